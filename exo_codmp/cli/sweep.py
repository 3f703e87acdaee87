"""``exo-codmp sweep DATASET --Q a:b:step --L a:b:step --c a:b:step``: the paper's search."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from exo_codmp.output_contract import FORCE_HELP

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    from exo_codmp.campaign import add_campaign_arguments

    p = subparsers.add_parser(
        "sweep",
        help="grid search of the ILC parameters Q, L, c (mean Co-DMP RMSE)",
        description="Evaluate Co-DMP with learning over the grid Q x L x c (each a:b:step, "
        "end inclusive, or one value) on every trial of DATASET, vectorised over the grid and "
        "spread over local processes or a Dask cluster (a campaign: docs/campaigns.md). Prints "
        "the best (Q, L, c) and its mean RMSE; writes the RMSE surface as CSV (atomically, under "
        "the output contract: docs/outputs.md). With --campaign DIR every task's result is kept "
        "in DIR as it finishes and a rerun computes only what is missing.",
    )
    p.add_argument("dataset", metavar="DATASET", help="dataset folder (or its dataset.toml)")
    p.add_argument("--Q", required=True, metavar="A:B:STEP", help="Q-filter values (Eq. 16)")
    p.add_argument("--L", required=True, metavar="A:B:STEP", help="learning gains (Eq. 16)")
    p.add_argument("--c", required=True, metavar="A:B:STEP", help="force gains (Eq. 15)")
    add_campaign_arguments(p)
    p.add_argument("--campaign", metavar="DIR", default=None,
                   help="resumable campaign folder: each task's result is written there as it "
                   "finishes, a rerun reuses them, the surface goes to DIR/surface.csv "
                   "(default: none, nothing kept between runs)")
    p.add_argument("--cycles", type=int, default=5, help="predicted cycles scored (default 5)")
    p.add_argument("--method", choices=("paper", "improved"), default="paper",
                   help="learner formulation (default paper)")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="RMSE surface CSV (default: sweep.csv in the current folder, or only "
                   "DIR/surface.csv with --campaign)")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--learner", metavar="TOML", default=None,
                   help="LearnerConfig TOML file (fields of exo_codmp.dmp.LearnerConfig) "
                   "replacing the method's learner; --method then picks the baseline (default: the "
                   "method's own learner)")
    p.add_argument("--json", action="store_true", help="print the best point as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from exo_codmp.campaign import CampaignFolder, campaign_exit, check_scheduler
    from exo_codmp.evaluation.sweep import SURFACE_NAME, parse_range, run_sweep
    from exo_codmp.runtime.clock import MonotonicClock

    if args.scheduler is not None:
        check_scheduler(args.scheduler)  # before any work
    Q = parse_range(args.Q, "Q")
    L = parse_range(args.L, "L")
    c = parse_range(args.c, "c")
    from exo_codmp.output_contract import claim_output

    out = args.out if args.out is not None or args.campaign is not None else "sweep.csv"
    claim = None if out is None else claim_output(out, command="sweep", kind="file",
                                                  inputs=[args.dataset], force=args.force)
    learner = None
    if args.learner is not None:
        from exo_codmp.dmp import LearnerConfig

        learner = LearnerConfig.from_toml(args.learner)
    folder = None
    if args.campaign is not None:
        folder = CampaignFolder.open(args.campaign, command="sweep", inputs=[args.dataset],
                                     force=args.force)
    res = run_sweep(args.dataset, Q, L, c, cycles=args.cycles, method=args.method,
                    learner=learner, jobs=args.jobs, scheduler=args.scheduler,
                    campaign=folder, clock=MonotonicClock(),
                    progress=None if args.quiet else sys.stderr, out=claim)
    camp = res.campaign
    assert camp is not None
    if folder is not None:
        print(f"exo-codmp sweep: campaign {args.campaign}: {len(camp.keys)} tasks, "
              f"{camp.reused} reused, {camp.computed} computed, {len(camp.failures)} failed",
              file=sys.stderr)
    if not camp.ok:
        return campaign_exit("sweep", camp)
    best = res.best()
    surface = str(out) if out is not None else f"{args.campaign}/{SURFACE_NAME}"
    doc = {"dataset": str(args.dataset), "method": args.method, "cycles": args.cycles,
           "grid_points": int(res.Q.size), "best": best, "elapsed_s": round(res.elapsed_s, 3),
           "surface": surface, "tasks": len(camp.keys), "reused": camp.reused}
    if args.json:
        sys.stdout.write(json.dumps(doc) + "\n")
    else:
        print(f"best Q={best['Q']:g} L={best['L']:g} c={best['c']:g}: mean RMSE "
              f"{best['mean_rmse_deg']:.3f} deg over {len(res.cells)} cells "
              f"({res.Q.size} grid points, {res.elapsed_s:.1f} s); surface: {surface}")
    return 0
