"""Fuzzing the CAN codec and drivers of every profile in ``hw/can_profiles/`` (issue 13).

Parse paths (``parse_reply``, ``parse_command``, ``parse_sensor_frame`` and the drivers behind
a real :class:`~exo_codmp.hw.CanNode` on python-can's ``virtual`` bus): any frame (lengths
0-8 and 64 as CAN FD, any standard or extended id, remote and error frames, all-0x00 and
all-0xFF payloads, random bytes) gives either a value inside the profile's ranges or
:class:`~exo_codmp.hw.FrameError`, never another exception; a driver never fails
(``handler_errors == 0``) and never publishes a value outside the ranges.

Encoders (``make_command``, ``make_reply``, ``make_sensor_frame``, the driver's
``command_torque``): any setpoint (NaN, inf, huge, at and beyond both ends of a range, None,
bools, strings, 400-digit ints) gives either a frame whose every field decodes inside the
profile's ranges or :class:`~exo_codmp.hw.CommandRangeError` (always for a value that is not
a finite number); under ``out_of_range = "refuse"`` every out-of-range value is refused.

The ranges come from the profile files (read here with ``tomllib``, not through the
package's loader), so the oracle does not trust the code it checks. Hypothesis runs
derandomised; the ``slow`` variants add seeded-random bulk runs (bounded, ~1 min in all).
Counts are printed in the terminal summary ("fuzz counts").
"""

from __future__ import annotations

import dataclasses
import functools
import math
import random
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import can
import pytest
import tomllib
from fuzz_counts import FUZZ
from hw_helpers import ACTUATOR_PROFILES, ACTUATORS, SENSOR_PROFILES, SENSORS
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.hw import (
    ActuatorDriver,
    CanNode,
    CommandRangeError,
    FrameError,
    MotorCommand,
    SensorDriver,
    SpecialCommand,
    make_command,
    make_reply,
    make_sensor_frame,
    parse_command,
    parse_reply,
    parse_sensor_frame,
)

PROFILE_DIR = Path(__file__).resolve().parents[2] / "hw" / "can_profiles"


def _toml(name: str) -> dict[str, Any]:
    with open(PROFILE_DIR / f"{name}.toml", "rb") as f:
        return tomllib.load(f)


RAW = {n: _toml(n) for n in ACTUATORS + SENSORS}


def _find(tree: Any, key: str) -> Any:
    """The first value of ``key`` anywhere in a parsed TOML tree (section names differ
    between actuator schema versions; the key names do not)."""
    if isinstance(tree, dict):
        if key in tree:
            return tree[key]
        for v in tree.values():
            got = _find(v, key)
            if got is not None:
                return got
    return None


def _range(name: str, key: str) -> tuple[float, float] | None:
    v = _find(RAW[name], key)
    return None if v is None else (float(v[0]), float(v[1]))


def test_the_oracle_reads_the_same_ranges_as_the_loader() -> None:
    """The independent TOML read agrees with the loaded profiles (else the oracle is off)."""
    for n in ACTUATORS:
        p = ACTUATOR_PROFILES[n]
        for key, attr in (("p_rad", "p_range_rad"), ("v_rad_s", "v_range_rad_s"),
                          ("t_nm", "t_range_nm")):
            got = _find(RAW[n], key)
            if got is not None:
                assert tuple(map(float, got)) == getattr(p, attr), (n, key)
    for n in SENSORS:
        sigs = {s["name"]: s for s in RAW[n]["signals"]}
        for s in SENSOR_PROFILES[n].signals:
            assert (float(sigs[s.name]["min"]), float(sigs[s.name]["max"])) == (s.min, s.max)


# ------------------------------------------------------------------ the oracle's checks
def _inside(x: float, lo: float, hi: float, slack: float = 0.0) -> bool:
    tol = 1e-9 * (hi - lo) + slack
    return math.isfinite(x) and lo - tol <= x <= hi + tol


