"""``exo-codmp sweep DATASET --Q a:b:step --L a:b:step --c a:b:step``: the paper's search."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from exo_codmp.output_contract import FORCE_HELP

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="grid search of the ILC parameters Q, L, c (mean Co-DMP RMSE)",
        description="Evaluate Co-DMP with learning over the grid Q x L x c (each a:b:step, "
        "end inclusive, or one value) on every trial of DATASET, vectorised over the grid and "
        "spread over processes. Prints the best (Q, L, c) and its mean RMSE; writes the RMSE "
        "surface as CSV (atomically, under the output contract: docs/outputs.md).",
    )
    p.add_argument("dataset", metavar="DATASET", help="dataset folder (or its dataset.toml)")
    p.add_argument("--Q", required=True, metavar="A:B:STEP", help="Q-filter values (Eq. 16)")
    p.add_argument("--L", required=True, metavar="A:B:STEP", help="learning gains (Eq. 16)")
    p.add_argument("--c", required=True, metavar="A:B:STEP", help="force gains (Eq. 15)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--cycles", type=int, default=5, help="predicted cycles scored (default 5)")
    p.add_argument("--method", choices=("paper", "improved"), default="paper",
                   help="learner formulation (default paper)")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="RMSE surface CSV (default: sweep.csv in the current folder)")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--learner", metavar="TOML", default=None,
                   help="LearnerConfig TOML file (fields of exo_codmp.dmp.LearnerConfig) "
                   "replacing the method's learner; --method then picks the baseline (default: the "
                   "method's own learner)")
    p.add_argument("--json", action="store_true", help="print the best point as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from exo_codmp.evaluation.sweep import parse_range, run_sweep
    from exo_codmp.runtime.clock import MonotonicClock

    Q = parse_range(args.Q, "Q")
    L = parse_range(args.L, "L")
    c = parse_range(args.c, "c")
    from exo_codmp.output_contract import claim_output

    out = args.out if args.out is not None else "sweep.csv"
    claim = claim_output(out, command="sweep", kind="file", inputs=[args.dataset], force=args.force)
    learner = None
    if args.learner is not None:
        from exo_codmp.dmp import LearnerConfig

        learner = LearnerConfig.from_toml(args.learner)
    res = run_sweep(args.dataset, Q, L, c, cycles=args.cycles, method=args.method,
                    learner=learner,
                    jobs=args.jobs, clock=MonotonicClock(),
                    progress=None if args.quiet else sys.stderr, out=claim)
    best = res.best()
    doc = {"dataset": str(args.dataset), "method": args.method, "cycles": args.cycles,
           "grid_points": int(res.Q.size), "best": best, "elapsed_s": round(res.elapsed_s, 3),
           "surface": str(out)}
    if args.json:
        sys.stdout.write(json.dumps(doc) + "\n")
    else:
        print(f"best Q={best['Q']:g} L={best['L']:g} c={best['c']:g}: mean RMSE "
              f"{best['mean_rmse_deg']:.3f} deg over {len(res.cells)} cells "
              f"({res.Q.size} grid points, {res.elapsed_s:.1f} s); surface: {out}")
    return 0
