"""``exo-codmp model urdf --exo-only``: write the leg model the tracking QP should use.

``exo-codmp model urdf --exo-only --thigh-length M --link-mass KG --link-com M
--link-inertia KG_M2 [--rotor-inertia KG_M2 --gear-ratio N] --out FILE [--force]``

Writes :func:`exo_codmp.runtime.exo_model.exo_only_urdf`: a hip-knee chain carrying only the
exoskeleton's shank link (plus the actuator's reflected rotor inertia), which the runtime
config names as ``[model] urdf``. The wearer's leg is not in it: it enters the QP through the
measured cuff torque (docs/controller.md). The file is written under the output contract
(docs/outputs.md): a new file with a sidecar manifest, an earlier output of this command
replaced, anything else refused unless ``--force`` (then moved aside, never deleted).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from exo_codmp.cli.exit_codes import ExitCode, finish
from exo_codmp.errors import InputError
from exo_codmp.output_contract import FORCE_HELP

__all__ = ["register", "run_urdf"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "model", help="write the leg model file the tracking QP uses (exo-only URDF)",
        description="Write model files for the runtime configuration. 'model urdf "
        "--exo-only' writes the URDF of the exoskeleton's own shank link (with the "
        "actuator's reflected rotor inertia) that [model] urdf names, so that the QP models "
        "what the motor moves and the wearer enters through the measured cuff torque.")
    sub = p.add_subparsers(dest="model_command", metavar="KIND")
    sub.required = True
    u = sub.add_parser(
        "urdf", help="the exo-only URDF for [model] urdf",
        description="Write a URDF of a hip-knee chain carrying only the exoskeleton's shank "
        "link: joints hip (about -y) and knee (about +y), a nominal 1 kg thigh, the link's "
        "mass, COM and inertia, plus the rotor inertia times the gear ratio squared about the "
        "knee axis. Name it in the runtime config as [model] urdf (a path relative to the "
        "config file). Values in SI units; measure or take them from the exoskeleton's CAD.")
    u.add_argument("--exo-only", action="store_true", required=True,
                   help="the exoskeleton's link alone, the wearer entering through the "
                   "measured cuff torque (required: the only kind written today; the "
                   "anthropometric leg needs no file, see [model] height_m and mass_kg)")
    u.add_argument("--thigh-length", type=float, required=True, metavar="M",
                   dest="thigh_length_m",
                   help="hip to knee axis distance in m (required; e.g. 0.245 times the "
                   "wearer's height)")
    u.add_argument("--link-mass", type=float, required=True, metavar="KG",
                   dest="link_mass_kg", help="mass of the exoskeleton's shank link in kg "
                   "(required; what the motor moves, cuff and strap included)")
    u.add_argument("--link-com", type=float, required=True, metavar="M", dest="link_com_m",
                   help="distance of the link's centre of mass below the knee axis in m "
                   "(required)")
    u.add_argument("--link-inertia", type=float, required=True, metavar="KG_M2",
                   dest="link_inertia_kgm2",
                   help="the link's inertia about its centre of mass, about the knee axis "
                   "direction, in kg m^2 (required)")
    u.add_argument("--rotor-inertia", type=float, default=0.0, metavar="KG_M2",
                   dest="rotor_inertia_kgm2",
                   help="the actuator's rotor inertia on the motor side in kg m^2 (default 0: "
                   "no reflected inertia)")
    u.add_argument("--gear-ratio", type=float, default=1.0, metavar="N",
                   help="the actuator's gear ratio, dimensionless; the reflected inertia is "
                   "rotor inertia times ratio squared (default 1)")
    u.add_argument("--out", required=True, metavar="FILE",
                   help="the URDF file to write (required; a sidecar manifest is written "
                   "beside it)")
    u.add_argument("--force", action="store_true", help=FORCE_HELP)
    u.set_defaults(func=run_urdf)


def run_urdf(args: argparse.Namespace) -> int:
    import math

    from exo_codmp.output_contract import claim_output, write_output_bytes
    from exo_codmp.runtime.exo_model import exo_only_urdf

    g = args.gear_ratio
    if not (math.isfinite(g) and g > 0):
        raise InputError(f"must be a finite number > 0, got {g!r}", key="--gear-ratio")
    if not (math.isfinite(args.rotor_inertia_kgm2) and args.rotor_inertia_kgm2 >= 0):
        raise InputError(f"must be a finite number >= 0, got {args.rotor_inertia_kgm2!r}",
                         key="--rotor-inertia")
    armature = args.rotor_inertia_kgm2 * g * g
    keys = {"thigh_length_m": "--thigh-length", "link_mass_kg": "--link-mass",
            "link_com_m": "--link-com", "link_inertia_kgm2": "--link-inertia"}
    try:
        text = exo_only_urdf(thigh_length_m=args.thigh_length_m, link_mass_kg=args.link_mass_kg,
                             link_com_m=args.link_com_m,
                             link_inertia_kgm2=args.link_inertia_kgm2, armature_kgm2=armature)
    except InputError as err:  # name the option, not the function's parameter
        raise InputError(err.message, key=keys.get(str(err.key), err.key)) from None
    claim = claim_output(args.out, command="model urdf", kind="file", force=args.force)
    path = write_output_bytes(claim, text.encode("utf-8"), command="model urdf")
    print(f"model urdf: link {args.link_mass_kg:g} kg, COM {args.link_com_m:g} m below the "
          f"knee, inertia {args.link_inertia_kgm2:g} + reflected {armature:.6g} kg m^2 about "
          f"the knee axis; thigh {args.thigh_length_m:g} m", file=sys.stderr)
    return finish("model urdf", ExitCode.OK, f"wrote {path}")
