"""The bench's per-step fast paths give exactly what the general code gives.

- ``Bench.direct_path`` (frames handed straight through the fault link while no loss,
  latency, wrong-DLC, silence or bus-off window is near) against the link's queue: the same
  frames, order, bytes and stamps on the bus, the same counters and truth, across every kind
  of fault window switching on and off, at 1 kHz and 10 kHz physics;
- ``LockstepBus.send_owned`` against ``send``;
- ``SensorEmulator.frame_values`` against the general ``frame`` path (every bundled profile,
  and a status signal with a non-identity scaling);
- the walker's one-evaluation-per-step kinematics, the plant's ``advance`` and the firmware's
  ``reply_to`` against the functions they stand in for.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from pathlib import Path

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.hw import codec, list_profiles, load_actuator_profile, load_sensor_profile
from exo_codmp.hw.profiles import SensorProfile
from sim_bench.bench import Bench
from sim_bench.faults import FaultLink, FaultSpec
from sim_bench.firmware import ActuatorEmulator
from sim_bench.plant import LegPlant
from sim_bench.scenario import load_scenario
from sim_bench.sensors import SensorEmulator
from sim_bench.transports import LOCKSTEP_INTERFACE, LockstepBus
from sim_bench.walker import Walker, WalkerParams, _eval_both

_n = itertools.count()

# one window of every kind, switching on and off within a second (several overlap)
WINDOWS = (
    FaultSpec("latency", 0.10, 0.16, {"latency_ms": 1.0, "jitter_ms": 2.5}),
    FaultSpec("frame_loss", 0.20, 0.26, {"percent": 30.0}),
    FaultSpec("bus_silence", 0.30, 0.32),
    FaultSpec("wrong_dlc", 0.35, 0.36, {"target": "actuator", "dlc": 5}),
    FaultSpec("wrong_dlc", 0.37, 0.38, {"target": "foot", "dlc": 3}),
    FaultSpec("sensor_spike", 0.40, 0.41, {"sensor": "interaction", "signal": "torque_nm",
                                           "magnitude": 20.0}),
    FaultSpec("sensor_nan", 0.42, 0.43, {"sensor": "imu"}),
    FaultSpec("sensor_stuck", 0.44, 0.46, {"sensor": "foot"}),
    FaultSpec("actuator_reboot", 0.50, 0.55),
    FaultSpec("actuator_error", 0.58, 0.60, {"code": 2}),
    FaultSpec("error_frames", 0.62, 0.66, {"rate_hz": 300.0}),
    FaultSpec("unknown_id", 0.00, 0.90, {"arbitration_id": 0x321, "rate_hz": 70.0}),
    FaultSpec("bus_off", 0.70, 0.72),
    FaultSpec("latency", 0.80, 0.83, {"latency_ms": 0.0, "jitter_ms": 0.7,
                                      "direction": "to_host"}),
)


def _run(direct: bool, *, physics_dt_s: float = 1e-3, duration_s: float = 1.0,
         faults: tuple[FaultSpec, ...] = WINDOWS) -> tuple[list[tuple], list[tuple], dict]:
    """A PD controller closing the loop through a LockstepBus; what a sniffer sees, the
    bench's truth per tick, and its counters."""
    ch = f"fastpath-{next(_n)}"
    sc = load_scenario("nominal").with_changes(duration_s=duration_s, faults=faults, seed=5,
                                               physics_dt_s=physics_dt_s)
    with Bench(sc, channel=ch, interface=LOCKSTEP_INTERFACE) as bench, \
            LockstepBus(channel=ch) as host, LockstepBus(channel=ch) as sniffer:
        bench.direct_path = direct
        prof = bench.actuator_profile
        rid = codec.reply_id(prof)
        host.send(codec.make_enter_motor_mode(prof).to_message())
        bench.step()
        p, frames, truth = 0.0, [], []
        k = 0
        while bench.t_s < duration_s - 1e-9:
            while (m := host.recv(timeout=0.0)) is not None:
                if not m.is_error_frame and m.arbitration_id == rid and m.dlc == prof.reply_dlc:
                    p = codec.parse_reply(prof, bytes(m.data), rid).p_rad
            tau = float(np.clip(15.0 * (0.4 - p), -8.0, 8.0))
            if k % 97 != 50:  # now and then a tick without a command
                host.send(codec.make_command(prof, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0,
                                             tau_ff_nm=tau).to_message())
            if k == 300:
                host.send(codec.make_enter_motor_mode(prof).to_message())  # two in one tick
            bench.step()
            k += 1
            while (m := sniffer.recv(timeout=0.0)) is not None:
                ts = m.timestamp if m.timestamp < 1e6 else None  # the host's: wall clock
                frames.append((ts, m.arbitration_id, m.is_error_frame, m.dlc, bytes(m.data)))
            truth.append(tuple(bench.truth()))
        counters = {"link": dataclasses.asdict(bench.link.counters),
                    "firmware": dataclasses.asdict(bench.actuator.counters),
                    "sent": bench.frames_sent, "received": bench.frames_received,
                    "sensors": [(e.counter, e.frames, e.next_due_s) for e in bench.sensors]}
    return frames, truth, counters


