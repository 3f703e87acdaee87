"""Issue 7's real-time acceptance: controller and bench as two processes over udp_multicast.

    python3 benchmarks/realtime_udp.py [--duration 30] [--scenario nominal] [--runs 1]

Runs ``exo-codmp bench SCENARIO --bus udp_multicast --duration S --json`` (``--runs`` times),
which re-executes itself inside a private network namespace (``unshare -n``, multicast routed
to ``lo`` only: nothing leaves the machine) with the bench in a child process, both in real
time, the controller with SCHED_FIFO/mlockall when permitted and its CAN frames received in
the spin window before each release (``CanNode.prefetch``). Targets: deadline misses <= 0.5 %,
tick latency p99 <= 500 µs.

The miss count is the whole run's, every release included. Because this shared VM sometimes
stalls a process for > 10 ms (a bare loop sees the same: ``benchmarks/loop.py`` counts its
stalls), each run also says where its misses fell (``miss_breakdown``): per safety state,
releases skipped, stalls (ticks > 10 ms) and the misses in the 100 ticks after each, before and
after the first fault. A stall longer than the feedback timeout makes the controller latch a
stale-data fault (zero torque): that is the correct reaction, reported, not hidden.

Prints a table and one JSON line per run (``name`` realtime_udp_<scenario>, ``median_us``,
``p99_us``, ``miss_rate``, ``miss_breakdown``, ``steal_pct``: the share of both vCPUs' time the
hypervisor stole during the run, from /proc/stat, ...). Skips (exit 0, a note) without namespaces.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from typing import Any

from _host import StealMeter

from sim_bench.netns import netns_available


def one_run(scenario: str, duration: float) -> dict[str, Any] | None:
    cmd = [sys.executable, "-m", "exo_codmp", "bench", scenario, "--bus", "udp_multicast",
           "--duration", str(duration), "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=duration * 4 + 60,
                          check=False)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    if proc.returncode not in (0, 4, 5) or not lines:  # ok, fault latched, check failed
        print(proc.stderr, file=sys.stderr)
        return None
    return dict(json.loads(lines[-1]))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=30.0)
    p.add_argument("--scenario", default="nominal")
    p.add_argument("--runs", type=int, default=1)
    args = p.parse_args(argv)
    if not (args.duration > 0 and args.runs >= 1):
        p.error("--duration must be > 0 and --runs >= 1")
    ok, why = netns_available()
    if not ok:
        print(f"skipped: no private network namespace ({why})")
        return 0
    rows = []
    for i in range(args.runs):
        with StealMeter() as steal:
            s = one_run(args.scenario, args.duration)
        if s is None:
            return 1
        lat = s["tick_latency_us"]
        mb = s.get("miss_breakdown", {})
        row = {"name": f"realtime_udp_{args.scenario}", "run": i + 1,
               "median_us": lat["median"], "p99_us": lat["p99"], "max_us": lat["max"],
               "miss_rate": s["miss_rate"], "deadline_misses": s["deadline_misses"],
               "ticks": s["ticks"], "lateness_us": s.get("lateness_us"),
               "compute_us": s.get("compute_us"), "miss_breakdown": mb,
               "tracking_rmse_deg": s["tracking_rmse_deg"],
               "torque_limit_violations": s["torque_limit_violations"],
               "faults_detected": s["faults_detected"], "final_state": s["final_state"],
               "frames_sent": s["frames_sent"], "frames_received": s["frames_received"],
               "sched_fifo": s["realtime"]["sched_fifo"], "steal_pct": steal.percent,
               "compiled_core": s["compiled_core"],
               "meets_miss_target": s["miss_rate"] <= 0.005,
               "meets_p99_target": lat["p99"] <= 500}
        rows.append(row)
        stalls = mb.get("stalls", {})
        print(f"run {i + 1}: udp_multicast, two processes, {args.duration:g} s of "
              f"{args.scenario}: {s['ticks']} ticks, {s['deadline_misses']} misses "
              f"({100 * s['miss_rate']:.3f} %, target <= 0.5 %), tick latency median/p99/max "
              f"{lat['median']:.0f} / {lat['p99']:.0f} / {lat['max']:.0f} µs (target p99 <= "
              f"500), SCHED_FIFO {s['realtime']['sched_fifo']}, tracking RMSE "
              f"{s['tracking_rmse_deg']} deg, faults "
              f"{[f['reason'] for f in s['faults_detected']]}, final state {s['final_state']}, "
              f"CPU time stolen by the hypervisor {steal.percent} %")
        if mb:
            states = ", ".join(f"{k} {v['misses']}/{v['ticks']} (p99 {v['p99_us']:.0f} µs)"
                               for k, v in mb["by_state"].items())
            print(f"    misses by state: {states}; skipped releases {mb['skipped_periods']}; "
                  f"stalls > 10 ms: {stalls.get('count')} (max {stalls.get('max_ms')} ms), "
                  f"misses in stalls + 100 ticks after: {mb['misses_in_stall_shadow']}, "
                  f"elsewhere: {mb['misses_outside_stalls']}; before / after the first "
                  f"fault: {mb['before_first_fault']['misses']} / "
                  f"{mb['after_first_fault']['misses']} misses in "
                  f"{mb['before_first_fault']['ticks']} / {mb['after_first_fault']['ticks']} "
                  "ticks")
    for row in rows:
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
