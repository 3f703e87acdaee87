"""The in-process ``sim_lockstep`` transport (:class:`sim_bench.transports.LockstepBus`):
python-can ``virtual`` semantics without the per-frame deep copy, proven frame for frame
against ``virtual`` on seeded bench runs; and the fault-free sensor path of the emulator."""

from __future__ import annotations

import hashlib
import itertools
import threading
from collections.abc import Iterator

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.hw import list_profiles, load_sensor_profile
from sim_bench import load_scenario
from sim_bench.orchestrate import run_bench
from sim_bench.sensors import SensorEmulator
from sim_bench.transports import (
    INTERFACES,
    LOCKSTEP_INTERFACE,
    LockstepBus,
    TransportError,
    open_bench_bus,
)

_n = itertools.count()


@pytest.fixture
def lchannel(request: pytest.FixtureRequest) -> str:
    return f"lockstep-test-{next(_n)}-{request.node.name}"


@pytest.fixture
def trio(lchannel: str) -> Iterator[tuple[LockstepBus, LockstepBus, LockstepBus]]:
    buses = (LockstepBus(channel=lchannel), LockstepBus(channel=lchannel),
             LockstepBus(channel=lchannel, preserve_timestamps=True))
    yield buses
    for b in buses:
        b.shutdown()


def _frame(i: int) -> can.Message:
    return can.Message(arbitration_id=0x100 + i, data=bytes([i, 2, 3]), is_extended_id=False,
                       timestamp=1.5 + i)


def test_is_a_python_can_bus_with_its_own_interface_name() -> None:
    assert issubclass(LockstepBus, can.BusABC)
    assert LOCKSTEP_INTERFACE == "sim_lockstep" and LOCKSTEP_INTERFACE in INTERFACES
    bus = open_bench_bus(LOCKSTEP_INTERFACE, "lockstep-open")
    try:
        assert isinstance(bus, LockstepBus) and bus.preserve_timestamps
    finally:
        bus.shutdown()


def test_every_other_bus_gets_every_frame_in_order_not_the_sender(
        trio: tuple[LockstepBus, LockstepBus, LockstepBus]) -> None:
    a, b, c = trio
    for i in range(5):
        a.send(_frame(i))
    c.send(_frame(9))
    assert a.recv(timeout=0).arbitration_id == 0x109  # type: ignore[union-attr]
    assert a.recv(timeout=0) is None  # its own five frames were not echoed
    got_b = [b.recv(timeout=0) for _ in range(6)]
    assert [m.arbitration_id for m in got_b if m] == [0x100, 0x101, 0x102, 0x103, 0x104, 0x109]
    got_c = [c.recv(timeout=0) for _ in range(5)]
    assert [m.arbitration_id for m in got_c if m] == [0x100 + i for i in range(5)]
    assert b.recv(timeout=0) is None and c.recv(timeout=0) is None
    m = got_b[0]
    assert m is not None and m.is_rx and m.channel == a.channel_id
    assert bytes(m.data) == bytes([0, 2, 3]) and m.dlc == 3 and not m.is_extended_id
    # timestamps: the sender's when the SENDER preserves them (as virtual), else the wall clock
    assert got_c[0] is not None and got_c[0].timestamp != 1.5
    assert got_b[5] is not None and got_b[5].timestamp == 1.5 + 9


def test_receivers_get_independent_copies(
        trio: tuple[LockstepBus, LockstepBus, LockstepBus]) -> None:
    a, b, c = trio
    msg = _frame(1)
    a.send(msg)
    msg.data[0] = 0xEE  # the sender changes its message afterwards
    mb, mc = b.recv(timeout=0), c.recv(timeout=0)
    assert mb is not None and mc is not None and mb is not mc and mb is not msg
    assert bytes(mb.data) == bytes(mc.data) == bytes([1, 2, 3])
    mb.data[1] = 0x55
    assert bytes(mc.data) == bytes([1, 2, 3])


@pytest.mark.parametrize("kind", ["virtual", "lockstep"])
def test_own_messages_and_filters_as_virtual(lchannel: str, kind: str) -> None:
    def bus(**kw: object) -> can.BusABC:
        if kind == "lockstep":
            return LockstepBus(channel=lchannel, **kw)
        return can.Bus(interface="virtual", channel=lchannel, **kw)

    a = bus(receive_own_messages=True)
    b = bus(can_filters=[{"can_id": 0x101, "can_mask": 0x7FF}])
    try:
        for i in (0, 1, 0, 1):
            a.send(_frame(i))
        own = a.recv(timeout=0)
        assert own is not None and own.arbitration_id == 0x100 and not own.is_rx
        # python-can's software filter: recv(timeout=0) reads one frame per call, and a
        # filtered one ends the call with None (VirtualBus does exactly this)
        got = [b.recv(timeout=0) for _ in range(5)]
        assert [m.arbitration_id if m else None for m in got] == [None, 0x101, None, 0x101,
                                                                   None]
    finally:
        a.shutdown()
        b.shutdown()


