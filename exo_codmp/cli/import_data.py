"""``exo-codmp import FORMAT ...``: convert other people's gait data into a dataset.

``exo-codmp import moore2015 DATA.csv EVENTS.csv OUT [--mass-kg M] [--height-m H]`` writes
one block of the Moore, Hnat & van den Bogert (2015) treadmill export as a single-walker
dataset (:mod:`exo_codmp.dataset.moore2015`; docs/dataset-format.md, "Importing real gait
data"). OUT is claimed through the output contract (:mod:`exo_codmp.output_contract`): it
may be absent, empty or an earlier output of this command; anything else is refused unless
``--force`` (moved aside, never deleted); never inside the folder of an input file. A bad
input file is one line naming the file and its line or column, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from exo_codmp.cli.exit_codes import ExitCode
from exo_codmp.output_contract import FORCE_HELP

__all__ = ["COMMAND_MOORE", "register", "run_moore2015"]

#: The command name in the output's manifest.
COMMAND_MOORE = "import moore2015"


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "import",
        help="convert published gait data into a dataset (moore2015)",
        description="Convert a published gait recording into a dataset of this project's "
        "format (docs/dataset-format.md). One sub-command per source.",
    )
    sub = p.add_subparsers(dest="source", metavar="SOURCE")
    m = sub.add_parser(
        "moore2015",
        help="one block of the Moore, Hnat and van den Bogert (2015) treadmill export",
        description="Write one block of the Moore et al. (2015) treadmill-walking export "
        "(DATA.csv with time, joint angles in rad and belt forces; EVENTS.csv with the "
        "authors' heel strikes and toe-offs lhs, lto, rhs, rto) as a single-walker dataset "
        "(format 1.2, kind single-walker): P1 is the left leg, P2 the right leg of the one "
        "person; knee and hip flexion in deg, linearly resampled onto a uniform grid; each "
        "belt's vertical force as the gait-event channel; the labelled events as the trial's "
        "heel_strikes_pK_s and toe_offs_pK_s. OUT is written only when complete, and only if "
        "it is absent, empty or an earlier output of this command (docs/outputs.md), never "
        "inside the folder of an input. A bad input file: one line naming the file and the "
        "line or column, exit status 2.",
    )
    m.add_argument("data", metavar="DATA.csv", help="the data export (e.g. UnpertPre_data.csv)")
    m.add_argument("events", metavar="EVENTS.csv",
                   help="its event file (e.g. UnpertPre__event.csv)")
    m.add_argument("out", metavar="OUT", help="dataset folder to write")
    m.add_argument("--mass-kg", type=float, default=None, metavar="KG",
                   help="body mass in kg (default: mass of SubjectInfo.csv beside DATA.csv; "
                   "required without it)")
    m.add_argument("--height-m", type=float, default=None, metavar="M",
                   help="body height in m (default: height of SubjectInfo.csv beside "
                   "DATA.csv; required without it)")
    m.add_argument("--fs-hz", type=float, default=100.0, metavar="HZ",
                   help="rate of the uniform grid in Hz (default 100, the export's nominal "
                   "rate)")
    m.add_argument("--start-s", type=float, default=None, metavar="S",
                   help="keep the recording from S seconds on (its own time axis; default: "
                   "from its start)")
    m.add_argument("--end-s", type=float, default=None, metavar="S",
                   help="keep the recording up to S seconds (default: to its end)")
    m.add_argument("--force", action="store_true", help=FORCE_HELP)
    m.add_argument("--json", action="store_true",
                   help="print what was written as one JSON object on stdout (nothing else)")
    m.set_defaults(func=run_moore2015)
    p.set_defaults(func=_no_source, parser=p)


def _no_source(args: argparse.Namespace) -> int:
    args.parser.print_help(sys.stderr)
    return int(ExitCode.USAGE)


def run_moore2015(args: argparse.Namespace) -> int:
    from exo_codmp.dataset.errors import MissingFileError
    from exo_codmp.dataset.moore2015 import import_moore2015
    from exo_codmp.output_contract import claim_output

    data, events = Path(args.data), Path(args.events)
    for f in (data, events):  # a missing input is named before the output is judged
        if not f.is_file():
            raise MissingFileError("file not found" if not f.exists() else
                                   "not a regular file", source=str(f))
    # never inside (or over) the folder an input file lies in
    claim = claim_output(args.out, command=COMMAND_MOORE, force=args.force,
                         inputs=sorted({data.parent, events.parent}, key=str))
    res = import_moore2015(data, events, claim, mass_kg=args.mass_kg, height_m=args.height_m,
                           fs_hz=args.fs_hz, start_s=args.start_s, end_s=args.end_s)
    if args.json:
        sys.stdout.write(json.dumps({
            "out": str(args.out), "samples_recorded": res.samples_in,
            "recorded_t0_s": res.recorded_t0_s, "recorded_t1_s": res.recorded_t1_s,
            "samples": res.samples_out, "fs_hz": res.fs_hz, "t0_s": res.t0_s,
            "t1_s": res.t1_s, "largest_gap_s": res.largest_gap_s, "events": res.events,
            "events_in_file": res.events_in_file, "walker": res.walker,
            "mass_kg": res.mass_kg, "height_m": res.height_m}) + "\n")
        return int(ExitCode.OK)
    ev = ", ".join(f"{k} {n}" + (f" of {res.events_in_file[k]}"
                                 if n != res.events_in_file[k] else "")
                   for k, n in res.events.items())
    print(f"walker {res.walker} ({res.mass_kg:g} kg, {res.height_m:g} m): P1 = left leg, "
          "P2 = right leg")
    print(f"{res.samples_in} recorded samples ({res.recorded_t0_s:.3f}-{res.recorded_t1_s:.3f}"
          f" s, largest gap {res.largest_gap_s:.3f} s) -> {res.samples_out} samples at "
          f"{res.fs_hz:g} Hz, t = {res.t0_s:.3f}-{res.t1_s:.3f} s")
    print(f"events: {ev}")
    print(f"wrote {args.out}")
    return int(ExitCode.OK)
