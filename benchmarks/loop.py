"""Deadline misses of the runtime loop against a bare Python loop, measured in the same run.

This machine is a shared 2-vCPU VM: even a bare loop that waits as well as Python can (sleep
in 50 µs chunks, then spin the last 200 µs -- the wait ``MonotonicClock`` uses; GC frozen;
SCHED_FIFO and mlockall when permitted) misses some of its 1 kHz periods because the
hypervisor preempts it. So we run:

- ``loop_bare``: a plain ``for`` loop doing ~100 µs of numpy work per period;
- ``loop_runtime_synthetic``: :class:`exo_codmp.runtime.loop.FixedRateLoop` (realtime=True)
  doing the same work, alternating with ``loop_bare`` in segments (both see the same noise);
- ``loop_runtime_udp`` (unless ``--no-udp``): the REAL controller tick, controller and bench as
  two processes over udp_multicast in a private network namespace (``exo-codmp bench nominal
  --bus udp_multicast --json``, one continuous run of ``--duration`` s), with a bare loop of
  ``--duration`` / 2 s just before and just after it (``loop_bare_around_udp``);

- ``loop_bare_pair`` (unless ``--no-udp``): the like-for-like baseline of that two-process
  run: the same bare loop while a second process runs a bare loop of ~60 µs of work per period
  (about the bench's step) at a lower SCHED_FIFO priority, as the bench process does;

and report each one's tick latency (release to completion) median/p99/max, its miss rate, its
stalls (ticks > 10 ms late or long: VM preemptions), the CPU time the hypervisor stole while it
ran (``steal_pct``, from /proc/stat: the share of both vCPUs' time) and the miss-rate ratio
ours / bare (goal <= 1.5).

    python3 benchmarks/loop.py [--duration 30] [--segment 5] [--rate 1000] [--no-udp]

Prints a table, then one JSON object per line (``name``, ``median_us``, ``p99_us``,
``max_us``, ``miss_rate``, ``misses``, ``periods``, ``stalls_over_10ms``, ``steal_pct``; and
``loop_ratio`` / ``loop_ratio_udp`` / ``loop_ratio_udp_pair`` with ``ratio``).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from _host import StealMeter

from exo_codmp.build_info import compiled_core
from exo_codmp.runtime.clock import MonotonicClock
from exo_codmp.runtime.loop import FixedRateLoop, TickStats, gc_frozen, realtime_priority


def make_work(target_us: float = 100.0) -> tuple[Callable[[], None], float]:
    """A numpy workload calibrated to ~``target_us``, allocating nothing per call."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((48, 48))
    x = rng.standard_normal(48)
    y = np.empty(48)
    reps = [1]

    def work() -> None:
        for _ in range(reps[0]):
            np.dot(a, x, out=y)
            np.tanh(y, out=y)
            np.multiply(y, 0.5, out=x)

    def paced_median_s(n: int = 200) -> float:
        # Measured as in the loop (one call per millisecond): a warm back-to-back loop is
        # about twice as fast on this VM as calls separated by a sleep.
        clock = MonotonicClock(200e-6)
        out = np.empty(n)
        t = time.perf_counter()
        for i in range(n):
            t += 1e-3
            clock.sleep_until(t)
            t0 = time.perf_counter()
            work()
            out[i] = time.perf_counter() - t0
        return float(np.median(out))

    for _ in range(4):  # calibrate the repetition count
        reps[0] = max(1, round(reps[0] * target_us * 1e-6 / paced_median_s()))
    samples = [paced_median_s()]
    return work, samples[0] * 1e6


def bare_segment(work: Callable[[], None], stats: TickStats, n: int, rate_hz: float) -> None:
    """The reference: the simplest loop with the best wait we know (sleep in 50 µs chunks,
    then spin the last 200 µs: what ``MonotonicClock`` does, written out inline)."""
    period = 1.0 / rate_hz
    spin = 200e-6
    chunk = 50e-6
    perf = time.perf_counter
    sleep = time.sleep
    t0 = perf() + period
    k = 0
    while k < n:
        release = t0 + k * period
        remaining = release - spin - perf()
        while remaining > 0.0:
            sleep(chunk if remaining > chunk else remaining)
            remaining = release - spin - perf()
        while perf() < release:
            pass
        wake = perf()
        work()
        end = perf()
        stats.record(max(0.0, wake - release), end - wake)
        k += 1
        behind = perf() - (t0 + k * period)
        if behind > period:
            n_skip = min(int(behind / period), n - k)
            stats.record_skipped(n_skip)
            k += n_skip


def stalls_over(stats: TickStats, limit_s: float = 10e-3) -> int:
    """Ticks whose latency exceeded ``limit_s`` (VM preemptions, on this machine)."""
    m = min(stats.ticks, stats.capacity)
    return int(np.count_nonzero(stats.latency_s[:m] > limit_s))


def bare_run(work: Callable[[], None], seconds: float, rate_hz: float) -> TickStats:
    n = max(1, int(seconds * rate_hz))
    stats = TickStats(1.0 / rate_hz, n)
    with realtime_priority(), gc_frozen():
        bare_segment(work, stats, n, rate_hz)
    return stats


