"""Drivers over python-can's virtual bus, non-threaded lockstep (deterministic) and threaded:
malformed frames, stale state, zeroing blackout, error byte and over-temperature, failing
buses (send raising, recv raising, error frames, bus-off)."""

from __future__ import annotations

import errno
import math
from dataclasses import replace
from typing import Any

import can
import pytest
from hw_helpers import KP_FAULT, FlakyBus, Responder

from exo_codmp.errors import HardwareError, InputError
from exo_codmp.hw import (
    ActuatorDriver,
    BusError,
    CanNode,
    CommandRangeError,
    EventKind,
    SensorDriver,
    load_actuator_profile,
    load_sensor_profile,
    make_reply,
    make_sensor_frame,
)
from exo_codmp.hw.drivers import DriverStateError
from exo_codmp.runtime.clock import MonotonicClock

PROF = load_actuator_profile("ak80-9_mit_v2")
TORQUE = load_sensor_profile("interaction_torque")


def _lockstep(host: can.BusABC, dev: can.BusABC, prof: Any = PROF, n: int = 50,
              dt: float = 0.001) -> list[tuple[float, ...]]:
    node = CanNode(host)
    act = ActuatorDriver(node, prof)
    tq = SensorDriver(node, TORQUE)
    resp = Responder(dev, prof, TORQUE)
    out = []
    t = 0.0
    assert act.enter_motor_mode(t)
    for k in range(n):
        resp.poll()
        t = (k + 1) * dt
        node.poll(t)
        assert act.state is not None and act.state.rx_time_s == t
        out.append((t, act.state.p_rad, act.state.tau_nm, act.state.latency_s or 0.0,
                    tq.state.values["torque_nm"] if tq.state else math.nan))
        act.command(t, p_rad=0.01 * k, v_rad_s=0.0, kp=5.0, kd=0.1, tau_ff_nm=0.1 * k)
    assert act.counters.latency_max_s == pytest.approx(dt)
    assert act.counters.dropped_replies == 0 and act.counters.malformed == 0
    node.close()
    return out


def test_lockstep_is_deterministic(vpair: tuple[can.BusABC, can.BusABC],
                                   vchannel: str) -> None:
    first = _lockstep(*vpair)
    a = can.Bus(interface="virtual", channel=vchannel + "_b")
    b = can.Bus(interface="virtual", channel=vchannel + "_b")
    try:
        second = _lockstep(a, b)
    finally:
        a.shutdown()
        b.shutdown()
    assert first == second
    assert first[-1][1] == pytest.approx(0.48, abs=1e-3)  # the last commanded p echoed back
    assert first[-1][2] == pytest.approx(4.8, abs=0.02)