@pytest.mark.parametrize("physics_dt_s", [1e-3, 1e-4], ids=["1kHz", "10kHz"])
def test_direct_path_gives_what_the_link_queue_gives(physics_dt_s: float) -> None:
    duration = 1.0 if physics_dt_s == 1e-3 else 0.75
    fq, tq, cq = _run(False, physics_dt_s=physics_dt_s, duration_s=duration)
    fd, td, cd = _run(True, physics_dt_s=physics_dt_s, duration_s=duration)
    assert len(fq) > 3000 * duration
    assert cq["link"]["delayed"] > 0 and cq["link"]["dropped_loss"] > 0  # faults did act
    assert cq["link"]["dropped_silence"] > 0 and cq["link"]["dlc_altered"] > 0
    assert cq["link"]["error_frames"] > 0 and cq["link"]["injected"] > 0
    assert fd == fq  # bytes, order and the bench's stamps
    assert td == tq  # ground truth, every tick, bit for bit
    assert cd == cq


def test_direct_path_without_faults_is_taken_and_equal() -> None:
    fq, tq, cq = _run(False, duration_s=0.3, faults=())
    fd, td, cd = _run(True, duration_s=0.3, faults=())
    assert (fd, td, cd) == (fq, tq, cq)
    link = FaultLink((), 0)
    assert link.passthrough(0.0, 1.0)


def test_passthrough_only_with_an_empty_queue_and_no_link_fault_near() -> None:
    link = FaultLink((FaultSpec("latency", 1.0, 2.0, {"latency_ms": 5.0}),
                      FaultSpec("sensor_spike", 0.0, 9.0, {"sensor": "x", "signal": "y",
                                                           "magnitude": 1.0})), 0)
    assert link.passthrough(0.0, 0.5)  # a sensor fault does not act on frames in the link
    assert not link.passthrough(0.5, 1.0)  # touches the window's start
    assert not link.passthrough(1.5, 1.6)
    assert not link.passthrough(2.0 + 1e-10, 2.1)  # 1 ns padding
    assert link.passthrough(2.0 + 2e-9, 2.1)
    msg = can.Message(arbitration_id=1, data=b"\x01", is_extended_id=False)
    link.to_host(msg, 1.5, "actuator")  # delayed to 1.505
    assert not link.passthrough(2.01, 2.1)  # still queued
    assert [m for _, _, m in link.pop_due(1.51)] == [msg]
    assert link.passthrough(2.01, 2.1)
    # direct_*: counted in and out; a stamp never before the last due of its direction
    assert link.direct_to_host(1.502, 2) == 1.505
    assert link.direct_to_host(2.0) == 2.0
    assert (link.counters.to_host_in, link.counters.to_host_out) == (4, 4)
    assert link.direct_to_device(0.7) == 0.7
    assert (link.counters.to_device_in, link.counters.to_device_out) == (1, 1)


