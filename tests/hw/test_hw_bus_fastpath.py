"""``CanNode.poll``'s fast path (a data frame on an id with one handler, no listener) does
what ``dispatch`` does: the same counters, driver state and events as the general path (a
node with a listener), for valid, malformed, unknown, error and remote frames, a shared
reply id and a failing handler; the per-poll bus-state check still reports an ERROR state."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from typing import Any

import can
import pytest
from can.interfaces.virtual import VirtualBus

from exo_codmp.hw import (
    ActuatorDriver,
    CanNode,
    EventKind,
    SensorDriver,
    load_actuator_profile,
    load_sensor_profile,
)
from exo_codmp.hw.codec import make_reply, make_sensor_frame

ACT = load_actuator_profile("ak80-9_mit_v2")
TQ = load_sensor_profile("interaction_torque")
BAD_ID = 0x321


class Exploding:
    """A frame handler that raises on every frame (a driver bug)."""

    name = "exploding"

    def __init__(self) -> None:
        self.calls = 0

    def arbitration_ids(self) -> Iterable[tuple[int, bool]]:
        return [(BAD_ID, False)]

    def claims(self, msg: can.Message) -> bool:
        return True

    def on_frame(self, msg: can.Message, now_s: float) -> None:
        self.calls += 1
        raise RuntimeError("driver bug")


def _frames() -> list[can.Message]:
    out: list[can.Message] = []
    for k in range(6):
        for mid in (1, 2):  # two motors answering on the same (fixed) reply id
            out.append(make_reply(ACT, motor_id=mid, p_rad=0.1 * k, v_rad_s=-0.2 * k,
                                  tau_nm=0.5 * k, temperature_c=30.0 + k).to_message(0.0))
        out.append(make_sensor_frame(TQ, torque_nm=0.25 * k, status=0,
                                     counter=k if k != 3 else 5).to_message(0.0))
    out.append(can.Message(arbitration_id=TQ.arbitration_id, is_extended_id=TQ.extended,
                           data=bytes(TQ.dlc + 1)))  # malformed: wrong length
    out.append(can.Message(arbitration_id=0x7F0, is_extended_id=False, data=bytes(8)))
    out.append(can.Message(arbitration_id=BAD_ID, is_extended_id=False, data=bytes(2)))
    out.append(can.Message(arbitration_id=TQ.arbitration_id, is_extended_id=TQ.extended,
                           is_remote_frame=True, dlc=TQ.dlc))
    out.append(can.Message(is_error_frame=True, arbitration_id=0x004, data=bytes(8)))
    out.append(make_sensor_frame(TQ, torque_nm=-1.0, status=0, counter=6).to_message(0.0))
    return out


def _plain(counters: Any) -> dict[str, Any]:
    """A counters dataclass as a dict, NaN as a string (NaN != NaN unless it is the same
    object, which the compiled core's float fields are not)."""
    return {k: "nan" if isinstance(v, float) and math.isnan(v) else v
            for k, v in dataclasses.asdict(counters).items()}


def _run(channel: str, listeners: list[can.Listener]) -> dict[str, Any]:
    host = can.Bus(interface="virtual", channel=channel)
    dev = can.Bus(interface="virtual", channel=channel)
    try:
        node = CanNode(host, listeners=listeners)
        a1 = ActuatorDriver(node, ACT, motor_id=1)
        a2 = ActuatorDriver(node, ACT, motor_id=2)
        tq = SensorDriver(node, TQ)
        boom = Exploding()
        node.add(boom)
        frames = _frames()
        for i, msg in enumerate(frames):
            dev.send(msg)
            if i % 4 == 3:
                node.poll(0.001 * i)
        n_last = node.poll(1.0)
        out = {
            "node": _plain(node.counters),
            "a1": (_plain(a1.counters), a1.latest, [e.kind for e in a1.drain_events()]),
            "a2": (_plain(a2.counters), a2.latest, [e.kind for e in a2.drain_events()]),
            "tq": (_plain(tq.counters), tq.latest, [e.kind for e in tq.drain_events()]),
            "events": [(e.kind, e.source) for e in node.drain_events()],
            "boom": boom.calls,
            "last": n_last,
            "bus_off": node.bus_off,
        }
        node.close()
        return out
    finally:
        host.shutdown()
        dev.shutdown()


def test_fast_path_equals_dispatch(vchannel: str) -> None:
    fast = _run(vchannel + "_fast", [])
    reader = can.BufferedReader()
    slow = _run(vchannel + "_slow", [reader])  # a listener: every frame through dispatch
    assert fast == slow
    heard = []
    while (m := reader.get_message(0.0)) is not None:
        heard.append(m)
    # the listener saw every received data frame (dispatch gives it no error/remote frame)
    assert len(heard) == len(_frames()) - 2
    c = fast["node"]
    assert c["rx_frames"] == len(_frames()) and c["unknown_id"] == 1
    assert c["error_frames"] == 1 and c["remote_frames"] == 1 and c["handler_errors"] == 1
    assert fast["boom"] == 1
    assert (EventKind.HANDLER_FAILED, "exploding") in fast["events"]
    assert fast["a1"][0]["replies"] == 6 and fast["a2"][0]["replies"] == 6
    assert fast["a1"][1][0] == 1 and fast["a2"][1][0] == 2
    tq_counters, tq_latest, tq_events = fast["tq"]
    assert tq_counters["malformed"] == 1 and tq_counters["counter_gaps"] == 2  # 2->5, 5->4
    assert EventKind.MALFORMED_FRAME in tq_events and EventKind.COUNTER_GAP in tq_events
    assert tq_latest[0][0] == pytest.approx(-1.0, abs=0.01)


class _ErrorStateBus(VirtualBus):
    """A virtual bus whose controller reports the error (bus-off) state."""

    @property
    def state(self) -> can.BusState:
        return can.BusState.ERROR


def test_bus_state_checked_only_when_the_bus_can_report_it(vchannel: str) -> None:
    plain = can.Bus(interface="virtual", channel=vchannel)
    with CanNode(plain, owns_bus=True) as node:
        assert node._static_state  # BusABC.state: always ACTIVE, nothing to check
        node.poll(0.0)
        assert not node.bus_off
    with CanNode(_ErrorStateBus(channel=vchannel), owns_bus=True) as node:
        assert not node._static_state
        node.poll(0.5)
        assert node.bus_off
        assert [e.kind for e in node.drain_events()] == [EventKind.BUS_OFF]
