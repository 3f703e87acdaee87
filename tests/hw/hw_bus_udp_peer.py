"""Run INSIDE a private network namespace (spawned by test_hw_bus_udp.py via run_in_netns).

Checks CanNode's direct udp_multicast receive path against python-can's own ``recv`` on two
real ``UdpMulticastBus`` objects in this process (one "device", one "host"), and prints one
JSON object with what it saw. Everything stays on the namespace's loopback.
"""

from __future__ import annotations

import json
import socket
import sys
import time
from typing import Any

import can
from can.interfaces.udp_multicast.utils import pack_message

from exo_codmp.hw import BusError, CanNode
from exo_codmp.hw.bus import in_private_netns

GROUP = "239.74.163.9"
PORT = 43119


def _open(**kw: Any) -> can.BusABC:
    return can.Bus(interface="udp_multicast", channel=GROUP, port=PORT, **kw)


class _Seen:
    """A handler that keeps what it is given."""

    name = "seen"

    def __init__(self, ids: list[tuple[int, bool]]) -> None:
        self.ids = ids
        self.frames: list[tuple[Any, ...]] = []

    def arbitration_ids(self) -> list[tuple[int, bool]]:
        return self.ids

    def claims(self, msg: can.Message) -> bool:
        return True

    def on_frame(self, msg: can.Message, now_s: float) -> None:
        self.frames.append((msg.arbitration_id, msg.is_extended_id, bytes(msg.data), msg.dlc,
                            msg.is_remote_frame, msg.is_fd, now_s))


def _drain(node: CanNode, now_s: float, want: int, timeout_s: float = 2.0) -> int:
    """Poll until ``want`` frames came off the bus (loopback delivery is asynchronous)."""
    got = 0
    t_end = time.perf_counter() + timeout_s
    while got < want and time.perf_counter() < t_end:
        got += node.poll(now_s)
    return got


def _frames() -> list[can.Message]:
    return [
        can.Message(arbitration_id=0x001, data=bytes([1, 2, 3, 4, 5, 6, 7, 8]),
                    is_extended_id=False),
        can.Message(arbitration_id=0x1ABCDE0, data=b"\x09\x08", is_extended_id=True),
        can.Message(arbitration_id=0x001, data=b"", is_extended_id=False, dlc=0),
        can.Message(arbitration_id=0x123, is_remote_frame=True, dlc=4, is_extended_id=False),
        can.Message(arbitration_id=0x001, data=bytes(range(12)), is_fd=True,
                    is_extended_id=False),
    ]


def main() -> int:
    if not in_private_netns():
        print(json.dumps({"error": "not in a private network namespace"}))
        return 3
    out: dict[str, Any] = {}
    dev = _open()
    host = _open()
    dev_classic: can.BusABC | None = None
    try:
        node = CanNode(host)
        out["fast_path"] = node._udp is not None
        with CanNode(can.Bus(interface="virtual"), owns_bus=True) as vnode:
            out["fast_path_virtual"] = vnode._udp is not None
        # 1. the python-can version this adapter is pinned to: its unpack_message decodes
        # what its pack_message writes, and its bus reads datagrams from fileno()
        from can.interfaces.udp_multicast.utils import unpack_message

        out["python_can"] = can.__version__
        out["pack_round_trip"] = all(
            unpack_message(pack_message(m), check=True).equals(m) for m in _frames())
        out["fileno_ok"] = host.fileno() >= 0
        # 2. the same frames arrive through the direct path and through python-can's recv
        seen = _Seen([(0x001, False), (0x1ABCDE0, True), (0x123, False)])
        node.add(seen)
        results = {}
        fast = node._udp
        for label, udp in (("fast", fast), ("generic", None)):
            node._udp = udp
            seen.frames.clear()
            for m in _frames():
                dev.send(m)
            out[f"{label}_taken"] = _drain(node, 1.25, len(_frames()))
            results[label] = [f[:6] for f in seen.frames]
            out[f"{label}_stamps_ok"] = all(f[6] == 1.25 for f in seen.frames)
        node._udp = fast
        out["same_frames"] = results["fast"] == results["generic"]
        out["n_frames"] = len(results["fast"])
        out["sent"] = [(m.arbitration_id, m.is_extended_id, bytes(m.data), m.dlc,
                        m.is_remote_frame, m.is_fd) for m in _frames()]
        out["received"] = results["fast"]
        out["remote_frames"] = node.counters.remote_frames
        # 3. own frames heard back are counted as echoes, not dispatched
        node.send(can.Message(arbitration_id=0x7E0, data=b"\x01", is_extended_id=False), 2.0)
        _drain(node, 2.0, 1)
        out["echo_frames"] = node.counters.echo_frames
        out["dev_got_our_frame"] = _recv_id(dev, 0x7E0)
        # 4. an undecodable datagram is a counted receive error raised as BusError, once
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        raw.sendto(b"\xc1 not msgpack", (GROUP, PORT))
        raw.close()
        errors_before = node.counters.rx_errors
        t_end = time.perf_counter() + 2.0
        raised = None
        while raised is None and time.perf_counter() < t_end:
            try:
                node.poll(3.0)
            except BusError as err:
                raised = str(err)
        out["malformed_raised"] = raised
        out["malformed_counted"] = node.counters.rx_errors - errors_before
        dev.send(_frames()[0])
        out["after_error_taken"] = _drain(node, 3.5, 1)
        # 5. prefetch keeps a receive failure for the next poll
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
        raw.sendto(b"\x93\x01\x02", (GROUP, PORT))  # a msgpack list, not a frame record
        raw.close()
        t_end = time.perf_counter() + 2.0
        while node._deferred is None and time.perf_counter() < t_end:
            node.prefetch(4.0)
        out["prefetch_deferred"] = node._deferred is not None
        try:
            node.poll(4.1)
            out["poll_raised_deferred"] = False
        except BusError:
            out["poll_raised_deferred"] = True
        out["poll_after_deferred"] = node.poll(4.2)
        # 6. a non-FD bus drops FD frames (as python-can does) and honours filters
        dev_classic = _open(fd=False)
        cnode = CanNode(dev_classic)
        out["classic_direct_before_filters"] = cnode._udp is not None
        cseen = _Seen([(0x001, False), (0x1ABCDE0, True)])
        cnode.add(cseen)
        dev_classic.set_filters([{"can_id": 0x1ABCDE0, "can_mask": 0x1FFFFFFF,
                                  "extended": True}])
        for m in _frames():
            host.send(m)
        _drain(cnode, 5.0, 1)  # python-can's recv applies the filter: one frame passes
        out["classic_seen"] = [f[:6] for f in cseen.frames]
    finally:
        dev.shutdown()
        host.shutdown()
        if dev_classic is not None:
            dev_classic.shutdown()
    print(json.dumps(out, default=lambda b: b.hex() if isinstance(b, bytes) else str(b)))
    return 0


def _recv_id(bus: can.BusABC, arb_id: int, timeout_s: float = 2.0) -> bool:
    t_end = time.perf_counter() + timeout_s
    while time.perf_counter() < t_end:
        msg = bus.recv(0.05)
        if msg is not None and msg.arbitration_id == arb_id:
            return True
    return False


if __name__ == "__main__":
    sys.exit(main())