# ------------------------------------------------------------------ LockstepBus.send_owned
def _fields(m: can.Message) -> tuple:
    return (m.timestamp, m.arbitration_id, m.is_extended_id, m.is_remote_frame,
            m.is_error_frame, m.channel, m.dlc, bytes(m.data), type(m.data), m.is_fd, m.is_rx,
            m.bitrate_switch, m.error_state_indicator)


def _msgs() -> list[can.Message]:
    return [can.Message(timestamp=0.25 * i, arbitration_id=0x100 + i, data=bytes([i] * i),
                        is_extended_id=bool(i % 2), is_error_frame=i == 3) for i in range(5)]


@pytest.mark.parametrize("preserve", [True, False])
def test_send_owned_delivers_what_send_delivers(preserve: bool) -> None:
    ch_a, ch_b = f"owned-a-{next(_n)}", f"owned-b-{next(_n)}"
    with LockstepBus(channel=ch_a, preserve_timestamps=preserve) as tx_a, \
            LockstepBus(channel=ch_a) as rx_a, \
            LockstepBus(channel=ch_b, preserve_timestamps=preserve) as tx_b, \
            LockstepBus(channel=ch_b) as rx_b:
        sent = _msgs()
        tx_a.send_owned(sent)
        for m in _msgs():
            tx_b.send(m)
        got_a = [rx_a.recv(timeout=0) for _ in sent]
        got_b = [rx_b.recv(timeout=0) for _ in sent]
        assert rx_a.recv(timeout=0) is None and tx_a.recv(timeout=0) is None
        for a, b in zip(got_a, got_b, strict=True):
            assert a is not None and b is not None
            fa, fb = _fields(a), _fields(b)
            assert fa[1:] == (*fb[1:5], ch_a, *fb[6:])  # the channel names differ
            if preserve:
                assert fa[0] == fb[0]
        assert all(a is m for a, m in zip(got_a, sent, strict=True))  # handed over, no copy


def test_send_owned_copies_for_a_sniffer_and_refuses_a_closed_bus() -> None:
    ch = f"owned-sniff-{next(_n)}"
    with LockstepBus(channel=ch, preserve_timestamps=True) as tx, \
            LockstepBus(channel=ch) as rx, LockstepBus(channel=ch) as sniffer:
        sent = _msgs()
        tx.send_owned(sent)
        a = [rx.recv(timeout=0) for _ in sent]
        b = [sniffer.recv(timeout=0) for _ in sent]
        assert [_fields(m) for m in a if m] == [_fields(m) for m in b if m]
        assert len(a) == 5 and not any(m is s for m, s in zip(a, sent, strict=True))
        a[2].data[0] = 0x7F  # type: ignore[union-attr]
        assert bytes(b[2].data) == bytes(sent[2].data) == b"\x02\x02"  # type: ignore[union-attr]
    with pytest.raises(can.CanOperationError):
        tx.send_owned(_msgs())


# ------------------------------------------------------------------ sensors
SENSORS = [p.name for p in list_profiles() if p.kind == "sensor"]


