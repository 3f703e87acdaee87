"""Opening buses through python-can's configuration, and :class:`CanNode`, the dispatcher.

A :class:`CanNode` owns one ``can.BusABC`` (any interface) and dispatches received frames
by arbitration id to the drivers registered on it. Two modes:

- non-threaded: ``poll(now_s)`` drains the bus with ``recv(timeout=0)`` and dispatches in
  the caller's thread, stamping each frame with ``now_s`` -- a lockstep simulation in one
  thread is deterministic;
- threaded: ``start(clock)`` runs a reader thread that stamps frames with ``clock()``; any
  exception there is caught, counted, queued as an event and re-raised in the caller's
  thread by ``check()`` -- reception continues (it never dies silently).

On python-can's ``udp_multicast`` bus, ``poll`` reads the bus's socket directly
(:class:`_UdpReceiver`: one non-blocking ``recv`` system call per frame through the bus's
public ``fileno()``, decoded by python-can's own ``udp_multicast.utils.unpack_message``,
instead of ``select`` + ``recvfrom`` + a timestamp ``ioctl``): the same frames, the same
checks, the same errors, about a third less per poll (docs/runtime.md, "Real time over
udp_multicast"). A bus with filters set is read through ``bus.recv`` (python-can applies
them). Frames are stamped with ``now_s``, as on every other bus. :meth:`CanNode.prefetch`
is ``poll`` for the idle part of a control period.

Send failures (``can.CanOperationError``: full TX queue / ENOBUFS, bus down) are counted and
raised as :class:`BusError` in the caller's thread (``send_errors="raise"``, default), or
returned as ``False`` with a queued ``TX_FAILED`` event (``send_errors="count"``). Error
frames are counted; a SocketCAN bus-off error frame, ``bus.state == ERROR``, or ``ENETDOWN``
on send sets ``bus_off``.
"""

from __future__ import annotations

import errno
import os
import socket
import threading
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any, Protocol

import can
from mypy_extensions import mypyc_attr

from exo_codmp.errors import HardwareError, InputError
from exo_codmp.hw.codec import Frame
from exo_codmp.hw.events import EventKind, HwEvent

__all__ = [
    "BusConfigError",
    "BusError",
    "CanNode",
    "FrameHandler",
    "NodeCounters",
    "in_private_netns",
    "open_bus",
    "open_udp_multicast_bus",
    "udp_multicast_refusal",
]

#: SocketCAN error-frame class bits (linux/can/error.h) carried in the arbitration id.
CAN_ERR_BUSOFF = 0x00000040
CAN_ERR_RESTARTED = 0x00000100


@mypyc_attr(native_class=False)  # an exception with a builtin base: a Python class
class BusError(HardwareError):
    """A bus operation failed (send refused, bus-off, interface gone)."""


class BusConfigError(InputError):
    """The bus configuration is incomplete or not allowed here (e.g. udp_multicast on the
    host network)."""


#: ioctl(2) request and flag of <linux/sockios.h>, <net/if.h>: an interface's flags.
_SIOCGIFFLAGS = 0x8913
_IFF_LOOPBACK = 0x8


def _is_loopback(name: str) -> bool:
    """Whether the kernel flags interface ``name`` as a loopback (IFF_LOOPBACK); False when
    the flags cannot be read (the caller then refuses)."""
    try:
        import fcntl
        import struct

        req = struct.pack("16sH14x", name.encode()[:15], 0)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            flags = struct.unpack("16sH14x", fcntl.ioctl(s, _SIOCGIFFLAGS, req))[1]
    except (ImportError, OSError):
        return False
    return bool(flags & _IFF_LOOPBACK)


def _interface_names() -> list[str] | None:
    """The interfaces of this process's network namespace (None: they cannot be listed).

    ``socket.if_nameindex()`` (netlink, per namespace), else ``/proc/self/net/dev`` (also per
    namespace). Not ``/sys/class/net``: after ``unshare -n`` without a new sysfs mount it
    still lists the host's interfaces.
    """
    try:
        return [name for _, name in socket.if_nameindex()]
    except (AttributeError, OSError):
        pass
    try:
        with open("/proc/self/net/dev", encoding="ascii") as f:
            lines = f.read().splitlines()[2:]
    except OSError:
        return None
    return [ln.split(":", 1)[0].strip() for ln in lines if ":" in ln]


