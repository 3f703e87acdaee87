"""The firmware emulator: codec golden frames, impedance law by hand, watchdog, blackout."""

from __future__ import annotations

import json
import math
from pathlib import Path

import can
import pytest
from bench_helpers import drain, replies, send
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.errors import InputError
from exo_codmp.hw import codec, list_profiles, load_actuator_profile
from sim_bench.bench import Bench
from sim_bench.firmware import FIRMWARE_DT_S, ActuatorEmulator, FirmwareParams
from sim_bench.scenario import load_scenario

GOLDEN = Path(__file__).resolve().parents[1] / "hw" / "golden"
PROFILES = Path(__file__).resolve().parents[2] / "hw" / "can_profiles"
ACTUATORS = [p.name for p in list_profiles() if p.kind == "actuator"]


def _msg(arbitration_id: int, data: bytes | str, extended: bool = False) -> can.Message:
    if isinstance(data, str):
        data = bytes.fromhex(data)
    return can.Message(arbitration_id=arbitration_id, data=data, dlc=len(data),
                       is_extended_id=extended)


def _golden(name: str) -> dict:
    path = GOLDEN / f"{name}.json"
    if not path.exists():
        pytest.fail(f"the codec's golden file is missing: {path}")
    return json.loads(path.read_text())


@pytest.mark.parametrize("name", ACTUATORS)
def test_golden_commands_decode_into_the_emulator_setpoints(name: str) -> None:
    prof = load_actuator_profile(name)
    gold = _golden(name)
    emu = ActuatorEmulator(prof)
    enter = gold["enter_motor_mode"]
    out = emu.on_frame(_msg(enter["id"], enter["data"], enter["extended"]), 0.0)
    assert len(out) == 1 and emu.motor_mode
    n = 0
    for key, case in gold.items():
        if not key.startswith("command_"):
            continue
        n += 1
        out = emu.on_frame(_msg(case["id"], case["data"], case["extended"]), 0.001 * n)
        assert len(out) == 1, key
        inp = case["inputs"]
        for attr, field, rng in (("p_des", "p_rad", prof.p_range_rad),
                                 ("v_des", "v_rad_s", prof.v_range_rad_s),
                                 ("kp", "kp", prof.kp_range), ("kd", "kd", prof.kd_range),
                                 ("t_ff", "tau_ff_nm", prof.t_range_nm)):
            width = 16 if field == "p_rad" else 12
            lsb = (rng[1] - rng[0]) / (2 ** width - 1)
            assert getattr(emu, attr) == pytest.approx(inp[field], abs=2.01 * lsb), (key, field)
    assert n >= 4


@pytest.mark.parametrize("name", ACTUATORS)
def test_golden_replies_are_what_the_emulator_sends(name: str) -> None:
    prof = load_actuator_profile(name)
    gold = _golden(name)
    n = 0
    for key, case in gold.items():
        if not key.startswith("reply_"):
            continue
        n += 1
        inp = case["inputs"]
        emu = ActuatorEmulator(prof, motor_id=inp["motor_id"])
        emu.set_kinematics(inp["p_rad"], inp["v_rad_s"])
        emu.tau_nm = inp["tau_nm"]
        if inp.get("temperature_c") is not None:
            emu.temperature_c = inp["temperature_c"]
        emu.injected_error = inp.get("error_code", 0) or 0
        msg = emu.reply(0.0)
        expected = bytes.fromhex(case["data"])[: prof.reply_dlc]
        assert msg.arbitration_id == case["id"], key
        assert bytes(msg.data) == expected, key
        assert msg.dlc == prof.reply_dlc
        # and the host decodes the emulator's state
        rep = codec.parse_reply(prof, bytes(msg.data), msg.arbitration_id)
        assert rep.motor_id == inp["motor_id"]
        assert rep.p_rad == pytest.approx(inp["p_rad"], abs=1e-3)
    assert n >= 3


@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=40)
@given(data=st.binary(min_size=8, max_size=8))
def test_any_command_bytes_set_what_cantools_decodes(name: str, data: bytes) -> None:
    # the independent check: the project's DBC decoded by cantools (within one LSB; a DBC
    # cannot tell the special frames apart, they are recognised by their bytes)
    import cantools

    prof = load_actuator_profile(name)
    db = cantools.database.load_file(str(PROFILES / f"{name}.dbc"))
    emu = ActuatorEmulator(prof)
    emu.on_frame(codec.make_enter_motor_mode(prof).to_message(), 0.0)
    out = emu.on_frame(_msg(codec.command_id(prof), data, prof.command_extended), 0.001)
    assert len(out) == 1
    if data in codec.SPECIAL_PAYLOADS.values():
        return
    ref = db.get_message_by_frame_id(codec.command_id(prof)).decode(data)
    for attr, sig, f in (("p_des", "p_des_rad", "p"), ("v_des", "v_des_rad_s", "v"),
                         ("kp", "kp_nm_per_rad", "kp"), ("kd", "kd_nm_s_per_rad", "kd"),
                         ("t_ff", "tau_ff_nm", "t")):
        step = codec.lsb(*prof.field_range(f), 16 if f == "p" else 12)
        assert abs(getattr(emu, attr) - ref[sig]) <= 1e-9 + 1e-6 * step, (attr, sig)