def _check_frame_values(prof: SensorProfile, data: st.DataObject) -> None:
    noise = {s.name: data.draw(st.sampled_from([0.0, 0.2, 3.0])) for s in prof.signals}
    fast = SensorEmulator(prof, "x", noise_std=noise, seed=9, stream=2)
    general = SensorEmulator(prof, "x", noise_std=noise, seed=9, stream=2)
    flags = sorted(set().union(*(s.flags.values() for s in prof.signals)))
    for k in range(5):
        values = [data.draw(st.one_of(st.floats(-1e5, 1e5), st.just(math.nan)))
                  for _ in fast.signal_names]
        names = data.draw(st.lists(st.sampled_from(flags), max_size=3)) if flags else []
        status = 0
        for name in names:
            status |= fast.flag_mask(name)
        t = (k + 1) * fast.period_s
        a = fast.frame_values(values, t, status)
        b = general.frame(dict(zip(fast.signal_names, values, strict=True)), t, flags=names,
                          spikes={"no-such-signal": 1.0})  # the general path, no change
        assert (bytes(a.data), a.arbitration_id, a.is_extended_id, a.timestamp) == (
            bytes(b.data), b.arbitration_id, b.is_extended_id, b.timestamp)
        assert (fast.counter, fast.next_due_s, fast.frames) == (
            general.counter, general.next_due_s, general.frames)


@pytest.mark.parametrize("name", SENSORS)
@settings(max_examples=15)
@given(data=st.data())
def test_frame_values_equals_the_general_path(name: str, data: st.DataObject) -> None:
    _check_frame_values(load_sensor_profile(name), data)


@pytest.fixture(scope="module")
def scaled_status_profile(tmp_path_factory: pytest.TempPathFactory) -> SensorProfile:
    """interaction_torque with a status of scale 2 and a 16-bit counter (not the bundled
    identity scaling: frame_values' general code path)."""
    bundled = load_sensor_profile("interaction_torque").path
    assert bundled is not None
    src = Path(bundled).read_text()
    text = re.sub(r'(name = "status"(?:.|\n)*?scale = )1\.0', r"\g<1>2.0", src, count=1)
    text = re.sub(r'(name = "counter"(?:.|\n)*?bits = )8', r"\g<1>16", text, count=1)
    text = text.replace("dlc = 4", "dlc = 5")
    assert text != src
    path = tmp_path_factory.mktemp("profiles") / "scaled_status.toml"
    path.write_text(text)
    prof = load_sensor_profile(path)
    assert prof.status_signal is not None and prof.counter_signal is not None
    assert prof.signal(prof.status_signal).scale == 2.0
    assert prof.signal(prof.counter_signal).bits == 16
    return prof


@settings(max_examples=15)
@given(data=st.data())
def test_frame_values_with_a_scaled_status(scaled_status_profile: SensorProfile,
                                           data: st.DataObject) -> None:
    _check_frame_values(scaled_status_profile, data)


# ------------------------------------------------------------------ walker, plant, firmware
@settings(max_examples=30)
@given(phase=st.floats(-50.0, 50.0), amp=st.floats(0.5, 1.4), w=st.floats(0.0, 1.0),
       rate=st.floats(2.0, 9.0), q=st.floats(-0.5, 2.0), v=st.floats(-8.0, 8.0),
       ff=st.floats(-30.0, 30.0))
def test_walker_kinematics_is_the_series_table(phase: float, amp: float, w: float,
                                               rate: float, q: float, v: float,
                                               ff: float) -> None:
    walker = Walker(WalkerParams())
    s, p = walker.state, walker.params
    s.phase_rad, s.amplitude_rad, s.walk_scale = phase, amp, w
    walker.last_phase_rate = rate
    hip, knee, y, dy = walker.kinematics()
    hy, hdy, hddy, ky, kdy, kddy = _eval_both(phase)
    r = rate if w > 0.0 else 0.0
    hs = w * p.hip_scale
    assert hip == (hs * hy + (1.0 - w) * p.stand_hip_rad, hs * hdy * r, hs * hddy * r * r)
    assert knee == (w * (p.knee_offset_rad + amp * ky) + (1.0 - w) * p.stand_knee_rad,
                    w * amp * kdy * r, w * amp * kddy * r * r)
    assert (y, dy) == (ky, kdy)
    assert walker.muscle_torque(q, v, ff, knee) == walker.muscle_torque(q, v, ff)
    assert walker.foot_truth() == dataclasses.astuple(walker.foot_contact())
    other = Walker(WalkerParams())
    for name in ("phase_rad", "amplitude_rad", "walk_scale"):
        setattr(other.state, name, getattr(s, name))
    other.last_phase_rate = rate
    walker.advance(1e-3, 1.0, 2.5, walker.kinematics())
    other.advance(1e-3, 1.0, 2.5)
    assert dataclasses.asdict(walker.state) == dataclasses.asdict(other.state)