def udp_multicast_refusal() -> str | None:
    """None when multicast cannot leave the machine, else the one-line reason to refuse.

    "Cannot leave the machine": this process's network namespace has no interface but its
    loopback (``IFF_LOOPBACK``), whatever the loopback's state. Any other interface -- up or
    down, physical, virtual (veth, dummy, tun) -- could carry the frames out (or be brought up
    later), so it refuses. Decided from the interfaces themselves, read afresh on every call;
    no environment variable is consulted.
    """
    names = _interface_names()
    if names is None:
        return ("udp_multicast refused: cannot list this network namespace's interfaces, so "
                "cannot tell that multicast stays on this machine")
    others = [n for n in names if not _is_loopback(n)]
    if not others and names:
        return None
    shown = ", ".join(others[:5]) + (", ..." if len(others) > 5 else "")
    return (f"udp_multicast refused: this network namespace has interfaces other than "
            f"loopback ({shown or 'none at all'}), so multicast could leave the machine; run it "
            "in a private network namespace with only loopback (unshare -n, lo up, "
            "224.0.0.0/4 routed to lo: docs/can-profiles.md)")


def in_private_netns() -> bool:
    """True when this process's network namespace has no interface but loopback
    (:func:`udp_multicast_refusal` is None): udp_multicast cannot leave the machine."""
    return udp_multicast_refusal() is None


def open_bus(**kwargs: Any) -> can.BusABC:
    """Open a bus with python-can's own configuration precedence.

    Explicit keyword arguments win, then ``can.rc``, then the ``CAN_INTERFACE``,
    ``CAN_CHANNEL``, ``CAN_BITRATE`` (and ``CAN_CONFIG``) environment variables, then the
    config files (``~/can.conf``, ``~/.canrc``, ...), exactly as ``can.Bus()`` resolves them.
    Nothing is hard-coded. ``udp_multicast`` is refused unless the network namespace is
    loopback-only.

    Raises
    ------
    BusConfigError
        No interface configured, or udp_multicast outside a private namespace.
    BusError
        python-can failed to open the interface.
    """
    try:
        config = can.util.load_config(config=dict(kwargs))
    except (can.CanInterfaceNotImplementedError, ValueError) as err:
        raise BusConfigError(f"bad or missing CAN configuration: {err} (pass interface=..., "
                             "set can.rc, CAN_INTERFACE or a python-can config file)",
                             key="interface") from err
    interface = config.get("interface")
    if not interface:
        raise BusConfigError("no CAN interface configured (pass interface=..., set can.rc, "
                             "CAN_INTERFACE or a python-can config file)", key="interface")
    if interface == "udp_multicast":
        why = udp_multicast_refusal()
        if why is not None:
            raise BusConfigError(why, key="interface")
    try:
        return can.Bus(**config)
    except (can.CanError, OSError) as err:
        raise BusError(f"cannot open CAN bus {interface}:{config.get('channel')}: {err}") \
            from err


def open_udp_multicast_bus(channel: str | None = None, **kwargs: Any) -> can.BusABC:
    """Open python-can's udp_multicast bus; refuses (``BusConfigError``) unless the network
    namespace is loopback-only (:func:`udp_multicast_refusal`), so no frame can leave."""
    if channel is None:
        from can.interfaces.udp_multicast import UdpMulticastBus

        channel = UdpMulticastBus.DEFAULT_GROUP_IPv4
    return open_bus(interface="udp_multicast", channel=channel, **kwargs)


#: Bytes read per datagram: python-can's own ``max_buffer`` default (a CAN FD frame's
#: msgpack record is under 200 bytes).
_UDP_MAX_DATAGRAM = 4096


