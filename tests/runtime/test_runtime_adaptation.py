"""Adaptation to a cadence change: the stride estimate, the recovery metric, bench runs (a short
one, and the 60 s acceptance scenario: recovery within 5 cycles)."""

from __future__ import annotations

import dataclasses
import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest

from exo_codmp.errors import InputError
from exo_codmp.runtime.codmp_reference import CoDMPReference
from exo_codmp.runtime.reference import Measurements
from sim_bench import load_scenario
from sim_bench.bench_config import default_model_path
from sim_bench.orchestrate import run_bench
from sim_bench.scenario import EventSpec, Scenario
from sim_bench.scoring import cadence_recovery

DEFAULT_MODEL = default_model_path()


def _strides(gen: CoDMPReference, strides: list[float]) -> list[tuple[float, float]]:
    """Drive ``gen`` with a heel force of the given strides; (time, period estimate) at each
    confirmed heel strike."""
    m = Measurements(knee_rad=0.2, interaction_torque_nm=0.0)
    gen.reset(0.0, m)
    edges = np.concatenate([[0.0], np.cumsum(strides)])
    out = []
    n = round(edges[-1] * 1000)
    for k in range(1, n + 1):
        t = k / 1000
        i = min(int(np.searchsorted(edges, t, side="right")) - 1, len(strides) - 1)
        frac = (t - edges[i]) / strides[i]
        m.heel_force_n = 500.0 if frac < 0.6 else 0.0
        ref = gen.update(t, 1e-3, m)
        assert ref.valid and ref.finite
        if ref.heel_strike:
            out.append((t, gen.gait.period_s))
    return out


def test_the_period_is_the_mean_of_the_last_two_strides() -> None:
    strides = [1.1] * 5 + [0.9] * 4  # +22 % cadence from stride 6 on
    est = _strides(CoDMPReference.from_model_file(DEFAULT_MODEL), strides)
    last = _strides(CoDMPReference.from_model_file(DEFAULT_MODEL, stride_window=1), strides)
    # strikes confirmed at the same ticks; detection is the same
    assert [t for t, _ in est] == [t for t, _ in last]
    times = [t for t, _ in est]
    k1 = next(i for i, t in enumerate(times) if t > 6.3)  # closes the first short stride
    assert last[k1][1] == pytest.approx(0.9, abs=2e-3)  # window 1: that stride
    assert est[k1][1] == pytest.approx(1.0, abs=2e-3)  # window 2: (1.1 + 0.9) / 2
    assert est[k1 + 1][1] == pytest.approx(0.9, abs=2e-3)  # one stride later: caught up
    assert est[k1 - 1][1] == pytest.approx(1.1, abs=2e-3)


def test_the_two_stride_mean_cancels_an_alternation_the_last_stride_passes_on() -> None:
    strides = [1.05, 1.15] * 6  # long/short alternation around 1.1 s
    est = _strides(CoDMPReference.from_model_file(DEFAULT_MODEL), strides)
    last = _strides(CoDMPReference.from_model_file(DEFAULT_MODEL, stride_window=1), strides)
    tail_est = np.array([p for _, p in est[4:]])
    tail_last = np.array([p for _, p in last[4:]])
    assert np.ptp(tail_est) < 3e-3  # ~1.1 s throughout
    assert np.ptp(tail_last) > 0.09  # swings by the full 0.1 s
    assert np.mean(tail_est) == pytest.approx(1.1, abs=2e-3)


def test_the_gait_phase_after_a_cadence_step() -> None:
    gen = CoDMPReference.from_model_file(DEFAULT_MODEL)
    _strides(gen, [1.1] * 5 + [0.9] * 2 + [0.45])  # stop half way through the 3rd short one
    assert gen.summary()["stride_window"] == 2
    assert gen.gait.period_s == pytest.approx(0.9, abs=2e-3)
    assert gen.gait.last_strike_s == pytest.approx(7.3, abs=2e-3)
    phase, _ = gen.gait.update(7.751, 0.0)  # half of a 0.9 s stride after that strike
    assert phase == pytest.approx(math.pi, abs=0.02)


@pytest.mark.parametrize("window", [0, 9, 1.5, True, "2"])
def test_stride_window_is_validated(window: object) -> None:
    with pytest.raises(InputError) as info:
        CoDMPReference.from_model_file(DEFAULT_MODEL, stride_window=window)
    assert "reference.stride_window" in str(info.value)


def _sc(t_change: float, ratio: float = 1.2) -> SimpleNamespace:
    return SimpleNamespace(events=(EventSpec("cadence", t_change, math.inf, {"scale": 1.2}),),
                           expectations={"interaction_recovery_ratio_max": ratio})