def test_blocking_recv_and_shutdown(lchannel: str) -> None:
    a = LockstepBus(channel=lchannel)
    b = LockstepBus(channel=lchannel)
    try:
        # a blocking receive wakes up when another thread sends
        t = threading.Thread(target=lambda: a.send(_frame(1)))
        t.start()
        got = b.recv(timeout=10.0)
        t.join()
        assert got is not None and got.arbitration_id == 0x101
    finally:
        a.shutdown()
        b.shutdown()
    with pytest.raises(can.CanOperationError):
        a.send(_frame(0))
    with pytest.raises(TransportError):
        LockstepBus(channel=lchannel, rx_queue_size=10)


def _sniffed_run(name: str, duration_s: float, bus: str) -> tuple[list[tuple], str, dict]:
    sc = load_scenario(name).with_changes(duration_s=duration_s)
    ch = f"lockstep-equiv-{bus}-{name}-{next(_n)}"
    sniffer = (LockstepBus(channel=ch, preserve_timestamps=True) if bus == "lockstep"
               else can.Bus(interface="virtual", channel=ch, preserve_timestamps=True))
    try:
        run = run_bench(sc, channel=ch, twin=False, bus=bus)
        frames = []
        while (m := sniffer.recv(timeout=0)) is not None:
            # the bench stamps simulated time; the controller's frames carry the wall clock
            ts = m.timestamp if m.timestamp < 1e6 else None
            frames.append((m.arbitration_id, m.is_extended_id, m.is_error_frame, m.dlc,
                           bytes(m.data), ts))
    finally:
        sniffer.shutdown()
    h = hashlib.sha256()
    for k in sorted(run.arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(run.arrays[k]).tobytes())
    return frames, h.hexdigest(), run.summary


@pytest.mark.slow
@pytest.mark.parametrize("name", ["nominal", "frame-loss-10", "error-frames", "wrong-dlc"])
def test_lockstep_delivers_exactly_the_frames_virtual_delivers(name: str) -> None:
    fv, av, sv = _sniffed_run(name, 1.5, "virtual")
    fl, al, sl = _sniffed_run(name, 1.5, "lockstep")
    assert len(fv) > 4000  # 1 command + 3 device frames per ms (fewer under faults)
    assert fl == fv  # byte-identical sequence, bench timestamps included
    assert al == av  # the controller recorded the same session
    assert sv["bus"] == "virtual" and sl["bus"] == "lockstep"
    for key in ("tracking_rmse_deg", "frames_sent", "frames_received", "frames_lost",
                "faults_detected", "final_state", "max_abs_torque_nm"):
        assert sl[key] == sv[key], key


SENSORS = [p.name for p in list_profiles() if p.kind == "sensor"]


@pytest.mark.parametrize("name", SENSORS)
@settings(max_examples=30)
@given(data=st.data())
def test_fault_free_sensor_path_equals_the_general_path(name: str,
                                                        data: st.DataObject) -> None:
    prof = load_sensor_profile(name)
    noise = {s.name: 0.3 for s in prof.signals}
    fast = SensorEmulator(prof, "x", noise_std=noise, seed=3, stream=7)
    general = SensorEmulator(prof, "x", noise_std=noise, seed=3, stream=7)
    flags = sorted(set().union(*(s.flags.values() for s in prof.signals)))
    for k in range(6):
        values = {n: data.draw(st.floats(-1e4, 1e4)) for n in fast.signal_names}
        fl = data.draw(st.lists(st.sampled_from(flags), max_size=3)) if flags else []
        t = (k + 1) * fast.period_s
        a = fast.frame(values, t, flags=fl)
        # a spike on no signal takes the general path and changes nothing
        b = general.frame(values, t, flags=fl, spikes={"no-such-signal": 1.0})
        assert bytes(a.data) == bytes(b.data) and a.timestamp == b.timestamp
        assert (fast.counter, fast.next_due_s, fast.frames) == (
            general.counter, general.next_due_s, general.frames)


_SLOTS = [s for s in can.Message.__slots__ if s != "__weakref__"]


def _fields(msg: can.Message) -> list[tuple[str, object, type]]:
    return [(s, getattr(msg, s), type(getattr(msg, s))) for s in _SLOTS]


