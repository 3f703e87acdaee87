"""Benchmark of ``exo-codmp bench --population``: 50 walkers over the documented ranges.

Targets (issue 16): every walker tracking <= 2 deg, interaction torque of the last 5 cycles
<= 50 % of the first 5 (steady walkers), zero torque-limit violations, <= 2 % of ticks at the
torque limit after the first 5 s (``sim_bench.population.TARGETS``).

    python3 benchmarks/population.py [-n 50] [--seed 2] [--jobs 1] [--duration 60]
        [--controller '{"ilc_harmonics": null}']

Prints one JSON object per walker as it finishes (``name`` "walker", its scores), then one
``name`` "worst" (the worst walker) and one ``name`` "population" (how many passed, the
controller settings, the wall time). ``--controller`` overrides fields of the bench's
``BenchSettings`` (a JSON object), e.g. to score the controller as it was before a change.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

from exo_codmp.runtime.clock import MonotonicClock
from sim_bench.bench_config import BENCH
from sim_bench.population import run_population, worst_walker


def _line(obj: dict) -> None:
    print(json.dumps(obj, default=lambda v: None if v != v else v), flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--scheduler", default=None, help="a Dask scheduler's address")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--controller", default="{}")
    args = ap.parse_args()
    controller = json.loads(args.controller)
    settings = {"duration_s": args.duration, "controller": controller}
    clock = MonotonicClock()
    t0 = clock.now()
    run = run_population(args.n, args.seed, settings, jobs=args.jobs,
                         scheduler=args.scheduler, progress=sys.stderr, clock=clock)
    wall = clock.now() - t0
    results = run.walkers
    for r in results:
        _line({"name": "walker", **r})
    _line({"name": "worst", **worst_walker(results)})
    _line({"name": "population", "n": args.n, "seed": args.seed,
           "passed": sum(1 for r in results if r["pass"]), "duration_s": args.duration,
           "tasks_failed": len(run.campaign.failures), "mode": run.campaign.mode,
           "controller": dataclasses.asdict(dataclasses.replace(BENCH, **controller)),
           "wall_s": round(wall, 1), "unix_time": round(time.time())})
    return 0


if __name__ == "__main__":
    sys.exit(main())