def test_the_cycle_in_which_the_cadence_changes_is_a_post_change_cycle() -> None:
    # cycle 6 starts 10 ms before the change: it is the first cycle AFTER it, not part of the
    # pre-change level (which would then be inflated)
    per = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 5.0, 3.0, 1.1, 1.0]
    starts = [24.0, 25.0, 26.0, 27.0, 28.0, 29.0, 29.99, 31.0, 32.0, 33.0]
    r = cadence_recovery(_sc(30.0), per, starts)
    assert r["interaction_pre_change_rms_nm"] == pytest.approx(1.0)
    assert r["interaction_recovery_cycles"] == 3  # 5.0, 3.0, then 1.1 <= 1.2


def test_recovery_means_back_within_the_ratio_and_staying_there() -> None:
    per = [1.0] * 5 + [3.0, 1.1, 2.0, 1.15, 1.0, 1.0]
    starts = [24.0, 25.0, 26.0, 27.0, 28.0, 30.0, 31.0, 32.0, 33.0, 34.0, 35.0]
    r = cadence_recovery(_sc(30.0), per, starts)
    assert r["interaction_recovery_cycles"] == 4  # the dip at cycle 2 does not count
    assert cadence_recovery(_sc(30.0, ratio=2.5), per, starts)[
        "interaction_recovery_cycles"] == 2  # the scenario's ratio is used
    never = cadence_recovery(_sc(30.0), [1.0] * 5 + [3.0, 1.0, 1.3], starts[:8])
    assert never["interaction_recovery_cycles"] is None


def _short_cadence_change() -> Scenario:
    """cadence-change shortened: +20 % preferred cadence at 6 s of 16 s."""
    sc = load_scenario("cadence-change")
    ev = dataclasses.replace(sc.events[0], start_s=6.0)
    return sc.with_changes(duration_s=16.0, events=(ev,))


@pytest.mark.slow
def test_short_lockstep_cadence_change_the_reference_follows_the_walker() -> None:
    run = run_bench(_short_cadence_change(), bus="lockstep")
    s, a = run.summary, run.arrays
    assert s["torque_limit_violations"] == 0 and s["final_state"] == "active"
    # the walker's true strides (bench truth), and the controller's estimate at the end
    t, cyc = a["truth_t_s"], a["truth_gait_cycles"]
    starts = t[np.nonzero(np.diff(cyc) > 0)[0] + 1]
    strides = np.diff(starts)
    assert strides[0] == pytest.approx(1 / 0.9, rel=0.01)  # before the change
    assert strides[-1] < strides[0] / 1.15  # the walker sped up by (nearly) 20 %
    ref = s["reference"]
    assert ref["stride_window"] == 2
    assert ref["period_s"] == pytest.approx(0.5 * (strides[-1] + strides[-2]), rel=0.01)
    # the thigh-IMU phase was learned before the change (5 strides) and drove the DMP after it
    assert ref["thigh_phase_ready"] and ref["thigh_strides_learned"] >= 8
    assert ref["thigh_phase_ticks"] > 9000
    # the DMP phase stays with the walker's phase through the change: no stride-long lag
    k = a["time_s"] > 6.0
    n = min(len(a["time_s"]), len(a["truth_gait_cycles"]))
    err = _phase_lag_pct(a, n)[k[:n]]
    assert np.nanmax(np.abs(err)) < 2.0


def _phase_lag_pct(a: dict[str, np.ndarray], n: int) -> np.ndarray:
    """The controller's phase minus the walker's (interpolated between its true heel
    strikes), % of a cycle."""
    t = a["truth_t_s"][:n]
    cyc = a["truth_gait_cycles"][:n]
    hs = np.nonzero(np.diff(cyc) > 0)[0] + 1
    walker = np.full(n, np.nan)
    for k0, k1 in itertools.pairwise(hs):
        walker[k0:k1] = 2 * math.pi * (t[k0:k1] - t[k0]) / (t[k1] - t[k0])
    d = (a["phase_rad"][:n] - walker + math.pi) % (2 * math.pi) - math.pi
    return np.asarray(100.0 * d / (2 * math.pi))


@pytest.mark.slow
def test_cadence_change_recovers_within_five_cycles() -> None:
    # issue 7's acceptance target, on the scenario itself (60 s, seed 2, lockstep)
    s = run_bench(load_scenario("cadence-change"), bus="lockstep").summary
    assert s["torque_limit_violations"] == 0 and s["final_state"] == "active"
    assert s["interaction_recovery_cycles"] is not None
    assert s["interaction_recovery_cycles"] <= 5
    assert s["tracking_rmse_deg"] < 2.0
    assert s["reference"]["thigh_phase_ready"]
