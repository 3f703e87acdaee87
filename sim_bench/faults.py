"""Fault injection between the emulated devices and the bus.

Every fault is a :class:`FaultSpec` ``(kind, start_s, end_s, params)`` active on the half-open
window ``[start_s, end_s)`` of bench time. The :class:`FaultLink` is the only path frames take
between the bus and the emulated devices, in both directions, so every fault is visible ON THE
BUS (to the controller and to any other bus opened on the same channel):

``frame_loss``      drop ``percent`` % of frames (seeded), ``direction`` both|to_device|to_host
``latency``         delay frames by ``latency_ms`` plus uniform ``[0, jitter_ms)`` (seeded); the
                    order of frames in one direction is kept (a CAN bus is a FIFO per sender)
``bus_silence``     nothing delivered in either direction
``bus_off``         one error frame ``CAN_ERR_BUSOFF`` at the start, then silence, then one
                    error frame ``CAN_ERR_RESTARTED`` at the end (the SocketCAN convention: what a
                    host's bus reports; :attr:`Bench.bus_state` is ``can.BusState.ERROR`` meanwhile)
``error_frames``    error frames (``is_error_frame``, id ``CAN_ERR_PROT | CAN_ERR_BUSERROR``) at
                    ``rate_hz``; traffic still flows
``actuator_reboot`` the actuator drops out at ``start_s`` (silent, torque off), and from ``end_s``
                    answers as freshly booted firmware (motor mode off, filters and setpoints zero)
``actuator_error``  the actuator reports error ``code`` (1 over-temperature, 2 over-current, ...)
                    in every reply and applies no torque during the window
``sensor_stuck``    sensor ``sensor`` repeats the values it had at ``start_s``; ``counter``
                    ``frozen`` (default: the whole frame repeated) or ``running`` (the
                    frame counter still advances: a live firmware with a frozen ADC)
``sensor_nan``      sensor ``sensor`` reports NaN for ``signal`` (or every signal)
``sensor_spike``    sensor ``sensor`` adds ``magnitude`` (SI units of the signal) to ``signal``
``wrong_dlc``       frames of ``target`` (``actuator`` or a sensor name) are cut/padded to ``dlc``
``unknown_id``      frames with ``arbitration_id`` (DLC ``dlc``) injected at ``rate_hz``
``device_silent``   nothing from ``target`` (``actuator`` or a sensor name) reaches the bus: a
                    device still booting or unplugged (``start_s = 0``: its first frame delayed
                    to ``end_s``); frames to it still arrive

Randomness: each fault has its own generator ``numpy.random.default_rng([seed, index])``, so a
run is byte-identical for a seed, and adding a fault does not change another fault's draws.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import can
import numpy as np
from mypy_extensions import mypyc_attr

from exo_codmp.errors import InputError
from exo_codmp.userfiles import is_finite_number

__all__ = [
    "CAN_ERR_BUSERROR",
    "CAN_ERR_BUSOFF",
    "CAN_ERR_PROT",
    "CAN_ERR_RESTARTED",
    "FAULT_KINDS",
    "FaultLink",
    "FaultSpec",
    "LinkCounters",
]

# linux/can/error.h error classes (in the error frame's arbitration id).
CAN_ERR_PROT = 0x00000008
CAN_ERR_BUSOFF = 0x00000040
CAN_ERR_BUSERROR = 0x00000080
CAN_ERR_RESTARTED = 0x00000100

_DIRECTIONS = ("both", "to_device", "to_host")

# kind -> {param: (type, default or REQUIRED)}
_REQUIRED = object()
FAULT_KINDS: dict[str, dict[str, tuple[type | tuple[type, ...], Any]]] = {
    "frame_loss": {"percent": ((int, float), _REQUIRED), "direction": (str, "both")},
    "latency": {"latency_ms": ((int, float), _REQUIRED), "jitter_ms": ((int, float), 0.0),
                "direction": (str, "both")},
    "bus_silence": {},
    "bus_off": {},
    "error_frames": {"rate_hz": ((int, float), 100.0)},
    "actuator_reboot": {},
    "actuator_error": {"code": (int, 1)},
    "sensor_stuck": {"sensor": (str, _REQUIRED), "counter": (str, "frozen")},
    "sensor_nan": {"sensor": (str, _REQUIRED), "signal": (str, "")},
    "sensor_spike": {"sensor": (str, _REQUIRED), "signal": (str, _REQUIRED),
                     "magnitude": ((int, float), _REQUIRED)},
    "wrong_dlc": {"target": (str, "actuator"), "dlc": (int, _REQUIRED)},
    "unknown_id": {"arbitration_id": (int, 0x7AB), "rate_hz": ((int, float), 50.0),
                   "dlc": (int, 8)},
    "device_silent": {"target": (str, "actuator")},
}


@mypyc_attr(native_class=False)  # a config: its own checks name the key
@dataclass(frozen=True)
class FaultSpec:
    """One fault on the window ``[start_s, end_s)``; ``params`` per :data:`FAULT_KINDS`."""

    kind: str
    start_s: float
    end_s: float
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise InputError(f"unknown fault kind {self.kind!r} (known: "
                             f"{', '.join(sorted(FAULT_KINDS))})", key="kind")
        for name in ("start_s", "end_s"):
            value = getattr(self, name)
            if not is_finite_number(value) or value < 0:
                raise InputError(f"must be a finite number >= 0, got {value!r}", key=name)
        if not self.end_s > self.start_s:
            raise InputError("must be > start_s", key="end_s")
        schema = FAULT_KINDS[self.kind]
        full: dict[str, Any] = {}
        for name in self.params:
            if name not in schema:
                raise InputError(f"unknown parameter for {self.kind} (known: "
                                 f"{', '.join(sorted(schema)) or 'none'})", key=f"params.{name}")
        for name, (typ, default) in schema.items():
            if name in self.params:
                value = self.params[name]
                if isinstance(value, bool) or not isinstance(value, typ):
                    raise InputError(f"wrong type {type(value).__name__}", key=f"params.{name}")
                if isinstance(value, (int, float)) and not is_finite_number(value):
                    raise InputError("must be finite", key=f"params.{name}")
                full[name] = value
            elif default is _REQUIRED:
                raise InputError(f"required for {self.kind}", key=f"params.{name}")
            else:
                full[name] = default
        _check_ranges(self.kind, full)
        object.__setattr__(self, "params", full)

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "start_s": self.start_s, "end_s": self.end_s,
                "params": dict(self.params)}


def _check_ranges(kind: str, p: dict[str, Any]) -> None:
    def bad(name: str, why: str) -> InputError:
        return InputError(why, key=f"params.{name}")

    if kind == "sensor_stuck" and p["counter"] not in ("frozen", "running"):
        raise bad("counter", "must be frozen or running")
    if "direction" in p and p["direction"] not in _DIRECTIONS:
        raise bad("direction", f"must be one of {', '.join(_DIRECTIONS)}")
    if kind == "frame_loss" and not 0.0 <= p["percent"] <= 100.0:
        raise bad("percent", "must be in [0, 100]")
    if kind == "latency" and (p["latency_ms"] < 0 or p["jitter_ms"] < 0):
        raise bad("latency_ms", "latency and jitter must be >= 0")
    if "rate_hz" in p and not 0.0 < p["rate_hz"] <= 10000.0:
        raise bad("rate_hz", "must be in (0, 10000]")
    if kind == "actuator_error" and not 1 <= p["code"] <= 255:
        raise bad("code", "must be in [1, 255]")
    if "dlc" in p and not 0 <= p["dlc"] <= 8:
        raise bad("dlc", "must be in [0, 8]")
    if kind == "unknown_id" and not 0 <= p["arbitration_id"] <= 0x7FF:
        raise bad("arbitration_id", "must be an 11-bit id")


@dataclass
class LinkCounters:
    """What the link did, per direction."""

    to_device_in: int = 0
    to_device_out: int = 0
    to_host_in: int = 0
    to_host_out: int = 0
    dropped_loss: int = 0
    dropped_silence: int = 0
    delayed: int = 0
    dlc_altered: int = 0
    injected: int = 0
    error_frames: int = 0


class FaultLink:
    """The fault-injecting link between devices and bus (both directions).

    Frames enter with :meth:`to_device` / :meth:`to_host` stamped with their send time and leave
    with :meth:`pop_due` once their delivery time has come. :meth:`spontaneous` yields the frames
    the link itself produces (error frames, unknown ids) in a time interval.
    """

    def __init__(self, faults: Sequence[FaultSpec], seed: int) -> None:
        self.faults = tuple(faults)
        self._rngs = [np.random.default_rng([int(seed), i]) for i in range(len(self.faults))]
        self._queue: list[tuple[float, int, str, can.Message, str]] = []
        self._seq = 0
        self._last_due = {"to_device": 0.0, "to_host": 0.0}
        self._next_spont = [f.start_s for f in self.faults]
        self._bus_off_marks: set[tuple[int, str]] = set()
        self.counters = LinkCounters()
        self._by_kind: dict[str, list[FaultSpec]] = {k: [] for k in FAULT_KINDS}
        for f in self.faults:
            self._by_kind[f.kind].append(f)
        self._silencers = self._by_kind["bus_silence"] + self._by_kind["bus_off"]
        self._traffic = [(i, f) for i, f in enumerate(self.faults)
                         if f.kind in ("frame_loss", "latency", "wrong_dlc")]
        # the faults that act on frames in the link (everything else acts on the devices)
        self._in_the_way = [f for f in self.faults if f.kind in (
            "frame_loss", "latency", "wrong_dlc", "bus_silence", "bus_off", "device_silent")]
        self._mute = self._by_kind["device_silent"]

    # -- queries ------------------------------------------------------------------------------
    def active(self, kind: str, t_s: float) -> list[FaultSpec]:
        """Faults of ``kind`` active at ``t_s``."""
        faults = self._by_kind[kind]
        return [f for f in faults if f.start_s <= t_s < f.end_s] if faults else []

    def silent(self, t_s: float) -> bool:
        """Bus silence or bus-off: nothing delivered in either direction."""
        for f in self._silencers:
            if f.start_s <= t_s < f.end_s:
                return True
        return False

    def bus_off(self, t_s: float) -> bool:
        return any(f.start_s <= t_s < f.end_s for f in self._by_kind["bus_off"])

    def passthrough(self, t0_s: float, t1_s: float) -> bool:
        """True when every frame entering in ``[t0_s, t1_s]`` would leave unchanged as soon as
        :meth:`pop_due` is next called: the queue is empty and no loss, latency, wrong-DLC,
        silence or bus-off window overlaps the interval (padded by 1 ns). Then a caller may
        count each frame with :meth:`direct_to_device` / :meth:`direct_to_host` and hand it
        on at once, instead of :meth:`to_device` / :meth:`to_host` and :meth:`pop_due`: the
        same frames, due times, order and counters.

        Why it is the same: with an empty queue, every frame queued so far had its due time
        <= ``t0_s + 1e-12`` (the last :meth:`pop_due`); without those faults a frame entering
        at ``t`` gets ``due = max(t, last due of its direction)`` (what the ``direct_*``
        methods return), is not dropped, and the queue pops frames in entry order."""
        if self._queue:
            return False
        lo, hi = t0_s - 1e-9, t1_s + 1e-9
        for f in self._in_the_way:
            if f.start_s <= hi and lo < f.end_s:
                return False
        return True

    def direct_to_device(self, t_s: float) -> float:
        """A frame from the bus entering at ``t_s`` and leaving at once (only while
        :meth:`passthrough` holds): counted in and out; returns its due time."""
        c = self.counters
        c.to_device_in += 1
        c.to_device_out += 1
        last = self._last_due
        due = last["to_device"]
        if t_s > due:
            last["to_device"] = due = t_s
        return due

    def direct_to_host(self, t_s: float, n: int = 1) -> float:
        """``n`` frames from the devices entering at ``t_s`` and leaving at once (only while
        :meth:`passthrough` holds): counted in and out; returns their due time (their
        stamp; the same for all: the first one's, which the others cannot precede)."""
        c = self.counters
        c.to_host_in += n
        c.to_host_out += n
        last = self._last_due
        due = last["to_host"]
        if t_s > due:
            last["to_host"] = due = t_s
        return due

    # -- traffic ------------------------------------------------------------------------------
    def _enqueue(self, direction: str, msg: can.Message, t_s: float, target: str) -> None:
        if self.silent(t_s):
            self.counters.dropped_silence += 1
            return
        if direction == "to_host":
            for f in self._mute:
                if f.params["target"] == target and f.start_s <= t_s < f.end_s:
                    self.counters.dropped_silence += 1
                    return
        due = t_s
        for i, f in self._traffic:
            if not f.start_s <= t_s < f.end_s:
                continue
            if f.kind == "frame_loss" and f.params["direction"] in ("both", direction):
                if self._rngs[i].random() * 100.0 < f.params["percent"]:
                    self.counters.dropped_loss += 1
                    return
            elif f.kind == "latency" and f.params["direction"] in ("both", direction):
                jitter = f.params["jitter_ms"]
                extra = self._rngs[i].random() * jitter if jitter > 0 else 0.0
                due += (f.params["latency_ms"] + extra) * 1e-3
                self.counters.delayed += 1
            elif f.kind == "wrong_dlc" and f.params["target"] == target:
                dlc = f.params["dlc"]
                data = bytes(msg.data[:dlc]).ljust(dlc, b"\x00")
                msg = can.Message(arbitration_id=msg.arbitration_id, data=data, dlc=dlc,
                                  is_extended_id=msg.is_extended_id, timestamp=msg.timestamp)
                self.counters.dlc_altered += 1
        due = max(due, self._last_due[direction])  # keep FIFO order per direction
        self._last_due[direction] = due
        self._seq += 1
        heapq.heappush(self._queue, (due, self._seq, direction, msg, target))

    def to_device(self, msg: can.Message, t_s: float) -> None:
        """A frame read from the bus at ``t_s``, on its way to the devices."""
        self.counters.to_device_in += 1
        self._enqueue("to_device", msg, t_s, "host")

    def to_host(self, msg: can.Message, t_s: float, target: str) -> None:
        """A frame a device (``target``: ``actuator`` or a sensor name) sent at ``t_s``."""
        self.counters.to_host_in += 1
        self._enqueue("to_host", msg, t_s, target)

    def next_due(self) -> float:
        return self._queue[0][0] if self._queue else math.inf

    def pop_due(self, t_s: float) -> list[tuple[float, str, can.Message]]:
        """Frames whose delivery time is <= ``t_s``: ``(due_s, direction, msg)`` in order.

        A frame that falls due inside a silence window is dropped then (it was on the wire).
        """
        out: list[tuple[float, str, can.Message]] = []
        while self._queue and self._queue[0][0] <= t_s + 1e-12:
            due, _, direction, msg, _ = heapq.heappop(self._queue)
            if self.silent(due):
                self.counters.dropped_silence += 1
                continue
            if direction == "to_device":
                self.counters.to_device_out += 1
            else:
                self.counters.to_host_out += 1
            out.append((due, direction, msg))
        return out

    def spontaneous(self, t0_s: float, t1_s: float) -> list[tuple[float, can.Message]]:
        """Frames the link itself puts on the bus in ``[t0_s, t1_s)``, in time order."""
        out: list[tuple[float, can.Message]] = []
        for i, f in enumerate(self.faults):
            if f.kind == "bus_off":
                for mark, t_mark, cls in ((0, f.start_s, CAN_ERR_BUSOFF),
                                          (1, f.end_s, CAN_ERR_RESTARTED)):
                    if t0_s <= t_mark < t1_s and (i, str(mark)) not in self._bus_off_marks:
                        self._bus_off_marks.add((i, str(mark)))
                        out.append((t_mark, _error_frame(cls, t_mark)))
                        self.counters.error_frames += 1
                continue
            if f.kind not in ("error_frames", "unknown_id"):
                continue
            period = 1.0 / f.params["rate_hz"]
            while self._next_spont[i] < t1_s and self._next_spont[i] < f.end_s:
                t = self._next_spont[i]
                self._next_spont[i] = t + period
                if t < t0_s or self.silent(t):
                    continue
                if f.kind == "error_frames":
                    out.append((t, _error_frame(CAN_ERR_PROT | CAN_ERR_BUSERROR, t)))
                    self.counters.error_frames += 1
                else:
                    dlc = f.params["dlc"]
                    data = bytes(int(b) for b in self._rngs[i].integers(0, 256, dlc))
                    out.append((t, can.Message(arbitration_id=f.params["arbitration_id"],
                                               data=data, dlc=dlc, is_extended_id=False,
                                               timestamp=t)))
                    self.counters.injected += 1
        out.sort(key=lambda item: item[0])
        return out


def _error_frame(error_class: int, t_s: float) -> can.Message:
    """A SocketCAN-style error frame (``linux/can/error.h``) carrying ``error_class``."""
    data = bytearray(8)
    if error_class & CAN_ERR_PROT:
        data[2] = 0x08  # CAN_ERR_PROT_BIT0: unable to send a dominant bit (bus error)
    return can.Message(arbitration_id=error_class, is_error_frame=True, data=bytes(data), dlc=8,
                       is_extended_id=False, timestamp=t_s)
