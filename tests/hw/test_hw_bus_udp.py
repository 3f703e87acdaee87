"""CanNode's direct udp_multicast receive path (one recv per frame) against python-can's own
recv, across real UdpMulticastBus sockets inside a private network namespace."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

from sim_bench.netns import netns_available, run_in_netns

PEER = Path(__file__).resolve().parent / "hw_bus_udp_peer.py"


@pytest.fixture(scope="module")
def peer() -> dict[str, Any]:
    ok, why = netns_available()
    if not ok:
        pytest.skip(f"no private network namespace: {why}")
    proc = run_in_netns([sys.executable, str(PEER)], timeout=60)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
    assert proc.returncode == 0 and lines, f"rc {proc.returncode}: {proc.stderr[-2000:]}"
    return dict(json.loads(lines[-1]))


pytestmark = pytest.mark.netns


def test_fast_path_only_on_python_cans_udp_multicast_bus(peer: dict[str, Any]) -> None:
    assert peer["fast_path"] is True
    assert peer["fast_path_virtual"] is False


def test_pinned_python_can_behaviour(peer: dict[str, Any]) -> None:
    # the adapter relies on these of python-can 4.x: unpack_message(pack_message(m)) == m
    # and a bus whose fileno() is the socket the datagrams arrive on
    assert peer["python_can"].split(".")[0] == "4"
    assert peer["pack_round_trip"] is True
    assert peer["fileno_ok"] is True


def test_direct_receive_gives_the_frames_python_can_gives(peer: dict[str, Any]) -> None:
    assert peer["fast_taken"] == peer["generic_taken"] == 5
    assert peer["same_frames"] is True
    assert peer["fast_stamps_ok"] and peer["generic_stamps_ok"]  # stamped with now_s
    # every data frame arrived intact (the remote frame is counted, not dispatched)
    want = [f for f in peer["sent"] if not f[4]]
    assert peer["received"] == want
    assert peer["remote_frames"] == 2  # one per path


def test_own_frames_are_counted_as_echoes_and_reach_the_peer(peer: dict[str, Any]) -> None:
    assert peer["echo_frames"] == 1
    assert peer["dev_got_our_frame"] is True


def test_undecodable_datagram_is_a_counted_bus_error_then_reception_goes_on(
        peer: dict[str, Any]) -> None:
    assert peer["malformed_raised"] and "could not unpack" in peer["malformed_raised"]
    assert peer["malformed_counted"] == 1
    assert peer["after_error_taken"] == 1


def test_prefetch_failure_is_raised_by_the_next_poll_once(peer: dict[str, Any]) -> None:
    assert peer["prefetch_deferred"] is True
    assert peer["poll_raised_deferred"] is True
    assert peer["poll_after_deferred"] == 0


def test_classic_bus_drops_fd_frames_and_honours_filters(peer: dict[str, Any]) -> None:
    assert peer["classic_direct_before_filters"] is True  # filters: python-can's recv
    assert peer["classic_seen"] == [[0x1ABCDE0, True, "0908", 2, False, False]]