def check_reply(name: str, data: bytes, arb: int) -> str:
    """``parse_reply`` of any frame: FrameError, or every field inside the profile's
    ranges. Returns the outcome's name."""
    p = ACTUATOR_PROFILES[name]
    try:
        r = parse_reply(p, data, arb)
    except FrameError as err:
        assert err.reason in ("dlc", "id", "motor_id", "range")
        return f"FrameError({err.reason})"
    d = p.axis_direction
    assert len(data) in p.reply_accept_dlc
    assert 0 <= r.motor_id <= 255
    assert _inside(d * r.p_rad, *p.p_range_rad), r
    assert _inside(d * r.v_rad_s, *p.v_range_rad_s), r
    if p.current_range_a is not None:
        amps = d * r.tau_nm / (p.torque_constant_nm_per_a * p.gear_ratio)
        assert _inside(amps, *p.current_range_a), r
    else:
        assert _inside(d * r.tau_nm, *p.t_range_nm), r
    if r.temperature_c is not None:
        assert _inside(r.temperature_c, -40.0, 255.0)
    if r.bus_voltage_v is not None:
        assert p.bus_voltage_range_v is not None
        assert _inside(r.bus_voltage_v, *p.bus_voltage_range_v)
    if r.error_code is not None:
        assert 0 <= r.error_code <= 255 and isinstance(r.error_name, str)
    return "reply"


def check_command_frame(name: str, arb: int, data: bytes) -> str:
    """``parse_command`` (the device side) of any frame: FrameError, a special frame, or
    every field inside the profile's ranges."""
    p = ACTUATOR_PROFILES[name]
    try:
        c = parse_command(p, arb, data)
    except FrameError as err:
        return f"FrameError({err.reason})"
    if isinstance(c, SpecialCommand):
        assert data == b"\xff" * 7 + bytes([c.kind.value])
        return "special"
    assert isinstance(c, MotorCommand) and 0 <= c.motor_id <= 255
    d = p.axis_direction
    for x, key in ((d * c.p_rad, "p"), (d * c.v_rad_s, "v"), (c.kp, "kp"), (c.kd, "kd"),
                   (d * c.tau_ff_nm, "t")):
        assert _inside(x, *p.field_range(key)), (key, c)
    return "command"


def check_sensor(name: str, arb: int, data: bytes) -> str:
    """``parse_sensor_frame`` of any frame: FrameError, or every value inside its
    signal's [min, max] (one LSB of rounding allowed), flags the profile names."""
    s = SENSOR_PROFILES[name]
    try:
        r = parse_sensor_frame(s, arb, data)
    except FrameError as err:
        return f"FrameError({err.reason})"
    specs = {sig["name"]: sig for sig in RAW[name]["signals"]}
    frame = RAW[name]["frame"]
    assert arb == frame["arbitration_id"] and len(data) == frame["dlc"]
    counter = frame.get("counter_signal")
    for key, v in r.values.items():
        sig = specs[key]
        assert _inside(v, float(sig["min"]), float(sig["max"]), abs(float(sig["scale"]))), \
            (key, v)
    flags = {f for sig in specs.values() for f in sig.get("flags", {}).values()}
    assert r.flags <= flags
    if counter:
        bits = specs[counter]["bits"]
        assert r.counter is not None and 0 <= r.counter < (1 << bits)
    return "reading"


# ------------------------------------------------------------------ frame strategies
def _ids_for(arb: int) -> st.SearchStrategy[int]:
    return st.one_of(st.just(arb), st.integers(max(0, arb - 3), arb + 3),
                     st.integers(0, 0x7FF), st.integers(0, 0x1FFFFFFF))


LENGTHS = [*range(9), 64]


def _payloads() -> st.SearchStrategy[bytes]:
    return st.one_of(
        st.sampled_from(LENGTHS).map(lambda n: b"\x00" * n),
        st.sampled_from(LENGTHS).map(lambda n: b"\xff" * n),
        st.sampled_from([b"\xff" * 7 + bytes([k]) for k in (0xFB, 0xFC, 0xFD, 0xFE, 0xFF)]),
        st.binary(min_size=0, max_size=8),
        st.binary(min_size=64, max_size=64))


def _actuator_ids(p: Any) -> list[int]:
    return [p.command_id_base + p.default_motor_id, p.reply_id_base,
            p.reply_id_base + p.default_motor_id]


@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=60)
@given(data=st.data(), payload=_payloads())
def test_actuator_parsers_give_a_value_in_range_or_frame_error(name: str, data: st.DataObject,
                                                                payload: bytes) -> None:
    p = ACTUATOR_PROFILES[name]
    arb = data.draw(st.sampled_from(_actuator_ids(p)).flatmap(_ids_for))
    if data.draw(st.booleans()):  # a length the profile accepts (a reply) or 8 (a command)
        n = data.draw(st.sampled_from([*p.reply_accept_dlc, 8]))
        payload = (payload * 9)[:n] if payload else bytes(n)
    # a reply whose byte 0 matches the id it came on (the common case of a live motor)
    if payload and data.draw(st.booleans()):
        payload = bytes([(arb - p.reply_id_base) & 0xFF]) + payload[1:]
    FUZZ["codec parse (actuators)"] += 1
    FUZZ[f"codec parse (actuators): reply {check_reply(name, payload, arb)}"] += 1
    FUZZ[f"codec parse (actuators): command {check_command_frame(name, arb, payload)}"] += 1


