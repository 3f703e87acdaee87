"""``exo-codmp inspect DATASET [--json]``: what a three-legged dataset holds, trial by trial.

Per trial: the channels found, duration, sample rate, heel-strike times and cycle count per
participant, the RMS interaction force per gait cycle of P1 (the sagittal force after Eq. 1
and the 10 Hz filter, over each P1 cycle [start, end)), and warnings (NaN runs, fewer than 2
cycles). Bad input exits with status 2 and one line naming the file and line, column or key.

``--json`` prints exactly one object::

    {"trials": [{"pair": int, "trial": int, "file": str, "duration_s": float,
                 "sample_rate_hz": float,
                 "participants": {"P1": {"heel_strikes_s": [float], "cycles": int},
                                  "P2": {...}},
                 "force_rms_per_cycle_n": [float],
                 "channels": [str], "warnings": [str], "usable_for_fit": bool,
                 "events": {"P1": str, "P2": str}, "force": str | null}]}
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["register", "run", "summarize"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "inspect",
        help="show what a three-legged dataset holds (channels, heel strikes, cycles, force)",
        description="Show what a three-legged walking dataset holds, trial by trial: the "
        "channels found, duration, sample rate, heel-strike times and gait cycles of each "
        "participant, the RMS sagittal interaction force per gait cycle of P1 (after Eq. 1 and "
        "the 10 Hz filter) and warnings (NaN runs, fewer than 2 cycles). Bad input exits with "
        "status 2 and one line naming the file and line, column or key; --json prints the "
        "same as one JSON object (docs/dataset-format.md).",
    )
    p.add_argument("dataset", metavar="DATASET", help="dataset folder (holding dataset.toml)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the tables")
    p.add_argument("--fs", type=float, default=None, metavar="HZ",
                   help="resample rate [Hz] (default: the file's mean rate)")
    p.set_defaults(func=run)


def summarize(path: str, fs_hz: float | None = None) -> dict[str, Any]:
    """The ``--json`` object for the dataset at ``path`` (raises InputError on bad input)."""
    return _collect(path, fs_hz)[1]


def _collect(path: str, fs_hz: float | None) -> tuple[Any, dict[str, Any]]:
    from exo_codmp.dataset import load_dataset

    ds = load_dataset(path)
    trials: list[dict[str, Any]] = []
    for entry in ds.trials:
        pt = ds.process_trial(entry.pair, entry.trial, fs_hz)
        # imported only now: bad files are reported without loading scipy (fast exit 2)
        from exo_codmp.signals import cycle_rms

        rms: list[float] = []
        if pt.force_sagittal_n is not None:
            rms = [round(float(v), 6) for v in cycle_rms(pt.force_sagittal_n, pt.cycles["P1"])]
        trials.append({
            "pair": entry.pair,
            "trial": entry.trial,
            "file": entry.file,
            "duration_s": round(float(pt.t_s[-1] - pt.t_s[0]), 6),
            "sample_rate_hz": float(pt.fs_hz),
            "participants": {
                role: {
                    "heel_strikes_s": [round(float(v), 6) for v in pt.heel_strikes_s[role]],
                    "cycles": len(pt.cycles[role]),
                }
                for role in ("P1", "P2")
            },
            "force_rms_per_cycle_n": rms,
            "channels": list(pt.channels),
            "warnings": list(pt.warnings),
            "usable_for_fit": pt.usable_for_fit,
            "events": dict(pt.events_kind),
            "force": pt.force_kind,
        })
    return ds, {"trials": trials}


def _fmt_list(values: list[float], fmt: str, limit: int = 12) -> str:
    shown = " ".join(format(v, fmt) for v in values[:limit])
    return shown + (f" ... (+{len(values) - limit})" if len(values) > limit else "")


def run(args: argparse.Namespace) -> int:
    ds, summary = _collect(args.dataset, args.fs)
    out = sys.stdout
    if args.json:
        json.dump(summary, out)
        out.write("\n")
        return 0
    print(f"dataset {ds.name!r} ({args.dataset}): pairs {', '.join(map(str, ds.pairs))}; "
          f"{len(ds.trials)} trial(s)", file=out)
    header = f"{'pair':>4} {'trial':>5}  {'file':<28} {'dur [s]':>8} {'fs [Hz]':>8} " \
             f"{'P1 cyc':>6} {'P2 cyc':>6} {'force':<16} fit"
    print(header, file=out)
    print("-" * len(header), file=out)
    for tr in summary["trials"]:
        p = tr["participants"]
        print(f"{tr['pair']:>4} {tr['trial']:>5}  {tr['file']:<28} {tr['duration_s']:>8.3f} "
              f"{tr['sample_rate_hz']:>8.6g} {p['P1']['cycles']:>6} {p['P2']['cycles']:>6} "
              f"{tr['force'] or '-':<16} {'ok' if tr['usable_for_fit'] else 'NO'}", file=out)
    for tr in summary["trials"]:
        print(f"\npair {tr['pair']} trial {tr['trial']} ({tr['file']})", file=out)
        print(f"  channels: {', '.join(tr['channels'])}", file=out)
        for role in ("P1", "P2"):
            pp = tr["participants"][role]
            print(f"  {role} ({tr['events'][role]}): {len(pp['heel_strikes_s'])} heel strikes, "
                  f"{pp['cycles']} cycles; at [s]: {_fmt_list(pp['heel_strikes_s'], '.3f')}",
                  file=out)
        if tr["force"] is None:
            print("  force: none (solo trial)", file=out)
        else:
            print(f"  force RMS per P1 cycle [N]: "
                  f"{_fmt_list(tr['force_rms_per_cycle_n'], '.2f') or '-'}", file=out)
        for w in tr["warnings"]:
            print(f"  warning: {w}", file=out)
    return 0
