"""The same driver suite back to back over python-can's virtual bus (responder in a thread),
across processes over udp_multicast inside a private network namespace, and over socketcan
when EXO_CAN_TEST_CHANNEL names a live vcan interface."""

from __future__ import annotations

import json
import os
import sys
import threading
from pathlib import Path

import can
import pytest
from hw_helpers import SUITE_PROFILE, SUITE_SENSOR, Responder, run_transport_suite

from exo_codmp.hw import BusConfigError, load_actuator_profile, load_sensor_profile, open_bus
from exo_codmp.runtime.clock import MonotonicClock
from sim_bench.netns import netns_available, run_in_netns

HELPERS = Path(__file__).resolve().parent / "hw_helpers.py"


def _threaded_responder_run(host: can.BusABC, dev: can.BusABC) -> dict[str, object]:
    resp = Responder(dev, load_actuator_profile(SUITE_PROFILE), load_sensor_profile(SUITE_SENSOR))
    stop = threading.Event()
    th = threading.Thread(target=resp.serve, args=(stop, 0.01), daemon=True)
    th.start()
    try:
        return run_transport_suite(host, MonotonicClock().now)
    finally:
        stop.set()
        th.join(5)


def _socketcan_channel() -> str | None:
    ch = os.environ.get("EXO_CAN_TEST_CHANNEL")
    if not ch:
        return None
    try:
        bus = can.Bus(interface="socketcan", channel=ch)
    except (can.CanError, OSError, ImportError):
        return None
    bus.shutdown()
    return ch


@pytest.mark.parametrize("transport", ["virtual",
                                       pytest.param("udp_multicast", marks=pytest.mark.netns),
                                       "socketcan"])
def test_driver_suite(transport: str, vchannel: str) -> None:
    if transport == "virtual":
        host = can.Bus(interface="virtual", channel=vchannel)
        dev = can.Bus(interface="virtual", channel=vchannel)
        try:
            result = _threaded_responder_run(host, dev)
        finally:
            host.shutdown()
            dev.shutdown()
    elif transport == "socketcan":
        ch = _socketcan_channel()
        if ch is None:
            pytest.skip("EXO_CAN_TEST_CHANNEL does not name a live vcan interface")
        host = can.Bus(interface="socketcan", channel=ch)
        dev = can.Bus(interface="socketcan", channel=ch)
        try:
            result = _threaded_responder_run(host, dev)
        finally:
            host.shutdown()
            dev.shutdown()
    else:
        ok, why = netns_available()
        if not ok:
            pytest.skip(f"no private network namespace: {why}")
        proc = run_in_netns([sys.executable, str(HELPERS), "suite", "--interface",
                             "udp_multicast", "--seconds", "60"], timeout=90)
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
        assert lines, f"no result (rc {proc.returncode}): {proc.stderr[-2000:]}"
        result = json.loads(lines[-1])
        assert result.get("ok"), result
        assert result["echo_frames"] > 0  # udp_multicast hears its own frames: counted apart
    assert result["ok"] is True
    assert result["replies"] >= 22 and result["wrong_motor_id"] == 1
    assert result["malformed"] == 1 and result["dropped"] >= 1
    assert 0 < result["latency_mean_s"] < 0.5


def test_udp_multicast_refused_outside_a_private_namespace(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from exo_codmp.hw import in_private_netns

    if in_private_netns():
        pytest.skip("this machine has no interface but loopback: udp_multicast is allowed")
    with pytest.raises(BusConfigError, match="private network namespace"):
        open_bus(interface="udp_multicast", channel="239.74.163.2")
    from exo_codmp.hw import open_udp_multicast_bus

    with pytest.raises(BusConfigError):
        open_udp_multicast_bus()
    # also when python-can's environment configuration selects it
    monkeypatch.setenv("CAN_INTERFACE", "udp_multicast")
    monkeypatch.setenv("CAN_CHANNEL", "239.74.163.2")
    with pytest.raises(BusConfigError):
        open_bus()
