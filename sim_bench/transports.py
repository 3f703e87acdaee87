"""Buses and clocks for the bench.

Transports (python-can interfaces):

- ``virtual``: one process; every ``can.Bus(interface="virtual", channel=C)`` on the same
  channel name sees the others' frames. The bench's bus keeps the frames' timestamps
  (``preserve_timestamps=True``) so a lockstep run stamps simulated time: byte- and
  time-identical for a seed.
- ``udp_multicast``: bench and controller in separate processes. It sends to the default
  network interface, so it is opened ONLY in a network namespace with no interface but
  loopback (``exo_codmp.hw.bus.in_private_netns()``, e.g. one made by :mod:`sim_bench.netns`);
  anywhere else :func:`open_bench_bus` raises :class:`TransportError`. A sender hears its own
  frames: the bench filters its echoes.
- ``socketcan``: a (v)can interface named by ``channel`` (e.g. ``vcan0``).
- ``sim_lockstep`` (:class:`LockstepBus`, ``exo-codmp bench --bus lockstep``): one process, the
  same send/receive semantics as ``virtual`` (a bus does not hear its own frames unless
  ``receive_own_messages``; every other bus on the channel gets every frame, in send order;
  ``preserve_timestamps`` as in ``virtual``) but without python-can's ``copy.deepcopy`` of each
  frame per receiver: each receiver gets a new ``can.Message`` with the same fields and its
  own copy of ``data``, built directly. Only for in-process lockstep benches; ``virtual``
  stays the default and reference transport (a test checks that both deliver the same frames,
  byte for byte, for seeded scenarios).

Clocks: :func:`make_clock` gives ``SimulatedClock`` (lockstep: simulated time, as fast as
possible) or ``MonotonicClock`` (real time), both from ``exo_codmp.runtime.clock``.
"""

from __future__ import annotations

import inspect
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import can

from exo_codmp.errors import InputError
from exo_codmp.hw.bus import udp_multicast_refusal
from exo_codmp.runtime.clock import Clock, MonotonicClock, SimulatedClock

__all__ = ["INTERFACES", "LOCKSTEP_INTERFACE", "LockstepBus", "TransportError", "make_clock",
           "message", "open_bench_bus"]

#: The in-process lockstep transport's interface name (:class:`LockstepBus`).
LOCKSTEP_INTERFACE = "sim_lockstep"
INTERFACES = ("virtual", "udp_multicast", "socketcan", LOCKSTEP_INTERFACE)
#: python-can's default IPv4 multicast group for udp_multicast.
UDP_CHANNEL_DEFAULT = "239.74.163.2"


class TransportError(InputError):
    """A transport that is unknown or not allowed here."""


def open_bench_bus(interface: str, channel: str, *, lockstep: bool = True,
                   **kwargs: Any) -> can.BusABC:
    """Open the bench's side of the bus.

    Parameters
    ----------
    interface:
        ``virtual``, ``udp_multicast`` or ``socketcan``.
    channel:
        Virtual channel name, multicast group address, or (v)can interface name.
    lockstep:
        For ``virtual``: keep the frames' (simulated) timestamps.
    """
    if interface not in INTERFACES:
        raise TransportError(f"unknown interface {interface!r} (known: {', '.join(INTERFACES)})",
                             key="interface")
    if not isinstance(channel, str) or not channel:
        raise TransportError("a channel is required", key="channel")
    if interface == "virtual":
        return can.Bus(interface="virtual", channel=channel, preserve_timestamps=lockstep,
                       receive_own_messages=False, **kwargs)
    if interface == LOCKSTEP_INTERFACE:
        return LockstepBus(channel=channel, preserve_timestamps=lockstep,
                           receive_own_messages=False, **kwargs)
    if interface == "udp_multicast":
        reason = udp_multicast_refusal()
        if reason is not None:
            raise TransportError(reason, key="interface")
        return can.Bus(interface="udp_multicast", channel=channel, **kwargs)
    try:
        return can.Bus(interface="socketcan", channel=channel, **kwargs)
    except (OSError, can.CanError) as err:
        raise TransportError(f"cannot open socketcan {channel!r}: {err}", key="channel") from err


# ------------------------------------------------------------------------- sim_lockstep
_channels: dict[Any, list[LockstepBus]] = {}
_MESSAGE_FIELDS = ["timestamp", "arbitration_id", "is_extended_id", "is_remote_frame",
                   "is_error_frame", "channel", "dlc", "data", "is_fd", "is_rx",
                   "bitrate_switch", "error_state_indicator"]
#: can.Message's leading parameters are the fields above, in this order (python-can 4.x)
_POSITIONAL = list(inspect.signature(can.Message.__init__).parameters)[1:13] == _MESSAGE_FIELDS
_channels_lock = threading.Lock()


