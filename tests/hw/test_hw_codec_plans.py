"""The per-profile fast paths of the codec (``_CommandPlan``, ``_ReplyPlan``, ``_SensorPlan``,
``uint_encoder``) give exactly what the generic code gave: same bytes, same values, same
errors (naming the same field), for every bundled profile and arbitrary inputs, in range or
not, finite or not."""

from __future__ import annotations

import math
from dataclasses import replace

import hw_codec_reference as ref
import pytest
from hw_helpers import ACTUATOR_PROFILES as _ACT
from hw_helpers import ACTUATORS, SENSORS
from hw_helpers import SENSOR_PROFILES as _SEN
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.hw import (
    CommandRangeError,
    FrameError,
    make_command,
    parse_reply,
    parse_sensor_frame,
)
from exo_codmp.hw.codec import SPECIAL_PAYLOADS, float_to_uint, uint_encoder

_ANY_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                       st.floats(-500.0, 500.0), st.integers(-600, 600))


def _outcome(fn, *args, **kwargs):  # type: ignore[no-untyped-def]
    try:
        return ("ok", fn(*args, **kwargs))
    except CommandRangeError as err:
        return ("range", err.key)
    except FrameError as err:
        return ("frame", err.reason)


@pytest.mark.parametrize("convention", ["cheetah", "tmotor", "dbc"])
@pytest.mark.parametrize("bits", [8, 12, 16])
@settings(max_examples=200)
@given(lo=st.floats(-100.0, 0.0), span=st.floats(0.01, 200.0),
       x=st.floats(-400.0, 400.0))
def test_uint_encoder_equals_float_to_uint(convention: str, bits: int, lo: float, span: float,
                                           x: float) -> None:
    hi = lo + span
    assert uint_encoder(lo, hi, bits, convention)(x) == float_to_uint(x, lo, hi, bits,
                                                                       convention)


@pytest.mark.parametrize("policy", ["clamp", "refuse"])
@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=60)
@given(vals=st.lists(_ANY_FLOAT, min_size=5, max_size=5))
def test_make_command_equals_the_generic_code(name: str, policy: str,
                                              vals: list[float]) -> None:
    p = replace(_ACT[name], out_of_range=policy)
    kw = dict(zip(("p_rad", "v_rad_s", "kp", "kd", "tau_ff_nm"), vals, strict=True))
    got = _outcome(make_command, p, **kw)
    want = _outcome(ref.make_command, p, **kw)
    if got[0] == "ok":
        f = got[1]
        got = ("ok", (f.arbitration_id, f.data, f.is_extended_id, f.clamped))
    assert got == want


@pytest.mark.parametrize("name", ACTUATORS)
def test_make_command_special_alias_equals_the_generic_code(name: str) -> None:
    # every field at its maximum: the frame would alias a special payload; kd loses one LSB
    p = _ACT[name]
    d = p.axis_direction
    kw = {"p_rad": d * p.p_range_rad[1], "v_rad_s": d * p.v_range_rad_s[1],
          "kp": p.kp_range[1], "kd": p.kd_range[1]}
    seen = 0
    for t in (p.t_range_nm[1] - k * 1e-4 for k in range(0, 200)):
        f = make_command(p, tau_ff_nm=d * t, **kw)
        want = ref.make_command(p, tau_ff_nm=d * t, **kw)
        assert (f.arbitration_id, f.data, f.is_extended_id, f.clamped) == want
        assert f.data not in SPECIAL_PAYLOADS.values()
        seen += "kd" in f.clamped
    assert p.float_convention == "tmotor" or seen > 0  # tmotor never reaches the top code


@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=80)
@given(data=st.binary(min_size=0, max_size=9), arb=st.integers(0, 0x7FF))
def test_parse_reply_equals_the_generic_code(name: str, data: bytes, arb: int) -> None:
    p = _ACT[name]
    for a in (arb, p.reply_id_base, p.reply_id_base + (data[0] if data else 0)):
        got = _outcome(parse_reply, p, data, a)
        if got[0] == "ok":
            r = got[1]
            got = ("ok", (r.motor_id, r.p_rad, r.v_rad_s, r.tau_nm, r.temperature_c,
                          r.bus_voltage_v, r.error_code, r.error_name, r.dlc))
        assert got == _outcome(ref.parse_reply, p, data, a)


@pytest.mark.parametrize("name", SENSORS)
@settings(max_examples=80)
@given(data=st.binary(min_size=0, max_size=9), arb=st.integers(0, 0x7FF))
def test_parse_sensor_frame_equals_the_generic_code(name: str, data: bytes, arb: int) -> None:
    p = _SEN[name]
    for a in (arb, p.arbitration_id):
        for d in (data, data.ljust(p.dlc, b"\x00")[: p.dlc]):
            got = _outcome(parse_sensor_frame, p, a, d)
            if got[0] == "ok":
                r = got[1]
                got = ("ok", (dict(r.values), r.flags, r.counter))
            want = _outcome(ref.parse_sensor_frame, p, a, d)
            assert got == want
            if got[0] == "ok":
                assert all(math.isfinite(v) for v in got[1][0].values())


_TORQUE = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-200.0, 200.0),
                    st.integers(-300, 300), st.sampled_from([0.0, -0.0, 1e-300, -1e-300]))


@pytest.mark.parametrize("policy", ["clamp", "refuse"])
@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=80)
@given(tau=_TORQUE)
def test_torque_only_command_equals_make_command(name: str, policy: str, tau: float) -> None:
    # the driver's pure-torque path (p = v = kp = kd = 0): the same bytes whenever it
    # answers; None (the driver then takes make_command) for anything it cannot vouch for
    from exo_codmp.hw.codec import _CommandPlan

    p = replace(_ACT[name], out_of_range=policy)
    got = _CommandPlan(p).torque_only_data(tau)
    want = _outcome(make_command, p, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0, tau_ff_nm=tau)
    if got is not None:
        assert want[0] == "ok" and want[1].data == got and not want[1].clamped
    else:
        assert (type(tau) is not float or not math.isfinite(tau)
                or want[0] != "ok" or want[1].clamped or want[1].data in
                SPECIAL_PAYLOADS.values())


@pytest.mark.parametrize("name", ACTUATORS)
def test_torque_only_command_over_the_whole_range(name: str) -> None:
    from exo_codmp.hw.codec import _CommandPlan

    p = _ACT[name]
    plan = _CommandPlan(p)
    lo, hi = p.t_range_nm
    for k in range(2001):
        tau = lo + (hi - lo) * k / 2000.0
        got = plan.torque_only_data(tau * p.axis_direction)
        want = ref.make_command(p, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0,
                                tau_ff_nm=tau * p.axis_direction)
        assert got == want[1] or (got is None and plan.zero_bits is None)