@pytest.mark.parametrize("name", ACTUATORS)
def test_every_frame_addressed_to_it_is_answered(name: str) -> None:
    prof = load_actuator_profile(name)
    emu = ActuatorEmulator(prof)
    cid = codec.command_id(prof)
    frames = [codec.make_enter_motor_mode(prof), codec.make_command(
        prof, p_rad=0.1, v_rad_s=0.0, kp=10.0, kd=0.5, tau_ff_nm=0.0),
        codec.make_exit_motor_mode(prof)]
    for i, fr in enumerate(frames):
        out = emu.on_frame(fr.to_message(), 0.001 * i)
        assert len(out) == 1
        assert out[0].dlc == prof.reply_dlc
        assert out[0].arbitration_id == codec.reply_id(prof)
        assert out[0].data[0] == prof.default_motor_id
    assert not emu.motor_mode
    # a frame of the wrong length to our id is still answered (and counted), setpoints kept
    out = emu.on_frame(_msg(cid, b"\x01\x02\x03", prof.command_extended), 0.01)
    assert len(out) == 1 and emu.counters.malformed == 1
    # frames for another motor, error frames and remote frames are not answered
    assert emu.on_frame(_msg(cid + 1, bytes(8), prof.command_extended), 0.02) == []
    err = can.Message(arbitration_id=0x40, is_error_frame=True, data=bytes(8))
    assert emu.on_frame(err, 0.03) == []
    # set zero: answered with the new zero, then silent for the blackout
    emu.set_kinematics(0.7, 0.0)
    out = emu.on_frame(codec.make_set_zero(prof).to_message(), 1.0)
    assert len(out) == 1
    rep = codec.parse_reply(prof, bytes(out[0].data), out[0].arbitration_id)
    assert abs(rep.p_rad) < 1e-3
    assert emu.on_frame(codec.make_enter_motor_mode(prof).to_message(), 1.0 + 0.5 *
                        prof.zero_blackout_s) == []
    assert len(emu.on_frame(codec.make_enter_motor_mode(prof).to_message(),
                            1.0 + prof.zero_blackout_s + 1e-6)) == 1


def test_commands_outside_motor_mode_are_answered_but_not_applied() -> None:
    prof = load_actuator_profile("ak80-9_mit_v2")
    emu = ActuatorEmulator(prof)
    cmd = codec.make_command(prof, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0, tau_ff_nm=5.0)
    assert len(emu.on_frame(cmd.to_message(), 0.0)) == 1
    assert emu.t_ff == 0.0 and emu.counters.commands_ignored == 1
    assert emu.output_torque(0.001) == 0.0


def test_impedance_law_matches_a_hand_computation() -> None:
    prof = load_actuator_profile("ak80-9_mit_v2")
    emu = ActuatorEmulator(prof)
    emu.on_frame(codec.make_enter_motor_mode(prof).to_message(), 0.0)
    frame = codec.make_command(prof, p_rad=0.5, v_rad_s=0.3, kp=20.0, kd=1.5, tau_ff_nm=2.0)
    emu.on_frame(frame.to_message(), 0.0)
    cmd = codec.parse_command(prof, frame.arbitration_id, frame.data)  # quantised setpoints
    assert isinstance(cmd, codec.MotorCommand)
    p, v = 0.2, -1.0
    emu.set_kinematics(p, v)
    # first loop cycle: the filtered feed-forward starts at 0 (zero-order hold)
    tau1 = emu.output_torque(FIRMWARE_DT_S)
    hand1 = cmd.kp * (cmd.p_rad - p) + cmd.kd * (cmd.v_rad_s - v) + 0.0
    assert tau1 == pytest.approx(hand1, rel=1e-12)
    # second cycle: t_ff_f = 0.9 * 0 + 0.1 * t_ff
    tau2 = emu.output_torque(FIRMWARE_DT_S)
    assert tau2 == pytest.approx(hand1 + 0.1 * cmd.tau_ff_nm, rel=1e-12)
    # a 1 ms step is 40 cycles: after it t_ff_f = t_ff (1 - 0.9^41) from the start
    emu.output_torque(1e-3)
    tau3 = emu.output_torque(FIRMWARE_DT_S)
    filt = cmd.tau_ff_nm * (1.0 - 0.9 ** 42)
    assert tau3 == pytest.approx(hand1 + filt, rel=1e-9)
    # saturation at the profile's torque limit, both signs
    emu.on_frame(codec.make_command(prof, p_rad=5.0, v_rad_s=0.0, kp=400.0, kd=0.0,
                                    tau_ff_nm=0.0).to_message(), 0.002)
    assert emu.output_torque(FIRMWARE_DT_S) == pytest.approx(prof.t_range_nm[1])
    emu.on_frame(codec.make_command(prof, p_rad=-5.0, v_rad_s=0.0, kp=400.0, kd=0.0,
                                    tau_ff_nm=0.0).to_message(), 0.002)
    assert emu.output_torque(FIRMWARE_DT_S) == pytest.approx(prof.t_range_nm[0])


