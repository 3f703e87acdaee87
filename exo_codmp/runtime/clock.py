"""Clocks. The only place in exo_codmp that reads the wall clock.

Everything else receives ``t`` or ``dt`` as an argument; the runtime loop and tools that
need elapsed time (progress lines) take a :class:`Clock` so the bench can substitute
simulated time.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable

__all__ = ["Clock", "LockstepClock", "MonotonicClock", "SimulatedClock", "wall_time_s"]


def wall_time_s() -> float:
    """The host's monotonic time (s): for measuring how long something took (stopwatches)."""
    return time.perf_counter()


@runtime_checkable
class Clock(Protocol):
    def now(self) -> float:
        """Seconds on a monotonic time base."""
        ...

    def sleep_until(self, t_s: float) -> None:
        """Return at (or as soon as possible after) time ``t_s`` on this clock."""
        ...


#: Only the last millisecond of a wait is slept in chunks (a 1 kHz loop: all of it).
_CHUNKED_WINDOW_S = 1e-3


class MonotonicClock:
    """The host's monotonic clock; ``sleep_until`` sleeps in short chunks, then spins.

    Parameters
    ----------
    spin_s:
        The last ``spin_s`` before the deadline are spent spinning (s; default 200 µs).
    sleep_chunk_s:
        Longest single ``time.sleep`` (s; default 50 µs; ``None``: one sleep up to the spin
        window). On a virtual machine a long sleep halts the virtual CPU long enough for the
        hypervisor to run something else on it, and the next tick runs on cold caches:
        measured here, a ~70 µs Python workload took 82 µs median / 125-270 µs p99 after one
        long sleep, 64-69 µs / 98-105 µs after 20-50 µs chunks (docs/runtime.md, "Real time
        over udp_multicast"). Short sleeps still leave the CPU to other processes (unlike
        spinning the whole wait) and count nothing against the real-time scheduler's
        throttling budget. Only the last millisecond of a longer wait is chunked.
    """

    def __init__(self, spin_s: float = 200e-6, sleep_chunk_s: float | None = 50e-6) -> None:
        if not spin_s >= 0.0:
            raise ValueError("spin_s must be >= 0")
        if sleep_chunk_s is not None and not 0.0 < sleep_chunk_s < 1.0:
            raise ValueError("sleep_chunk_s must be in (0, 1) s (or None)")
        self.spin_s = float(spin_s)
        self.sleep_chunk_s = None if sleep_chunk_s is None else float(sleep_chunk_s)

    def now(self) -> float:
        return time.perf_counter()

    def _sleep_to(self, wake: float) -> None:
        """Sleep (chunked, see the class docstring) until about ``wake``; no spinning."""
        perf = time.perf_counter
        sleep = time.sleep
        remaining = wake - perf()
        chunk = self.sleep_chunk_s
        if chunk is None:
            if remaining > 0.0:
                sleep(remaining)
            return
        if remaining > _CHUNKED_WINDOW_S:  # a long wait: one sleep, chunks at the end
            sleep(remaining - _CHUNKED_WINDOW_S)
            remaining = wake - perf()
        while remaining > 0.0:
            sleep(chunk if remaining > chunk else remaining)
            remaining = wake - perf()

    def sleep_until(self, t_s: float) -> None:
        self._sleep_to(t_s - self.spin_s)
        perf = time.perf_counter
        while perf() < t_s:
            pass

    def sleep_until_polling(self, t_s: float, poll: Callable[[float], object],
                            guard_s: float = 50e-6) -> None:
        """``sleep_until(t_s)``, calling ``poll(now_s)`` in the spin window instead of idling.

        Sleeps (chunked) up to the spin window as :meth:`sleep_until` does, then calls
        ``poll(now)`` back to back while more than ``guard_s`` is left before ``t_s``, then
        spins to ``t_s``. A ``poll`` that runs past ``t_s`` makes the caller late (and its
        lateness shows it): keep ``poll`` short.
        """
        self._sleep_to(t_s - self.spin_s)
        perf = time.perf_counter
        last = t_s - guard_s
        t = perf()
        while t < last:
            poll(t)
            t = perf()
        while perf() < t_s:
            pass


class SimulatedClock:
    """Simulated time: ``sleep_until`` jumps straight to the deadline (lockstep runs)."""

    def __init__(self, t0_s: float = 0.0) -> None:
        self._t = float(t0_s)

    def now(self) -> float:
        return self._t

    def sleep_until(self, t_s: float) -> None:
        if t_s > self._t:
            self._t = float(t_s)

    def advance(self, dt_s: float) -> None:
        if not dt_s >= 0.0:
            raise ValueError("dt_s must be >= 0")
        self._t += float(dt_s)


class LockstepClock(SimulatedClock):
    """Simulated time that drives a simulation: ``sleep_until`` steps it up to the deadline.

    ``step(dt_s)`` is called with the simulated time to advance (for a bench in lockstep: its
    ``step``), then the clock jumps to the deadline. Each call advances by at most ``max_dt_s``
    so a long wait becomes several fixed steps (``None``: one step).
    """

    def __init__(
        self, step: Callable[[float], object], t0_s: float = 0.0, max_dt_s: float | None = None
    ) -> None:
        super().__init__(t0_s)
        if max_dt_s is not None and not max_dt_s > 0.0:
            raise ValueError("max_dt_s must be > 0")
        self._step = step
        self._max_dt = max_dt_s

    def sleep_until(self, t_s: float) -> None:
        while t_s > self._t:
            dt = t_s - self._t
            if self._max_dt is not None and dt > self._max_dt * (1.0 + 1e-9):
                dt = self._max_dt
                self._step(dt)
                self._t += dt
            else:
                self._step(dt)
                self._t = float(t_s)
