"""Every fault is observable ON THE BUS, from a second bus on the same channel."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import can
import pytest
from bench_helpers import drain, replies, send

from exo_codmp.errors import InputError
from exo_codmp.hw import CanNode, codec, load_sensor_profile
from exo_codmp.hw.codec import FrameError
from sim_bench.bench import Bench
from sim_bench.faults import CAN_ERR_BUSOFF, CAN_ERR_RESTARTED, FaultLink, FaultSpec
from sim_bench.scenario import load_scenario

INTERACTION = load_sensor_profile("interaction_torque")


@dataclass
class Run:
    bench: Bench
    frames: list[can.Message]          # what the monitor saw (host commands included)
    commands: list[float]              # times the host sent a command

    def from_bench(self) -> list[can.Message]:
        prof = self.bench.actuator_profile
        cid = codec.command_id(prof)
        return [m for m in self.frames if m.is_error_frame or m.arbitration_id != cid]

    def replies(self) -> list[can.Message]:
        return replies(self.frames, self.bench.actuator_profile)

    def sensor(self, arbitration_id: int) -> list[can.Message]:
        return [m for m in self.frames
                if not m.is_error_frame and m.arbitration_id == arbitration_id]


def _run(channel: str, host_bus: can.BusABC, monitor: can.BusABC, faults: list[FaultSpec],
         duration_s: float = 0.6, tau_ff_nm: float = 1.0, seed: int = 11) -> Run:
    sc = load_scenario("nominal").with_changes(duration_s=duration_s, faults=tuple(faults),
                                               seed=seed)
    bench = Bench(sc, channel=channel)
    prof = bench.actuator_profile
    send(host_bus, codec.make_enter_motor_mode(prof), 0.0)
    bench.step()
    cmds = []
    cmd = codec.make_command(prof, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0, tau_ff_nm=tau_ff_nm)
    frames: list[can.Message] = []
    while bench.t_s < duration_s - 1e-9:
        cmds.append(bench.t_s)
        send(host_bus, cmd, bench.t_s)
        bench.step()
        frames.extend(drain(monitor))
        drain(host_bus)
    bench.close()
    return Run(bench, frames, cmds)


def _in(msgs: list[can.Message], t0: float, t1: float) -> list[can.Message]:
    return [m for m in msgs if t0 - 1e-9 <= m.timestamp < t1 - 1e-9]


def test_baseline_every_command_is_answered(channel: str, host_bus: can.BusABC,
                                            monitor: can.BusABC) -> None:
    run = _run(channel, host_bus, monitor, [])
    assert len(run.replies()) == len(run.commands) + 1
    assert len(run.sensor(INTERACTION.arbitration_id)) == pytest.approx(600, abs=2)


def test_frame_loss_is_seeded_and_near_its_percentage(channel: str, host_bus: can.BusABC,
                                                      monitor: can.BusABC) -> None:
    f = FaultSpec("frame_loss", 0.1, 0.6, {"percent": 20.0})
    run = _run(channel, host_bus, monitor, [f])
    n_cmd = len([t for t in run.commands if 0.1 <= t < 0.6])
    n_rep = len(_in(run.replies(), 0.1, 0.6))
    # both directions lose 20 %: about 64 % of the commands get a reply back
    assert 0.52 < n_rep / n_cmd < 0.76
    n_sens = len(_in(run.sensor(INTERACTION.arbitration_id), 0.1, 0.6))
    assert 0.7 < n_sens / 500 < 0.9
    assert len(_in(run.replies(), 0.0, 0.1)) >= 99  # outside the window: nothing lost
    assert run.bench.link.counters.dropped_loss > 0


def test_latency_and_jitter_delay_the_replies(channel: str, host_bus: can.BusABC,
                                              monitor: can.BusABC) -> None:
    f = FaultSpec("latency", 0.2, 0.6, {"latency_ms": 3.0, "jitter_ms": 2.0,
                                       "direction": "to_host"})
    run = _run(channel, host_bus, monitor, [f])
    reps = run.replies()
    early = _in(reps, 0.0, 0.2)
    assert early and all(abs(m.timestamp - round(m.timestamp, 3)) < 1e-9 for m in early)
    late = _in(reps, 0.25, 0.55)
    # a reply to the command sent at tick t arrives at t + 3 ms + [0, 2) ms, order kept
    delays = [m.timestamp - max(t for t in run.commands if t <= m.timestamp - 0.003 + 1e-9)
              for m in late]
    assert min(delays) >= 0.003 - 1e-9 and max(delays) < 0.005 + 1e-3
    stamps = [m.timestamp for m in late]
    assert stamps == sorted(stamps)
    assert len({round(d, 6) for d in delays}) > 5  # jitter: not a constant delay


def test_bus_silence_nothing_in_either_direction(channel: str, host_bus: can.BusABC,
                                                 monitor: can.BusABC) -> None:
    f = FaultSpec("bus_silence", 0.2, 0.3)
    run = _run(channel, host_bus, monitor, [f])
    assert _in(run.from_bench(), 0.2, 0.3) == []
    assert len(_in(run.replies(), 0.3, 0.4)) >= 99  # back afterwards
    assert run.bench.actuator.counters.commands < len(run.commands) - 90  # none got through


def test_bus_off_error_frames_and_silence_seen_by_the_host_node(
        channel: str, host_bus: can.BusABC, monitor: can.BusABC) -> None:
    f = FaultSpec("bus_off", 0.2, 0.3)
    run = _run(channel, host_bus, monitor, [f])
    errs = [m for m in run.frames if m.is_error_frame]
    assert [m.arbitration_id for m in errs] == [CAN_ERR_BUSOFF, CAN_ERR_RESTARTED]
    assert errs[0].timestamp == pytest.approx(0.2) and errs[1].timestamp == pytest.approx(0.3)
    normal = [m for m in run.from_bench() if not m.is_error_frame]
    assert _in(normal, 0.2, 0.3) == []
    # the host's node (exo_codmp.hw) reports bus-off from those frames
    node = CanNode(can.Bus(interface="virtual", channel="unused-" + channel), owns_bus=True)
    try:
        node.dispatch(errs[0], 0.2)
        assert node.bus_off
        node.dispatch(errs[1], 0.3)
        assert not node.bus_off
    finally:
        node.close()


def test_bench_bus_state_during_bus_off(channel: str) -> None:
    sc = load_scenario("nominal").with_changes(
        duration_s=1.0, faults=(FaultSpec("bus_off", 0.05, 0.1),))
    with Bench(sc, channel=channel) as bench:
        states = []
        for _ in range(150):
            bench.step()
            states.append(bench.bus_state)
        assert can.BusState.ERROR in states and states[-1] == can.BusState.ACTIVE


def test_error_frames_at_their_rate(channel: str, host_bus: can.BusABC,
                                    monitor: can.BusABC) -> None:
    f = FaultSpec("error_frames", 0.1, 0.3, {"rate_hz": 100.0})
    run = _run(channel, host_bus, monitor, [f])
    errs = [m for m in run.frames if m.is_error_frame]
    assert len(errs) == 20
    assert all(0.1 - 1e-9 <= m.timestamp < 0.3 for m in errs)
    assert len(_in(run.replies(), 0.1, 0.3)) == 200  # traffic still flows


def test_actuator_reboot_silent_then_fresh_firmware(channel: str, host_bus: can.BusABC,
                                                    monitor: can.BusABC) -> None:
    f = FaultSpec("actuator_reboot", 0.2, 0.3)
    run = _run(channel, host_bus, monitor, [f], tau_ff_nm=3.0)
    prof = run.bench.actuator_profile
    assert _in(run.replies(), 0.2, 0.3) == []
    before = [codec.parse_reply(prof, bytes(m.data), 0).tau_nm for m in _in(run.replies(),
                                                                            0.15, 0.2)]
    after = [codec.parse_reply(prof, bytes(m.data), 0).tau_nm for m in _in(run.replies(),
                                                                           0.3, 0.6)]
    assert min(before) > 2.9
    assert len(after) == 300  # it answers again ...
    assert max(abs(x) for x in after) < 0.01  # ... but motor mode is off: commands not applied
    assert not run.bench.actuator.motor_mode


def test_actuator_error_code_in_the_replies(channel: str, host_bus: can.BusABC,
                                            monitor: can.BusABC) -> None:
    f = FaultSpec("actuator_error", 0.2, 0.3, {"code": 2})
    run = _run(channel, host_bus, monitor, [f], tau_ff_nm=3.0)
    prof = run.bench.actuator_profile
    codes = {codec.parse_reply(prof, bytes(m.data), 0).error_code
             for m in _in(run.replies(), 0.2, 0.3)}
    assert codes == {2}
    assert {codec.parse_reply(prof, bytes(m.data), 0).error_code
            for m in _in(run.replies(), 0.31, 0.6)} == {0}


def _torques(msgs: list[can.Message]) -> list[float]:
    return [codec.parse_sensor_frame(INTERACTION, m.arbitration_id, bytes(m.data))
            .values["torque_nm"] for m in msgs]


def test_sensor_stuck_repeats_the_same_frame(channel: str, host_bus: can.BusABC,
                                             monitor: can.BusABC) -> None:
    f = FaultSpec("sensor_stuck", 0.2, 0.3, {"sensor": "interaction"})
    run = _run(channel, host_bus, monitor, [f])
    stuck = _in(run.sensor(INTERACTION.arbitration_id), 0.2, 0.3)
    assert len(stuck) == 100 and len({bytes(m.data) for m in stuck}) == 1
    live = _in(run.sensor(INTERACTION.arbitration_id), 0.3, 0.4)
    assert len({bytes(m.data) for m in live}) > 50


def test_sensor_stuck_with_a_running_counter(channel: str, host_bus: can.BusABC,
                                             monitor: can.BusABC) -> None:
    """``counter = "running"``: the value is frozen, the frame counter still advances (a
    live firmware with a frozen ADC), so the frames differ only in their counter byte."""
    f = FaultSpec("sensor_stuck", 0.2, 0.3, {"sensor": "interaction", "counter": "running"})
    run = _run(channel, host_bus, monitor, [f])
    stuck = _in(run.sensor(INTERACTION.arbitration_id), 0.2, 0.3)
    assert len(stuck) == 100 and len(set(_torques(stuck))) == 1
    counters = [codec.parse_sensor_frame(INTERACTION, m.arbitration_id, bytes(m.data)).counter
                for m in stuck]
    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(counters))
    with pytest.raises(InputError):
        FaultSpec("sensor_stuck", 0.2, 0.3, {"sensor": "interaction", "counter": "slow"})


def test_sensor_nan_sends_the_not_available_code(channel: str, host_bus: can.BusABC,
                                                 monitor: can.BusABC) -> None:
    f = FaultSpec("sensor_nan", 0.2, 0.3, {"sensor": "interaction", "signal": "torque_nm"})
    run = _run(channel, host_bus, monitor, [f])
    bad = _in(run.sensor(INTERACTION.arbitration_id), 0.2, 0.3)
    assert len(bad) == 100
    for m in bad:
        assert bytes(m.data[0:2]) == b"\x00\x80"  # int16 -32768, little-endian
        with pytest.raises(FrameError) as err:
            codec.parse_sensor_frame(INTERACTION, m.arbitration_id, bytes(m.data))
        assert err.value.reason == "range"
        assert m.data[2] & 0b10  # amplifier_fault flag
    assert _torques(_in(run.sensor(INTERACTION.arbitration_id), 0.3, 0.35))  # valid again


def test_sensor_spike_adds_its_magnitude(channel: str, host_bus: can.BusABC,
                                         monitor: can.BusABC) -> None:
    f = FaultSpec("sensor_spike", 0.2, 0.205, {"sensor": "interaction", "signal": "torque_nm",
                                              "magnitude": 40.0})
    run = _run(channel, host_bus, monitor, [f])
    msgs = run.sensor(INTERACTION.arbitration_id)
    spike = _torques(_in(msgs, 0.2, 0.205))
    around = _torques(_in(msgs, 0.19, 0.2)) + _torques(_in(msgs, 0.205, 0.215))
    assert len(spike) == 5
    assert min(spike) > max(around) + 30.0


def test_wrong_dlc_on_the_replies(channel: str, host_bus: can.BusABC,
                                  monitor: can.BusABC) -> None:
    f = FaultSpec("wrong_dlc", 0.2, 0.3, {"target": "actuator", "dlc": 5})
    run = _run(channel, host_bus, monitor, [f])
    prof = run.bench.actuator_profile
    short = _in(run.replies(), 0.2, 0.3)
    assert len(short) == 100 and {m.dlc for m in short} == {5}
    with pytest.raises(FrameError) as err:
        codec.parse_reply(prof, bytes(short[0].data), short[0].arbitration_id)
    assert err.value.reason == "dlc"
    assert {m.dlc for m in _in(run.replies(), 0.3, 0.6)} == {prof.reply_dlc}


def test_unknown_id_frames_injected(channel: str, host_bus: can.BusABC,
                                    monitor: can.BusABC) -> None:
    f = FaultSpec("unknown_id", 0.1, 0.3, {"arbitration_id": 0x555, "rate_hz": 50.0})
    run = _run(channel, host_bus, monitor, [f])
    odd = run.sensor(0x555)
    assert len(odd) == 10 and all(0.1 - 1e-9 <= m.timestamp < 0.3 for m in odd)


def test_fault_specs_are_validated() -> None:
    with pytest.raises(InputError, match=r"params\.percent"):
        FaultSpec("frame_loss", 0.0, 1.0, {"percent": 150.0})
    with pytest.raises(InputError, match="unknown fault kind"):
        FaultSpec("gremlins", 0.0, 1.0)
    with pytest.raises(InputError, match="end_s"):
        FaultSpec("bus_silence", 1.0, 1.0)
    with pytest.raises(InputError, match=r"params\.sensor"):
        FaultSpec("sensor_nan", 0.0, 1.0)
    with pytest.raises(InputError, match=r"params\.colour"):
        FaultSpec("bus_off", 0.0, 1.0, {"colour": "red"})


def test_a_fault_naming_an_unknown_sensor_is_rejected(channel: str) -> None:
    sc = load_scenario("nominal").with_changes(
        faults=(FaultSpec("sensor_stuck", 0.0, 1.0, {"sensor": "knee_goniometer"}),))
    with pytest.raises(InputError, match="knee_goniometer"):
        Bench(sc, channel=channel)


def test_adding_a_fault_does_not_change_another_faults_draws() -> None:
    loss = FaultSpec("frame_loss", 0.0, 10.0, {"percent": 50.0})
    other = FaultSpec("latency", 0.0, 10.0, {"latency_ms": 0.0, "jitter_ms": 1.0})
    msg = can.Message(arbitration_id=1, data=bytes(8))

    def kept(link: FaultLink) -> list[int]:
        out = []
        for i in range(200):
            before = link.counters.dropped_loss
            link.to_host(msg, i * 1e-3, "actuator")
            out.append(link.counters.dropped_loss - before)
        return out

    assert kept(FaultLink([loss], 3)) == kept(FaultLink([loss, other], 3))
    assert kept(FaultLink([loss], 3)) != kept(FaultLink([loss], 4))
