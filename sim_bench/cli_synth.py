"""``exo-codmp synth OUT``: write a synthetic three-legged walking dataset (issue 3 item 6)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from exo_codmp.errors import InputError
from exo_codmp.output_contract import FORCE_HELP

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "synth",
        help="write a synthetic three-legged walking dataset (with ground_truth.json)",
        description="Simulate pairs of walkers tied at one ankle (tension-only cable, load "
        "cell, IMU yaw, smart shoes, sensor noise) and write a dataset folder in format "
        "exo-codmp/three-legged version 1, plus ground_truth.json.",
    )
    p.add_argument("out", metavar="OUT",
                   help="dataset folder to write: absent, empty or an earlier synth output "
                   "(replaced atomically; docs/outputs.md)")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--pairs", type=int, default=2, help="number of pairs (default 2)")
    p.add_argument("--trials", type=int, default=3, help="trials per pair (default 3)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--fs", type=float, default=100.0, dest="fs_hz",
                   help="nominal sample rate in Hz (default 100)")
    p.add_argument("--duration", type=float, default=12.0, dest="duration_s",
                   help="trial length in s (default 12, about 10 strides)")
    p.add_argument("--cadence-change", action="store_true",
                   help="P1 of pair 2 changes cadence by +15%% half-way through trial 2")
    p.add_argument("--force-spike", action="store_true",
                   help="a stumble jerks the cable in pair 1, trial 3, third gait cycle")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary (per trial RMS sagittal force) on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from exo_codmp.output_contract import claim_output
    from sim_bench.synth import SynthConfig, write_synth

    try:
        cfg = SynthConfig(pairs=args.pairs, trials=args.trials, seed=args.seed,
                          fs_hz=args.fs_hz, duration_s=args.duration_s,
                          cadence_change=args.cadence_change, force_spike=args.force_spike)
    except ValueError as err:
        raise InputError(str(err), key="synth") from err
    claim = claim_output(args.out, command="synth", force=args.force)
    ds = write_synth(claim, cfg)
    rows = [{"pair": t["pair"], "trial": t["trial"], "file": t["file"],
             "force_sagittal_rms_n": round(t["force_sagittal_rms_n"], 3)}
            for t in ds.ground_truth["trials"]]
    if args.json:
        print(json.dumps({"dataset": str(args.out), "trials": rows}))
    else:
        for r in rows:
            print(f"pair {r['pair']} trial {r['trial']}: {r['file']}  "
                  f"RMS F_N {r['force_sagittal_rms_n']:.2f} N", file=sys.stderr)
        print(f"wrote {args.out}", file=sys.stderr)
    return 0
