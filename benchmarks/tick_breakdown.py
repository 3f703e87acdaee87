"""Where a simulated millisecond goes in a lockstep bench run (issue 7, realtime factor).

    python3 benchmarks/tick_breakdown.py [--scenario nominal] [--duration 20] [--bus lockstep]

Runs ``sim_bench.orchestrate.run_bench`` (the code behind ``exo-codmp bench --json``) with
``perf_counter`` wrapped around the three things a lockstep period does: the controller tick
(``ExoController.tick``), the bench step (``Bench.step``) and the bench CLI's truth sampling.
Together they are nearly all of the loop's wall time per period (the realtime factor is 1 ms
over that); the rest is the loop itself, the wrappers (~1 µs each) and the stop sequence.
Prints a table, then one JSON object per part with ``name``, ``median_us``, ``mean_us``,
``p99_us``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import sim_bench.orchestrate as orchestrate
from exo_codmp.build_info import compiled_core
from exo_codmp.runtime.controller import ExoController
from sim_bench import Bench, load_scenario


def _timed(cls: Any, name: str, into: list[float]) -> Callable[[], None]:
    """Wrap ``cls.name`` to append each call's duration (s) to ``into``; returns the undo."""
    orig = getattr(cls, name)
    pc = time.perf_counter

    def wrapper(self: Any, *args: Any) -> Any:
        t0 = pc()
        out = orig(self, *args)
        into.append(pc() - t0)
        return out

    setattr(cls, name, wrapper)
    return lambda: setattr(cls, name, orig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="nominal")
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--bus", default="lockstep", choices=("lockstep", "virtual"))
    args = p.parse_args(argv)
    if compiled_core():
        # compiled methods call each other directly, past the perf_counter wrappers
        print("tick_breakdown.py times the pure-Python build only: the compiled core calls "
              "these methods directly; run it where exo_codmp is installed without "
              "EXO_CODMP_COMPILE", file=sys.stderr)
        return 2
    parts: dict[str, list[float]] = {"controller_tick": [], "bench_step": [], "truth_sample": []}
    undo = [_timed(ExoController, "tick", parts["controller_tick"]),
            _timed(Bench, "step", parts["bench_step"]),
            _timed(orchestrate.TruthLog, "sample", parts["truth_sample"])]
    try:
        sc = load_scenario(args.scenario).with_changes(duration_s=args.duration)
        s = orchestrate.run_bench(sc, twin=False, bus=args.bus).summary
    finally:
        for u in undo:
            u()
    rtf = s["realtime_factor"]
    print(f"{args.scenario}, {args.duration:g} s on {args.bus}: realtime factor {rtf:.2f} "
          f"({1e3 / rtf:.1f} µs of wall time per simulated ms)")
    print(f"{'part':<16} {'calls':>7} {'mean µs':>8} {'median µs':>10} {'p99 µs':>8}")
    rows = []
    for name, v in parts.items():
        us = np.asarray(v) * 1e6
        row = {"name": f"tick_breakdown_{name}", "calls": int(us.size),
               "mean_us": round(float(us.mean()), 2), "median_us": round(float(np.median(us)), 2),
               "p99_us": round(float(np.percentile(us, 99)), 2)}
        rows.append(row)
        print(f"{name:<16} {row['calls']:>7} {row['mean_us']:>8.1f} {row['median_us']:>10.1f} "
              f"{row['p99_us']:>8.1f}")
    for row in rows:
        print(json.dumps({**row, "scenario": args.scenario, "bus": args.bus,
                          "realtime_factor": rtf}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
