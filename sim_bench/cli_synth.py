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
    p.add_argument("--pairs", type=int, default=2, help="number of pairs, 1 to 9 (default 2)")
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
    g = p.add_argument_group(
        "coupling pathways", "each pathway has a magnitude and a switch; --coupling picks a "
        "named setting (docs/fitting.md), the flags below override it")
    g.add_argument("--coupling", default="default",
                   choices=("default", "informative", "control", "kinematic"),
                   help="default: the original generator; informative: a taut tie, knees "
                   "deflected by the force, phases entrained by it; control: the same force "
                   "channel without entrainment or knee deflection, recorded from an "
                   "independent walk; kinematic: no entrainment or knee deflection, this "
                   "walk's own tie force")
    g.add_argument("--force-source", choices=("tie", "independent"), default=None,
                   help="tie: the load cell measures this walk's tie; independent: the tie "
                   "of an independent walk of the same pair, a force with no information "
                   "(default: the --coupling setting's; tie except for control)")
    g.add_argument("--knee-compliance", type=float, default=None, metavar="DEG_PER_N",
                   help="mean knee deflection in deg per N of sagittal tie force (x U(0.6, 1.4) "
                   "per person); 0 switches the pathway off (default: the --coupling "
                   "setting's; for default, each person's U(0.05, 0.12) deg/N)")
    g.add_argument("--no-knee-compliance", action="store_true", help="= --knee-compliance 0")
    g.add_argument("--entrainment", type=float, default=None, metavar="SCALE",
                   help="scale of the force-driven phase and cadence adaptation (1 = the "
                   "generator's gains); 0 switches entrainment off (default: the --coupling "
                   "setting's, 1 for default and informative)")
    g.add_argument("--no-entrainment", action="store_true", help="= --entrainment 0")
    g.add_argument("--rest-length", type=float, default=None, metavar="M",
                   help="tie rest length in m across the 0.25 m gap, shorter = taut (default: the "
                   "--coupling setting's, 0.25 for default, 0.20 for the others)")
    g.add_argument("--stride-cv", type=float, default=None, metavar="FRACTION",
                   help="stride-to-stride cadence variability as a fraction, 0: off (default: "
                   "the --coupling setting's, 0.015 for default, 0.03 for the others)")
    g.add_argument("--cadence-drift", type=float, default=None, metavar="FRACTION",
                   help="partner-dependent drift of the preferred cadence over a trial "
                   "(each walker U(-1, 1) x FRACTION; default: the --coupling setting's, 0 "
                   "(off) for default, 0.03 for the others)")
    p.add_argument("--json", action="store_true",
                   help="print a JSON summary (per trial RMS sagittal force) on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from exo_codmp.output_contract import claim_output
    from sim_bench.synth import SynthConfig, write_synth
    from sim_bench.synth.generate import COUPLING_PRESETS

    kw = dict(COUPLING_PRESETS[args.coupling])
    over = {"knee_compliance_deg_per_n": 0.0 if args.no_knee_compliance else args.knee_compliance,
            "entrainment": 0.0 if args.no_entrainment else args.entrainment,
            "rest_length_m": args.rest_length, "stride_cv": args.stride_cv,
            "cadence_drift": args.cadence_drift, "force_source": args.force_source}
    kw.update({k: v for k, v in over.items() if v is not None})
    try:
        cfg = SynthConfig(pairs=args.pairs, trials=args.trials, seed=args.seed,
                          fs_hz=args.fs_hz, duration_s=args.duration_s,
                          cadence_change=args.cadence_change, force_spike=args.force_spike,
                          **kw)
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
