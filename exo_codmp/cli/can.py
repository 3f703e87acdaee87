"""``exo-codmp can``: CAN profiles, bus budget, and log decoding.

- ``exo-codmp can list``: the profiles on the search path;
- ``exo-codmp can budget --profile P [--profile P2 ...] [--rate HZ] [--sensors S[@HZ] ...]
  [--bitrate B] [--json]``: bus load of one command + one reply per actuator tick plus each
  sensor at its rate. A worst-case load above 70 % prints a warning on stderr; the exit status
  stays 0 (the budget is advice, not a failure) unless ``--strict`` is given (then 1);
- ``exo-codmp can decode FILE --profile P [--motor-id N ...] [--sensor S ...] [--out CSV]``:
  decode a python-can log (``.asc``, ``.blf``, ``.log``, ``.csv``, ``.trc`` ... anything
  ``can.LogReader`` reads) into a CSV of SI values; a missing or unreadable file is a one-line
  error with exit status 2.

python-can and the hardware layer are imported inside the run functions only.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from pathlib import Path
from typing import Any

from exo_codmp.errors import InputError
from exo_codmp.output_contract import FORCE_HELP, claim_output, write_output_bytes

__all__ = ["register"]

#: CSV columns of ``can decode`` (empty where a frame kind has no such field).
ACTUATOR_COLUMNS = ("motor_id", "p_rad", "v_rad_s", "kp", "kd", "tau_ff_nm", "tau_nm",
                    "temperature_c", "bus_voltage_v", "error_code", "error_name")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "can", help="CAN profiles: bus budget, log decoding",
        description="Work with the CAN profiles (the TOML files that describe an actuator's or "
        "a sensor's frames, docs/can-profiles.md) without any hardware: list the profiles on "
        "the search path, compute the bus load of a configuration against the bitrate, or "
        "decode a python-can log into a CSV of SI values.")
    sub = p.add_subparsers(dest="can_command", metavar="CAN_COMMAND")

    ls = sub.add_parser("list", help="list the actuator and sensor profiles found",
                        description="List the actuator and sensor profiles on the search path "
                        "(the bundled ones and those in the folders of EXO_CODMP_PROFILE_PATH): "
                        "one line each with its name, its kind and the file it comes from.")
    ls.set_defaults(func=run_list)

    b = sub.add_parser(
        "budget", help="bus load of a configuration against the bitrate",
        description="The bus load of a configuration: one command and one reply per actuator "
        "per control tick, plus each sensor at its rate, as a share of the bitrate, nominal "
        "(no stuff bits) and worst case (maximum bit stuffing). A worst-case load above 70 % "
        "prints a warning on stderr; the exit status stays 0 (the budget is advice) unless "
        "--strict is given, then 1.")
    b.add_argument("--profile", action="append", required=True, metavar="P",
                   help="actuator profile name or path (repeat for several actuators; motor "
                        "ids count up from the profile's default id)")
    b.add_argument("--rate", type=float, default=1000.0, metavar="HZ",
                   help="actuator command rate in Hz (one command + one reply per tick; "
                        "default 1000)")
    b.add_argument("--sensors", nargs="*", default=[], metavar="S[@HZ]",
                   help="sensor profiles, each optionally with its rate in Hz (default: no "
                        "sensors; a sensor without @HZ at its profile's rate)")
    b.add_argument("--bitrate", type=int, default=None, metavar="B",
                   help="bus bitrate in bit/s (default: the first profile's)")
    b.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the table")
    b.add_argument("--strict", action="store_true",
                   help="exit 1 (not 0) when the worst-case load exceeds 70 %%")
    b.set_defaults(func=run_budget)

    d = sub.add_parser(
        "decode", help="decode a python-can log into a CSV of SI values",
        description="Decode a python-can log (.asc, .blf, .log, .csv, .trc: anything "
        "python-can's LogReader reads) with an actuator profile and any sensor profiles into "
        "a CSV of SI values, one row per frame: commands, replies, special frames, sensor "
        "readings, and unknown or malformed frames named as such. A missing, unreadable or "
        "empty log is a one-line error with exit status 2.")
    d.add_argument("file", type=Path, metavar="FILE", help="log file (.asc, .blf, .log, ...)")
    d.add_argument("--profile", required=True, metavar="P", help="actuator profile name or path")
    d.add_argument("--motor-id", type=int, action="append", default=None, metavar="N",
                   help="motor ids on the bus (default: the profile's default id)")
    d.add_argument("--sensor", action="append", default=[], metavar="S",
                   help="sensor profile name or path (repeat for several; default: none)")
    d.add_argument("--out", type=Path, default=None, metavar="CSV",
                   help="output CSV (written atomically, docs/outputs.md; default: stdout)")
    d.add_argument("--force", action="store_true", help=FORCE_HELP)
    d.set_defaults(func=run_decode)
    p.set_defaults(func=lambda args: _no_sub(p))


def _no_sub(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return 2


def run_list(args: argparse.Namespace) -> int:
    from exo_codmp.hw import list_profiles

    for info in list_profiles():
        print(f"{info.name:<24} {info.kind:<9} {info.path}")
    return 0


def run_budget(args: argparse.Namespace) -> int:
    from exo_codmp.hw import bus_budget, load_actuator_profile, load_sensor_profile
    from exo_codmp.hw.budget import WARN_LOAD

    acts = []
    for i, name in enumerate(args.profile):
        prof = load_actuator_profile(name)
        acts.append((prof, args.rate, prof.default_motor_id + i))
    sensors = []
    for spec in args.sensors:
        name, _, rate = spec.partition("@")
        sprof = load_sensor_profile(name)
        try:
            hz = float(rate) if rate else sprof.rate_hz
        except ValueError:
            raise InputError(f"bad rate in {spec!r}", key="--sensors") from None
        sensors.append((sprof, hz))
    bitrate = args.bitrate if args.bitrate is not None else acts[0][0].bitrate
    report = bus_budget(acts, sensors, bitrate=bitrate)
    if args.json:
        print(json.dumps({
            "bitrate": bitrate, "load_nominal": report.load_nominal,
            "load_worst": report.load_worst, "warn_above": WARN_LOAD,
            "rows": [{"name": r.name, "arbitration_id": r.arbitration_id, "dlc": r.dlc,
                      "rate_hz": r.rate_hz, "bits_nominal": r.bits_nominal,
                      "bits_worst": r.bits_worst, "load_nominal": r.load_nominal,
                      "load_worst": r.load_worst} for r in report.rows]}))
    else:
        print(report.table())
    if report.over_warning:
        print(f"exo-codmp: warning: worst-case bus load {100 * report.load_worst:.1f} % exceeds "
              f"{100 * WARN_LOAD:.0f} % of {bitrate} bit/s", file=sys.stderr)
        return 1 if args.strict else 0
    return 0


def _fmt(x: float | int | str | None) -> str:
    if x is None:
        return ""
    if isinstance(x, float):
        return repr(x)
    return str(x)


def run_decode(args: argparse.Namespace) -> int:
    import can

    from exo_codmp.hw import (
        FrameError,
        MotorCommand,
        SpecialCommand,
        SpecialKind,
        load_actuator_profile,
        load_sensor_profile,
        parse_command,
        parse_reply,
        parse_sensor_frame,
    )
    from exo_codmp.hw.codec import command_id, reply_id

    prof = load_actuator_profile(args.profile)
    sensors = [load_sensor_profile(s) for s in args.sensor]
    claim = None if args.out is None else claim_output(
        args.out, command="can decode", kind="file", inputs=[args.file], force=args.force)
    motor_ids = args.motor_id or [prof.default_motor_id]
    cmd_ids = {(command_id(prof, m), prof.command_extended) for m in motor_ids}
    rep_ids = {(reply_id(prof, m), prof.reply_extended) for m in motor_ids}
    by_id = {(s.arbitration_id, s.extended): s for s in sensors}
    sensor_cols: list[str] = []
    for s in sensors:
        sensor_cols += [f"{s.name}.{n}" for n in s.value_names]
    header = ["timestamp_s", "arbitration_id", "extended", "direction", "kind",
              *ACTUATOR_COLUMNS, *sensor_cols, "flags", "detail"]
    special_names = {SpecialKind.ENTER: "enter_motor_mode", SpecialKind.EXIT: "exit_motor_mode",
                     SpecialKind.ZERO: "set_zero"}

    path: Path = args.file
    if not path.is_file():
        raise InputError("no such log file", source=path)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    n = 0
    try:
        reader = can.LogReader(str(path))
        try:
            for msg in reader:
                row: dict[str, str] = {
                    "timestamp_s": repr(float(msg.timestamp)),
                    "arbitration_id": f"0x{msg.arbitration_id:X}",
                    "extended": "1" if msg.is_extended_id else "0",
                    "direction": "rx" if msg.is_rx else "tx",
                }
                key = (msg.arbitration_id, bool(msg.is_extended_id))
                data = bytes(msg.data)
                try:
                    if msg.is_error_frame:
                        row["kind"] = "error_frame"
                    elif key in cmd_ids:
                        cmd = parse_command(prof, msg.arbitration_id, data)
                        row["motor_id"] = str(cmd.motor_id)
                        if isinstance(cmd, SpecialCommand):
                            row["kind"] = special_names[cmd.kind]
                        elif isinstance(cmd, MotorCommand):
                            row["kind"] = "command"
                            row.update(p_rad=_fmt(cmd.p_rad), v_rad_s=_fmt(cmd.v_rad_s),
                                       kp=_fmt(cmd.kp), kd=_fmt(cmd.kd),
                                       tau_ff_nm=_fmt(cmd.tau_ff_nm))
                    elif key in rep_ids:
                        rep = parse_reply(prof, data, msg.arbitration_id)
                        row.update(kind="reply", motor_id=str(rep.motor_id),
                                   p_rad=_fmt(rep.p_rad), v_rad_s=_fmt(rep.v_rad_s),
                                   tau_nm=_fmt(rep.tau_nm),
                                   temperature_c=_fmt(rep.temperature_c),
                                   bus_voltage_v=_fmt(rep.bus_voltage_v),
                                   error_code=_fmt(rep.error_code),
                                   error_name=_fmt(rep.error_name))
                    elif key in by_id:
                        sp = by_id[key]
                        rd = parse_sensor_frame(sp, msg.arbitration_id, data)
                        row["kind"] = sp.name
                        for k, v in rd.values.items():
                            row[f"{sp.name}.{k}"] = _fmt(v)
                        row["flags"] = "|".join(sorted(rd.flags))
                    else:
                        row["kind"] = "unknown"
                        row["detail"] = data.hex()
                except FrameError as err:
                    row["kind"] = "malformed"
                    row["detail"] = f"{err.reason}: {err}"
                writer.writerow([row.get(c, "") for c in header])
                n += 1
        finally:
            stop = getattr(reader, "stop", None)
            if stop is not None:
                stop()
    except InputError:
        raise
    except Exception as err:  # any reader failure is a bad input file, reported in one line
        raise InputError(f"cannot read CAN log: {type(err).__name__}: {err}",
                         source=path) from err
    if n == 0:
        raise InputError("no CAN frames in this log (empty, truncated or not a CAN log)",
                         source=path)
    if args.out is None:
        sys.stdout.write(buf.getvalue())
    else:
        assert claim is not None
        write_output_bytes(claim, buf.getvalue().encode("utf-8"))
        print(f"decoded {n} frames -> {args.out}", file=sys.stderr)
    return 0