@settings(max_examples=30)
@given(q=st.lists(st.floats(-0.5, 2.4), min_size=3, max_size=3),
       v=st.lists(st.floats(-10.0, 10.0), min_size=3, max_size=3),
       hip=st.one_of(st.none(), st.tuples(st.floats(-0.5, 0.5), st.floats(-3, 3),
                                          st.floats(-30, 30))),
       tau_m=st.floats(-80, 80), tau_a=st.floats(-20, 20))
def test_plant_step_reads_and_leaves_its_state(q: list[float], v: list[float],
                                               hip: tuple[float, float, float] | None,
                                               tau_m: float, tau_a: float) -> None:
    """The step starts from ``state`` as a caller left it and leaves ``last_q``/``last_v``
    equal to it; it returns the cuff torque of the state it started from (the formula of
    the module docstring, written out here)."""
    a, _ = _plants()
    a.state.q[:] = q
    a.state.v[:] = v
    p = a.params
    want = p.cuff_stiffness_nm_rad * (q[2] - q[1]) + p.cuff_damping_nms_rad * (v[2] - v[1])
    assert a.interaction_torque() == want
    assert a.step(1e-3, hip=hip, tau_muscle_nm=tau_m, tau_actuator_nm=tau_a) == want
    assert a.state.q.tolist() == list(a.last_q)
    assert a.state.v.tolist() == list(a.last_v)
    assert a.interaction_torque(a.last_q, a.last_v) == a.interaction_torque()


_PLANTS: list[LegPlant] = []


def _plants() -> tuple[LegPlant, LegPlant]:
    if not _PLANTS:
        _PLANTS.extend([LegPlant(), LegPlant()])
    return _PLANTS[0], _PLANTS[1]


ACTUATORS = [p.name for p in list_profiles() if p.kind == "actuator"]


@pytest.mark.parametrize("name", ACTUATORS)
@settings(max_examples=10)
@given(frames=st.lists(st.one_of(st.binary(min_size=8, max_size=8),
                                 st.sampled_from(list(codec.SPECIAL_PAYLOADS.values())),
                                 st.binary(max_size=7)), min_size=1, max_size=6),
       p=st.floats(-3, 3), v=st.floats(-20, 20))
def test_reply_to_is_on_frame(name: str, frames: list[bytes], p: float, v: float) -> None:
    prof = load_actuator_profile(name)
    a, b = ActuatorEmulator(prof), ActuatorEmulator(prof)
    cid = codec.command_id(prof)
    for i, data in enumerate(frames):
        for emu in (a, b):
            emu.set_kinematics(p, v)
            emu.output_torque(1e-3)
        msg = can.Message(arbitration_id=cid, data=data, is_extended_id=prof.command_extended)
        ra = a.reply_to(msg, 1e-3 * i)
        rb = b.on_frame(msg, 1e-3 * i)
        assert [(m.arbitration_id, bytes(m.data), m.timestamp) for m in rb] == (
            [] if ra is None else [(ra.arbitration_id, bytes(ra.data), ra.timestamp)])
        assert dataclasses.asdict(a.counters) == dataclasses.asdict(b.counters)
        assert (a.p_des, a.v_des, a.kp, a.kd, a.t_ff, a.motor_mode, a.tau_nm) == (
            b.p_des, b.v_des, b.kp, b.kd, b.t_ff, b.motor_mode, b.tau_nm)