def _message_by_keyword(  # pragma: no cover - another python-can
        timestamp: float, arbitration_id: int, is_extended_id: bool, is_remote_frame: bool,
        is_error_frame: bool, channel: Any, dlc: int | None,
        data: bytes | bytearray | None) -> can.Message:
    return can.Message(timestamp=timestamp, arbitration_id=arbitration_id,
                       is_extended_id=is_extended_id, is_remote_frame=is_remote_frame,
                       is_error_frame=is_error_frame, channel=channel, dlc=dlc, data=data)


#: The slots ``can.Message.__init__`` sets (python-can 4.x): :func:`_message_direct` sets
#: every one of them; with another set of slots, ``message`` falls back to the constructor.
_MESSAGE_SLOTS = {"__weakref__", *_MESSAGE_FIELDS}
_DIRECT = (_POSITIONAL and set(can.Message.__slots__) == _MESSAGE_SLOTS
           and can.Message.__mro__ == (can.Message, object))
_new_object = object.__new__


def _message_direct(timestamp: float, arbitration_id: int, is_extended_id: bool,
                    is_remote_frame: bool, is_error_frame: bool, channel: Any, dlc: int | None,
                    data: bytes | bytearray | None) -> can.Message:
    """``can.Message(timestamp, arbitration_id, is_extended_id, is_remote_frame,
    is_error_frame, channel, dlc, data)``: the same object, every slot set to what
    ``__init__`` sets (``is_fd``/``bitrate_switch``/``error_state_indicator`` False, ``is_rx``
    True; tested), without the constructor's call and defaults (about half its cost)."""
    msg = _new_object(can.Message)
    msg.timestamp = timestamp
    msg.arbitration_id = arbitration_id
    msg.is_extended_id = is_extended_id
    msg.is_remote_frame = is_remote_frame
    msg.is_error_frame = is_error_frame
    msg.channel = channel
    msg.is_fd = False
    msg.is_rx = True
    msg.bitrate_switch = False
    msg.error_state_indicator = False
    if data is None or is_remote_frame:  # as __init__ does
        msg.data = bytearray()
    else:
        msg.data = data if isinstance(data, bytearray) else bytearray(data)
    msg.dlc = len(msg.data) if dlc is None else dlc
    return msg


#: ``message(timestamp, arbitration_id, is_extended_id, is_remote_frame, is_error_frame,
#: channel, dlc, data)``: a ``can.Message`` with exactly the fields the constructor gives it,
#: built slot by slot where python-can 4.x's slots are known (:func:`_message_direct`), else
#: ``can.Message`` called by position (half the cost of the keyword call) or by keyword.
message: Callable[[float, int, bool, bool, bool, Any, int | None, bytes | bytearray | None],
                  can.Message] = (
    _message_direct if _DIRECT else can.Message if _POSITIONAL else _message_by_keyword)


