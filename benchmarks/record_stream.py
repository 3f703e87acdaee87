"""What streaming a recording to disk costs the 1 kHz loop (``exo_codmp.runtime.stream``).

The stream formats rows in the loop's idle time, appends them every 0.25 s and has a helper
thread fsync the file every second; the tick itself is unchanged. This measures, interleaved in the same run (off,
on, off, on, ...: both see the same machine noise):

- ``loop_off`` / ``loop_on``: a :class:`~exo_codmp.runtime.loop.FixedRateLoop` at 1 kHz on the
  wall clock whose tick appends one 18-column row (``SESSION_COLUMNS``) to a
  :class:`~exo_codmp.runtime.recorder.SessionRecorder` and does ~60 µs of numpy work (about
  the controller tick), without / with a :class:`~exo_codmp.runtime.stream.TrialStream` as the
  loop's ``idle``;
- ``bench_off`` / ``bench_on``: the real controller against the bench, paced on the wall
  clock (``run_bench(realtime=True)``), without / with ``record_dir``.

For each: the tick's own compute time (``compute_us``, loop only), its latency (release to
completion) median/p99/max, the deadline-miss rate and the hypervisor's steal. Each figure is
the median over the segments of that variant.

    python3 benchmarks/record_stream.py [--segments 4] [--segment-s 5]

Prints a table, then one JSON object per line.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from _host import StealMeter
from loop import make_work

from exo_codmp.dataset import begin_dataset, begin_trial
from exo_codmp.runtime.clock import MonotonicClock
from exo_codmp.runtime.controller import SESSION_COLUMNS
from exo_codmp.runtime.loop import FixedRateLoop
from exo_codmp.runtime.recorder import SessionRecorder
from exo_codmp.runtime.stream import TrialStream


def loop_segment(work: Any, seconds: float, stream_on: bool, tmp: Path, k: int
                 ) -> dict[str, Any]:
    rec = SessionRecorder(SESSION_COLUMNS)
    stream = None
    if stream_on:
        d = tmp / f"loop{k}"
        begin_dataset(d, name="bench", participants=[
            {"id": "w", "pair": 1, "role": "P1", "tied_leg": "R"},
            {"id": "c", "pair": 1, "role": "P2", "tied_leg": "R"}])
        _, path = begin_trial(d, pair=1, trial=1, columns=SESSION_COLUMNS)
        stream = TrialStream(rec, path, SESSION_COLUMNS)
    n = len(SESSION_COLUMNS)

    def tick(t_s: float, dt_s: float) -> None:
        work()
        rec.append((t_s, *([0.5] * 3), 0.0, 0.0, *([1.25] * (n - 6))))

    loop = FixedRateLoop(tick, rate_hz=1000.0, clock=MonotonicClock(), realtime=True,
                         idle=stream.pump if stream is not None else None)
    with StealMeter() as steal:
        res = loop.run(duration_s=seconds)
    if stream is not None:
        assert stream.close() == rec.rows
    s = res.stats
    return {"compute_us": s["compute_us"], "tick_latency_us": s["tick_latency_us"],
            "miss_rate": s["miss_rate"], "steal_pct": steal.percent}


def bench_segment(seconds: float, record: bool, tmp: Path, k: int) -> dict[str, Any]:
    from sim_bench import load_scenario
    from sim_bench.orchestrate import run_bench

    sc = load_scenario("nominal").with_changes(duration_s=seconds)
    with StealMeter() as steal:
        run = run_bench(sc, realtime=True, record_dir=tmp / f"bench{k}" if record else None)
    s = run.summary
    return {"tick_latency_us": s["tick_latency_us"],
            "miss_rate": s["deadline_misses"] / max(1, s["ticks"]), "steal_pct": steal.percent}


def _median(rows: list[dict[str, Any]], key: str, sub: str | None = None) -> float | None:
    vals = [r[key][sub] if sub else r[key] for r in rows if r.get(key) is not None]
    return round(statistics.median(vals), 4) if vals else None


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--segments", type=int, default=4, help="segments per variant")
    p.add_argument("--segment-s", type=float, default=5.0, help="seconds per segment")
    p.add_argument("--no-bench", action="store_true", help="only the loop cases")
    args = p.parse_args()
    work, work_us = make_work(60.0)
    results: dict[str, list[dict[str, Any]]] = {}
    with tempfile.TemporaryDirectory(prefix="exo_codmp_stream_bench_") as tmpname:
        tmp = Path(tmpname)
        k = 0
        for _ in range(args.segments):
            for on in (False, True):
                name = f"loop_{'on' if on else 'off'}"
                results.setdefault(name, []).append(
                    loop_segment(work, args.segment_s, on, tmp, k))
                k += 1
            if not args.no_bench:
                for on in (False, True):
                    name = f"bench_{'on' if on else 'off'}"
                    results.setdefault(name, []).append(
                        bench_segment(args.segment_s, on, tmp, k))
                    k += 1
    rows = []
    for name, segs in results.items():
        row: dict[str, Any] = {"name": name, "segments": len(segs),
                               "segment_s": args.segment_s}
        for key in ("compute_us", "tick_latency_us"):
            for sub in ("median", "p99", "max"):
                v = _median(segs, key, sub) if key in segs[0] else None
                if v is not None:
                    row[f"{key.removesuffix('_us')}_{sub}_us"] = round(v, 1)
        row["miss_rate"] = _median(segs, "miss_rate")
        row["steal_pct"] = _median(segs, "steal_pct")
        rows.append(row)
    print(f"numpy work per tick ~{work_us:.0f} µs; medians over {args.segments} segments of "
          f"{args.segment_s:g} s, variants interleaved", file=sys.stderr)
    hdr = ("name", "compute_median_us", "compute_p99_us", "tick_latency_median_us",
           "tick_latency_p99_us", "tick_latency_max_us", "miss_rate", "steal_pct")
    print("  ".join(f"{h:>22}" for h in hdr))
    for r in rows:
        print("  ".join(f"{r.get(h, '-')!s:>22}" for h in hdr))
    for r in rows:
        print(json.dumps(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
