"""The fixed-rate loop: release a tick every period on an injected clock, measure it, stop cleanly.

One tick is released at ``t0 + k * period_s`` (k = 0, 1, ...). The loop waits for the
release on its :class:`~exo_codmp.runtime.clock.Clock` (a :class:`MonotonicClock` sleeps in
short chunks, then spins the last ~200 µs -- optionally calling an ``idle`` function such as
``CanNode.prefetch`` instead of idling; a :class:`SimulatedClock` jumps, which is how lockstep
runs go as fast as the computer allows), calls ``tick(t_s, dt_s)``, and records three figures
per tick in preallocated numpy buffers (no allocation per tick):

- ``lateness``: wake time minus release time, on the loop's clock;
- ``compute``: the tick's own duration, on the ``stopwatch`` (the wall clock by default, also in
  lockstep runs, so simulated runs still report what the tick costs);
- ``latency`` = lateness + compute: release to completion. A tick whose latency exceeds one
  period has missed its deadline (it finished after the next release). When the loop falls
  more than one whole period behind, the releases it could not serve are skipped (not queued
  up), and each skipped release also counts as a missed deadline.

For the duration of :meth:`FixedRateLoop.run` the garbage collector is collected, frozen and
disabled (a full collection in the loop costs 9-14 ms on this kind of machine), and optionally
the process is switched to ``SCHED_FIFO`` and its memory locked with ``mlockall``: tried,
recorded in :attr:`LoopResult.realtime`, never required. Everything is restored afterwards.
``SIGINT`` and ``SIGTERM`` (when the loop runs in the main thread) only set a flag; the loop
ends at the next tick boundary and the ``on_stop`` sequence runs (also after an exception in
the tick, before it propagates).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

import numpy as np

from exo_codmp.runtime.clock import Clock, MonotonicClock

__all__ = [
    "FixedRateLoop",
    "LoopResult",
    "RealtimeReport",
    "TickStats",
    "gc_frozen",
    "realtime_priority",
]

#: Buffer capacity when the run length is not known in advance: 2**20 ticks, 17.5 min at 1 kHz.
DEFAULT_CAPACITY = 1 << 20
#: Most ``idle`` calls in the catch-up before the first release (with CanNode.prefetch: 4000
#: frames, seconds of a rig's traffic).
CATCH_UP_CALLS = 1000

TickFunction = Callable[[float, float], object]
"""``tick(t_s, dt_s)``: ``t_s`` the wake time on the loop's clock (s), ``dt_s`` the nominal time
since the previous tick (one period, or more after skipped releases). The return value is
ignored; call :meth:`FixedRateLoop.request_stop` to end the loop."""


class TickStats:
    """Per-tick timing in preallocated buffers, with exact counters over the whole run.

    The buffers are a ring of ``capacity`` entries (the most recent ticks, used for the
    percentiles); ``ticks``, ``misses``, ``skipped`` and the maxima count every tick.

    Parameters
    ----------
    period_s:
        The loop period (s); a tick whose latency exceeds it is a deadline miss.
    capacity:
        Number of ticks kept for percentiles (float64 each, three buffers).
    """

    def __init__(self, period_s: float, capacity: int = DEFAULT_CAPACITY) -> None:
        if not (math.isfinite(period_s) and period_s > 0.0):
            raise ValueError(f"period_s must be a positive finite number, got {period_s!r}")
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity!r}")
        self.period_s = float(period_s)
        self.capacity = int(capacity)
        self.lateness_s = np.zeros(self.capacity)
        self.compute_s = np.zeros(self.capacity)
        self.latency_s = np.zeros(self.capacity)
        self.reset()

    def reset(self) -> None:
        """Forget every tick (the buffers are kept, not reallocated)."""
        self.ticks = 0
        self.misses = 0
        self.skipped = 0
        self.max_latency_s = 0.0
        self.max_compute_s = 0.0
        self.max_lateness_s = 0.0

    def record(self, lateness_s: float, compute_s: float) -> bool:
        """Store one tick; return True when it missed its deadline. Allocates nothing."""
        i = self.ticks % self.capacity
        latency = lateness_s + compute_s
        self.lateness_s[i] = lateness_s
        self.compute_s[i] = compute_s
        self.latency_s[i] = latency
        self.ticks += 1
        if latency > self.max_latency_s:
            self.max_latency_s = latency
        if compute_s > self.max_compute_s:
            self.max_compute_s = compute_s
        if lateness_s > self.max_lateness_s:
            self.max_lateness_s = lateness_s
        if latency > self.period_s:
            self.misses += 1
            return True
        return False

    def record_skipped(self, n: int) -> None:
        """Count ``n`` releases the loop could not serve (each a missed deadline)."""
        self.skipped += n
        self.misses += n

    @property
    def periods(self) -> int:
        """Releases due so far: ticks run plus releases skipped."""
        return self.ticks + self.skipped

    @property
    def miss_rate(self) -> float:
        """Missed deadlines per release (0 when nothing ran)."""
        return self.misses / self.periods if self.periods else 0.0

    def _window(self, buf: np.ndarray) -> np.ndarray:
        return buf[: min(self.ticks, self.capacity)]

    def summary(self) -> dict[str, Any]:
        """Figures in µs (percentiles over the kept window, maxima over the whole run).

        Returns
        -------
        dict
            ``ticks``, ``periods``, ``deadline_misses``, ``skipped_periods``, ``miss_rate``,
            ``tick_latency_us`` / ``compute_us`` / ``lateness_us`` each ``{median, p99, max}``.
        """

        def pct(buf: np.ndarray, mx: float) -> dict[str, float]:
            w = self._window(buf)
            if w.size == 0:
                return {"median": 0.0, "p99": 0.0, "max": 0.0}
            med, p99 = np.percentile(w, [50.0, 99.0])
            return {"median": float(med) * 1e6, "p99": float(p99) * 1e6, "max": mx * 1e6}

        return {
            "ticks": self.ticks,
            "periods": self.periods,
            "deadline_misses": self.misses,
            "skipped_periods": self.skipped,
            "miss_rate": self.miss_rate,
            "tick_latency_us": pct(self.latency_s, self.max_latency_s),
            "compute_us": pct(self.compute_s, self.max_compute_s),
            "lateness_us": pct(self.lateness_s, self.max_lateness_s),
        }


@dataclass(frozen=True)
class RealtimeReport:
    """What the real-time set-up achieved (every field recorded, nothing required)."""

    requested: bool
    sched_fifo: bool = False
    sched_priority: int = 0
    mlockall: bool = False
    gc_frozen: bool = False
    signals_handled: bool = False
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {
            "requested": self.requested,
            "sched_fifo": self.sched_fifo,
            "sched_priority": self.sched_priority,
            "mlockall": self.mlockall,
            "gc_frozen": self.gc_frozen,
            "signals_handled": self.signals_handled,
            "notes": list(self.notes),
        }


@dataclass(frozen=True)
class LoopResult:
    """The outcome of :meth:`FixedRateLoop.run`."""

    stop_reason: str
    stats: dict[str, Any]
    realtime: RealtimeReport
    t_start_s: float
    t_end_s: float
    wall_s: float  # wall time of the ticks (the stop sequence excluded: see extra)
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def realtime_factor(self) -> float:
        """Loop-clock time covered per wall-clock second (1 in real time, >> 1 in lockstep)."""
        return (self.t_end_s - self.t_start_s) / self.wall_s if self.wall_s > 0 else math.inf


@contextlib.contextmanager
def gc_frozen() -> Iterator[bool]:
    """Collect, freeze and disable the garbage collector for the block; restore it after.

    Yields True. Objects created before the block are moved to the permanent generation, so a
    collection could never have to traverse them; reference counting still frees everything
    acyclic, so a loop that allocates nothing per tick does not grow.
    """
    was_enabled = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield True
    finally:
        gc.unfreeze()
        if was_enabled:
            gc.enable()


_MCL_CURRENT = 1
_MCL_FUTURE = 2
_PR_SET_TIMERSLACK = 29
_PR_GET_TIMERSLACK = 30


def _libc() -> Any:
    name = ctypes.util.find_library("c")
    return ctypes.CDLL(name, use_errno=True)


@contextlib.contextmanager
def realtime_priority(priority: int = 50, lock_memory: bool = True) -> Iterator[dict[str, Any]]:
    """Try ``SCHED_FIFO`` at ``priority``, ``mlockall`` and a 1 ns timer slack; restore after.

    Yields a dict with ``sched_fifo`` (bool), ``sched_priority``, ``mlockall`` (bool),
    ``timer_slack_ns`` (when set) and ``notes`` (why something did not work). Never raises for
    lack of permission. The timer slack (Linux ``prctl``) makes ``sleep`` wake closer to its
    deadline, leaving less to spin.
    """
    out: dict[str, Any] = {"sched_fifo": False, "sched_priority": 0, "mlockall": False,
                           "notes": []}
    old_policy: int | None = None
    old_param: Any = None
    if hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_FIFO"):
        try:
            old_policy = os.sched_getscheduler(0)
            old_param = os.sched_getparam(0)
            lo = os.sched_get_priority_min(os.SCHED_FIFO)
            hi = os.sched_get_priority_max(os.SCHED_FIFO)
            prio = max(lo, min(hi, int(priority)))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            out["sched_fifo"] = True
            out["sched_priority"] = prio
        except OSError as err:
            old_policy = None
            out["notes"].append(f"SCHED_FIFO refused: {err.strerror or err}")
    else:
        out["notes"].append("SCHED_FIFO not available on this platform")
    libc: Any = None
    if lock_memory:
        try:
            libc = _libc()
            if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
                out["mlockall"] = True
            else:
                out["notes"].append(f"mlockall refused: {os.strerror(ctypes.get_errno())}")
        except (OSError, AttributeError) as err:
            out["notes"].append(f"mlockall unavailable: {err}")
    old_slack: int | None = None
    try:
        libc = libc if libc is not None else _libc()
        old_slack = int(libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0))
        if old_slack < 0 or libc.prctl(_PR_SET_TIMERSLACK, 1, 0, 0, 0) != 0:
            old_slack = None
        else:
            out["timer_slack_ns"] = 1
    except (OSError, AttributeError):
        old_slack = None
    try:
        yield out
    finally:
        if old_slack is not None and libc is not None:
            libc.prctl(_PR_SET_TIMERSLACK, old_slack, 0, 0, 0)
        if out["mlockall"] and libc is not None:
            libc.munlockall()
        if old_policy is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, old_policy, old_param)


class FixedRateLoop:
    """Run ``tick(t_s, dt_s)`` at a fixed rate on an injected clock until told to stop.

    Parameters
    ----------
    tick:
        Called once per release with the wake time ``t_s`` (s, loop clock) and the nominal
        elapsed time ``dt_s`` (s): one period, or ``n`` periods after ``n - 1`` skipped releases.
    rate_hz:
        Release rate (Hz), 1000 by default.
    clock:
        Schedules the releases; :class:`MonotonicClock` (default) or a simulated clock.
    stopwatch:
        Measures the tick's compute time; ``time.perf_counter`` by default (also in lockstep).
        With the default clock and stopwatch both are the same time base.
    on_stop:
        The stop sequence ``on_stop(reason)``: runs once after the last tick, whatever ended the
        loop (duration, max ticks, :meth:`request_stop`, a signal, an exception in the tick).
    capacity:
        Tick-statistics buffer length; defaults to the run length when ``duration_s`` or
        ``max_ticks`` bound it, else :data:`DEFAULT_CAPACITY`.
    realtime:
        Try ``SCHED_FIFO`` (priority ``rt_priority``) and ``mlockall`` during the run.
    freeze_gc:
        Collect, freeze and disable the garbage collector during the run (default True).
    handle_signals:
        Install SIGINT/SIGTERM handlers that request a stop (main thread only; restored after).
    idle:
        Optional ``idle(now_s)`` called while the loop waits for the next release, e.g. a
        CAN node's :meth:`~exo_codmp.hw.CanNode.prefetch` so the frames that arrived during
        the period are received and decoded before the release instead of inside the next
        tick. With a clock that has ``sleep_until_polling`` (:class:`MonotonicClock`) it is
        called back to back in the spin window until ``idle_guard_s`` before the release;
        with any other clock, once before each wait. Its work is not part of a tick's
        latency, but a call that runs past the release makes the tick late (lateness).
        Before the first release it is also called back to back until it returns a falsy
        value (nothing left to do; at most :data:`CATCH_UP_CALLS` times), so what arrived
        during the set-up does not land in the first tick.
    idle_guard_s:
        No ``idle`` call starts later than this before a release (s; default 50 µs).
    """

    def __init__(
        self,
        tick: TickFunction,
        *,
        rate_hz: float = 1000.0,
        clock: Clock | None = None,
        stopwatch: Callable[[], float] | None = None,
        on_stop: Callable[[str], object] | None = None,
        capacity: int | None = None,
        realtime: bool = False,
        rt_priority: int = 50,
        freeze_gc: bool = True,
        handle_signals: bool = True,
        idle: Callable[[float], object] | None = None,
        idle_guard_s: float = 50e-6,
    ) -> None:
        if not (math.isfinite(rate_hz) and 0.0 < rate_hz <= 100_000.0):
            raise ValueError(f"rate_hz must be in (0, 100000], got {rate_hz!r}")
        self.tick = tick
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.clock: Clock = MonotonicClock() if clock is None else clock
        self.stopwatch = time.perf_counter if stopwatch is None else stopwatch
        self.on_stop = on_stop
        self.capacity = capacity
        self.realtime = bool(realtime)
        self.rt_priority = int(rt_priority)
        self.freeze_gc = bool(freeze_gc)
        self.handle_signals = bool(handle_signals)
        if not (math.isfinite(idle_guard_s) and idle_guard_s >= 0.0):
            raise ValueError(f"idle_guard_s must be a finite number >= 0, got {idle_guard_s!r}")
        self.idle = idle
        self.idle_guard_s = float(idle_guard_s)
        self._stop_reason: str | None = None
        self.signals_received = 0
        self.stats = TickStats(self.period_s, capacity or 1)

    # ------------------------------------------------------------------ stopping
    def request_stop(self, reason: str = "requested") -> None:
        """Ask the loop to end after the current tick (safe from a tick or a signal handler)."""
        if self._stop_reason is None:
            self._stop_reason = reason

    @property
    def stop_requested(self) -> bool:
        return self._stop_reason is not None

    @property
    def stop_reason(self) -> str | None:
        """Why a stop was requested (the first reason given), or None."""
        # read through here, not as ``self._stop_reason`` right after run() reset it: mypy
        # (and with it the compiled core) would still take it for the None assigned there
        return self._stop_reason

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        # Only a flag (and a count): the loop notices it at the next tick boundary; a stop
        # sequence may check ``signals_received > 1`` to cut itself short.
        self.signals_received += 1
        self.request_stop(f"signal {signal.Signals(signum).name}")

    # ------------------------------------------------------------------ running
    def run(self, *, duration_s: float | None = None, max_ticks: int | None = None) -> LoopResult:
        """Run until ``duration_s`` of loop-clock time, ``max_ticks`` ticks, or a stop request.

        Returns
        -------
        LoopResult
            The stop reason, :meth:`TickStats.summary`, the real-time report and the time span.
        """
        if duration_s is not None and not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f"duration_s must be a finite number >= 0, got {duration_s!r}")
        if max_ticks is not None and max_ticks < 0:
            raise ValueError(f"max_ticks must be >= 0, got {max_ticks!r}")
        n_bound: int | None = None
        bound_reason = "max_ticks"
        if duration_s is not None:
            n_bound = math.floor(duration_s * self.rate_hz + 1e-9)
            bound_reason = "duration"
        if max_ticks is not None and (n_bound is None or max_ticks < n_bound):
            n_bound = max_ticks
            bound_reason = "max_ticks"
        cap = self.capacity or (max(1, n_bound) if n_bound is not None else DEFAULT_CAPACITY)
        if cap != self.stats.capacity:
            self.stats = TickStats(self.period_s, cap)
        else:
            self.stats.reset()
        self._stop_reason = None
        self.signals_received = 0

        notes: list[str] = []
        old_handlers: dict[int, Any] = {}
        signals_ok = False
        if self.handle_signals:
            if threading.current_thread() is threading.main_thread():
                for sig in (signal.SIGINT, signal.SIGTERM):
                    old_handlers[sig] = signal.signal(sig, self._on_signal)
                signals_ok = True
            else:
                notes.append("signal handlers not installed: loop not in the main thread")

        rt_info: dict[str, Any] = {"sched_fifo": False, "sched_priority": 0, "mlockall": False,
                                   "notes": []}
        wall0 = time.perf_counter()
        wall_ticks = 0.0
        t_start = self.clock.now()
        t_end = t_start
        exc: BaseException | None = None
        with contextlib.ExitStack() as stack:
            if self.realtime:
                rt_info = stack.enter_context(realtime_priority(self.rt_priority))
            frozen = stack.enter_context(gc_frozen()) if self.freeze_gc else False
            if self.idle is not None:
                self._catch_up(self.idle)
            t_start = self.clock.now()  # after the set-up (gc.collect takes milliseconds)
            wall0 = time.perf_counter()
            try:
                t_end = self._run_ticks(t_start, n_bound)
            except BaseException as err:  # the stop sequence must run whatever happened
                exc = err
                self.request_stop(f"exception: {type(err).__name__}: {err}")
                t_end = self.clock.now()
            wall_ticks = time.perf_counter() - wall0
            reason = self.stop_reason or bound_reason
            try:
                # still with the signal handlers (a second signal only sets the flag again)
                # and the real-time settings: the stop sequence keeps ticking
                if self.on_stop is not None:
                    self.on_stop(reason)
            except BaseException as err:
                if exc is None:
                    exc = err
                else:
                    err.__cause__ = exc
                    exc = err
            finally:
                for signum, handler in old_handlers.items():
                    signal.signal(signum, handler)
        if exc is not None:
            raise exc
        report = RealtimeReport(
            requested=self.realtime,
            sched_fifo=bool(rt_info["sched_fifo"]),
            sched_priority=int(rt_info["sched_priority"]),
            mlockall=bool(rt_info["mlockall"]),
            gc_frozen=bool(frozen),
            signals_handled=signals_ok,
            notes=tuple(notes + list(rt_info["notes"])),
        )
        stop_wall = time.perf_counter() - wall0 - wall_ticks
        return LoopResult(reason, self.stats.summary(), report, t_start, t_end, wall_ticks,
                          extra={"stop_sequence_wall_s": stop_wall})

    def _catch_up(self, idle: Callable[[float], object]) -> None:
        """Before the first release: call ``idle`` back to back until it reports nothing done
        (a falsy return, e.g. :meth:`~exo_codmp.hw.CanNode.prefetch` taking no frame), at
        most :data:`CATCH_UP_CALLS` times. What arrived during the set-up (the frames of the
        milliseconds ``gc.collect`` takes) is handled here instead of in the first tick,
        which would otherwise start with a backlog (measured over udp_multicast: a first
        tick of 1.5-3.3 ms, nearly all of it draining that backlog)."""
        now = self.clock.now
        for _ in range(CATCH_UP_CALLS):
            if not idle(now()):
                return

    def _run_ticks(self, t0: float, n_bound: int | None) -> float:
        clock = self.clock
        now = clock.now
        sleep_until = clock.sleep_until
        watch = self.stopwatch
        tick = self.tick
        stats = self.stats
        period = self.period_s
        idle = self.idle
        guard = self.idle_guard_s
        polling = getattr(clock, "sleep_until_polling", None) if idle is not None else None
        k = 0
        prev_k = -1
        while self._stop_reason is None and (n_bound is None or k < n_bound):
            release = t0 + k * period
            if idle is None:
                sleep_until(release)
            elif polling is not None:
                polling(release, idle, guard)
            else:
                idle(now())
                sleep_until(release)
            t_wake = now()
            lateness = t_wake - release
            if lateness < 0.0:  # a clock that woke early: treat as on time
                lateness = 0.0
            dt = (k - prev_k) * period
            w0 = watch()
            tick(t_wake, dt)
            compute = watch() - w0
            stats.record(lateness, compute)
            prev_k = k
            k += 1
            # Behind by more than one whole period: skip the releases we cannot serve.
            behind = now() - (t0 + k * period)
            if behind > period:
                n_skip = int(behind / period)
                if n_bound is not None:
                    n_skip = min(n_skip, n_bound - k)
                stats.record_skipped(n_skip)
                k += n_skip
        return t0 + k * period