@pytest.mark.parametrize("name", SENSORS)
@settings(max_examples=60)
@given(data=st.data(), payload=_payloads())
def test_sensor_parser_gives_a_value_in_range_or_frame_error(name: str, data: st.DataObject,
                                                             payload: bytes) -> None:
    s = SENSOR_PROFILES[name]
    arb = data.draw(_ids_for(s.arbitration_id))
    if data.draw(st.booleans()):  # the profile's id and length: the values are judged
        arb = s.arbitration_id
        payload = (payload * 9)[:s.dlc] if payload else bytes(s.dlc)
    FUZZ["codec parse (sensors)"] += 1
    FUZZ[f"codec parse (sensors): {check_sensor(name, arb, payload)}"] += 1


def _random_frame(rng: random.Random, ids: list[int]) -> tuple[int, bytes]:
    arb = rng.choice(ids) if rng.random() < 0.7 else rng.randrange(0x800)
    n = rng.choice(LENGTHS)
    kind = rng.random()
    if kind < 0.1:
        data = b"\x00" * n
    elif kind < 0.2:
        data = b"\xff" * n
    else:
        data = rng.randbytes(n)
    return arb, data


@pytest.mark.slow
def test_parsers_bulk_seeded_random() -> None:
    """The same oracle on 20,000 seeded-random frames per profile (300,000 in all)."""
    rng = random.Random(13)
    for name in ACTUATORS:
        p = ACTUATOR_PROFILES[name]
        ids = _actuator_ids(p)
        for _ in range(20_000):
            arb, data = _random_frame(rng, ids)
            if data and rng.random() < 0.5:
                data = bytes([(arb - p.reply_id_base) & 0xFF]) + data[1:]
            check_reply(name, data, arb)
            check_command_frame(name, arb, data)
        FUZZ["codec parse bulk (seeded random, actuators)"] += 20_000
    for name in SENSORS:
        s = SENSOR_PROFILES[name]
        for _ in range(20_000):
            arb, data = _random_frame(rng, [s.arbitration_id])
            if rng.random() < 0.5:
                data = rng.randbytes(s.dlc)
            check_sensor(name, arb, data)
        FUZZ["codec parse bulk (seeded random, sensors)"] += 20_000


# ------------------------------------------------------------------ drivers on a real bus
@pytest.fixture
def node(vchannel: str) -> Iterator[CanNode]:
    bus = can.Bus(interface="virtual", channel=vchannel)
    n = CanNode(bus, owns_bus=True, send_errors="count")
    yield n
    n.close()


def _message(rng: random.Random, ids: list[int], t: float) -> can.Message:
    arb, data = _random_frame(rng, ids)
    kind = rng.random()
    ext = kind < 0.1
    if kind > 0.95:
        return can.Message(timestamp=t, arbitration_id=rng.randrange(0x200),
                           is_error_frame=True, data=rng.randbytes(8), dlc=8)
    if 0.9 < kind <= 0.95:
        return can.Message(timestamp=t, arbitration_id=arb, is_remote_frame=True,
                           dlc=rng.randrange(9), is_extended_id=ext)
    if ext and rng.random() < 0.5:
        arb = rng.randrange(0x20000000)
    fd = len(data) > 8
    return can.Message(timestamp=t, arbitration_id=arb, is_extended_id=ext, data=data,
                       dlc=len(data), is_fd=fd)


def _drivers_hold_valid_values(act: dict[str, ActuatorDriver],
                               sen: dict[str, SensorDriver]) -> None:
    for name, drv in act.items():
        a = drv.latest
        if a is not None:
            p = ACTUATOR_PROFILES[name]
            d = p.axis_direction
            assert _inside(d * a[1], *p.p_range_rad) and _inside(d * a[2], *p.v_range_rad_s)
            assert math.isfinite(a[3])
    for name, drv in sen.items():
        s = sen[name].latest
        if s is not None:
            specs = {sig["name"]: sig for sig in RAW[name]["signals"]}
            for key, v in zip(drv.value_names, s[0], strict=True):
                sig = specs[key]
                assert _inside(v, float(sig["min"]), float(sig["max"]),
                               abs(float(sig["scale"])))


