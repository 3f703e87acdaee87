"""Each profile's DBC is committed, up to date, and decodes like the codec (within 1 LSB)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cantools
import numpy as np
import pytest
from hw_helpers import ACTUATORS, SENSORS

from exo_codmp.hw import (
    MotorCommand,
    list_profiles,
    load_actuator_profile,
    load_sensor_profile,
    make_command,
    make_reply,
    make_sensor_frame,
    parse_command,
    parse_reply,
    parse_sensor_frame,
)
from exo_codmp.hw.codec import lsb
from exo_codmp.hw.dbc import profile_to_dbc

N = 200


def test_committed_dbc_files_are_up_to_date(profiles_dir: Path) -> None:
    for info in list_profiles():
        dbc = info.path.with_suffix(".dbc")
        from exo_codmp.hw import load_profile

        assert dbc.read_text() == profile_to_dbc(load_profile(info.path)), (
            f"{dbc.name} is stale: run python3 hw/can_profiles/make_dbc.py")
    proc = subprocess.run([sys.executable, str(profiles_dir / "make_dbc.py"), "--check"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stdout


@pytest.mark.parametrize("name", ACTUATORS)
def test_actuator_dbc_agrees_with_codec(name: str, profiles_dir: Path) -> None:
    p = load_actuator_profile(name)
    db = cantools.database.load_file(str(profiles_dir / f"{name}.dbc"))
    cmd_msg = db.get_message_by_frame_id(p.command_id_base + p.default_motor_id)
    rep_msg = db.get_message_by_frame_id(p.reply_id_base)
    rng = np.random.default_rng(5)
    d = p.axis_direction
    tol = {f: lsb(*p.field_range(f), 16 if f == "p" else 12) * 1.0001 for f in
           ("p", "v", "kp", "kd", "t")}
    names = {"p": "p_des_rad", "v": "v_des_rad_s", "kp": "kp_nm_per_rad",
             "kd": "kd_nm_s_per_rad", "t": "tau_ff_nm"}
    for _ in range(N):
        kw = {}
        for f, key in (("p", "p_rad"), ("v", "v_rad_s"), ("kp", "kp"), ("kd", "kd"),
                       ("t", "tau_ff_nm")):
            lo, hi = p.field_range(f)
            x = rng.uniform(lo, hi)
            kw[key] = float(d * x if f in ("p", "v", "t") else x)
        frame = make_command(p, **kw)
        ours = parse_command(p, frame.arbitration_id, frame.data)
        assert isinstance(ours, MotorCommand)
        theirs = cmd_msg.decode(frame.data, decode_choices=False)
        for f, key in (("p", "p_rad"), ("v", "v_rad_s"), ("kp", "kp"), ("kd", "kd"),
                       ("t", "tau_ff_nm")):
            # the same bytes decode to the same value (well within 1 LSB)
            assert abs(float(theirs[names[f]]) - getattr(ours, key)) <= tol[f] * 1e-3, (f, key)
        # cantools encodes (rounding) within 1 LSB of our encoding
        enc = cmd_msg.encode({names[f]: getattr(ours, k) for f, k in (
            ("p", "p_rad"), ("v", "v_rad_s"), ("kp", "kp"), ("kd", "kd"), ("t", "tau_ff_nm"))},
            scaling=True, strict=False)
        back = parse_command(p, frame.arbitration_id, enc)
        assert isinstance(back, MotorCommand)
        for f, key in (("p", "p_rad"), ("v", "v_rad_s"), ("kp", "kp"), ("kd", "kd"),
                       ("t", "tau_ff_nm")):
            assert abs(getattr(back, key) - getattr(ours, key)) <= tol[f], (f, key)
        # replies
        rf = make_reply(p, motor_id=p.default_motor_id, p_rad=kw["p_rad"],
                        v_rad_s=kw["v_rad_s"], tau_nm=kw["tau_ff_nm"],
                        temperature_c=float(rng.integers(0, 100)),
                        error_code=int(rng.integers(0, 7)))
        r = parse_reply(p, rf.data, rf.arbitration_id)
        t = rep_msg.decode(rf.data, decode_choices=False)
        assert int(t["motor_id"]) == r.motor_id
        assert abs(float(t["p_rad"]) - r.p_rad) <= tol["p"] * 1e-3
        assert abs(float(t["v_rad_s"]) - r.v_rad_s) <= tol["v"] * 1e-3
        assert abs(float(t["tau_nm"]) - r.tau_nm) <= tol["t"] * 1e-3
        if r.temperature_c is not None:
            assert float(t["temperature_c"]) == r.temperature_c
        if r.error_code is not None:
            assert int(t["error_code"]) == r.error_code
        assert len(rf.data) == rep_msg.length


@pytest.mark.parametrize("name", SENSORS)
def test_sensor_dbc_agrees_with_codec(name: str, profiles_dir: Path) -> None:
    p = load_sensor_profile(name)
    db = cantools.database.load_file(str(profiles_dir / f"{name}.dbc"))
    msg = db.get_message_by_frame_id(p.arbitration_id)
    assert msg.length == p.dlc
    rng = np.random.default_rng(11)
    for _ in range(N):
        kw: dict[str, float] = {}
        for s in p.signals:
            if s.name in (p.counter_signal, p.status_signal):
                kw[s.name] = int(rng.integers(0, 256))
            else:
                kw[s.name] = float(rng.uniform(s.min, s.max))
        frame = make_sensor_frame(p, **kw)
        ours = parse_sensor_frame(p, frame.arbitration_id, frame.data)
        theirs = msg.decode(frame.data, decode_choices=False)
        for s in p.signals:
            if s.name == p.counter_signal:
                assert int(theirs[s.name]) == ours.counter
            elif s.name == p.status_signal:
                assert int(theirs[s.name]) == kw[s.name]
            else:
                assert abs(float(theirs[s.name]) - ours.values[s.name]) <= abs(s.scale) * 1e-6
        enc = msg.encode(kw, scaling=True, strict=False)
        assert enc == frame.data  # both round to the nearest code