def test_axis_direction_the_host_sees_the_profile_sign() -> None:
    prof = load_actuator_profile("ak10-9_mit_v1.1")
    assert prof.axis_direction == -1
    emu = ActuatorEmulator(prof)
    emu.on_frame(codec.make_enter_motor_mode(prof).to_message(), 0.0)
    emu.on_frame(codec.make_command(prof, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0,
                                    tau_ff_nm=4.0).to_message(), 0.0)
    emu.set_kinematics(0.3, 0.0)
    for _ in range(200):
        tau = emu.output_torque(FIRMWARE_DT_S)
    assert tau == pytest.approx(4.0, abs=0.02)  # joint frame: what the host asked for
    msg = emu.reply(0.01)
    # on the wire the firmware's own sign: position code below mid-scale for +0.3 rad
    p_code = int.from_bytes(bytes(msg.data[1:3]), "big")
    assert p_code < 0x7FFF
    rep = codec.parse_reply(prof, bytes(msg.data), msg.arbitration_id)
    assert rep.p_rad == pytest.approx(0.3, abs=1e-3)
    assert rep.tau_nm == pytest.approx(4.0, abs=0.05)


def test_temperature_rises_with_current_and_trips_over_temperature() -> None:
    prof = load_actuator_profile("ak80-9_mit_v2")
    emu = ActuatorEmulator(prof)
    emu.on_frame(codec.make_enter_motor_mode(prof).to_message(), 0.0)
    t0 = emu.temperature_c
    tripped_at = None
    t = 0.0
    for _ in range(20000):  # up to 400 s in 20 ms steps at the torque limit, commands alive
        emu.on_frame(codec.make_command(prof, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0,
                                        tau_ff_nm=18.0).to_message(), t)
        emu.output_torque(0.02)
        t += 0.02
        if emu.error_code == 1 and tripped_at is None:
            tripped_at = t
            break
    assert emu.temperature_c > t0 + 20.0
    assert tripped_at is not None
    rep = codec.parse_reply(prof, bytes(emu.reply(t).data), 0)
    assert rep.error_code == 1 and rep.error_name == "over_temperature"
    assert emu.output_torque(0.001) == 0.0  # no torque while over temperature


def test_standalone_output_step_moves_under_torque() -> None:
    prof = load_actuator_profile("ak80-9_mit_v2")
    emu = ActuatorEmulator(prof)
    emu.on_frame(codec.make_enter_motor_mode(prof).to_message(), 0.0)
    emu.on_frame(codec.make_command(prof, p_rad=1.0, v_rad_s=0.0, kp=20.0, kd=1.0,
                                    tau_ff_nm=0.0).to_message(), 0.0)
    for k in range(2000):  # 20 ms of commands only: the watchdog then zeroes the gains
        if k % 10 == 0 and k < 200:
            emu.on_frame(codec.make_command(prof, p_rad=1.0, v_rad_s=0.0, kp=20.0, kd=1.0,
                                            tau_ff_nm=0.0).to_message(), emu.t_s)
        emu.step(1e-4, 0.0)
    assert emu.position_rad > 0.5
    assert emu.kp == 0.0 and emu.counters.timeouts == 1


def _bench(channel: str):  # type: ignore[no-untyped-def]
    sc = load_scenario("nominal").with_changes(duration_s=5.0)
    return Bench(sc, channel=channel)


