"""Actuator and sensor drivers on a :class:`~exo_codmp.hw.bus.CanNode`.

Drivers keep the latest decoded state with its receive time (the ``now_s`` the node was
polled with, or the reader thread's clock), judge staleness against a ``now_s`` the caller
passes, and count everything odd. Faults reported by devices (error byte, over-temperature,
sensor status flags) are state fields and queued :class:`~exo_codmp.hw.events.HwEvent`\\ s
that the caller reads with ``drain_events()``; nothing is raised in a receive path.
"""

from __future__ import annotations

import inspect
import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field

import can
from mypy_extensions import mypyc_attr

from exo_codmp.errors import ExoCodmpError, InputError
from exo_codmp.hw.bus import CanNode
from exo_codmp.hw.codec import (
    ActuatorCodec,
    ActuatorState,
    Frame,
    FrameError,
    SensorCodec,
    SensorReading,
    SensorSample,
    make_enter_motor_mode,
    make_exit_motor_mode,
    make_set_zero,
    reply_id,
)
from exo_codmp.hw.events import EventKind, HwEvent
from exo_codmp.hw.profiles import ActuatorProfile, SensorProfile

__all__ = [
    "ActuatorCounters",
    "ActuatorDriver",
    "ActuatorState",
    "DriverStateError",
    "EventKind",
    "HwEvent",
    "SensorCounters",
    "SensorDriver",
    "SensorSample",
    "SensorState",
]


#: can.Message's leading parameters, in order (python-can 4.x): positional calls are cheaper
_POSITIONAL = list(inspect.signature(can.Message.__init__).parameters)[1:9] == [
    "timestamp", "arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame",
    "channel", "dlc", "data"]


@mypyc_attr(native_class=False)  # an exception with a builtin base: a Python class
class DriverStateError(ExoCodmpError, RuntimeError):
    """A driver call that its state forbids (e.g. a command before enter_motor_mode)."""


@dataclass
class ActuatorCounters:
    """Monotonic counters of an :class:`ActuatorDriver`."""

    tx_commands: int = 0
    tx_special: int = 0
    replies: int = 0
    malformed: int = 0
    wrong_motor_id: int = 0
    dropped_replies: int = 0
    unsolicited_replies: int = 0
    clamped_commands: int = 0
    held_in_blackout: int = 0
    latency_last_s: float = math.nan
    latency_max_s: float = 0.0
    latency_sum_s: float = 0.0
    latency_count: int = 0

    @property
    def latency_mean_s(self) -> float:
        return self.latency_sum_s / self.latency_count if self.latency_count else math.nan


class _EventQueue:
    def __init__(self, maxlen: int) -> None:
        self._q: deque[HwEvent] = deque(maxlen=maxlen)
        self.dropped = 0

    def put(self, ev: HwEvent) -> None:
        if len(self._q) == self._q.maxlen:
            self.dropped += 1
        self._q.append(ev)

    def drain(self) -> list[HwEvent]:
        out = list(self._q)
        self._q.clear()
        return out