def test_malformed_unknown_and_wrong_motor_id_are_counted(
        vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, dev = vpair
    node = CanNode(host)
    act = ActuatorDriver(node, PROF)
    tq = SensorDriver(node, TORQUE)
    good = make_reply(PROF, motor_id=1, p_rad=0.3, v_rad_s=0, tau_nm=0, temperature_c=30)
    frames = [
        can.Message(arbitration_id=0, data=good.data[:5], is_extended_id=False),  # DLC 5
        can.Message(arbitration_id=0x555, data=b"\x01", is_extended_id=False),  # unknown id
        can.Message(arbitration_id=0, data=bytes([9]) + good.data[1:], is_extended_id=False),
        can.Message(arbitration_id=0, data=good.data, is_extended_id=True),  # 29-bit id 0
        can.Message(arbitration_id=TORQUE.arbitration_id, data=b"\x00\x00",
                    is_extended_id=False),  # sensor frame too short
        can.Message(arbitration_id=0, data=good.data, is_extended_id=False),  # the good one
    ]
    for m in frames:
        dev.send(m)
    assert node.poll(0.1) == len(frames)
    assert act.counters.malformed == 1 and act.counters.wrong_motor_id == 1
    assert node.counters.unknown_id == 2 and tq.counters.malformed == 1
    assert act.counters.replies == 1 and act.state is not None
    assert act.state.p_rad == pytest.approx(0.3, abs=1e-3) and act.state.rx_time_s == 0.1
    kinds = [e.kind for e in act.drain_events()]
    assert kinds == [EventKind.MALFORMED_FRAME, EventKind.WRONG_MOTOR_ID]
    assert act.drain_events() == []
    node.close()


def test_stale_detection(vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, dev = vpair
    node = CanNode(host)
    act = ActuatorDriver(node, PROF)
    tq = SensorDriver(node, TORQUE)
    assert act.is_stale(0.0, 0.01) and tq.is_stale(0.0, 0.01)
    dev.send(make_reply(PROF, motor_id=1, p_rad=0, v_rad_s=0, tau_nm=0,
                        temperature_c=30).to_message())
    dev.send(make_sensor_frame(TORQUE, torque_nm=2.0, status=0, counter=0).to_message())
    node.poll(1.000)
    assert not act.is_stale(1.005, 0.01) and not tq.is_stale(1.005, 0.01)
    assert act.is_stale(1.0101, 0.01) and tq.is_stale(1.0101, 0.01)
    assert act.counters.unsolicited_replies == 1
    node.close()


def test_zeroing_blackout_holds_commands_and_is_not_a_fault(
        vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, dev = vpair
    node = CanNode(host)
    act = ActuatorDriver(node, PROF, reply_timeout_s=0.01)
    resp = Responder(dev, PROF, None)
    assert act.enter_motor_mode(0.0)
    resp.poll()
    node.poll(0.001)
    assert act.set_zero(1.0)
    resp.handled = 0
    resp.bus.recv(timeout=0)  # the emulated firmware goes silent: drop the zero frame
    assert act.in_blackout(1.2) and not act.is_stale(2.4, 0.01)
    assert act.command(1.2, p_rad=0, v_rad_s=0, kp=1, kd=0, tau_ff_nm=0) is False
    assert act.enter_motor_mode(1.3) is False and act.set_zero(1.4) is False
    assert act.counters.held_in_blackout == 3
    act.update(2.0)
    assert act.counters.dropped_replies == 0  # the unanswered zero frame is forgiven
    assert act.drain_events() == []
    # after the blackout: commands flow again; staleness counts from the blackout's end
    assert not act.in_blackout(2.5)
    assert not act.is_stale(2.505, 0.01) and act.is_stale(2.52, 0.01)
    assert act.command(2.5, p_rad=0.2, v_rad_s=0, kp=1, kd=0, tau_ff_nm=0)
    resp.poll()
    node.poll(2.501)
    assert act.state is not None and act.state.latency_s == pytest.approx(0.001)
    assert not act.is_stale(2.505, 0.01)
    node.close()


def test_error_byte_and_over_temperature_are_state_and_events(
        vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, dev = vpair
    node = CanNode(host)
    act = ActuatorDriver(node, PROF)
    resp = Responder(dev, PROF, None)
    act.enter_motor_mode(0.0)
    resp.poll()
    node.poll(0.001)
    assert act.error_code == 0 and not act.over_temperature
    act.command(0.001, p_rad=0, v_rad_s=0, kp=KP_FAULT, kd=0, tau_ff_nm=0)
    resp.poll()
    node.poll(0.002)  # nothing raised here: it is reported
    assert act.error_code == 1 and act.over_temperature
    assert act.state is not None and act.state.error_name == "over_temperature"
    assert act.state.temperature_c == 90.0
    act.command(0.002, p_rad=0, v_rad_s=0, kp=1, kd=0, tau_ff_nm=0)
    resp.poll()
    node.poll(0.003)
    ev = act.drain_events()
    assert [(e.kind, e.code) for e in ev] == [
        (EventKind.MOTOR_ERROR, 1), (EventKind.OVER_TEMPERATURE, None),
        (EventKind.MOTOR_ERROR_CLEARED, 0), (EventKind.TEMPERATURE_OK, None)]
    assert ev[0].t_s == 0.002 and ev[0].source == "ak80-9_mit_v2#1"
    # a 6-byte profile has no temperature: nothing is invented
    six = load_actuator_profile("ak80-9_mit_v1.1")
    act6 = ActuatorDriver(CanNode(host), six, motor_id=2)
    dev.send(make_reply(six, motor_id=2, p_rad=0, v_rad_s=0, tau_nm=0).to_message())
    act6.node.poll(0.01)
    assert act6.state is not None and act6.state.temperature_c is None
    assert act6.error_code is None and not act6.over_temperature
    node.close()


def test_nan_and_state_errors_send_nothing(vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, dev = vpair
    node = CanNode(host)
    act = ActuatorDriver(node, PROF)
    with pytest.raises(DriverStateError):
        act.command(0.0, p_rad=0, v_rad_s=0, kp=0, kd=0, tau_ff_nm=0)
    act.enter_motor_mode(0.0)
    with pytest.raises(CommandRangeError):
        act.command(0.0, p_rad=0, v_rad_s=0, kp=0, kd=0, tau_ff_nm=math.nan)
    assert node.counters.tx_frames == 1 and act.counters.tx_commands == 0
    assert dev.recv(timeout=0) is not None and dev.recv(timeout=0) is None
    f = act.command(0.0, p_rad=0, v_rad_s=0, kp=0, kd=0, tau_ff_nm=1e6)
    assert f and act.counters.clamped_commands == 1
    node.close()


def test_firmware_watchdog_tracking(vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, _ = vpair
    node = CanNode(host)
    act = ActuatorDriver(node, PROF)
    assert not act.watchdog_expired(10.0)  # not in motor mode
    act.enter_motor_mode(1.0)
    assert not act.watchdog_expired(1.02) and act.watchdog_expired(1.03)  # 25 ms
    act.command(1.05, p_rad=0, v_rad_s=0, kp=0, kd=0, tau_ff_nm=0.5)
    assert not act.watchdog_expired(1.07) and act.watchdog_expired(1.0751)
    act.exit_motor_mode(1.1)
    assert not act.watchdog_expired(5.0)
    node.close()


def test_two_motors_share_the_master_reply_id(vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, dev = vpair
    node = CanNode(host)
    left = ActuatorDriver(node, PROF, motor_id=1)
    right = ActuatorDriver(node, PROF, motor_id=2)
    for mid, p in ((1, 0.5), (2, -0.5), (3, 9.0)):
        dev.send(make_reply(PROF, motor_id=mid, p_rad=p, v_rad_s=0, tau_nm=0,
                            temperature_c=20).to_message())
    node.poll(0.5)
    assert left.state is not None and right.state is not None
    assert left.state.p_rad == pytest.approx(0.5, abs=1e-3)
    assert right.state.p_rad == pytest.approx(-0.5, abs=1e-3)
    assert left.counters.wrong_motor_id == 1 and right.counters.wrong_motor_id == 0
    node.close()


def test_send_raising_full_queue_is_a_typed_error(vchannel: str) -> None:
    inner = can.Bus(interface="virtual", channel=vchannel)
    bus = FlakyBus(inner, fail_send=3)
    node = CanNode(bus, owns_bus=True)
    act = ActuatorDriver(node, PROF)
    with pytest.raises(BusError) as ei:
        act.enter_motor_mode(0.0)
    assert isinstance(ei.value, HardwareError) and "No buffer space" in str(ei.value)
    with pytest.raises(BusError):
        act.set_zero(0.0)
    assert not act.in_blackout(0.5)  # a zero frame that was never sent starts no blackout
    # the bus's own error travels with ours: as the cause (``raise ... from``), or in the
    # compiled core, which does not set causes, as the context
    assert isinstance(ei.value.__cause__ or ei.value.__context__, can.CanOperationError)
    assert not act.motor_mode and node.counters.tx_errors == 2
    node.send_errors = "count"
    assert act.enter_motor_mode(0.001) is False
    assert node.counters.tx_errors == 3
    assert [e.kind for e in node.drain_events()] == [EventKind.TX_FAILED] * 3
    bus.fail_send = 1
    assert act.set_zero(0.0015) is False and not act.in_blackout(0.0016)
    node.drain_events()
    assert act.enter_motor_mode(0.002) is True and act.motor_mode
    act.update(1.0)  # the two refused frames are not awaited; only the sent one is overdue
    assert act.counters.dropped_replies == 1
    node.close()
    node.close()  # idempotent
    assert bus._is_shutdown and inner._is_shutdown


def test_network_down_on_send_is_bus_off(vchannel: str) -> None:
    inner = can.Bus(interface="virtual", channel=vchannel)
    down = can.CanOperationError("[Errno 100] Network is down", error_code=errno.ENETDOWN)
    with CanNode(FlakyBus(inner, fail_send=1, send_exc=down), owns_bus=True,
                 send_errors="count") as node:
        act = ActuatorDriver(node, PROF)
        assert act.enter_motor_mode(0.0) is False
        assert node.bus_off
        assert EventKind.BUS_OFF in {e.kind for e in node.drain_events()}


def test_error_frames_counted_and_bus_off_detected(
        vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, dev = vpair
    node = CanNode(host)
    ActuatorDriver(node, PROF)
    dev.send(can.Message(is_error_frame=True, arbitration_id=0x004, data=bytes(8)))  # ctrl
    node.poll(0.1)
    assert node.counters.error_frames == 1 and not node.bus_off
    dev.send(can.Message(is_error_frame=True, arbitration_id=0x040, data=bytes(8)))  # bus-off
    node.poll(0.2)
    assert node.counters.error_frames == 2 and node.bus_off
    kinds = [e.kind for e in node.drain_events()]
    assert kinds == [EventKind.ERROR_FRAME, EventKind.ERROR_FRAME, EventKind.BUS_OFF]
    dev.send(can.Message(is_error_frame=True, arbitration_id=0x100, data=bytes(8)))  # restart
    node.poll(0.3)
    assert not node.bus_off
    node.close()


def test_recv_failure_in_poll_is_raised_typed(vchannel: str) -> None:
    inner = can.Bus(interface="virtual", channel=vchannel)
    with CanNode(FlakyBus(inner, fail_recv=1), owns_bus=True) as node:
        with pytest.raises(BusError):
            node.poll(0.0)
        assert node.counters.rx_errors == 1
        assert node.poll(0.1) == 0  # the bus works again


def test_threaded_reader_survives_and_reports_in_callers_thread(vchannel: str) -> None:
    inner = can.Bus(interface="virtual", channel=vchannel)
    dev = can.Bus(interface="virtual", channel=vchannel)
    seen = can.BufferedReader()
    node = CanNode(FlakyBus(inner, fail_recv=1), owns_bus=True, listeners=[seen])
    act = ActuatorDriver(node, PROF)
    tq = SensorDriver(node, TORQUE)
    clock = MonotonicClock()
    try:
        node.start(clock.now, recv_timeout_s=0.005)
        dev.send(make_reply(PROF, motor_id=1, p_rad=0.25, v_rad_s=0, tau_nm=0,
                            temperature_c=95.0, error_code=3).to_message())
        dev.send(make_sensor_frame(TORQUE, torque_nm=-4.0, status=1, counter=7).to_message())
        assert seen.get_message(timeout=5.0) is not None  # listeners run after the driver
        assert seen.get_message(timeout=5.0) is not None
        assert act.state is not None and act.state.p_rad == pytest.approx(0.25, abs=1e-3)
        assert act.error_code == 3 and act.over_temperature  # reported, never raised there
        assert tq.state is not None and tq.state.flags == {"overload"}
        assert node.running
        with pytest.raises(BusError, match="receive failed"):
            node.check()
        node.check()  # reported once
        assert node.counters.rx_errors == 1
        with pytest.raises(BusError):
            node.poll(0.0)  # one mode at a time
        kinds = {e.kind for e in act.drain_events()}
        assert {EventKind.MOTOR_ERROR, EventKind.OVER_TEMPERATURE} <= kinds
        assert [e.kind for e in tq.drain_events()] == [EventKind.SENSOR_FLAG]
    finally:
        node.close()
        dev.shutdown()
    assert not node.running


def test_sensor_counter_gaps_counted(vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, dev = vpair
    node = CanNode(host)
    tq = SensorDriver(node, TORQUE)
    for c in (250, 251, 254, 255, 0, 1):  # 252, 253 lost; the wrap 255 -> 0 is no gap
        dev.send(make_sensor_frame(TORQUE, torque_nm=0.5, status=0, counter=c).to_message())
    node.poll(0.0)
    assert tq.counters.frames == 6 and tq.counters.counter_gaps == 1
    assert tq.counters.lost_frames == 2
    ev = tq.drain_events()
    assert [(e.kind, e.code) for e in ev] == [(EventKind.COUNTER_GAP, 2)]
    node.close()


def test_refuse_profile_driver(vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, _ = vpair
    prof = replace(PROF, out_of_range="refuse", path=None)
    node = CanNode(host)
    act = ActuatorDriver(node, prof)
    act.enter_motor_mode(0.0)
    with pytest.raises(CommandRangeError):
        act.command(0.0, p_rad=0, v_rad_s=0, kp=0, kd=0, tau_ff_nm=18.5)
    assert act.counters.tx_commands == 0
    node.close()


def test_command_torque_sends_what_command_sends(vpair: tuple[can.BusABC, can.BusABC]) -> None:
    # the pure-torque fast path and the general command: the same frames and counters,
    # including torques it hands to the general path (out of range: clamped; NaN: refused)
    host, dev = vpair
    node = CanNode(host)
    act = ActuatorDriver(node, PROF)
    with pytest.raises(DriverStateError):
        act.command_torque(0.0, 1.0)
    act.enter_motor_mode(0.0)
    dev.recv(timeout=0)
    taus = [0.0, -0.0, 1.234, -17.9, 18.0, -18.0, 25.0, -40.0, 3, 1e-300]
    sent: list[bytes] = []
    for k, tau in enumerate(taus):
        t = 0.001 * (k + 1)
        assert act.command_torque(t, tau)
        fast = dev.recv(timeout=0)
        assert act.command(t, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0, tau_ff_nm=tau)
        slow = dev.recv(timeout=0)
        assert fast is not None and slow is not None
        assert (fast.arbitration_id, fast.is_extended_id, fast.dlc, bytes(fast.data)) == (
            slow.arbitration_id, slow.is_extended_id, slow.dlc, bytes(slow.data))
        sent.append(bytes(fast.data))
    assert act.counters.tx_commands == 2 * len(taus)
    assert act.counters.clamped_commands == 4  # 25 and -40, once per path
    with pytest.raises(CommandRangeError):
        act.command_torque(1.0, math.nan)
    assert dev.recv(timeout=0) is None  # nothing sent for NaN
    assert sent[0] == sent[1] == sent[-1] and sent[4] == sent[6]  # ±0, 1e-300; 18 = clamp 25
    act.set_zero(2.0)
    assert not act.command_torque(2.0 + PROF.zero_blackout_s / 2, 1.0)  # held
    assert act.counters.held_in_blackout == 1
    node.close()


def test_state_objects_follow_the_latest_frame(vpair: tuple[can.BusABC, can.BusABC]) -> None:
    host, dev = vpair
    node = CanNode(host)
    act = ActuatorDriver(node, PROF)
    tq = SensorDriver(node, TORQUE)
    assert act.state is None and act.latest is None and tq.state is None
    assert tq.value_names == ("torque_nm", "status")
    assert tq.value_index("torque_nm") == 0
    with pytest.raises(InputError):
        tq.value_index("nope")
    for k in range(3):
        dev.send(make_reply(PROF, motor_id=1, p_rad=0.1 * k, v_rad_s=-1.0, tau_nm=2.0,
                            temperature_c=35.0).to_message())
        dev.send(make_sensor_frame(TORQUE, torque_nm=0.5 * k, status=0b1 if k == 2 else 0,
                                   counter=k).to_message())
        node.poll(0.01 * k)
        st = act.state
        assert st is act.state  # built once per frame
        assert st is not None and (st.p_rad, st.rx_time_s) == (act.latest.p_rad, 0.01 * k)
        assert st.p_rad == pytest.approx(0.1 * k, abs=1e-3) and st.temperature_c == 35.0
        assert st is act.latest
        s = tq.state
        assert s is not None and s.values == {"torque_nm": pytest.approx(0.5 * k, abs=0.01),
                                              "status": float(k == 2)}
        assert s.rx_time_s == 0.01 * k and s.counter == k
        assert s.flags == (frozenset({"overload"}) if k == 2 else frozenset())
        assert s is tq.state
    assert not tq.is_stale(0.025, 0.01) and tq.is_stale(0.031, 0.01)
    assert not act.is_stale(0.025, 0.01) and act.is_stale(0.031, 0.01)
    node.close()
