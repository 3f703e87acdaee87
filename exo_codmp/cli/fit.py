"""``exo-codmp fit DATASET --out DIR``: reproduce Table II and write the fitted models.

``exo-codmp fit DATASET DATASET ... --out DIR`` (or ``--cohort``): the same evaluation on every
dataset, as a resumable campaign on local processes or a Dask cluster (docs/campaigns.md)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from exo_codmp.output_contract import FORCE_HELP

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "fit",
        help="evaluate Co-DMP with learning vs the baseline DMP and write the fitted models",
        description="For every pair, trial and participant of DATASET: the baseline DMP (fitted "
        "on the previous cycle) and the Co-DMP with iterative learning, RMSE over the first N "
        "predicted cycles (Table II). Writes DIR/rmse.csv, DIR/results.json, DIR/model.json, "
        "DIR/models/*.json and DIR/plots/*.png; DIR is replaced only when complete, and only if "
        "it is absent, empty or an earlier fit output (docs/outputs.md). With two or more "
        "datasets (or --cohort), a cohort fit: every dataset evaluated as one task of a "
        "resumable campaign on local processes or a Dask cluster, DIR holding cohort.csv, "
        "cohort.json and the task results (docs/campaigns.md).",
    )
    from exo_codmp.campaign import add_campaign_arguments

    p.add_argument("dataset", metavar="DATASET", nargs="+",
                   help="dataset folder (or its dataset.toml); several for a cohort fit")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--cycles", type=int, default=5,
                   help="predicted cycles scored per participant (default 5, as the paper)")
    p.add_argument("--method", choices=("paper", "improved"), default="paper",
                   help="paper: Eqs. 2-17 as printed, with the interpretation choices of "
                   "docs/formulation.md where the paper is silent; improved: the measured "
                   "variant with the learned, gated force coupling (default: paper)")
    p.add_argument("--baseline", choices=("lwr", "global"), default=None,
                   help="regression of the baseline DMP (default: lwr for paper, global for "
                   "improved)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--learner", metavar="TOML", default=None,
                   help="LearnerConfig TOML file (fields of exo_codmp.dmp.LearnerConfig) "
                   "replacing the method's learner; --method then picks the baseline (default: the "
                   "method's own learner)")
    p.add_argument("--tune", action="store_true",
                   help="choose the method's gains by leave-one-pair-out cross-validation "
                   "(paper: Q, L, c; improved: force_ridge, force_memory_cycles), report the "
                   "held-out score and fit with the gains chosen (docs/fitting.md)")
    p.add_argument("--json", action="store_true",
                   help="print the result rows as one JSON object on stdout (nothing else)")
    p.add_argument("--cohort", action="store_true",
                   help="a cohort fit even of one dataset (implied by two or more): a resumable "
                   "campaign folder with cohort.csv, no models or plots (docs/campaigns.md)")
    add_campaign_arguments(p)
    p.add_argument("--quiet", action="store_true", help="cohort fit: no progress lines")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.cohort or len(args.dataset) > 1:
        return _run_cohort(args)
    if args.scheduler is not None or args.jobs != 1:
        from exo_codmp.errors import InputError

        raise InputError("--jobs and --scheduler run a cohort fit: give two or more datasets "
                         "or --cohort", key="--jobs" if args.scheduler is None else "--scheduler")
    args.dataset = args.dataset[0]
    return _run_single(args)


def _run_cohort(args: argparse.Namespace) -> int:
    from exo_codmp.campaign import CampaignFolder, campaign_exit, check_scheduler
    from exo_codmp.evaluation.cohort import run_cohort
    from exo_codmp.runtime.clock import MonotonicClock

    if args.scheduler is not None:
        check_scheduler(args.scheduler)  # before any work
    folder = CampaignFolder.open(args.out, command="fit", inputs=args.dataset, force=args.force)
    learner = None
    if args.learner is not None:
        from exo_codmp.dmp import LearnerConfig

        learner = LearnerConfig.from_toml(args.learner)
    res = run_cohort(args.dataset, cycles=args.cycles, method=args.method,
                     baseline=args.baseline, learner=learner, tune=args.tune, jobs=args.jobs,
                     scheduler=args.scheduler, folder=folder, clock=MonotonicClock(),
                     progress=None if args.quiet else sys.stderr)
    camp = res.campaign
    print(f"exo-codmp fit: cohort {args.out}: {len(camp.keys)} datasets, {camp.reused} reused, "
          f"{camp.computed} computed, {len(camp.failures)} failed", file=sys.stderr)
    if not camp.ok:
        return campaign_exit("fit", camp)
    if args.json:
        sys.stdout.write(json.dumps(res.to_json()) + "\n")
        return 0
    for name, doc in zip(args.dataset, res.docs, strict=True):
        assert doc is not None
        rows = doc["rows"]
        wins = sum(r["rmse_codmp_deg"] < r["rmse_baseline_deg"] for r in rows)
        mean_c = sum(r["rmse_codmp_deg"] for r in rows) / max(len(rows), 1)
        mean_b = sum(r["rmse_baseline_deg"] for r in rows) / max(len(rows), 1)
        print(f"{name}: Co-DMP beats the baseline in {wins} of {len(rows)} cells; mean RMSE "
              f"Co-DMP {mean_c:.3f} deg, baseline {mean_b:.3f} deg")
    print(f"wrote {args.out}/cohort.csv")
    return 0


def _run_single(args: argparse.Namespace) -> int:
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation import EvalConfig, evaluate_dataset, write_evaluation
    from exo_codmp.output_contract import claim_output

    claim = claim_output(args.out, command="fit", inputs=[args.dataset], force=args.force)

    learner = None
    if args.learner is not None:
        from exo_codmp.dmp import LearnerConfig

        learner = LearnerConfig.from_toml(args.learner)
    cfg = EvalConfig(cycles=args.cycles, method=args.method, baseline=args.baseline,
                     learner=learner)
    ds = load_dataset(args.dataset)
    for entry in ds.trials:
        if entry.cut_short:  # a recording that never finished: its complete rows are used
            print(f"exo-codmp fit: warning: pair {entry.pair} trial {entry.trial} "
                  f"({entry.file}) was cut short: its recording did not finish (status = "
                  "\"recording\"); fitting its complete rows", file=sys.stderr)
    tuned = None
    if args.tune:
        from exo_codmp.evaluation.tune import tune

        tuned, cfg = tune(ds, cfg)
    result = evaluate_dataset(ds, cfg, label=str(args.dataset))
    write_evaluation(result, ds, claim, plots=not args.no_plots)
    if args.json:
        doc = result.to_json()
        if tuned is not None:
            doc["tune"] = tuned.to_json()
        sys.stdout.write(json.dumps(doc) + "\n")
        return 0
    if tuned is not None:
        print(f"tuned (leave-one-pair-out): {tuned.chosen}; held-out mean RMSE "
              f"{tuned.held_out_rmse_deg:.3f} deg (the method's default gains: "
              f"{tuned.default_held_out_rmse_deg:.3f} deg)")
    print(f"{'pair':>4} {'trial':>5}  {'P1 Co-DMP':>9} {'P1 unc':>7} {'P1 base':>8}  "
          f"{'P2 Co-DMP':>9} {'P2 unc':>7} {'P2 base':>8}   (RMSE, deg, {args.method}; "
          "unc = the same learner without the force)")
    for t in result.trials:
        r = {row.role: row for row in t.rows}
        print(f"{t.pair:>4} {t.trial:>5}  {r['P1'].rmse_codmp_deg:9.3f} "
              f"{r['P1'].rmse_uncoupled_deg:7.3f} "
              f"{r['P1'].rmse_baseline_deg:8.3f}  {r['P2'].rmse_codmp_deg:9.3f} "
              f"{r['P2'].rmse_uncoupled_deg:7.3f} {r['P2'].rmse_baseline_deg:8.3f}")
    wins = sum(row.rmse_codmp_deg < row.rmse_baseline_deg for row in result.rows)
    print(f"Co-DMP beats the baseline in {wins} of {len(result.rows)} cells; wrote {args.out}")
    return 0