class ActuatorDriver:
    """One AK-series actuator in MIT mode on a :class:`CanNode`.

    Parameters
    ----------
    node:
        The node owning the bus; the driver registers itself for its reply id.
    profile:
        The actuator profile (ids, ranges, reply format, timing).
    motor_id:
        CAN id of the motor (default: the profile's ``default_motor_id``).
    reply_timeout_s:
        A sent frame without a reply for this long counts as a dropped reply (default:
        the profile's ``command_timeout_s``).
    max_events:
        Size of the driver's event queue.
    """

    def __init__(self, node: CanNode, profile: ActuatorProfile, *, motor_id: int | None = None,
                 reply_timeout_s: float | None = None, max_events: int = 256) -> None:
        self.node = node
        self.profile = profile
        self.motor_id = profile.default_motor_id if motor_id is None else motor_id
        if not 0 <= self.motor_id <= 0xFF:
            raise InputError(f"must be 0..255, got {self.motor_id}", key="motor_id")
        self.reply_timeout_s = (profile.command_timeout_s if reply_timeout_s is None
                                else reply_timeout_s)
        if not self.reply_timeout_s > 0:
            raise InputError("must be > 0", key="reply_timeout_s")
        self.name = f"{profile.name}#{self.motor_id}"
        self.counters = ActuatorCounters()
        #: the latest reply (None: no reply yet)
        self.latest: ActuatorState | None = None
        self.motor_mode = False
        self.error_code: int | None = None
        self.over_temperature = False
        self.last_command_s: float | None = None
        self._blackout_until = -math.inf
        self._pending: deque[float] = deque()
        self._events = _EventQueue(max_events)
        self._reply_key = (reply_id(profile, self.motor_id), profile.reply_extended)
        #: the profile's codec (both directions), built once
        self.codec = ActuatorCodec(profile)
        self._decode = self.codec.decode_reply
        self._cmd_id = profile.command_id_base + self.motor_id
        self._cmd_ext = profile.command_extended
        self._cmd_fast = type(self.motor_id) is int
        self._over_temp_c = profile.over_temperature_c
        node.add(self)

    @property
    def state(self) -> ActuatorState | None:
        """Latest reply (SI, exoskeleton convention) with its receive time; None before the
        first (the same object as :attr:`latest`)."""
        return self.latest

    # -- FrameHandler --------------------------------------------------------------
    def arbitration_ids(self) -> Iterable[tuple[int, bool]]:
        return [self._reply_key]

    def claims(self, msg: can.Message) -> bool:
        return len(msg.data) >= 1 and msg.data[0] == self.motor_id

    def on_frame(self, msg: can.Message, now_s: float) -> None:
        pending = self._pending
        timeout_s = self.reply_timeout_s
        latency: float | None = None
        if pending:  # the send this reply answers: the oldest one _expire keeps
            sent = pending[0]
            if not now_s - sent > timeout_s:
                latency = now_s - sent
            else:
                for sent in pending:
                    if not now_s - sent > timeout_s:
                        latency = now_s - sent
                        break
        try:
            rep = self._decode(msg.data, msg.arbitration_id, now_s, latency)
        except FrameError as err:
            self.counters.malformed += 1
            self._events.put(HwEvent(EventKind.MALFORMED_FRAME, now_s, self.name, str(err)))
            return
        if rep.motor_id != self.motor_id:
            self.counters.wrong_motor_id += 1
            self._events.put(HwEvent(EventKind.WRONG_MOTOR_ID, now_s, self.name,
                                     f"byte 0 = {rep.motor_id}, expected {self.motor_id}",
                                     code=rep.motor_id))
            return
        if pending and now_s - pending[0] > timeout_s:
            self._expire(now_s)
        c = self.counters
        if latency is not None:  # pending[0] is the send it answers
            pending.popleft()
            c.latency_last_s = latency
            if latency > c.latency_max_s:
                c.latency_max_s = latency
            c.latency_sum_s += latency
            c.latency_count += 1
        else:
            c.unsolicited_replies += 1
        c.replies += 1
        self.latest = rep
        error_code = rep.error_code
        if error_code is not None:
            if error_code != (self.error_code or 0):
                kind = EventKind.MOTOR_ERROR if error_code else EventKind.MOTOR_ERROR_CLEARED
                self._events.put(HwEvent(kind, now_s, self.name, str(rep.error_name),
                                         code=error_code))
            self.error_code = error_code
        temperature_c = rep.temperature_c
        if temperature_c is not None:
            hot = temperature_c >= self._over_temp_c
            if hot != self.over_temperature:
                kind = EventKind.OVER_TEMPERATURE if hot else EventKind.TEMPERATURE_OK
                self._events.put(HwEvent(kind, now_s, self.name,
                                         f"{temperature_c:g} degC (limit "
                                         f"{self.profile.over_temperature_c:g})"))
            self.over_temperature = hot

    # -- sending -------------------------------------------------------------------
    def _expire(self, now_s: float) -> None:
        while self._pending and now_s - self._pending[0] > self.reply_timeout_s:
            sent = self._pending.popleft()
            if sent < self._blackout_until:  # silence while zeroing is not a fault
                continue
            self.counters.dropped_replies += 1
            self._events.put(HwEvent(EventKind.REPLY_DROPPED, now_s, self.name,
                                     f"no reply to frame sent at {sent:.6f} s"))

    def _send(self, frame: Frame | can.Message, now_s: float) -> bool:
        # the send time is queued first: in threaded mode the reply may beat send()'s return
        pending = self._pending
        with self.node._lock:
            if pending and now_s - pending[0] > self.reply_timeout_s:
                self._expire(now_s)
            pending.append(now_s)
        ok = False
        try:
            ok = self.node.send(frame, now_s)
        finally:
            if not ok:
                with self.node._lock:
                    if self._pending and self._pending[-1] == now_s:
                        self._pending.pop()
        return ok

    def in_blackout(self, now_s: float) -> bool:
        """Whether the motor is in its post-zeroing silence (``zero_blackout_s``)."""
        return now_s < self._blackout_until

    def enter_motor_mode(self, now_s: float) -> bool:
        """Send "enter motor mode" (also the way to ask for a state reply). ``False`` if held
        (zeroing blackout) or the bus refused it with ``send_errors="count"``."""
        if self.in_blackout(now_s):
            self.counters.held_in_blackout += 1
            return False
        ok = self._send(make_enter_motor_mode(self.profile, self.motor_id), now_s)
        if ok:
            self.counters.tx_special += 1
            if not self.motor_mode:
                self.last_command_s = now_s
            self.motor_mode = True
        return ok

    def exit_motor_mode(self, now_s: float) -> bool:
        """Send "exit motor mode" (the motor goes limp)."""
        if self.in_blackout(now_s):
            self.counters.held_in_blackout += 1
            return False
        ok = self._send(make_exit_motor_mode(self.profile, self.motor_id), now_s)
        if ok:
            self.counters.tx_special += 1
            self.motor_mode = False
        return ok

    def set_zero(self, now_s: float) -> bool:
        """Send "set zero"; for ``zero_blackout_s`` commands are held and silence is expected
        (not a drop, not stale). Replies still in flight are forgiven."""
        if self.in_blackout(now_s):
            self.counters.held_in_blackout += 1
            return False
        with self.node._lock:
            self._pending.clear()
            previous, self._blackout_until = (self._blackout_until,
                                              now_s + self.profile.zero_blackout_s)
        ok = False
        try:
            ok = self.node.send(make_set_zero(self.profile, self.motor_id), now_s)
        finally:
            if not ok:  # not sent: no blackout to expect
                with self.node._lock:
                    self._blackout_until = previous
        if not ok:
            return False
        self.counters.tx_special += 1
        return True

    def command(self, now_s: float, *, p_rad: object, v_rad_s: object, kp: object,
                kd: object, tau_ff_nm: object) -> bool:
        """Send one MIT command (SI, exoskeleton convention; see ``make_command``).

        Returns ``False`` when held (zeroing blackout) or refused by the bus with
        ``send_errors="count"``.

        Raises
        ------
        DriverStateError
            Motor mode was not entered.
        CommandRangeError
            NaN/inf, or out of range under ``out_of_range = "refuse"``.
        BusError
            The bus refused the frame (``send_errors="raise"``).
        """
        if not self.motor_mode:
            raise DriverStateError(f"{self.name}: enter_motor_mode() before command()")
        if self.in_blackout(now_s):
            self.counters.held_in_blackout += 1
            return False
        frame = self.codec.encode_command(p_rad=p_rad, v_rad_s=v_rad_s, kp=kp, kd=kd,
                                          tau_ff_nm=tau_ff_nm, motor_id=self.motor_id)
        if frame.clamped:
            self.counters.clamped_commands += 1
        ok = self._send(frame, now_s)
        if ok:
            self.counters.tx_commands += 1
            self.last_command_s = now_s
        return ok

    def command_torque(self, now_s: float, tau_ff_nm: object) -> bool:
        """Pure torque mode: ``command(now_s, p_rad=0, v_rad_s=0, kp=0, kd=0,
        tau_ff_nm=tau_ff_nm)``, the same frame, checks and counters, with the four fixed
        fields encoded once (``ActuatorCodec.torque_only_data``; any torque it cannot vouch
        for goes through :meth:`command`)."""
        if not self.motor_mode:
            raise DriverStateError(f"{self.name}: enter_motor_mode() before command()")
        data = self.codec.torque_only_data(tau_ff_nm) if self._cmd_fast else None
        if data is None:
            return self.command(now_s, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0,
                                tau_ff_nm=tau_ff_nm)
        if now_s < self._blackout_until:  # in_blackout(now_s)
            self.counters.held_in_blackout += 1
            return False
        if _POSITIONAL:
            msg = can.Message(now_s, self._cmd_id, self._cmd_ext, False, False, None, 8, data)
        else:  # pragma: no cover - a python-can with another Message signature
            msg = can.Message(timestamp=now_s, arbitration_id=self._cmd_id,
                              is_extended_id=self._cmd_ext, data=data, dlc=8)
        ok = self._send(msg, now_s)
        if ok:
            self.counters.tx_commands += 1
            self.last_command_s = now_s
        return ok

    def watchdog_expired(self, now_s: float) -> bool:
        """Whether the firmware's command watchdog (``timing.command_timeout_s``) has run out:
        in motor mode with no command sent for longer than that, the firmware has zeroed its
        setpoints and gains (the joint is limp) until the next command."""
        if not self.motor_mode or self.last_command_s is None:
            return False
        return now_s - self.last_command_s > self.profile.command_timeout_s

    # -- reading -------------------------------------------------------------------
    def is_stale(self, now_s: float, timeout_s: float) -> bool:
        """True when no reply arrived within ``timeout_s`` before ``now_s`` (never during the
        zeroing blackout; after it the age counts from the blackout's end)."""
        if self.in_blackout(now_s):
            return False
        rec = self.latest
        if rec is None:
            return True
        ref = max(rec.rx_time_s, self._blackout_until)
        return now_s - ref > timeout_s

    def update(self, now_s: float) -> None:
        """Count replies overdue at ``now_s`` as dropped (also done on every send/reply)."""
        with self.node._lock:
            self._expire(now_s)

    def drain_events(self) -> list[HwEvent]:
        with self.node._lock:
            return self._events.drain()