@given(ts=st.floats(allow_nan=False, allow_infinity=False), aid=st.integers(0, 0x1FFFFFFF),
       ext=st.booleans(), remote=st.booleans(), err=st.booleans(),
       channel=st.sampled_from([None, "ch", 3]), data=st.binary(max_size=8),
       as_bytearray=st.booleans(), dlc_none=st.booleans())
@settings(max_examples=200)
def test_message_builder_sets_every_slot_as_the_constructor(
        ts: float, aid: int, ext: bool, remote: bool, err: bool, channel: object, data: bytes,
        as_bytearray: bool, dlc_none: bool) -> None:
    """``transports.message`` (slot by slot where python-can's slots are known) gives the
    object ``can.Message(...)`` gives: every slot equal and of the same type, ``data`` kept
    when it is a bytearray, copied otherwise."""
    from sim_bench import transports

    payload: bytes | bytearray = bytearray(data) if as_bytearray else data
    dlc = None if dlc_none else len(data)
    args = (ts, aid, ext, remote, err, channel, dlc, payload)
    want = can.Message(*args)  # type: ignore[arg-type]
    got = transports.message(*args)  # type: ignore[arg-type]
    assert type(got) is can.Message and _fields(got) == _fields(want)
    assert (got.data is payload) == (want.data is payload)
    assert transports._DIRECT  # python-can 4.x here: the direct builder is the one in use


@pytest.mark.parametrize("remote", [False, True])
def test_lockstep_copy_equals_the_constructor_copy(lchannel: str, remote: bool) -> None:
    """What :meth:`LockstepBus.send` delivers equals the positional ``can.Message`` copy it
    replaced (every slot, fresh ``data``), for data, remote, FD and error-state fields."""
    a, b = LockstepBus(channel=lchannel, preserve_timestamps=True), LockstepBus(channel=lchannel)
    try:
        msg = can.Message(timestamp=2.5, arbitration_id=0x123, is_extended_id=True,
                          is_remote_frame=remote, dlc=3, data=b"" if remote else b"\x01\x02\x03",
                          is_fd=not remote, bitrate_switch=not remote,
                          error_state_indicator=not remote)
        a.send(msg)
        got = b.recv(timeout=0)
        assert got is not None
        want = can.Message(2.5, msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame,
                           msg.is_error_frame, a.channel_id, msg.dlc, bytearray(msg.data),
                           msg.is_fd, True, msg.bitrate_switch, msg.error_state_indicator)
        assert _fields(got) == _fields(want) and got.data is not msg.data
    finally:
        a.shutdown()
        b.shutdown()


def test_truth_log_columns_and_capacity() -> None:
    """The bench run's truth log: float64 columns of the named BenchTruth fields in ``names``
    order, the capacity kept."""
    from sim_bench.bench import BenchTruth
    from sim_bench.orchestrate import TruthLog

    class _Fake:
        k = 0

        def truth(self) -> BenchTruth:
            self.k += 1
            k = self.k
            return BenchTruth(
                t_s=k * 1e-3, hip_rad=9.0, knee_human_rad=-0.2, knee_exo_rad=0.1 * k,
                knee_human_rad_s=9.0, knee_exo_rad_s=9.0, interaction_nm=1.0 / 3.0,
                actuator_torque_nm=-5.5, muscle_torque_nm=9.0, walker_knee_ref_rad=7.0,
                walker_phase_rad=9.0, walker_cadence_hz=9.0, walker_amplitude_rad=9.0,
                gait_cycles=k // 2, stance=True, motor_mode=True, actuator_temperature_c=9.0,
                hip_rate_rad_s=9.0, heel_force_n=9.0, toe_force_n=9.0, heel_contact=True,
                toe_contact=False)

    log = TruthLog(3)
    assert all(v.shape == (0,) and v.dtype == np.float64 for v in log.arrays().values())
    fake = _Fake()
    for _ in range(5):
        log.sample(fake)
    arr = log.arrays()
    assert log.n == 3 and list(arr) == list(TruthLog.names)
    assert arr["t_s"].tolist() == [1e-3, 2e-3, 3e-3]
    assert arr["knee_exo_rad"].tolist() == [0.1, 0.2, 0.1 * 3]
    assert arr["gait_cycles"].dtype == np.float64 and arr["gait_cycles"].tolist() == [0, 1, 1]
    assert arr["interaction_nm"].tolist() == [1.0 / 3.0] * 3
    assert arr["walker_knee_ref_rad"].tolist() == [7.0] * 3
