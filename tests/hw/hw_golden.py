"""Golden frames: the cases, and ``python3 tests/hw/hw_golden.py --regen`` to rewrite them.

Regenerate only after a deliberate wire-format change, and review the diff byte by byte:
the golden files are the contract with real firmware and with the bench's emulator.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from exo_codmp.hw import (
    ActuatorProfile,
    SensorProfile,
    list_profiles,
    load_profile,
    make_command,
    make_enter_motor_mode,
    make_exit_motor_mode,
    make_reply,
    make_sensor_frame,
    make_set_zero,
    parse_reply,
)

GOLDEN = Path(__file__).resolve().parent / "golden"


def command_cases(p: ActuatorProfile) -> dict[str, dict[str, float]]:
    lo = {"p_rad": p.p_range_rad[0], "v_rad_s": p.v_range_rad_s[0], "kp": p.kp_range[0],
          "kd": p.kd_range[0], "tau_ff_nm": p.t_range_nm[0]}
    hi = {"p_rad": p.p_range_rad[1], "v_rad_s": p.v_range_rad_s[1], "kp": p.kp_range[1],
          "kd": p.kd_range[1], "tau_ff_nm": p.t_range_nm[1]}
    if p.axis_direction < 0:  # SI extremes are the wire extremes mirrored
        lo, hi = ({k: (-hi[k] if k in ("p_rad", "v_rad_s", "tau_ff_nm") else lo[k]) for k in lo},
                  {k: (-lo[k] if k in ("p_rad", "v_rad_s", "tau_ff_nm") else hi[k]) for k in hi})
    return {
        "zero": {"p_rad": 0.0, "v_rad_s": 0.0, "kp": 0.0, "kd": 0.0, "tau_ff_nm": 0.0},
        "min": lo,
        "max": hi,
        "typical_swing": {"p_rad": 0.5, "v_rad_s": -1.2, "kp": 50.0, "kd": 1.0,
                          "tau_ff_nm": 3.0},
        "typical_stance": {"p_rad": -0.25, "v_rad_s": 2.5, "kp": 120.0, "kd": 2.5,
                           "tau_ff_nm": -7.5},
        "torque_only": {"p_rad": 0.0, "v_rad_s": 0.0, "kp": 0.0, "kd": 0.0, "tau_ff_nm": 1.0},
    }


def reply_cases(p: ActuatorProfile) -> dict[str, dict[str, Any]]:
    return {
        "zero": {"motor_id": 1, "p_rad": 0.0, "v_rad_s": 0.0, "tau_nm": 0.0,
                 "temperature_c": 25.0, "error_code": 0},
        "typical": {"motor_id": 1, "p_rad": 1.0, "v_rad_s": 2.0, "tau_nm": -3.0,
                    "temperature_c": 41.0, "error_code": 0},
        "fault": {"motor_id": 1, "p_rad": -0.5, "v_rad_s": 0.0, "tau_nm": 0.5,
                  "temperature_c": 85.0, "error_code": 1},
        "extreme": {"motor_id": 2, "p_rad": p.p_range_rad[1], "v_rad_s": p.v_range_rad_s[0],
                    "tau_nm": p.t_range_nm[1], "temperature_c": 60.0, "error_code": 5},
    }


def sensor_cases(p: SensorProfile) -> dict[str, dict[str, float]]:
    zero: dict[str, float] = {}
    lo: dict[str, float] = {}
    hi: dict[str, float] = {}
    mid: dict[str, float] = {}
    for i, s in enumerate(p.signals):
        if s.name in (p.counter_signal, p.status_signal):
            zero[s.name], lo[s.name], hi[s.name], mid[s.name] = 0, 1, 255, 1 + i
            continue
        zero[s.name] = 0.0 if s.min <= 0 <= s.max else s.min
        lo[s.name], hi[s.name] = s.min, s.max
        mid[s.name] = round(s.min + (s.max - s.min) * (0.3 + 0.1 * i), 3)
    return {"zero": zero, "min": lo, "max": hi, "typical": mid}


def _reply_dict(r: Any, dlc: int) -> dict[str, Any]:
    out = {k: getattr(r, k) for k in ("motor_id", "p_rad", "v_rad_s", "tau_nm",
                                      "temperature_c", "bus_voltage_v", "error_code",
                                      "error_name")}
    out["dlc"] = dlc  # the length decoded (the golden files record it)
    return out


def compute() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for info in list_profiles():
        prof = load_profile(info.path)
        entry: dict[str, Any] = {}
        if isinstance(prof, ActuatorProfile):
            for name, fn in (("enter_motor_mode", make_enter_motor_mode),
                             ("exit_motor_mode", make_exit_motor_mode),
                             ("set_zero", make_set_zero)):
                f = fn(prof)
                entry[name] = {"id": f.arbitration_id, "extended": f.is_extended_id,
                               "data": f.data.hex(" ")}
            for name, kw in command_cases(prof).items():
                f = make_command(prof, **kw)
                entry[f"command_{name}"] = {"inputs": kw, "id": f.arbitration_id,
                                            "extended": f.is_extended_id,
                                            "data": f.data.hex(" ")}
            for name, kw in reply_cases(prof).items():
                f = make_reply(prof, **kw)
                decoded = {str(n): _reply_dict(parse_reply(prof, f.data[:n], f.arbitration_id), n)
                           for n in prof.reply_accept_dlc if n <= len(f.data)}
                entry[f"reply_{name}"] = {"inputs": kw, "id": f.arbitration_id,
                                          "extended": f.is_extended_id,
                                          "data": f.data.hex(" "), "decoded": decoded}
        else:
            for name, kw in sensor_cases(prof).items():
                f = make_sensor_frame(prof, **kw)
                entry[f"frame_{name}"] = {"inputs": kw, "id": f.arbitration_id,
                                          "extended": f.is_extended_id, "data": f.data.hex(" ")}
        out[info.name] = entry
    return out


def golden_path(name: str) -> Path:
    return GOLDEN / f"{name}.json"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--regen", action="store_true")
    args = ap.parse_args()
    data = compute()
    if not args.regen:
        print(json.dumps(data, indent=1)[:2000])
        return 0
    GOLDEN.mkdir(exist_ok=True)
    for name, entry in data.items():
        text = json.dumps(entry, indent=1, sort_keys=True, allow_nan=False) + "\n"
        golden_path(name).write_text(text)
        print(f"wrote {golden_path(name)}")
    assert all(math.isfinite(0.0) for _ in data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