class LockstepBus(can.BusABC):
    """In-process CAN bus for lockstep benches: python-can ``virtual`` without the deep copy.

    Semantics as :class:`can.interfaces.virtual.VirtualBus`: every bus opened on the same
    ``channel`` (any hashable) in this process receives every frame another one sends, in send
    order; a sender hears its own frames only with ``receive_own_messages``; a received frame
    is stamped with the send time (``time.time()``) unless ``preserve_timestamps``, carries
    ``channel`` and ``is_rx``. The difference: where ``virtual`` runs ``copy.deepcopy`` on the
    message for each receiver (about 10 µs per frame and receiver on the bench machine), this
    bus builds each receiver's ``can.Message`` directly from the sent one's fields with its own
    copy of ``data`` (a ``bytearray``, as after a deep copy), so a receiver can never see a
    sender's later changes. Receive queues are unbounded (``virtual``'s default
    ``rx_queue_size=0``; a bounded queue is refused). ``recv(timeout)`` blocks up to
    ``timeout`` like ``virtual`` (``None``: forever).

    Interface name ``sim_lockstep`` (``sim_bench.transports.open_bench_bus``); constructed
    directly here, since python-can only lists interfaces declared as ``can.interface`` entry
    points.
    """

    def __init__(self, channel: Any = "sim_lockstep-0", receive_own_messages: bool = False,
                 rx_queue_size: int = 0, preserve_timestamps: bool = False,
                 **kwargs: Any) -> None:
        if rx_queue_size:
            raise TransportError("sim_lockstep queues are unbounded (rx_queue_size=0)",
                                 key="rx_queue_size")
        super().__init__(channel=channel, receive_own_messages=receive_own_messages, **kwargs)
        self.channel_id = channel
        self.channel_info = f"sim_lockstep bus channel {channel}"
        self.receive_own_messages = bool(receive_own_messages)
        self.preserve_timestamps = bool(preserve_timestamps)
        self._queue: deque[can.Message] = deque()
        self._cond = threading.Condition(threading.Lock())
        self._waiting = 0
        self._open = True
        with _channels_lock:
            self._peers = _channels.setdefault(channel, [])
            self._peers.append(self)

    def _check_if_open(self) -> None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        ts = msg.timestamp if self.preserve_timestamps else time.time()
        Message = can.Message
        for bus in self._peers:
            own = bus is self
            if own and not self.receive_own_messages:
                continue
            # what VirtualBus delivers (a deep copy, then timestamp, channel and is_rx set)
            if _DIRECT:  # slot by slot costs least; the same fields every way
                copy = _new_object(Message)
                copy.timestamp = ts
                copy.arbitration_id = msg.arbitration_id
                copy.is_extended_id = msg.is_extended_id
                copy.is_remote_frame = msg.is_remote_frame
                copy.is_error_frame = msg.is_error_frame
                copy.channel = self.channel_id
                copy.is_fd = msg.is_fd
                copy.is_rx = not own
                copy.bitrate_switch = msg.bitrate_switch
                copy.error_state_indicator = msg.error_state_indicator
                copy.data = bytearray() if msg.is_remote_frame else bytearray(msg.data)
                copy.dlc = len(copy.data) if msg.dlc is None else msg.dlc
            elif _POSITIONAL:  # pragma: no cover - the keyword call costs more
                copy = Message(ts, msg.arbitration_id, msg.is_extended_id,
                               msg.is_remote_frame, msg.is_error_frame, self.channel_id,
                               msg.dlc, bytearray(msg.data), msg.is_fd, not own,
                               msg.bitrate_switch, msg.error_state_indicator)
            else:  # pragma: no cover - a python-can with another Message signature
                copy = Message(timestamp=ts, arbitration_id=msg.arbitration_id,
                               is_extended_id=msg.is_extended_id,
                               is_remote_frame=msg.is_remote_frame,
                               is_error_frame=msg.is_error_frame, channel=self.channel_id,
                               dlc=msg.dlc, data=bytearray(msg.data), is_fd=msg.is_fd,
                               is_rx=not own, bitrate_switch=msg.bitrate_switch,
                               error_state_indicator=msg.error_state_indicator)
            bus._queue.append(copy)
            if bus._waiting:
                with bus._cond:
                    bus._cond.notify()

    def send_owned(self, msgs: Sequence[can.Message]) -> None:
        """:meth:`send` of each of ``msgs`` in order, for a sender that hands them over and
        never reads or changes them again (the bench: every frame it sends is built for that
        one send). The receivers get what :meth:`send` gives them (the same fields, ``data`` a
        ``bytearray`` no other receiver holds); when there is only one receiver (bench and
        controller alone on the channel) it gets each message itself, its ``timestamp``,
        ``channel`` and ``is_rx`` set as :meth:`send` sets them, instead of a copy; with more
        (a sniffer) or ``receive_own_messages``, copies as :meth:`send`. A closed bus raises
        before anything is sent."""
        if not self._open:
            self._check_if_open()  # raises
        peers = self._peers
        if len(peers) != 2 or self.receive_own_messages:
            for msg in msgs:  # a sniffer too, or own messages: copies
                self.send(msg)
            return
        bus = peers[1] if peers[0] is self else peers[0]
        queue = bus._queue
        channel = self.channel_id
        stamp = not self.preserve_timestamps
        for msg in msgs:
            if type(msg.data) is not bytearray:  # not as can.Message makes it: a copy
                self.send(msg)
                continue
            if stamp:
                msg.timestamp = time.time()
            msg.channel = channel
            msg.is_rx = True
            queue.append(msg)
        if bus._waiting:
            with bus._cond:
                bus._cond.notify()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        # fast path of BusABC.recv: a frame waiting and no filters to apply
        if self._queue and self._filters is None and self._open:
            return self._queue.popleft()
        if timeout == 0 and not self._queue and self._open:
            return None
        return super().recv(timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self._check_if_open()
        q = self._queue
        if q:
            return q.popleft(), False
        if timeout is not None and timeout <= 0:
            return None, False
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            self._waiting += 1
            try:
                while not q and self._open:
                    left = None if deadline is None else deadline - time.monotonic()
                    if left is not None and left <= 0:
                        break
                    self._cond.wait(left)
            finally:
                self._waiting -= 1
        self._check_if_open()
        return (q.popleft(), False) if q else (None, False)

    def shutdown(self) -> None:
        super().shutdown()
        if self._open:
            self._open = False
            with self._cond:
                self._cond.notify_all()
            with _channels_lock:
                self._peers.remove(self)
                if not self._peers:
                    _channels.pop(self.channel_id, None)


def make_clock(realtime: bool) -> Clock:
    """``MonotonicClock()`` for real time, ``SimulatedClock()`` for lockstep."""
    return MonotonicClock() if realtime else SimulatedClock()