def test_command_timeout_observed_on_the_bus(channel: str, host_bus: can.BusABC,
                                             monitor: can.BusABC) -> None:
    with _bench(channel) as bench:
        prof = bench.actuator_profile
        send(host_bus, codec.make_enter_motor_mode(prof), bench.t_s)
        bench.step()
        cmd = codec.make_command(prof, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0, tau_ff_nm=3.0)
        for _ in range(100):
            send(host_bus, cmd, bench.t_s)
            bench.step()
        t_last = bench.t_s - bench.dt_s
        for _ in range(60):  # poll the state without commanding (enter motor mode again)
            send(host_bus, codec.make_enter_motor_mode(prof), bench.t_s)
            bench.step()
        seen = replies(drain(monitor), prof)
        torques = [(m.timestamp, codec.parse_reply(prof, bytes(m.data), m.arbitration_id).tau_nm)
                   for m in seen]
        before = [tau for t, tau in torques if t_last + 0.005 <= t <= t_last + 0.020]
        after = [tau for t, tau in torques if t >= t_last + 0.030]
        assert before and min(before) > 2.8
        assert after and max(abs(x) for x in after) < 0.05
        assert bench.actuator.counters.timeouts == 1


@pytest.mark.parametrize("timeout_s, persists", [(0.0, True), (None, False), (0.1, True)],
                         ids=["off", "profile-25ms", "100ms"])
def test_firmware_watchdog_is_a_unit_setting_that_can_be_off(timeout_s: float | None,
                                                               persists: bool) -> None:
    """0 = off (a factory unit): 40 ms after the last command its torque is still applied;
    the profile's 25 ms zeroes it; a unit set to 100 ms still holds it at 40 ms."""
    prof = load_actuator_profile("ak80-9_mit_v2")
    emu = ActuatorEmulator(prof, params=FirmwareParams(command_timeout_s=timeout_s))
    assert emu.command_timeout_s == (prof.command_timeout_s if timeout_s is None else timeout_s)
    emu.on_frame(codec.make_enter_motor_mode(prof).to_message(), 0.0)
    cmd = codec.make_command(prof, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0, tau_ff_nm=3.0)
    t = 0.0
    for _ in range(50):
        emu.on_frame(cmd.to_message(), t)
        emu.output_torque(1e-3)
        t += 1e-3
    while emu.t_s < t + 0.040:  # 40 ms without a frame
        tau = emu.output_torque(1e-3)
    assert (abs(tau) > 2.9) is persists, tau
    assert emu.counters.timeouts == (0 if persists else 1)


def test_firmware_timeout_must_be_a_non_negative_number() -> None:
    with pytest.raises(InputError, match="command_timeout_s"):
        FirmwareParams(command_timeout_s=-0.01)


def test_zero_blackout_observed_on_the_bus(channel: str, host_bus: can.BusABC,
                                           monitor: can.BusABC) -> None:
    with _bench(channel) as bench:
        prof = bench.actuator_profile
        for _ in range(10):
            send(host_bus, codec.make_enter_motor_mode(prof), bench.t_s)
            bench.step()
        t_zero = bench.t_s
        send(host_bus, codec.make_set_zero(prof), t_zero)
        bench.step()
        n = round((prof.zero_blackout_s + 0.2) / bench.dt_s)
        for _ in range(n):
            send(host_bus, codec.make_enter_motor_mode(prof), bench.t_s)
            bench.step()
        seen = replies(drain(monitor), prof)
        times = [m.timestamp for m in seen if m.timestamp >= t_zero - 1e-9]
        assert times[0] == pytest.approx(t_zero)  # the zero frame itself is answered
        first = codec.parse_reply(prof, bytes(seen[-len(times)].data), 0)
        assert abs(first.p_rad) < 1e-3
        gap = [t for t in times[1:] if t < t_zero + prof.zero_blackout_s - 1e-9]
        assert gap == []
        later = [t for t in times if t >= t_zero + prof.zero_blackout_s]
        assert len(later) >= 150
        assert math.isclose(later[0], t_zero + prof.zero_blackout_s, abs_tol=2 * bench.dt_s)


@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=40)
@given(data=st.binary(min_size=8, max_size=8), p=st.floats(-50, 50), v=st.floats(-100, 100),
       dt=st.floats(1e-5, 2e-3))
def test_output_torque_never_leaves_the_profile_limits(name: str, data: bytes, p: float,
                                                       v: float, dt: float) -> None:
    prof = load_actuator_profile(name)
    emu = ActuatorEmulator(prof)
    emu.on_frame(codec.make_enter_motor_mode(prof).to_message(), 0.0)
    emu.on_frame(_msg(codec.command_id(prof), data, prof.command_extended), 0.0)
    emu.set_kinematics(p, v)
    lo, hi = emu.torque_range_wire_nm
    for _ in range(3):
        tau = emu.output_torque(dt)
        wire = prof.axis_direction * tau
        assert lo - 1e-9 <= wire <= hi + 1e-9
        assert math.isfinite(tau)