#: The partner process's work per period (µs): about the bench's step over udp_multicast.
PARTNER_WORK_US = 60.0


def partner_main(seconds: float, rate_hz: float) -> int:
    """The second process of ``loop_bare_pair``: calibrate, say ``ready``, wait for ``go`` on
    stdin, then run a bare loop of :data:`PARTNER_WORK_US` at SCHED_FIFO priority 40 (the
    bench process's)."""
    work, _ = make_work(PARTNER_WORK_US)
    print("ready", flush=True)
    if sys.stdin.readline().strip() != "go":
        return 1
    n = max(1, int(seconds * rate_hz))
    stats = TickStats(1.0 / rate_hz, n)
    with realtime_priority(40), gc_frozen():
        bare_segment(work, stats, n, rate_hz)
    return 0


def bare_pair_run(work: Callable[[], None], seconds: float, rate_hz: float) -> TickStats:
    """:func:`bare_run` while a partner process (:func:`partner_main`) loads the other vCPU."""
    child = subprocess.Popen(
        [sys.executable, __file__, "--partner", str(seconds + 1.0), "--rate", str(rate_hz)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert child.stdin is not None and child.stdout is not None
    try:
        if child.stdout.readline().strip() != "ready":
            raise RuntimeError("the partner loop did not start")
        child.stdin.write("go\n")
        child.stdin.flush()
        return bare_run(work, seconds, rate_hz)
    finally:
        child.wait(timeout=seconds + 30)


def udp_run(duration_s: float) -> dict[str, Any] | None:
    """The real two-process run (``exo-codmp bench nominal --bus udp_multicast --json``)."""
    from sim_bench.netns import netns_available

    ok, why = netns_available()
    if not ok:
        print(f"udp run skipped: no private network namespace ({why})")
        return None
    cmd = [sys.executable, "-m", "exo_codmp", "bench", "nominal", "--bus", "udp_multicast",
           "--duration", str(duration_s), "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=duration_s * 4 + 60,
                          check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode not in (0, 4, 5) or not lines:  # ok, fault latched, check failed
        print(f"udp run failed: {proc.stderr[-2000:]}", file=sys.stderr)
        return None
    return dict(json.loads(lines[-1]))


class _Accumulate:
    """Concatenate several loop runs' per-tick figures into one TickStats."""

    def __init__(self, period_s: float, capacity: int) -> None:
        self.total = TickStats(period_s, capacity)

    def add(self, part: TickStats) -> None:
        m = min(part.ticks, part.capacity)
        for i in range(m):
            self.total.record(float(part.lateness_s[i]), float(part.compute_s[i]))
        self.total.record_skipped(part.skipped)


def _row(name: str, stats: TickStats, steal_pct: float | None) -> dict[str, Any]:
    s = stats.summary()
    lat = s["tick_latency_us"]
    return {
        "name": name,
        "median_us": round(lat["median"], 2),
        "p99_us": round(lat["p99"], 2),
        "max_us": round(lat["max"], 2),
        "compute_median_us": round(s["compute_us"]["median"], 2),
        "miss_rate": s["miss_rate"],
        "misses": s["deadline_misses"],
        "periods": s["periods"],
        "stalls_over_10ms": stalls_over(stats),
        "steal_pct": steal_pct,
        "compiled_core": compiled_core(),
    }


def _ratio(ours: float, bare: float) -> float:
    return (ours / bare) if bare > 0 else (0.0 if ours == 0 else math.inf)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=30.0, help="seconds per loop (default 30)")
    p.add_argument("--segment", type=float, default=5.0, help="alternation segment (s)")
    p.add_argument("--rate", type=float, default=1000.0, help="loop rate (Hz)")
    p.add_argument("--no-udp", action="store_true",
                   help="skip the real controller over udp_multicast (two processes) and its "
                        "two-process bare baseline")
    p.add_argument("--partner", type=float, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.partner is not None:  # the second process of loop_bare_pair
        return partner_main(args.partner, args.rate)
    if not (args.duration > 0 and args.segment > 0 and args.rate > 0):
        p.error("--duration, --segment and --rate must be > 0")

    work, work_us = make_work()
    tick_name = "synthetic"

    def tick(t_s: float, dt_s: float) -> None:
        work()

    period = 1.0 / args.rate
    n_total = int(args.duration * args.rate)
    n_seg = max(1, int(args.segment * args.rate))
    bare = _Accumulate(period, n_total)
    ours = _Accumulate(period, n_total)
    seg_stats = TickStats(period, n_seg)
    loop = FixedRateLoop(tick, rate_hz=args.rate, clock=MonotonicClock(200e-6),
                         realtime=True, capacity=n_seg, handle_signals=True)
    rt_report = None
    done = 0
    with StealMeter() as steal_bare:  # both loops alternate: one steal figure for the two
        while done < n_total:
            n = min(n_seg, n_total - done)
            seg_stats.reset()
            with realtime_priority(), gc_frozen():
                bare_segment(work, seg_stats, n, args.rate)
            bare.add(seg_stats)
            gc.collect()
            res = loop.run(max_ticks=n)
            rt_report = res.realtime
            ours.add(loop.stats)
            done += n
            if res.stop_reason.startswith("signal"):
                break

    rows = [_row("loop_bare", bare.total, steal_bare.percent),
            _row(f"loop_runtime_{tick_name}", ours.total, steal_bare.percent)]
    b, o = rows[0]["miss_rate"], rows[1]["miss_rate"]
    ratio = _ratio(o, b)

    udp_rows: list[dict[str, Any]] = []
    udp_summary: dict[str, Any] | None = None
    if not args.no_udp:
        around = _Accumulate(period, n_total + 2)
        with StealMeter() as steal_around:
            around.add(bare_run(work, args.duration / 2, args.rate))
        with StealMeter() as steal_udp:
            udp_summary = udp_run(args.duration)
        with StealMeter() as steal_after:
            around.add(bare_run(work, args.duration / 2, args.rate))
        with StealMeter() as steal_pair:
            pair = bare_pair_run(work, args.duration, args.rate)
        st = [x for x in (steal_around.percent, steal_after.percent) if x is not None]
        udp_rows.append(_row("loop_bare_around_udp", around.total,
                             round(sum(st) / len(st), 2) if st else None))
        udp_rows.append(_row("loop_bare_pair", pair, steal_pair.percent))
        if udp_summary is not None:
            lat = udp_summary["tick_latency_us"]
            mb = udp_summary.get("miss_breakdown", {})
            udp_rows.append({
                "name": "loop_runtime_udp",
                "median_us": lat["median"], "p99_us": lat["p99"], "max_us": lat["max"],
                "compute_median_us": udp_summary.get("compute_us", {}).get("median"),
                "miss_rate": udp_summary["miss_rate"],
                "misses": udp_summary["deadline_misses"],
                "periods": udp_summary["ticks"] + mb.get("skipped_periods", 0),
                "stalls_over_10ms": mb.get("stalls", {}).get("count"),
                "faults_detected": [f["reason"] for f in udp_summary["faults_detected"]],
                "steal_pct": steal_udp.percent,
                "miss_breakdown": mb,
            })

    print(f"loop benchmark: {args.rate:g} Hz, {args.duration:g} s per loop in "
          f"{args.segment:g} s alternating segments, synthetic work {work_us:.0f} µs median")
    if rt_report is not None:
        print(f"realtime: SCHED_FIFO={rt_report.sched_fifo} (prio {rt_report.sched_priority}), "
              f"mlockall={rt_report.mlockall}, gc frozen={rt_report.gc_frozen}"
              + (f", notes: {'; '.join(rt_report.notes)}" if rt_report.notes else ""))
    print(f"{'loop':<28}{'median µs':>11}{'p99 µs':>10}{'max µs':>10}{'misses':>8}"
          f"{'periods':>9}{'miss %':>9}{'stalls':>8}{'steal %':>9}")
    for r in rows + udp_rows:
        print(f"{r['name']:<28}{r['median_us']:>11.1f}{r['p99_us']:>10.1f}{r['max_us']:>10.1f}"
              f"{r['misses']:>8d}{r['periods']:>9d}{100 * r['miss_rate']:>9.3f}"
              f"{r['stalls_over_10ms']!s:>8}{r['steal_pct']!s:>9}")
    print(f"miss-rate ratio ours/bare, synthetic tick: {ratio:.2f} (goal <= 1.5)")
    udp_ratio = pair_ratio = None
    if len(udp_rows) == 3:
        ours_udp, pair_rate = udp_rows[2]["miss_rate"], udp_rows[1]["miss_rate"]
        udp_ratio = _ratio(ours_udp, udp_rows[0]["miss_rate"])
        pair_ratio = _ratio(ours_udp, pair_rate)
        print(f"miss-rate ratio ours/bare, real controller over udp_multicast (bare loop "
              f"{args.duration / 2:g} s before + after): {udp_ratio:.2f} (goal <= 1.5); faults "
              f"{udp_rows[2]['faults_detected']}")
        print(f"miss-rate ratio ours/bare pair (two processes, as the udp run): "
              f"{pair_ratio:.2f}")
    for r in rows + udp_rows:
        print(json.dumps(r))
    print(json.dumps({"name": "loop_ratio", "median_us": rows[1]["median_us"],
                      "p99_us": rows[1]["p99_us"], "ratio": ratio if math.isfinite(ratio)
                      else None, "miss_rate": o, "bare_miss_rate": b}))
    if udp_ratio is not None and pair_ratio is not None:
        for name, q, base in (("loop_ratio_udp", udp_ratio, udp_rows[0]),
                              ("loop_ratio_udp_pair", pair_ratio, udp_rows[1])):
            print(json.dumps({"name": name, "median_us": udp_rows[2]["median_us"],
                              "p99_us": udp_rows[2]["p99_us"],
                              "ratio": q if math.isfinite(q) else None,
                              "miss_rate": udp_rows[2]["miss_rate"],
                              "bare_miss_rate": base["miss_rate"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
