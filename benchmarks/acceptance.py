"""Issue 7 acceptance: every bench scenario, lockstep, with the bundled model; figures + checks.

    python3 benchmarks/acceptance.py [--scenarios nominal,bus-silence,...] [--duration S]
                                     [--bus virtual,lockstep]

For each scenario and each in-process transport it runs ``sim_bench.orchestrate.run_bench`` (the
same code as ``exo-codmp bench SCENARIO [--bus lockstep] --json``) and prints a table of the
headline figures and every expectation check, one row per (scenario, transport), the
transport in the ``bus`` column:

- ``virtual``: python-can's ``virtual`` bus, the default and reference transport;
- ``lockstep``: ``sim_bench.transports.LockstepBus`` (``sim_lockstep``), the same frames
  without python-can's per-frame deep copy (docs/bench.md, "Transports").

Everything but the timing (realtime factor, tick latency, deadline misses) is the same on both
(a test proves the frames are identical). Then one JSON object per line with ``name``
(``acceptance_<scenario>`` on virtual, ``acceptance_<scenario>_lockstep`` on lockstep),
``bus``, ``median_us`` / ``p99_us`` (controller tick compute in lockstep), the figures and the
checks, and ``steal_pct`` (the share of CPU time the hypervisor stole during the run, from
/proc/stat: the realtime factor drops with it).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time

from _host import StealMeter

from sim_bench import list_scenarios, load_scenario
from sim_bench.cli_bench import _jsonable
from sim_bench.orchestrate import run_bench

ISSUE_ORDER = ("nominal", "frame-loss-10", "bus-silence", "actuator-reboot", "sensor-spike",
               "sensor-nan", "cadence-change", "sensor-stuck")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", default=",".join(ISSUE_ORDER),
                   help="comma-separated scenario names (default: those issue 7 names and "
                   "issue 13's sensor-stuck)")
    p.add_argument("--duration", type=float, default=None, help="override every duration")
    p.add_argument("--bus", default="virtual,lockstep",
                   help="comma-separated in-process transports (default: virtual,lockstep)")
    args = p.parse_args(argv)
    buses = [b for b in args.bus.split(",") if b]
    if not buses or any(b not in ("virtual", "lockstep") for b in buses):
        p.error("--bus takes virtual and/or lockstep")
    names = [n for n in args.scenarios.split(",") if n]
    unknown = [n for n in names if n not in list_scenarios()]
    if unknown:
        p.error(f"unknown scenario(s): {', '.join(unknown)}")
    results = []
    for name, bus in itertools.product(names, buses):
        sc = load_scenario(name)
        if args.duration is not None:
            sc = sc.with_changes(duration_s=args.duration)
        t0 = time.perf_counter()
        with StealMeter() as steal:
            s = run_bench(sc, bus=bus).summary
        s["wall_s"] = time.perf_counter() - t0
        s["steal_pct"] = steal.percent
        results.append(s)
        checks = s["checks"]
        bad = [k for k, c in checks.items() if c["pass"] is False]
        print(f"{name:<16} bus {bus:<8} "
              f"rmse {s['tracking_rmse_deg'] or float('nan'):6.3f} deg  "
              f"last5/first5 {s.get('interaction_rms_last5_over_first5') or float('nan'):5.2f}  "
              f"viol {s['torque_limit_violations']}  rtf {s['realtime_factor']:5.2f}  "
              f"faults {[f['reason'] for f in s['faults_detected']][:3]}  "
              f"safe-stop {s['safe_stop_latency_ms']}  final {s['final_state']}  "
              f"steal {s['steal_pct']} %  "
              f"{'compiled' if s['compiled_core'] else 'interpreted'}  "
              f"{'OK' if not bad else 'FAIL ' + ','.join(bad)}", flush=True)
    for s in results:
        lat = s["tick_latency_us"]
        suffix = "" if s["bus"] == "virtual" else f"_{s['bus']}"
        row = {"name": f"acceptance_{s['scenario']}{suffix}", "median_us": lat["median"],
               "p99_us": lat["p99"], **{k: v for k, v in s.items() if k not in (
                   "interaction_torque_rms_per_cycle_nm", "realtime", "reference")}}
        print(json.dumps(_jsonable(row)))
    return 0 if all(c["pass"] is not False for s in results for c in s["checks"].values()) \
        else 1


if __name__ == "__main__":
    sys.exit(main())