class _UdpReceiver:
    """Receiving from a python-can ``UdpMulticastBus`` straight from its socket.

    Built only for that exact class (a subclass may override ``recv``) through its public
    API: ``fileno()`` (duplicated, so closing this never closes the bus's socket),
    ``protocol`` and ``can.interfaces.udp_multicast.utils.unpack_message``. What
    ``bus.recv(timeout=0)`` gives, per datagram: the record unpacked with
    ``can.Message(check=True)`` (an undecodable one raises ``CanOperationError("could not
    unpack received message")``), an FD frame dropped on a non-FD bus. It reads on past a
    dropped frame where python-can returns None. Pinned against python-can's own ``recv``
    in tests/hw/test_hw_bus_udp.py (measured: benchmarks/realtime_udp.py).
    """

    __slots__ = ("fd", "sock", "unpack")

    def __init__(self, sock: socket.socket, fd: bool) -> None:
        from can.interfaces.udp_multicast.utils import unpack_message

        self.sock = sock
        self.fd = fd
        self.unpack = unpack_message

    def receive(self, now_s: float) -> can.Message | None:
        """The next frame waiting, stamped ``now_s`` (None: none waits)."""
        while True:
            try:
                data = self.sock.recv(_UDP_MAX_DATAGRAM, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                return None
            try:
                msg = self.unpack(data, replace={"timestamp": now_s}, check=True)
            except Exception as err:  # as python-can's own recv words it
                raise can.CanOperationError("could not unpack received message") from err
            if self.fd or not msg.is_fd:
                return msg

    def close(self) -> None:
        self.sock.close()


def _udp_receiver(bus: can.BusABC) -> _UdpReceiver | None:
    try:
        from can.interfaces.udp_multicast import UdpMulticastBus
    except ImportError:  # pragma: no cover - python-can without the interface
        return None
    if type(bus) is not UdpMulticastBus or not hasattr(socket, "MSG_DONTWAIT"):
        return None
    try:
        fd = bus.protocol is can.CanProtocol.CAN_FD
        sock = socket.socket(fileno=os.dup(bus.fileno()))
    except (AttributeError, NotImplementedError, OSError):  # pragma: no cover
        return None
    try:
        return _UdpReceiver(sock, fd)
    except ImportError:  # pragma: no cover - msgpack is required by the interface itself
        sock.close()
        return None


class FrameHandler(Protocol):
    """What a driver registers on a node."""

    name: str

    def arbitration_ids(self) -> Iterable[tuple[int, bool]]:
        """(id, is_extended) pairs this handler consumes."""
        ...

    def claims(self, msg: can.Message) -> bool:
        """Whether a frame on a shared id is this handler's (e.g. reply byte 0 = motor id)."""
        ...

    def on_frame(self, msg: can.Message, now_s: float) -> None:
        """Handle one frame (called with the node's lock held; must not raise)."""
        ...


@dataclass
class NodeCounters:
    """Counters of a :class:`CanNode` (monotonic; read them any time)."""

    rx_frames: int = 0
    tx_frames: int = 0
    unknown_id: int = 0
    error_frames: int = 0
    remote_frames: int = 0
    echo_frames: int = 0  # own frames heard back (udp_multicast) on an id we send
    tx_errors: int = 0
    rx_errors: int = 0
    handler_errors: int = 0
    events_dropped: int = 0


class CanNode:
    """Owns a bus and dispatches its frames to registered drivers (see module docstring).

    Parameters
    ----------
    bus:
        Any python-can bus.
    owns_bus:
        If true, :meth:`close` shuts the bus down.
    send_errors:
        ``"raise"`` (default): a failed send raises :class:`BusError` after counting it;
        ``"count"``: ``send`` returns ``False`` and queues a ``TX_FAILED`` event.
    listeners:
        python-can listeners (``can.Logger``, ``can.Printer``, ``can.BufferedReader``...)
        that get a copy of every frame sent and received, stamped with ``now_s``.
    max_events:
        Size of the event queue; older events are dropped (and counted) when it is full.
    """

    def __init__(
        self,
        bus: can.BusABC,
        *,
        owns_bus: bool = False,
        send_errors: str = "raise",
        listeners: Iterable[can.Listener] = (),
        max_events: int = 1024,
    ) -> None:
        if send_errors not in ("raise", "count"):
            raise InputError(f"must be 'raise' or 'count', got {send_errors!r}",
                             key="send_errors")
        self.bus = bus
        self.owns_bus = owns_bus
        self.send_errors = send_errors
        self.listeners = list(listeners)
        self.counters = NodeCounters()
        self.bus_off = False
        self._handlers: dict[tuple[int, bool], list[FrameHandler]] = {}
        self._tx_ids: set[tuple[int, bool]] = set()
        self._events: deque[HwEvent] = deque(maxlen=max_events)
        self._lock = threading.RLock()
        self._reader_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._failure: BaseException | None = None
        self._closed = False
        self._udp = _udp_receiver(bus)
        self._deferred: BusError | None = None  # a prefetch() failure, raised by poll()
        #: ids with exactly one handler (the common case of ``dispatch``)
        self._solo: dict[tuple[int, bool], FrameHandler] = {}
        #: ``bus.state`` is python-can's base property, which always answers ACTIVE: the
        #: per-poll state check can tell nothing and is skipped
        self._static_state = getattr(type(bus), "state", None) is can.BusABC.state

    # -- registration --------------------------------------------------------------
    def add(self, handler: FrameHandler) -> None:
        """Register a driver for its arbitration ids.

        Several handlers may share an id (e.g. AK replies all on the master id 0): a frame
        goes to the first whose ``claims(msg)`` is true, else to the first registered (which
        counts it as not its own).
        """
        with self._lock:
            for key in handler.arbitration_ids():
                lst = self._handlers.setdefault(key, [])
                if handler not in lst:
                    lst.append(handler)
                if len(lst) == 1:
                    self._solo[key] = lst[0]
                else:
                    self._solo.pop(key, None)

    # -- events --------------------------------------------------------------------
    def emit(self, event: HwEvent) -> None:
        with self._lock:
            if len(self._events) == self._events.maxlen:
                self.counters.events_dropped += 1
            self._events.append(event)

    def drain_events(self) -> list[HwEvent]:
        """Events of the node itself (bus errors, unknown ids, reader failures), oldest first."""
        with self._lock:
            out = list(self._events)
            self._events.clear()
        return out

    # -- sending -------------------------------------------------------------------
    def send(self, frame: Frame | can.Message, now_s: float) -> bool:
        """Send one frame now. Returns ``True`` when the bus accepted it.

        Raises
        ------
        BusError
            The bus refused the frame (``send_errors="raise"``) or the node is closed.
        """
        if self._closed:
            raise BusError("node is closed")
        if type(frame) is Frame:
            # Frame.to_message(now_s), without the call and its lazy import
            msg = can.Message(timestamp=now_s, arbitration_id=frame.arbitration_id,
                              is_extended_id=frame.is_extended_id, data=frame.data,
                              dlc=len(frame.data))
        elif isinstance(frame, Frame):
            msg = frame.to_message(now_s)
        else:
            msg = frame
        try:
            self.bus.send(msg, timeout=0)
        except (can.CanError, OSError) as err:
            with self._lock:
                self.counters.tx_errors += 1
                code = (getattr(err, "errno", None) or getattr(err, "error_code", None)
                        or getattr(err.__cause__, "errno", None))  # python-can wraps OSError
                if code in (errno.ENETDOWN, errno.ENODEV):
                    self.bus_off = True
                    self.emit(HwEvent(EventKind.BUS_OFF, now_s, "bus", str(err)))
                self.emit(HwEvent(EventKind.TX_FAILED, now_s, "bus",
                                  f"0x{msg.arbitration_id:X}: {err}"))
            if self.send_errors == "raise":
                raise BusError(f"send of 0x{msg.arbitration_id:X} failed: {err}") from err
            return False
        self.counters.tx_frames += 1
        self._tx_ids.add((msg.arbitration_id, bool(msg.is_extended_id)))
        if self.listeners:
            copy = can.Message(timestamp=now_s, arbitration_id=msg.arbitration_id,
                               is_extended_id=msg.is_extended_id, data=msg.data, dlc=msg.dlc,
                               is_rx=False, channel=msg.channel)
            self._to_listeners(copy)
        return True

    def _to_listeners(self, msg: can.Message) -> None:
        for lst in self.listeners:
            try:
                lst.on_message_received(msg)
            except Exception as err:  # a broken logger must not stop the control path
                self.counters.handler_errors += 1
                self.emit(HwEvent(EventKind.HANDLER_FAILED, msg.timestamp, "listener",
                                  repr(err)))

    # -- receiving -----------------------------------------------------------------
    def dispatch(self, msg: can.Message, now_s: float) -> None:
        """Hand one received frame to its driver (or count it); never raises."""
        with self._lock:
            self._deliver(msg, now_s)

    def _deliver(self, msg: can.Message, now_s: float) -> None:
        """:meth:`dispatch` with the node's lock held (``poll`` holds it over a drain)."""
        self.counters.rx_frames += 1
        if msg.is_error_frame:
            self.counters.error_frames += 1
            self.emit(HwEvent(EventKind.ERROR_FRAME, now_s, "bus",
                              f"error class 0x{msg.arbitration_id:X}",
                              code=msg.arbitration_id))
            if msg.arbitration_id & CAN_ERR_BUSOFF:
                self.bus_off = True
                self.emit(HwEvent(EventKind.BUS_OFF, now_s, "bus", "bus-off error frame"))
            elif msg.arbitration_id & CAN_ERR_RESTARTED:
                self.bus_off = False
            return
        if msg.is_remote_frame:
            self.counters.remote_frames += 1
            return
        key = (msg.arbitration_id, bool(msg.is_extended_id))
        handler = self._solo.get(key)  # the one handler of the id (the common case)
        if handler is None:
            handlers = self._handlers.get(key)
            if handlers:
                handler = next((h for h in handlers if h.claims(msg)), handlers[0])
            elif key in self._tx_ids:
                self.counters.echo_frames += 1
            else:
                self.counters.unknown_id += 1
        if handler is not None:
            try:
                handler.on_frame(msg, now_s)
            except Exception as err:  # a driver bug must not stop reception
                self.counters.handler_errors += 1
                self.emit(HwEvent(EventKind.HANDLER_FAILED, now_s, handler.name, repr(err)))
        if self.listeners:  # after the driver: a listener sees the state already updated
            copy = can.Message(timestamp=now_s, arbitration_id=msg.arbitration_id,
                               is_extended_id=msg.is_extended_id, data=msg.data,
                               dlc=msg.dlc, is_rx=True, channel=msg.channel)
            self._to_listeners(copy)

    def _check_state(self, now_s: float) -> None:
        try:
            state = self.bus.state
        except (NotImplementedError, can.CanError, OSError):
            return
        if state == can.BusState.ERROR and not self.bus_off:
            self.bus_off = True
            self.emit(HwEvent(EventKind.BUS_OFF, now_s, "bus", "bus state ERROR"))

    def poll(self, now_s: float, max_frames: int | None = None) -> int:
        """Non-threaded mode: receive every frame waiting (``recv(timeout=0)``) and dispatch
        it, stamped ``now_s``. Returns the number of frames taken off the bus.

        Raises
        ------
        BusError
            The bus failed to receive (after counting it), or the node runs a reader thread,
            or a :meth:`prefetch` since the last poll failed (its error, raised here once).
        """
        if self._reader_thread is not None:
            raise BusError("poll() while the reader thread runs; use check()")
        deferred = self._deferred
        if deferred is not None:
            self._deferred = None
            raise deferred
        udp = self._udp
        if udp is not None and self.bus.filters:
            udp = None  # python-can applies the filters in its recv
        recv = self.bus.recv
        deliver = self._deliver
        counters = self.counters
        limit = -1 if max_frames is None else max(0, max_frames)
        n = 0
        # the lock (re-entrant, as ``dispatch`` takes it) is held over the whole drain
        # instead of once per frame: every handler still runs with it held, and neither
        # receive blocks
        with self._lock:
            while n != limit:
                try:
                    msg = recv(timeout=0) if udp is None else udp.receive(now_s)
                except (can.CanError, OSError) as err:
                    counters.rx_errors += 1
                    self.emit(HwEvent(EventKind.RX_FAILED, now_s, "bus", repr(err)))
                    raise BusError(f"receive failed: {err}") from err
                if msg is None:
                    break
                n += 1
                deliver(msg, now_s)
        if not self._static_state:
            self._check_state(now_s)
        return n

    def prefetch(self, now_s: float, max_frames: int = 4) -> int:
        """``poll(now_s, max_frames)`` for the idle part of a control period (the loop's
        ``idle`` hook, called back to back while it waits).

        Up to ``max_frames`` frames waiting now are received and dispatched, stamped
        ``now_s``: when they were actually taken off the bus, so the age of the data a driver
        holds is, if anything, larger than if the next tick's ``poll`` had stamped them. The
        bound (default 4, one period's traffic of the exoskeleton) keeps one call short so it
        cannot push the next release late by much; the tick's own ``poll`` drains whatever is
        left. Never raises: a receive failure is kept and raised by the next :meth:`poll`, in
        the controller's tick, exactly as if that poll had failed; until then ``prefetch``
        receives nothing more. A no-op while a reader thread runs or after :meth:`close`.
        Returns the number of frames taken off the bus.
        """
        if self._reader_thread is not None or self._deferred is not None or self._closed:
            return 0
        try:
            return self.poll(now_s, max_frames)
        except BusError as err:
            self._deferred = err
            return 0

    # -- threaded mode -------------------------------------------------------------
    def start(self, clock: Callable[[], float], *, recv_timeout_s: float = 0.01) -> None:
        """Start the reader thread; ``clock()`` stamps frames (e.g. ``MonotonicClock().now``)."""
        if self._reader_thread is not None:
            raise BusError("reader thread already running")
        self._stop.clear()
        t = threading.Thread(target=self._reader, args=(clock, recv_timeout_s),
                             name="exo_codmp-can-reader", daemon=True)
        self._reader_thread = t
        t.start()

    def _reader(self, clock: Callable[[], float], recv_timeout_s: float) -> None:
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=recv_timeout_s)
                if msg is not None:
                    self.dispatch(msg, clock())
            except Exception as err:  # captured for check(); reception goes on
                if self._stop.is_set():
                    break
                with self._lock:
                    self.counters.rx_errors += 1
                    if self._failure is None:
                        self._failure = err
                now = 0.0
                try:
                    now = clock()
                except Exception:  # pragma: no cover - a broken clock
                    pass
                self.emit(HwEvent(EventKind.RX_FAILED, now, "bus", repr(err)))
                self._stop.wait(recv_timeout_s)  # back off, do not spin on a dead bus

    def check(self) -> None:
        """Re-raise in the caller's thread the first reader failure since the last check.

        Raises
        ------
        BusError
            Wrapping the exception the reader thread caught.
        """
        with self._lock:
            err, self._failure = self._failure, None
        if err is not None:
            raise BusError(f"CAN reader failed: {err!r}") from err

    @property
    def running(self) -> bool:
        return self._reader_thread is not None and self._reader_thread.is_alive()

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop the reader thread (no-op if not running)."""
        t = self._reader_thread
        if t is None:
            return
        self._stop.set()
        t.join(timeout_s)
        self._reader_thread = None

    # -- lifetime ------------------------------------------------------------------
    def close(self) -> None:
        """Stop the reader, stop listeners, and shut the bus down if owned. Idempotent."""
        if self._closed:
            return
        self.stop()
        self._closed = True
        for lst in self.listeners:
            try:
                lst.stop()
            except Exception:
                self.counters.handler_errors += 1
        if self._udp is not None:
            self._udp.close()
        if self.owns_bus:
            self.bus.shutdown()

    def __enter__(self) -> CanNode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
