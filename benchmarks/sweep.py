"""Benchmark of ``exo-codmp sweep``: 1,000 (Q, L, c) combinations on a 2-pair, 3-trial dataset.

Target (issue 3 item 7): <= 60 s on this 2-core machine with ``--jobs 2``.

    python3 benchmarks/sweep.py [--jobs 2 | --scheduler tcp://HOST:PORT] [--repeats 1]
                                [--method paper]

Prints a table and one JSON object per line: ``name``, ``median_us`` (wall time per grid
combination, median over repeats), ``total_s`` (median wall time of the whole sweep),
``combinations``, ``jobs``, ``best``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from exo_codmp.evaluation.sweep import parse_range, run_sweep
from exo_codmp.runtime.clock import MonotonicClock
from sim_bench.synth import SynthConfig, write_synth

GRID = {"Q": "0.5:0.95:0.05", "L": "0.02:0.2:0.02", "c": "0.0:0.45:0.05"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--scheduler", default=None, help="a running Dask scheduler instead")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--method", default="paper", choices=("paper", "improved"))
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    grid = {k: parse_range(v, k) for k, v in GRID.items()}
    n = int(np.prod([g.size for g in grid.values()]))
    with tempfile.TemporaryDirectory(prefix="exo-codmp-bench-") as tmp:
        data = Path(tmp) / "synth"
        write_synth(data, SynthConfig(pairs=2, trials=3, seed=args.seed))
        totals = []
        best = {}
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            res = run_sweep(data, grid["Q"], grid["L"], grid["c"], method=args.method,
                            jobs=args.jobs, scheduler=args.scheduler, clock=MonotonicClock(),
                            progress=sys.stderr,
                            out=Path(tmp) / "surface.csv")
            totals.append(time.perf_counter() - t0)
            best = res.best()
    total = statistics.median(totals)
    where = "dask" if args.scheduler else f"jobs{args.jobs}"
    row = {"name": f"sweep_{n}_{args.method}_{where}",
           "median_us": round(total / n * 1e6, 1), "total_s": round(total, 3),
           "combinations": n, "jobs": args.jobs, "trials": 6, "repeats": args.repeats,
           "target_total_s": 60.0, "best": best}
    print(f"{'benchmark':<28} {'combos':>6} {'jobs':>4} {'total s':>8} {'us/combo':>9}")
    print(f"{row['name']:<28} {n:>6} {args.jobs:>4} {total:8.2f} {row['median_us']:9.1f}")
    print(f"best: {best}")
    print(json.dumps(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
