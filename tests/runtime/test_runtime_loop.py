"""The fixed-rate loop: release times, deadline accounting, GC, signals, the stop sequence."""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import textwrap
from typing import Any

import numpy as np
import pytest

from exo_codmp.runtime.clock import LockstepClock, MonotonicClock, SimulatedClock
from exo_codmp.runtime.loop import (
    CATCH_UP_CALLS,
    FixedRateLoop,
    TickStats,
    gc_frozen,
    realtime_priority,
)


def test_lockstep_releases_are_exact_and_counted() -> None:
    clock = SimulatedClock()
    times = np.full(1000, np.nan)
    dts = np.full(1000, np.nan)
    i = [0]

    def tick(t_s: float, dt_s: float) -> None:
        times[i[0]] = t_s
        dts[i[0]] = dt_s
        i[0] += 1

    loop = FixedRateLoop(tick, rate_hz=1000.0, clock=clock, stopwatch=clock.now)
    res = loop.run(max_ticks=1000)
    assert res.stop_reason == "max_ticks"
    np.testing.assert_allclose(times, np.arange(1000) * 1e-3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(dts, 1e-3, rtol=1e-12)
    assert res.stats["ticks"] == 1000 and res.stats["deadline_misses"] == 0
    assert res.t_end_s == pytest.approx(1.0)
    assert res.realtime_factor > 1.0  # simulated time runs faster than the wall clock


def test_duration_bound_and_realtime_factor() -> None:
    clock = SimulatedClock(5.0)
    loop = FixedRateLoop(lambda t, dt: None, rate_hz=500.0, clock=clock)
    res = loop.run(duration_s=0.25)
    assert res.stop_reason == "duration"
    assert res.stats["ticks"] == 125
    assert res.t_start_s == 5.0 and res.t_end_s == pytest.approx(5.25)


def test_overrun_counts_a_miss_and_skips_unservable_releases() -> None:
    clock = SimulatedClock()
    period = 1e-3
    seen: list[tuple[float, float]] = []

    def tick(t_s: float, dt_s: float) -> None:
        seen.append((t_s, dt_s))
        # tick 10 "computes" for 2.5 periods; every other tick for 0.1 period
        clock.advance(2.5 * period if len(seen) == 11 else 0.1 * period)

    loop = FixedRateLoop(tick, rate_hz=1000.0, clock=clock, stopwatch=clock.now)
    res = loop.run(max_ticks=20)
    s = res.stats
    # tick 10 missed (latency 2.5 T), release 11 was skipped; tick at release 12 started
    # 0.5 T late but finished within its period.
    assert s["deadline_misses"] == 2 and s["skipped_periods"] == 1
    assert s["ticks"] == 19 and s["periods"] == 20
    assert seen[11][0] == pytest.approx(10 * period + 2.5 * period)  # woke late, at once
    assert seen[11][1] == pytest.approx(2 * period)  # nominal dt spans the skipped release
    assert s["tick_latency_us"]["max"] == pytest.approx(2500.0)
    assert s["miss_rate"] == pytest.approx(2 / 20)


def test_tick_stats_percentiles_and_ring_keep_exact_counters() -> None:
    rng = np.random.default_rng(3)
    compute = rng.uniform(0, 2e-3, 5000)
    st = TickStats(1e-3, capacity=1000)
    for c in compute:
        st.record(0.0, float(c))
    assert st.ticks == 5000
    assert st.misses == int(np.sum(compute > 1e-3))
    summ = st.summary()
    window = compute[-1000:]
    # the ring holds the last 1000 ticks in rotated order: percentiles are order-free
    assert summ["tick_latency_us"]["p99"] == pytest.approx(np.percentile(window, 99) * 1e6)
    assert summ["tick_latency_us"]["max"] == pytest.approx(compute.max() * 1e6)


def test_gc_frozen_and_disabled_during_the_loop_and_restored() -> None:
    state = np.zeros((3, 2))
    k = [0]

    def tick(t_s: float, dt_s: float) -> None:
        if k[0] < 3:
            state[k[0]] = (gc.isenabled(), gc.get_freeze_count() > 0)
        k[0] += 1

    assert gc.isenabled()
    FixedRateLoop(tick, clock=SimulatedClock()).run(max_ticks=3)
    assert not state[:, 0].any() and state[:, 1].all()
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_the_loop_itself_keeps_no_memory_per_tick() -> None:
    clock = SimulatedClock()
    loop = FixedRateLoop(lambda t, dt: None, clock=clock, capacity=50_000)
    loop.run(max_ticks=1000)
    before = sys.getallocatedblocks()
    loop.run(max_ticks=50_000)
    grown = sys.getallocatedblocks() - before
    assert grown < 200, f"{grown} blocks kept after 50,000 ticks"


def test_sigint_sets_a_flag_and_the_stop_sequence_runs_once() -> None:
    calls: list[str] = []
    prev = signal.getsignal(signal.SIGINT)
    n = [0]

    def tick(t_s: float, dt_s: float) -> None:
        n[0] += 1
        if n[0] == 5:
            os.kill(os.getpid(), signal.SIGINT)

    loop = FixedRateLoop(tick, clock=SimulatedClock(), on_stop=calls.append)
    res = loop.run(max_ticks=1000)
    assert res.stop_reason == "signal SIGINT"
    assert calls == ["signal SIGINT"]
    assert 5 <= res.stats["ticks"] <= 6
    assert res.realtime.signals_handled
    assert signal.getsignal(signal.SIGINT) is prev


def test_exception_in_tick_runs_stop_sequence_then_propagates() -> None:
    calls: list[str] = []

    def tick(t_s: float, dt_s: float) -> None:
        if t_s >= 0.003:
            raise ZeroDivisionError("boom")

    loop = FixedRateLoop(tick, clock=SimulatedClock(), on_stop=calls.append)
    with pytest.raises(ZeroDivisionError):
        loop.run(max_ticks=100)
    assert len(calls) == 1 and calls[0].startswith("exception: ZeroDivisionError")
    assert gc.isenabled() and gc.get_freeze_count() == 0


def test_request_stop_from_tick() -> None:
    loop: FixedRateLoop

    def tick(t_s: float, dt_s: float) -> None:
        if t_s >= 0.0095:
            loop.request_stop("enough")

    loop = FixedRateLoop(tick, clock=SimulatedClock())
    res = loop.run(duration_s=10.0)
    assert res.stop_reason == "enough" and res.stats["ticks"] == 11


def test_realtime_setup_is_recorded_and_undone() -> None:
    if not hasattr(os, "sched_getscheduler"):
        pytest.skip("no POSIX scheduling API on this platform")
    before = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    with realtime_priority(10) as info:
        during = os.sched_getscheduler(0)
        assert info["sched_fifo"] == (during == os.SCHED_FIFO)
        if not info["sched_fifo"]:
            assert info["notes"]  # says why
    assert (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority) == before
    res = FixedRateLoop(lambda t, dt: None, clock=SimulatedClock(), realtime=True,
                        rt_priority=10).run(max_ticks=10)
    assert res.realtime.requested and res.realtime.gc_frozen
    assert os.sched_getscheduler(0) == before[0]


def test_gc_frozen_context_restores_disabled_state() -> None:
    gc.disable()
    try:
        with gc_frozen():
            assert not gc.isenabled()
        assert not gc.isenabled()
    finally:
        gc.enable()


def test_lockstep_clock_steps_the_simulation_to_each_release() -> None:
    steps: list[float] = []
    clock = LockstepClock(steps.append, max_dt_s=1e-3)
    FixedRateLoop(lambda t, dt: None, rate_hz=250.0, clock=clock).run(max_ticks=5)
    # releases at 0, 4, 8, 12, 16 ms: each 4 ms wait is four 1 ms steps
    assert len(steps) == 16 and sum(steps) == pytest.approx(0.016)
    assert clock.now() == pytest.approx(0.016)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_rate_refused(bad: float) -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        FixedRateLoop(lambda t, dt: None, rate_hz=bad)


def test_sigterm_ends_a_real_time_loop_cleanly_in_a_subprocess() -> None:
    code = textwrap.dedent(
        """
        import sys
        from exo_codmp.runtime.clock import MonotonicClock
        from exo_codmp.runtime.loop import FixedRateLoop
        n = [0]
        def tick(t, dt):
            n[0] += 1
            if n[0] == 50:
                print("running", flush=True)
        loop = FixedRateLoop(tick, clock=MonotonicClock(),
                             on_stop=lambda r: print("stopped:", r, flush=True))
        res = loop.run(duration_s=20.0)
        print("ticks", res.stats["ticks"], flush=True)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "running"
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0
    lines = out.strip().splitlines()
    assert lines[0] == "stopped: signal SIGTERM"
    assert 50 <= int(lines[1].split()[1]) < 20_000


def test_monotonic_clock_never_returns_early() -> None:
    clock = MonotonicClock(spin_s=1e-3)
    t = clock.now() + 2e-3
    clock.sleep_until(t)
    assert clock.now() >= t


class _FakeTime:
    """Stands in for the ``time`` module inside exo_codmp.runtime.clock: no real waiting.

    ``sleep(d)`` advances by ``d`` plus a fixed overshoot; every ``perf_counter()`` read
    advances by ``read_cost_s`` (so a spin loop terminates).
    """

    def __init__(self, overshoot_s: float = 5e-6, read_cost_s: float = 1e-6) -> None:
        self.t = 100.0
        self.overshoot_s = overshoot_s
        self.read_cost_s = read_cost_s
        self.sleeps: list[float] = []

    def perf_counter(self) -> float:
        self.t += self.read_cost_s
        return self.t

    def sleep(self, d: float) -> None:
        assert d > 0.0
        self.sleeps.append(d)
        self.t += d + self.overshoot_s


@pytest.fixture
def fake_time(monkeypatch: pytest.MonkeyPatch) -> _FakeTime:
    import exo_codmp.runtime.clock as clock_mod

    fake = _FakeTime()
    monkeypatch.setattr(clock_mod, "time", fake)
    return fake


def test_monotonic_clock_sleeps_in_short_chunks_then_spins(fake_time: _FakeTime) -> None:
    clock = MonotonicClock(spin_s=200e-6, sleep_chunk_s=50e-6)
    t = fake_time.t + 900e-6
    clock.sleep_until(t)
    assert fake_time.t >= t  # never early
    assert fake_time.t - t < 5e-6  # and the spin ends right at the deadline
    assert len(fake_time.sleeps) >= 10 and max(fake_time.sleeps) <= 50e-6 + 1e-12
    # nothing slept inside the spin window
    assert sum(fake_time.sleeps) <= 700e-6 + 1e-9


def test_monotonic_clock_long_wait_sleeps_once_then_chunks(fake_time: _FakeTime) -> None:
    clock = MonotonicClock(spin_s=200e-6, sleep_chunk_s=50e-6)
    t = fake_time.t + 0.5
    clock.sleep_until(t)
    assert fake_time.t >= t
    assert fake_time.sleeps[0] > 0.49  # one long sleep up to the last millisecond
    assert max(fake_time.sleeps[1:]) <= 50e-6 + 1e-12
    assert 15 <= len(fake_time.sleeps) <= 25


def test_monotonic_clock_without_chunks_sleeps_once(fake_time: _FakeTime) -> None:
    clock = MonotonicClock(spin_s=200e-6, sleep_chunk_s=None)
    t = fake_time.t + 900e-6
    clock.sleep_until(t)
    assert len(fake_time.sleeps) == 1 and fake_time.sleeps[0] == pytest.approx(700e-6, abs=2e-6)
    assert fake_time.t >= t


@pytest.mark.parametrize("kw", [{"spin_s": -1e-6}, {"sleep_chunk_s": 0.0},
                                {"sleep_chunk_s": -1.0}, {"sleep_chunk_s": float("nan")},
                                {"sleep_chunk_s": float("inf")}])
def test_monotonic_clock_bad_arguments_refused(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        MonotonicClock(**kw)


def test_sleep_until_polling_polls_in_the_spin_window_up_to_the_guard(
        fake_time: _FakeTime) -> None:
    clock = MonotonicClock(spin_s=200e-6, sleep_chunk_s=50e-6)
    t = fake_time.t + 900e-6
    calls: list[float] = []

    def poll(now_s: float) -> None:
        calls.append(now_s)
        fake_time.t += 10e-6  # each poll costs 10 µs

    clock.sleep_until_polling(t, poll, guard_s=50e-6)
    assert fake_time.t >= t
    assert calls and all(c < t - 50e-6 for c in calls)  # none started inside the guard
    assert calls[0] >= t - 200e-6 - 10e-6  # only in the spin window
    assert 10 <= len(calls) <= 16  # ~150 µs of window / (10 µs + reads)


def test_loop_idle_hook_runs_between_ticks_with_a_simulated_clock() -> None:
    clock = SimulatedClock()
    ticks: list[float] = []
    idles: list[float] = []
    loop = FixedRateLoop(lambda t, dt: ticks.append(t), rate_hz=1000.0, clock=clock,
                         stopwatch=clock.now, idle=idles.append)
    res = loop.run(max_ticks=5)
    assert res.stats["ticks"] == 5 and res.stats["deadline_misses"] == 0
    # the catch-up call before the first release (append returns None: nothing left), then,
    # with a clock without sleep_until_polling, idle once before each wait at the current time
    np.testing.assert_allclose(idles, [0.0, 0.0, 0.0, 1e-3, 2e-3, 3e-3], atol=1e-12)
    np.testing.assert_allclose(ticks, np.arange(5) * 1e-3, atol=1e-12)


def test_loop_catches_up_the_idle_work_before_the_first_tick() -> None:
    # what arrived during the set-up is handled before the first release, not in the tick
    clock = SimulatedClock()
    backlog = [7, 7, 7, 3]  # frames taken per call, then nothing
    taken: list[int] = []
    seen_at_first_tick: list[int] = []

    def idle(now_s: float) -> int:
        n = backlog.pop(0) if backlog else 0
        taken.append(n)
        return n

    loop = FixedRateLoop(lambda t, dt: seen_at_first_tick.append(sum(taken)), rate_hz=1000.0,
                         clock=clock, stopwatch=clock.now, idle=idle)
    loop.run(max_ticks=2)
    assert seen_at_first_tick[0] == 24 and taken[:5] == [7, 7, 7, 3, 0]

    # an idle hook that always says it did something is cut off, and the loop still runs
    calls = [0]

    def busy(now_s: float) -> bool:
        calls[0] += 1
        return True

    res = FixedRateLoop(lambda t, dt: None, rate_hz=1000.0, clock=SimulatedClock(),
                        idle=busy).run(max_ticks=1)
    assert res.stats["ticks"] == 1
    assert calls[0] == CATCH_UP_CALLS + 1  # the catch-up, then once before the release


class _PollingClock(SimulatedClock):
    """A simulated clock with the polling wait: each poll costs ``cost_s`` of clock time."""

    def __init__(self, cost_s: float) -> None:
        super().__init__()
        self.cost_s = cost_s

    def sleep_until_polling(self, t_s: float, poll: Any, guard_s: float = 50e-6) -> None:
        while self.now() < t_s - guard_s:
            poll(self.now())
            self.advance(self.cost_s)
        self.sleep_until(t_s)


def test_loop_idle_hook_uses_the_clocks_polling_wait_and_overruns_show_as_lateness() -> None:
    clock = _PollingClock(cost_s=0.34e-3)
    idles: list[float] = []
    loop = FixedRateLoop(lambda t, dt: None, rate_hz=1000.0, clock=clock,
                         stopwatch=clock.now, idle=idles.append, idle_guard_s=0.2e-3)
    res = loop.run(max_ticks=3)
    assert res.stats["ticks"] == 3
    assert len(idles) >= 6  # several polls per wait
    # the last poll before a release starts >= 0.2 ms before it but runs 0.34 ms: the wake is
    # late (by at most 0.14 ms), and the statistics say so
    assert 0.0 < res.stats["lateness_us"]["max"] <= 140.0 + 1e-6


def test_loop_bad_idle_guard_refused() -> None:
    with pytest.raises(ValueError):
        FixedRateLoop(lambda t, dt: None, idle_guard_s=-1.0)


def test_miss_breakdown_splits_the_total_without_redefining_it() -> None:
    from sim_bench.scoring import STALL_SHADOW_TICKS, miss_breakdown

    period = 1e-3
    stats = TickStats(period, 1000)
    lat = np.full(1000, 200e-6)
    lat[[5, 700]] = 1.5e-3  # two isolated misses
    lat[300] = 25e-3  # a stall...
    lat[310:315] = 1.2e-3  # ...and misses in its shadow
    for v in lat:
        stats.record(0.0, float(v))
    stats.record_skipped(24)
    state = np.full(1000, 2.0)
    state[:10] = 1.0
    state[302:] = 4.0  # fault latched right after the stall
    mb = miss_breakdown(stats, state)
    assert stats.misses == 2 + 1 + 5 + 24  # the run's total, unchanged
    assert mb["skipped_periods"] == 24
    assert mb["by_state"]["enabling"] == {"ticks": 10, "misses": 1,
                                          "p99_us": pytest.approx(1383.0, abs=0.1)}
    assert mb["by_state"]["active"]["misses"] == 1 and mb["by_state"]["fault"]["misses"] == 6
    assert mb["stalls"] == {"count": 1, "max_ms": 25.0}
    assert 310 - 300 <= STALL_SHADOW_TICKS
    assert mb["misses_in_stall_shadow"] == 6 and mb["misses_outside_stalls"] == 2
    assert mb["before_first_fault"] == {"ticks": 302, "misses": 2}
    assert mb["after_first_fault"] == {"ticks": 698, "misses": 6}