def _drive_node(node: CanNode, frames: int, seed: int) -> None:
    """Every actuator profile (each on its own id block, motor ids 1-8) and every sensor
    profile behind one node, then ``frames`` random frames dispatched to it."""
    act = {}
    ids = []
    for k, name in enumerate(ACTUATORS):
        p = dataclasses.replace(ACTUATOR_PROFILES[name], command_id_base=0x20 * k,
                                reply_id_base=0x300 + 0x20 * k)
        drv = act[name] = ActuatorDriver(node, p, motor_id=1 + k % 8)
        ids.append(p.reply_id_base + (0 if p.reply_id_mode == "fixed" else drv.motor_id))
    sen = {name: SensorDriver(node, SENSOR_PROFILES[name]) for name in SENSORS}
    ids += [SENSOR_PROFILES[n].arbitration_id for n in SENSORS]
    rng = random.Random(seed)
    for i in range(frames):
        msg = _message(rng, ids, i * 1e-4)
        # a reply's byte 0 is its motor id half of the time
        if msg.data and not msg.is_error_frame and rng.random() < 0.5:
            msg.data[0] = (msg.arbitration_id - 0x300) % 0x20
        node.dispatch(msg, i * 1e-4)
        if i % 97 == 0:
            _drivers_hold_valid_values(act, sen)
    _drivers_hold_valid_values(act, sen)
    assert node.counters.handler_errors == 0
    FUZZ["drivers (CanNode.dispatch, every profile)"] += frames


def test_drivers_never_fail_on_random_traffic(node: CanNode) -> None:
    _drive_node(node, 5_000, seed=1)


@pytest.mark.slow
def test_drivers_never_fail_on_random_traffic_long(node: CanNode) -> None:
    _drive_node(node, 100_000, seed=2)


# ------------------------------------------------------------------ encoders
BAD_NON_NUMBERS: list[object] = [None, True, False, "1.0", b"1", 1j, [1.0], 10**400,
                                 -10**400, math.nan, math.inf, -math.inf]


@functools.cache
def _setpoints(lo: float, hi: float) -> st.SearchStrategy[object]:
    """Setpoints for a field of range [lo, hi] (built once per range)."""
    span = hi - lo
    return st.one_of(
        st.sampled_from(BAD_NON_NUMBERS),
        st.sampled_from([lo, hi, -lo, -hi, lo - 1e-9 * span, hi + 1e-9 * span, 0.0, -0.0,
                         1e308, -1e308, 5e-324, 2**53, -(2**53), 10**30]),
        st.floats(allow_nan=True, allow_infinity=True),
        st.floats(lo - span, hi + span),
        st.integers(-10**6, 10**6))


def _valid_number(x: object) -> bool:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return False
    try:
        return math.isfinite(float(x))
    except OverflowError:
        return False


_FIELDS = (("p_rad", "p"), ("v_rad_s", "v"), ("kp", "kp"), ("kd", "kd"), ("tau_ff_nm", "t"))


def check_make_command(p: Any, values: dict[str, object]) -> str:
    """make_command: CommandRangeError exactly when a value is not a finite number (or, under
    "refuse", out of range); else a frame whose fields all decode inside the ranges, each
    within 1 LSB of the (clamped) setpoint."""
    d = p.axis_direction
    wire = {}
    for key, f in _FIELDS:
        x = values[key]
        wire[f] = (d * float(x) if f in "pvt" else float(x)) if _valid_number(x) else None  # type: ignore[arg-type]
    must_refuse = any(w is None for w in wire.values()) or (
        p.out_of_range == "refuse" and any(
            not p.field_range(f)[0] <= w <= p.field_range(f)[1]
            for f, w in wire.items() if w is not None))
    try:
        frame = make_command(p, **values)  # type: ignore[arg-type]
    except CommandRangeError as err:
        assert must_refuse, (values, err)
        assert err.key in {k for k, _ in _FIELDS}
        return "CommandRangeError"
    assert not must_refuse, values
    assert len(frame.data) == 8 and frame.arbitration_id == p.command_id_base + p.default_motor_id
    c = parse_command(p, frame.arbitration_id, frame.data)
    assert isinstance(c, MotorCommand), "a command aliased a special frame"
    got = {"p": d * c.p_rad, "v": d * c.v_rad_s, "kp": c.kp, "kd": c.kd, "t": d * c.tau_ff_nm}
    bits = {"p": 16, "v": 12, "kp": 12, "kd": 12, "t": 12}
    for f, w in wire.items():
        lo, hi = p.field_range(f)
        assert _inside(got[f], lo, hi), (f, got[f])
        one = (hi - lo) / ((1 << bits[f]) - 1)
        assert w is not None and abs(got[f] - min(max(w, lo), hi)) <= 2 * one + 1e-12, (f, w)
    return "frame"


