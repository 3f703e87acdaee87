"""CanNode.prefetch: poll() for the idle part of a period, its failures raised by the next poll."""

from __future__ import annotations

from typing import Any

import can
import pytest
from hw_helpers import FlakyBus

from exo_codmp.hw import BusError, CanNode, EventKind, SensorDriver, load_sensor_profile

TORQUE = load_sensor_profile("interaction_torque")


def _torque_frame(counter: int, torque_nm: float) -> can.Message:
    from exo_codmp.hw import make_sensor_frame

    f = make_sensor_frame(TORQUE, torque_nm=torque_nm, counter=counter, status=0)
    return f.to_message()


@pytest.fixture
def pair(vchannel: str) -> Any:
    inner = can.Bus(interface="virtual", channel=vchannel)
    dev = can.Bus(interface="virtual", channel=vchannel)
    node = CanNode(FlakyBus(inner), owns_bus=True)
    yield node, dev
    node.close()
    dev.shutdown()


def test_prefetch_dispatches_stamped_with_its_own_time(pair: Any) -> None:
    node, dev = pair
    sensor = SensorDriver(node, TORQUE)
    dev.send(_torque_frame(1, 2.5))
    assert node.prefetch(0.0105) == 1
    assert sensor.state is not None and sensor.state.rx_time_s == 0.0105
    assert sensor.state.values["torque_nm"] == pytest.approx(2.5, abs=0.05)
    # the tick's poll finds nothing more; the sample keeps its (earlier) receive time
    assert node.poll(0.011) == 0
    assert sensor.state.rx_time_s == 0.0105
    assert sensor.is_stale(0.0105 + 0.02 + 1e-9, 0.02)


def test_prefetch_failure_is_kept_and_raised_by_the_next_poll_once(pair: Any) -> None:
    node, dev = pair
    sensor = SensorDriver(node, TORQUE)
    node.bus.fail_recv = 1
    assert node.prefetch(1.0) == 0  # never raises
    assert node.counters.rx_errors == 1
    assert [e.kind for e in node.drain_events()] == [EventKind.RX_FAILED]
    dev.send(_torque_frame(2, 1.0))
    assert node.prefetch(1.0002) == 0  # holds off until the tick has seen the failure
    assert sensor.state is None
    with pytest.raises(BusError, match="receive failed"):
        node.poll(1.001)
    assert node.poll(1.002) == 1  # raised once; reception goes on
    assert sensor.state is not None and sensor.state.rx_time_s == 1.002


def test_prefetch_is_a_no_op_with_a_reader_thread_or_closed(pair: Any) -> None:
    node, dev = pair
    node.close()
    dev.send(_torque_frame(3, 0.0))
    assert node.prefetch(2.0) == 0


def test_prefetch_takes_at_most_max_frames_per_call(pair: Any) -> None:
    node, dev = pair
    sensor = SensorDriver(node, TORQUE)
    for k in range(7):
        dev.send(_torque_frame(k, 0.1 * k))
    assert node.prefetch(0.5) == 4  # default bound
    assert node.prefetch(0.5001, max_frames=2) == 2
    assert node.poll(0.501) == 1  # the tick's poll drains the rest
    assert sensor.counters.frames == 7 and sensor.counters.lost_frames == 0
