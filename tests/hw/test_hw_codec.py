"""The pure codec: golden frames for every profile, hand-checked anchors, 6/7/8-byte replies,
clamp/refuse, special frames, axis direction, round trips within 1 LSB (every convention)."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import replace
from pathlib import Path

import pytest
from hw_golden import command_cases, compute, reply_cases, sensor_cases
from hw_helpers import ACTUATOR_PROFILES as _ACT
from hw_helpers import ACTUATORS, SENSORS
from hw_helpers import SENSOR_PROFILES as _SEN
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.hw import (
    ActuatorProfile,
    CommandRangeError,
    FrameError,
    MotorCommand,
    SensorProfile,
    SpecialCommand,
    SpecialKind,
    list_profiles,
    load_actuator_profile,
    load_profile,
    load_sensor_profile,
    make_command,
    make_enter_motor_mode,
    make_exit_motor_mode,
    make_reply,
    make_sensor_frame,
    make_set_zero,
    parse_command,
    parse_reply,
    parse_sensor_frame,
)
from exo_codmp.hw.codec import float_to_uint, lsb, uint_to_float

_COMPUTED = compute()


def test_every_required_model_has_a_profile() -> None:
    models = {load_actuator_profile(n).model for n in ACTUATORS}
    assert {"AK80-9", "AK70-10", "AK60-6", "AK10-9", "AK80-64"} <= models
    assert {"interaction_torque", "foot_insole", "thigh_imu", "rig_load_cell", "rig_imu_yaw",
            "rig_knee_encoders", "rig_smart_shoe"} <= set(SENSORS)


@pytest.mark.parametrize("name", ACTUATORS + SENSORS)
def test_golden_frames(name: str, golden_dir: Path) -> None:
    path = golden_dir / f"{name}.json"
    assert path.exists(), f"no golden file for {name}: run tests/hw/hw_golden.py --regen"
    golden = json.loads(path.read_text())
    now = _COMPUTED[name]
    assert sorted(now) == sorted(golden)
    for case, exp in golden.items():
        got = now[case]
        assert (got["id"], got["extended"], got["data"]) == (exp["id"], exp["extended"],
                                                             exp["data"]), case
        if "decoded" in exp:
            assert got["decoded"] == exp["decoded"], case


def test_golden_decodes_independently(golden_dir: Path) -> None:
    """Parse the stored bytes (not re-encoded ones) and compare with the stored inputs."""
    for name in ACTUATORS:
        prof = load_actuator_profile(name)
        golden = json.loads((golden_dir / f"{name}.json").read_text())
        for case, exp in golden.items():
            data = bytes.fromhex(exp["data"])
            if case in ("enter_motor_mode", "exit_motor_mode", "set_zero"):
                assert isinstance(parse_command(prof, exp["id"], data), SpecialCommand)
                continue
            if case.startswith("reply_"):
                r = parse_reply(prof, data, exp["id"])
                tol = lsb(*prof.p_range_rad, 16) * (1 + 1e-9)
                assert abs(r.p_rad - exp["inputs"]["p_rad"]) <= tol
                continue
            cmd = parse_command(prof, exp["id"], data)
            assert isinstance(cmd, MotorCommand)
            for key, field in (("p_rad", "p"), ("v_rad_s", "v"), ("kp", "kp"), ("kd", "kd"),
                               ("tau_ff_nm", "t")):
                lo, hi = prof.field_range(field)
                bits = 16 if field == "p" else 12
                si_lo, si_hi = (-hi, -lo) if prof.axis_direction < 0 and field in "pvt" \
                    else (lo, hi)
                want = min(max(exp["inputs"][key], si_lo), si_hi)
                assert abs(getattr(cmd, key) - want) <= lsb(lo, hi, bits) * (1 + 1e-9), \
                    (name, case, key)


# --- hand-checked anchors (computed on paper from the formulas in the notes) ------------

def test_zero_position_code_differs_by_convention() -> None:
    tm = load_actuator_profile("ak80-9_mit_v2")  # tmotor: 12.5 * 65536 / 25 = 32768
    ch = load_actuator_profile("ak80-9_mit_v1.1")  # cheetah: floor(12.5 * 65535 / 25) = 32767
    zero = {"p_rad": 0.0, "v_rad_s": 0.0, "kp": 0.0, "kd": 0.0, "tau_ff_nm": 0.0}
    assert make_command(tm, **zero).data == bytes.fromhex("8000 800 000 000 800".replace(" ", ""))
    assert make_command(ch, **zero).data == bytes.fromhex("7fff 7ff 000 000 7ff".replace(" ", ""))
    # the nibble layout: p 16 | v 12 | kp 12 | kd 12 | t 12
    f = make_command(ch, p_rad=12.5, v_rad_s=-22.5, kp=500.0, kd=0.0, tau_ff_nm=18.0)
    assert f.data == bytes([0xFF, 0xFF, 0x00, 0x0F, 0xFF, 0x00, 0x0F, 0xFF])
    assert f.arbitration_id == 1 and not f.is_extended_id


def test_tmotor_largest_code_is_2n_minus_2() -> None:
    assert float_to_uint(12.5, -12.5, 12.5, 16, "tmotor") == 65534
    assert float_to_uint(12.5, -12.5, 12.5, 16, "cheetah") == 65535
    assert float_to_uint(12.5, -12.5, 12.5, 16, "dbc") == 65535
    assert float_to_uint(-12.5, -12.5, 12.5, 16, "tmotor") == 0
    assert uint_to_float(65535, -12.5, 12.5, 16) == 12.5


def test_special_frames_bytes_and_recognition() -> None:
    for name in ACTUATORS:
        p = load_actuator_profile(name)
        for fn, tail, kind in ((make_enter_motor_mode, 0xFC, SpecialKind.ENTER),
                               (make_exit_motor_mode, 0xFD, SpecialKind.EXIT),
                               (make_set_zero, 0xFE, SpecialKind.ZERO)):
            f = fn(p, 3)
            assert f.data == b"\xff" * 7 + bytes([tail])
            assert f.arbitration_id == p.command_id_base + 3
            assert parse_command(p, f.arbitration_id, f.data) == SpecialCommand(3, kind)


def test_command_never_aliases_a_special_frame() -> None:
    p = load_actuator_profile("ak80-9_mit_v1.1")  # cheetah reaches the all-ones codes
    hi = p.t_range_nm[1]
    step = lsb(*p.t_range_nm, 12)
    for k in range(6):
        f = make_command(p, p_rad=12.5, v_rad_s=22.5, kp=500.0, kd=5.0,
                         tau_ff_nm=hi - k * step * 0.999)
        cmd = parse_command(p, f.arbitration_id, f.data)
        assert isinstance(cmd, MotorCommand), f.data.hex()
        assert cmd.kd >= 5.0 - lsb(*p.kd_range, 12) - 1e-12


# --- replies ------------------------------------------------------------------------

@pytest.mark.parametrize("name", ACTUATORS)
def test_reply_lengths_6_7_8(name: str) -> None:
    p = load_actuator_profile(name)
    full = make_reply(p, motor_id=1, p_rad=1.0, v_rad_s=-2.0, tau_nm=3.0, temperature_c=45.0,
                      error_code=2)
    assert len(full.data) == p.reply_dlc
    padded = full.data + bytes(8 - len(full.data))
    for n in (6, 7, 8):
        data = padded[:n]
        if n not in p.reply_accept_dlc:
            with pytest.raises(FrameError) as ei:
                parse_reply(p, data, full.arbitration_id)
            assert ei.value.reason == "dlc"
            continue
        r = parse_reply(p, data, full.arbitration_id)
        assert r.motor_id == 1
        assert abs(r.p_rad - 1.0) <= lsb(*p.p_range_rad, 16)
        assert abs(r.v_rad_s + 2.0) <= lsb(*p.v_range_rad_s, 12)
        assert abs(r.tau_nm - 3.0) <= lsb(*p.t_range_nm, 12)
        has_t = n >= 7 and p.byte6 == "temperature"
        assert (r.temperature_c == 45.0) if has_t else r.temperature_c is None
        has_e = n == 8 and p.byte7 == "error_code"
        assert (r.error_code, r.error_name) == ((2, "over_current") if has_e else (None, None))
    for bad in (b"", b"\x01\x02\x03\x04\x05", bytes(9)):
        with pytest.raises(FrameError):
            parse_reply(p, bad, full.arbitration_id)


def test_reply_id_checked() -> None:
    p = load_actuator_profile("ak80-9_mit_v2")
    f = make_reply(p, motor_id=1, p_rad=0, v_rad_s=0, tau_nm=0, temperature_c=20)
    assert f.arbitration_id == 0
    with pytest.raises(FrameError) as ei:
        parse_reply(p, f.data, 0x7)
    assert ei.value.reason == "id"
    q = replace(p, reply_id_mode="base_plus_motor", reply_id_base=0x100, path=None)
    g = make_reply(q, motor_id=5, p_rad=0, v_rad_s=0, tau_nm=0, temperature_c=20)
    assert g.arbitration_id == 0x105 and parse_reply(q, g.data, 0x105).motor_id == 5
    with pytest.raises(FrameError):
        parse_reply(q, g.data, 0x104)


def test_temperature_offset40_and_bus_voltage_and_current_field() -> None:
    p = load_actuator_profile("ak80-9_mit_v2")
    q = replace(p, temperature="offset40", path=None)
    f = make_reply(q, motor_id=1, p_rad=0, v_rad_s=0, tau_nm=0, temperature_c=25.0)
    assert f.data[6] == 65 and parse_reply(q, f.data, 0).temperature_c == 25.0
    assert parse_reply(p, f.data, 0).temperature_c == 65.0  # the same byte read raw
    v = replace(p, byte6="bus_voltage", temperature="none", byte7="none",
                bus_voltage_range_v=(0.0, 40.0), reply_dlc=7, reply_accept_dlc=(7,), path=None)
    g = make_reply(v, motor_id=1, p_rad=0, v_rad_s=0, tau_nm=0, bus_voltage_v=24.0)
    r = parse_reply(v, g.data, 0)
    assert len(g.data) == 7 and abs(r.bus_voltage_v - 24.0) <= 40 / 255  # type: ignore[operator]
    assert r.temperature_c is None and r.error_code is None
    c = replace(p, torque_field="current", current_range_a=(-20.0, 20.0), path=None)
    h = make_reply(c, motor_id=1, p_rad=0, v_rad_s=0, tau_nm=9.0, temperature_c=30)
    # 9 N.m / (0.091 N.m/A * 9) = 10.99 A on the wire
    assert abs(uint_to_float(int.from_bytes(h.data[4:6], "big") & 0xFFF, -20, 20, 12)
               - 9.0 / (0.091 * 9)) <= lsb(-20, 20, 12)
    assert abs(parse_reply(c, h.data, 0).tau_nm - 9.0) <= lsb(-20, 20, 12) * 0.091 * 9


def test_axis_direction_mirrors_position_velocity_torque() -> None:
    rev = load_actuator_profile("ak10-9_mit_v1.1")
    assert rev.axis_direction == -1
    fwd = replace(rev, axis_direction=1, path=None)
    kw = {"p_rad": 0.7, "v_rad_s": -3.0, "kp": 20.0, "kd": 0.4, "tau_ff_nm": 5.0}
    mirrored = {**kw, "p_rad": -0.7, "v_rad_s": 3.0, "tau_ff_nm": -5.0}
    assert make_command(rev, **kw).data == make_command(fwd, **mirrored).data
    f = make_reply(rev, motor_id=1, p_rad=0.7, v_rad_s=-3.0, tau_nm=5.0)
    r_rev, r_fwd = parse_reply(rev, f.data, 0), parse_reply(fwd, f.data, 0)
    assert r_rev.p_rad == -r_fwd.p_rad and abs(r_rev.p_rad - 0.7) < 1e-3
    assert r_rev.tau_nm == -r_fwd.tau_nm


def test_kp_first_layout() -> None:
    p = load_actuator_profile("ak80-9_mit_v2")
    v3 = replace(p, command_layout="mit_kp_first", command_extended=True,
                 command_id_base=8 << 8, path=None)
    f = make_command(v3, p_rad=12.5 - 1e-9, v_rad_s=0.0, kp=500.0, kd=0.0, tau_ff_nm=0.0)
    assert f.is_extended_id and f.arbitration_id == 0x801
    # [kp 12][kd 12][p 16][v 12][t 12]: kp at its top code 4094 (tmotor) comes first
    assert f.data[:3] == bytes([0xFF, 0xE0, 0x00]) and f.data[3:5] == b"\xff\xfe"
    cmd = parse_command(v3, 0x801, f.data)
    assert isinstance(cmd, MotorCommand)
    assert abs(cmd.kp - 500) < 0.3 and abs(cmd.p_rad - 12.5) < 1e-3


# --- out of range -------------------------------------------------------------------

def test_clamp_policy_clamps_and_reports() -> None:
    p = load_actuator_profile("ak80-9_mit_v2")
    assert p.out_of_range == "clamp"
    f = make_command(p, p_rad=99.0, v_rad_s=-99.0, kp=1e4, kd=-1.0, tau_ff_nm=1e3)
    assert set(f.clamped) == {"p_rad", "v_rad_s", "kp", "kd", "tau_ff_nm"}
    g = make_command(p, p_rad=12.5, v_rad_s=-50.0, kp=500.0, kd=0.0, tau_ff_nm=18.0)
    assert f.data == g.data and g.clamped == ()
    cmd = parse_command(p, 1, f.data)
    assert isinstance(cmd, MotorCommand) and cmd.tau_ff_nm <= p.t_range_nm[1]


def test_refuse_policy_raises_naming_the_field() -> None:
    p = replace(load_actuator_profile("ak70-10_mit_v2"), out_of_range="refuse", path=None)
    ok = {"p_rad": 0.0, "v_rad_s": 0.0, "kp": 0.0, "kd": 0.0, "tau_ff_nm": 0.0}
    make_command(p, **ok)
    for key, bad in (("tau_ff_nm", 25.01), ("p_rad", -13.0), ("kd", 5.5), ("kp", -0.1)):
        with pytest.raises(CommandRangeError) as ei:
            make_command(p, **{**ok, key: bad})
        assert ei.value.key == key and "outside" in str(ei.value)


@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=50)
@given(x=st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=5, max_size=5))
def test_commanded_torque_never_leaves_its_limits(name: str, x: list[float]) -> None:
    """Whatever finite setpoints come in, what reaches the motor is inside its ranges."""
    p = _ACT[name]
    f = make_command(p, p_rad=x[0], v_rad_s=x[1], kp=x[2], kd=x[3], tau_ff_nm=x[4])
    cmd = parse_command(p, f.arbitration_id, f.data)
    assert isinstance(cmd, MotorCommand)
    d = p.axis_direction
    for key, field in (("p_rad", "p"), ("v_rad_s", "v"), ("tau_ff_nm", "t")):
        lo, hi = p.field_range(field)
        assert lo - 1e-9 <= d * getattr(cmd, key) <= hi + 1e-9
    assert p.kp_range[0] <= cmd.kp <= p.kp_range[1] and p.kd_range[0] <= cmd.kd <= p.kd_range[1]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_always_refused(bad: float) -> None:
    p = load_actuator_profile("ak80-9_mit_v2")
    with pytest.raises(CommandRangeError) as ei:
        make_command(p, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0, tau_ff_nm=bad)
    assert ei.value.key == "tau_ff_nm"
    with pytest.raises(CommandRangeError):
        make_reply(p, motor_id=1, p_rad=bad, v_rad_s=0, tau_nm=0, temperature_c=20)


def test_bad_motor_id_and_command_frames() -> None:
    p = load_actuator_profile("ak80-9_mit_v2")
    with pytest.raises(CommandRangeError):
        make_enter_motor_mode(p, 256)
    with pytest.raises(FrameError) as ei:
        parse_command(p, 1, b"\xff" * 7)
    assert ei.value.reason == "dlc"


# --- round trips (hypothesis) --------------------------------------------------------

@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=50)
@given(data=st.data())
def test_command_round_trip_within_one_lsb(name: str, data: st.DataObject) -> None:
    p = _ACT[name]
    d = p.axis_direction

    def si(field: str) -> float:
        lo, hi = p.field_range(field)
        if field in ("p", "v", "t") and d < 0:
            lo, hi = -hi, -lo
        return data.draw(st.floats(lo, hi, allow_nan=False), label=field)

    kw = {"p_rad": si("p"), "v_rad_s": si("v"), "kp": si("kp"), "kd": si("kd"),
          "tau_ff_nm": si("t")}
    f = make_command(p, **kw)
    cmd = parse_command(p, f.arbitration_id, f.data)
    assert isinstance(cmd, MotorCommand)
    for key, field, bits in (("p_rad", "p", 16), ("v_rad_s", "v", 12), ("kp", "kp", 12),
                             ("kd", "kd", 12), ("tau_ff_nm", "t", 12)):
        lo, hi = p.field_range(field)
        assert abs(getattr(cmd, key) - kw[key]) <= lsb(lo, hi, bits) * (1 + 1e-9), key


@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=50)
@given(data=st.data())
def test_reply_round_trip_within_one_lsb(name: str, data: st.DataObject) -> None:
    p = _ACT[name]
    lo_p, hi_p = p.p_range_rad
    lo_v, hi_v = p.v_range_rad_s
    lo_t, hi_t = p.t_range_nm
    pr = data.draw(st.floats(-hi_p, hi_p))
    vr = data.draw(st.floats(-hi_v, hi_v))
    tr = data.draw(st.floats(-hi_t, hi_t))
    temp = data.draw(st.integers(0, 120))
    code = data.draw(st.integers(0, 6))
    f = make_reply(p, motor_id=7, p_rad=pr, v_rad_s=vr, tau_nm=tr, temperature_c=temp,
                   error_code=code)
    r = parse_reply(p, f.data, f.arbitration_id)
    k = 1.0 + 1e-9
    assert r.motor_id == 7
    assert abs(r.p_rad - pr) <= k * lsb(lo_p, hi_p, 16)
    assert abs(r.v_rad_s - vr) <= k * lsb(lo_v, hi_v, 12)
    assert abs(r.tau_nm - tr) <= k * lsb(lo_t, hi_t, 12)
    if p.byte6 == "temperature":
        assert r.temperature_c == temp
    if p.byte7 == "error_code":
        assert r.error_code == code


@pytest.mark.parametrize("name", SENSORS)
@settings(max_examples=50)
@given(data=st.data())
def test_sensor_round_trip_within_one_lsb(name: str, data: st.DataObject) -> None:
    p = _SEN[name]
    kw: dict[str, float] = {}
    for s in p.signals:
        if s.name in (p.counter_signal, p.status_signal):
            kw[s.name] = data.draw(st.integers(0, 255), label=s.name)
        else:
            kw[s.name] = data.draw(st.floats(s.min, s.max), label=s.name)
    f = make_sensor_frame(p, **kw)
    assert len(f.data) == p.dlc and f.arbitration_id == p.arbitration_id
    rd = parse_sensor_frame(p, f.arbitration_id, f.data)
    for s in p.signals:
        if s.name == p.counter_signal:
            assert rd.counter == kw[s.name]
        elif s.name == p.status_signal:
            assert rd.flags == {n for b, n in s.flags.items() if int(kw[s.name]) >> b & 1}
        else:
            assert abs(rd.values[s.name] - kw[s.name]) <= abs(s.scale) / 2 + 1e-9, s.name


def test_sensor_frame_errors() -> None:
    p = load_sensor_profile("interaction_torque")
    good = make_sensor_frame(p, torque_nm=1.0, status=0, counter=3)
    assert good.data == bytes([0x64, 0x00, 0x00, 0x03])  # 100 * 0.01 N.m, little-endian
    with pytest.raises(FrameError) as ei:
        parse_sensor_frame(p, p.arbitration_id, good.data[:3])
    assert ei.value.reason == "dlc"
    with pytest.raises(FrameError):
        parse_sensor_frame(p, p.arbitration_id + 1, good.data)
    with pytest.raises(FrameError) as ei:  # -327.68 N.m: beyond the declared +-300
        parse_sensor_frame(p, p.arbitration_id, bytes([0x00, 0x80, 0, 0]))
    assert ei.value.reason == "range"
    with pytest.raises(CommandRangeError):
        make_sensor_frame(p, torque_nm=301.0, status=0, counter=0)
    with pytest.raises(CommandRangeError):
        make_sensor_frame(p, torque_nm=1.0, status=0)
    with pytest.raises(CommandRangeError):
        make_sensor_frame(p, torque_nm=1.0, status=0, counter=0, extra=1.0)
    flagged = parse_sensor_frame(p, p.arbitration_id, bytes([0, 0, 0b101, 0]))
    assert flagged.flags == {"overload", "not_tared"}


def test_case_tables_cover_every_profile() -> None:
    for info in list_profiles():
        prof = load_profile(info.path)
        if isinstance(prof, ActuatorProfile):
            assert len(command_cases(prof)) >= 5 and len(reply_cases(prof)) >= 3
        else:
            assert isinstance(prof, SensorProfile) and len(sensor_cases(prof)) >= 3


@settings(max_examples=200)
@given(data=st.binary(min_size=0, max_size=8), arb=st.integers(0, 0x7FF),
       which=st.sampled_from(ACTUATORS), sensor=st.sampled_from(SENSORS))
def test_any_bytes_decode_or_raise_frame_error(data: bytes, arb: int, which: str,
                                               sensor: str) -> None:
    """Garbage on the bus never escapes as anything but FrameError, nor yields NaN."""
    p, s = _ACT[which], _SEN[sensor]
    for fn in (lambda: parse_reply(p, data, arb), lambda: parse_command(p, arb, data),
               lambda: parse_sensor_frame(s, s.arbitration_id, data)):
        try:
            out = fn()
        except FrameError:
            continue
        fields = out._asdict() if isinstance(out, tuple) else dataclasses.asdict(out)
        values = [v for v in fields.values() if isinstance(v, float)]
        values += list(getattr(out, "values", {}).values())
        assert all(math.isfinite(v) for v in values)