def _actuator_profiles() -> list[Any]:
    out = []
    for n in ACTUATORS:
        p = ACTUATOR_PROFILES[n]
        out.append(p)
        out.append(dataclasses.replace(p, out_of_range="refuse" if p.out_of_range == "clamp"
                                       else "clamp"))
    return out


PROFILES_BOTH_POLICIES = _actuator_profiles()


@pytest.mark.parametrize("i", range(len(PROFILES_BOTH_POLICIES)),
                         ids=lambda i: f"{PROFILES_BOTH_POLICIES[i].name}-"
                                       f"{PROFILES_BOTH_POLICIES[i].out_of_range}")
@settings(max_examples=25)
@given(data=st.data())
def test_make_command_never_leaves_the_ranges(i: int, data: st.DataObject) -> None:
    p = PROFILES_BOTH_POLICIES[i]
    values = {k: data.draw(_setpoints(*p.field_range(f)), label=k) for k, f in _FIELDS}
    FUZZ["encoder make_command"] += 1
    FUZZ[f"encoder make_command: {check_make_command(p, values)}"] += 1


def check_make_reply(p: Any, values: dict[str, object]) -> str:
    need = ["p_rad", "v_rad_s", "tau_nm"]
    if p.reply_dlc >= 7 and p.byte6 == "temperature":
        need.append("temperature_c")
    if p.reply_dlc >= 7 and p.byte6 == "bus_voltage" and p.bus_voltage_range_v is not None:
        need.append("bus_voltage_v")
    must_refuse = not all(_valid_number(values[k]) for k in need)
    try:
        frame = make_reply(p, motor_id=1, **values)  # type: ignore[arg-type]
    except CommandRangeError:
        assert must_refuse, values
        return "CommandRangeError"
    assert not must_refuse, values
    check_reply(p.name, frame.data, frame.arbitration_id)
    return "frame"


@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=25)
@given(data=st.data())
def test_make_reply_never_leaves_the_ranges(name: str, data: st.DataObject) -> None:
    p = ACTUATOR_PROFILES[name]
    values = {"p_rad": data.draw(_setpoints(*p.p_range_rad)),
              "v_rad_s": data.draw(_setpoints(*p.v_range_rad_s)),
              "tau_nm": data.draw(_setpoints(*p.t_range_nm)),
              "temperature_c": data.draw(_setpoints(-40.0, 215.0)),
              "bus_voltage_v": data.draw(_setpoints(0.0, 60.0))}
    FUZZ["encoder make_reply"] += 1
    FUZZ[f"encoder make_reply: {check_make_reply(p, values)}"] += 1


def check_make_sensor_frame(name: str, values: dict[str, object]) -> str:
    s = SENSOR_PROFILES[name]
    must_refuse = False
    for sig in s.signals:
        x = values[sig.name]
        if not _valid_number(x):
            must_refuse = True
        elif sig.name != s.counter_signal and not sig.min <= float(x) <= sig.max:  # type: ignore[arg-type]
            must_refuse = True
    try:
        frame = make_sensor_frame(s, **values)  # type: ignore[arg-type]
    except CommandRangeError:
        assert must_refuse, values
        return "CommandRangeError"
    assert not must_refuse, values
    assert check_sensor(name, frame.arbitration_id, frame.data) == "reading"
    return "frame"


@pytest.mark.parametrize("name", SENSORS)
@settings(max_examples=25)
@given(data=st.data())
def test_make_sensor_frame_never_leaves_the_ranges(name: str, data: st.DataObject) -> None:
    s = SENSOR_PROFILES[name]
    values = {sig.name: data.draw(_setpoints(sig.min, sig.max), label=sig.name)
              for sig in s.signals}
    FUZZ["encoder make_sensor_frame"] += 1
    FUZZ[f"encoder make_sensor_frame: {check_make_sensor_frame(name, values)}"] += 1