#: A sensor's latest frame with its values by name (built when asked for): the codec's
#: :class:`~exo_codmp.hw.codec.SensorReading` with the receive time.
SensorState = SensorReading


@dataclass
class SensorCounters:
    frames: int = 0
    malformed: int = 0
    counter_gaps: int = 0
    lost_frames: int = 0  # sum of counter gaps
    flag_frames: dict[str, int] = field(default_factory=dict)


class SensorDriver:
    """A broadcasting sensor (see its profile) on a :class:`CanNode`."""

    def __init__(self, node: CanNode, profile: SensorProfile, *, max_events: int = 256) -> None:
        self.node = node
        self.profile = profile
        self.name = profile.name
        self.counters = SensorCounters()
        #: the latest valid frame, ``values`` in :attr:`value_names` order (None: none yet);
        #: :attr:`state` is the same with the values by name, built when asked for
        self.latest: SensorSample | None = None
        self._state: SensorState | None = None
        self._state_src: object = None
        self._events = _EventQueue(max_events)
        self._counter_mod = (1 << profile.signal(profile.counter_signal).bits
                             if profile.counter_signal is not None else 0)
        #: the profile's codec, built once
        self.codec = SensorCodec(profile)
        self._decode = self.codec.decode
        #: names of the entries of ``latest.values`` (every signal but the counter)
        self.value_names: tuple[str, ...] = self.codec.value_names
        node.add(self)

    @property
    def state(self) -> SensorState | None:
        """Latest valid frame (SI values by name, flags, counter, receive time); None
        before the first."""
        rec = self.latest
        if rec is None:
            return None
        if self._state_src is not self.latest:  # self.latest itself: see ActuatorDriver.state
            self._state = SensorState(dict(zip(self.value_names, rec.values, strict=True)),
                                      rec.flags, rec.counter, rec.rx_time_s)
            self._state_src = self.latest
        return self._state

    def value_index(self, name: str) -> int:
        """Position of signal ``name`` in ``latest.values`` (InputError if the profile has no
        such value signal)."""
        try:
            return self.value_names.index(name)
        except ValueError:
            raise InputError(f"sensor {self.name!r} has no value signal {name!r} "
                             f"(it has {list(self.value_names)})", key=name) from None

    def arbitration_ids(self) -> Iterable[tuple[int, bool]]:
        return [(self.profile.arbitration_id, self.profile.extended)]

    def claims(self, msg: can.Message) -> bool:
        return len(msg.data) == self.profile.dlc

    def on_frame(self, msg: can.Message, now_s: float) -> None:
        try:
            sample = self._decode(msg.data, msg.arbitration_id, now_s)
        except FrameError as err:
            self.counters.malformed += 1
            self._events.put(HwEvent(EventKind.MALFORMED_FRAME, now_s, self.name, str(err)))
            return
        prev = self.latest
        c = self.counters
        counter, flags = sample.counter, sample.flags
        if counter is not None and prev is not None and prev.counter is not None:
            gap = (counter - prev.counter - 1) % self._counter_mod
            if gap:
                c.counter_gaps += 1
                c.lost_frames += gap
                self._events.put(HwEvent(EventKind.COUNTER_GAP, now_s, self.name,
                                         f"{gap} frame(s) lost", code=gap))
        if flags:
            old = prev.flags if prev is not None else frozenset()
            if flags != old:
                for flag in sorted(flags - old):
                    self._events.put(HwEvent(EventKind.SENSOR_FLAG, now_s, self.name, flag))
            counts = c.flag_frames
            for flag in flags:
                counts[flag] = counts.get(flag, 0) + 1
        c.frames += 1
        self.latest = sample

    def is_stale(self, now_s: float, timeout_s: float) -> bool:
        """True when no valid frame arrived within ``timeout_s`` before ``now_s``."""
        rec = self.latest
        return rec is None or now_s - rec.rx_time_s > timeout_s

    def drain_events(self) -> list[HwEvent]:
        with self.node._lock:
            return self._events.drain()