@pytest.mark.parametrize("key", [k for k, _ in _FIELDS])
@pytest.mark.parametrize("bad", [None, True, False, 10**400, -10**400, "0"],
                         ids=repr)
def test_codec_api_refuses_non_numbers_alike_for_every_field(key: str, bad: object) -> None:
    """Issue 13: None and a 400-digit int raised TypeError/OverflowError, and True was
    accepted for p, v and tau but refused for kp and kd. Now every field refuses every one
    of them with the package's CommandRangeError naming the field."""
    p = ACTUATOR_PROFILES["ak80-9_mit_v2"]
    values: dict[str, object] = {k: 0.0 for k, _ in _FIELDS}
    values[key] = bad
    with pytest.raises(CommandRangeError) as err:
        make_command(p, **values)  # type: ignore[arg-type]
    assert err.value.key == key


@settings(max_examples=60)
@given(data=st.data())
def test_driver_command_torque_never_leaves_the_ranges(data: st.DataObject) -> None:
    """``ActuatorDriver.command_torque`` (the runtime's pure torque mode, with its
    pre-encoded fast path) on a real virtual bus: each frame on the bus decodes inside the
    ranges, p = v = kp = kd = 0, or the call raises CommandRangeError for a bad value."""
    name = data.draw(st.sampled_from(ACTUATORS))
    p = ACTUATOR_PROFILES[name]
    tau = data.draw(_setpoints(*p.t_range_nm))
    ch = f"fuzz_cmd_{data.draw(st.integers(0, 10**9))}"
    with can.Bus(interface="virtual", channel=ch) as host_bus, \
            can.Bus(interface="virtual", channel=ch) as dev:
        n = CanNode(host_bus)
        drv = ActuatorDriver(n, p)
        assert drv.enter_motor_mode(0.0) and drv.motor_mode
        assert dev.recv(timeout=1.0) is not None  # the enter-motor-mode frame
        FUZZ["driver command_torque"] += 1
        try:
            drv.command_torque(0.01, tau)  # type: ignore[arg-type]
        except CommandRangeError:
            assert not _valid_number(tau) or p.out_of_range == "refuse"
            return
        assert _valid_number(tau)
        msg = dev.recv(timeout=1.0)
        assert msg is not None
        c = parse_command(p, msg.arbitration_id, bytes(msg.data))
        assert isinstance(c, MotorCommand)
        assert c.kp == 0.0 and c.kd == 0.0
        assert _inside(p.axis_direction * c.tau_ff_nm, *p.t_range_nm)


@pytest.mark.slow
def test_encoders_bulk_seeded_random() -> None:
    """Seeded-random bulk run of the encoder oracles: 4,000 commands per profile and policy,
    2,000 replies per actuator profile, 2,000 frames per sensor profile."""
    rng = random.Random(7)

    def pick(lo: float, hi: float) -> object:
        r = rng.random()
        span = hi - lo
        if r < 0.1:
            return rng.choice(BAD_NON_NUMBERS)
        if r < 0.3:
            return rng.choice([lo, hi, -lo, -hi, lo - 1e-9 * span, hi + 1e-9 * span, 1e308])
        if r < 0.4:
            return rng.randint(-10**6, 10**6)
        return rng.uniform(lo - span, hi + span)

    for p in PROFILES_BOTH_POLICIES:
        for _ in range(4_000):
            check_make_command(p, {k: pick(*p.field_range(f)) for k, f in _FIELDS})
        FUZZ["encoder bulk make_command (seeded random)"] += 4_000
    for name in ACTUATORS:
        p = ACTUATOR_PROFILES[name]
        for _ in range(2_000):
            check_make_reply(p, {"p_rad": pick(*p.p_range_rad), "v_rad_s": pick(*p.v_range_rad_s),
                                 "tau_nm": pick(*p.t_range_nm),
                                 "temperature_c": pick(-40.0, 215.0),
                                 "bus_voltage_v": pick(0.0, 60.0)})
        FUZZ["encoder bulk make_reply (seeded random)"] += 2_000
    for name in SENSORS:
        s = SENSOR_PROFILES[name]
        for _ in range(2_000):
            check_make_sensor_frame(name, {sig.name: pick(sig.min, sig.max)
                                           for sig in s.signals})
        FUZZ["encoder bulk make_sensor_frame (seeded random)"] += 2_000

