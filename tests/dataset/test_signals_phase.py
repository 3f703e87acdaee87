"""Gait phase as a measured capability (issue 16 items 1 and 3): the estimator's invariants
and fallbacks, the RMSE metric against a hand-computed oracle, real data (Moore 2015)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from exo_codmp.signals.gait_phase import (
    SOURCE_HEEL,
    SOURCE_NONE,
    SOURCE_STOPPED,
    SOURCE_THIGH,
    GaitPhaseEstimator,
)
from exo_codmp.signals.phase_metrics import phase_error_report, run_estimator, truth_phase

TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------- a synthetic walker
def _walk(duration_s: float, stride_s: float, fs: float = 200.0, seed: int = 0,
          stand_from_s: float | None = None) -> dict[str, np.ndarray]:
    """Heel force and a thigh curve with two harmonics at a constant stride; the true phase."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(duration_s * fs)) / fs
    phase = (TWO_PI * t / stride_s) % TWO_PI
    frac = phase / TWO_PI
    heel = np.where(frac < 0.3, 500.0 * np.sin(np.pi * frac / 0.3), 0.0)
    thigh = (np.radians(15.0) * np.cos(phase) + np.radians(4.0) * np.cos(2 * phase + 0.5)
             + np.radians(10.0))
    if stand_from_s is not None:
        stand = t >= stand_from_s
        heel[stand] = 400.0
        thigh[stand] = np.radians(2.0)
    heel = heel + rng.normal(0.0, 2.0, t.size)
    thigh = thigh + rng.normal(0.0, np.radians(0.2), t.size)
    strikes = np.arange(0.0, duration_s, stride_s)
    return {"t": t, "heel": heel, "thigh": thigh, "phase": phase, "strikes": strikes}


def _feed(est: GaitPhaseEstimator, w: dict[str, np.ndarray], *, heel_nan_from: float = math.inf,
          thigh_nan_from: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    t = w["t"]
    heel = np.where(t >= heel_nan_from, np.nan, w["heel"])
    thigh = np.where(t >= thigh_nan_from, np.nan, w["thigh"])
    est.reset(float(t[0]))
    out = np.empty(t.size)
    src = np.empty(t.size, dtype=int)
    prev = t[0] - (t[1] - t[0])
    for i in range(t.size):
        out[i] = est.update(float(t[i]), float(t[i] - prev), float(heel[i]), float(thigh[i]))
        src[i] = est.source
        prev = t[i]
    return out, src


def _rmse_pct(est: np.ndarray, truth: np.ndarray) -> float:
    d = (est - truth + math.pi) % TWO_PI - math.pi
    return float(100.0 * np.sqrt(np.mean(d * d)) / TWO_PI)


# ---------------------------------------------------------------- the metric's oracle
def test_truth_phase_is_linear_between_strikes_and_absent_outside() -> None:
    t = np.array([-0.5, 0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 2.5])
    ph, idx = truth_phase(t, [0.0, 1.0, 2.0])
    want = [math.nan, 0.0, math.pi / 2, math.pi, 0.0, math.pi, math.nan, math.nan]
    np.testing.assert_allclose(ph, want, atol=1e-15)
    assert idx.tolist() == [-1, 0, 0, 0, 1, 1, -1, -1]


def test_rmse_hand_computed_with_a_wrap() -> None:
    # strikes at 0, 1, 2: samples every 0.25 s; errors (% of the cycle) chosen by hand:
    # +1, -1 (an estimate just below 2 pi against a truth of 0: the wrap), +2, 0, +3, +1;
    # RMSE = sqrt((1 + 1 + 4 + 0 + 9 + 1) / 6) = sqrt(16 / 6)
    t = np.array([0.25, 1.0, 0.5, 0.75, 1.25, 1.5])
    truth = np.array([0.25, 0.0, 0.5, 0.75, 0.25, 0.5])  # fractions of the cycle
    err = np.array([0.01, -0.01, 0.02, 0.0, 0.03, 0.01])
    est = ((truth + err) % 1.0) * TWO_PI
    assert est[1] > 6.2  # the wrap case really is just below 2 pi
    rep = phase_error_report(t, est, [0.0, 1.0, 2.0], warmup_strides=0)
    assert rep["strides"] == 2 and rep["samples"] == 6 and rep["coverage"] == 1.0
    assert rep["rmse_pct"] == pytest.approx(math.sqrt(16.0 / 6.0), rel=1e-9)
    assert rep["cadence_changes"] == 0 and rep["after_change_rmse_pct"] is None


def test_cadence_change_window_and_recovery_by_hand() -> None:
    # 4 strides of 1 s then 4 of 0.75 s (a 25 % change at stride 4); samples every 0.125 s
    # (8 per long stride, 6 per short one). Errors by hand: 6 % over stride 4, 4 % over
    # stride 5, 0 elsewhere. After the change (strides 4, 5, 6):
    # sqrt((36 * 6 + 16 * 6 + 0 * 6) / 18) = sqrt(52 / 3); recovery: stride 4 >= 5 %,
    # stride 5 < 5 %: 1 stride. Steady: strides 3 and 7 (0-2 warm-up): 0.
    strikes = np.concatenate([np.arange(5) * 1.0, 4.0 + np.arange(1, 5) * 0.75])
    t = np.arange(0.0, 7.0, 0.125)
    truth, idx = truth_phase(t, strikes)
    err = np.where(idx == 4, 0.06, np.where(idx == 5, 0.04, 0.0)) * TWO_PI
    rep = phase_error_report(t, truth + err, strikes)
    assert rep["cadence_changes"] == 1
    assert rep["after_change_rmse_pct"] == pytest.approx(math.sqrt(52.0 / 3.0), rel=1e-9)
    assert rep["recovery_strides"] == [1] and rep["recovery_strides_max"] == 1
    assert rep["steady_rmse_pct"] == pytest.approx(0.0, abs=1e-9)
    # the same change given by its time (in stride 4) instead of detected
    rep2 = phase_error_report(t, truth + err, strikes, change_times_s=[4.1])
    assert rep2["after_change_rmse_pct"] == rep["after_change_rmse_pct"]


def test_missing_estimates_count_in_coverage_only() -> None:
    t = np.arange(0.0, 2.0, 0.25)
    truth, _ = truth_phase(t, [0.0, 1.0, 2.0])
    est = truth.copy()
    est[2] = np.nan
    rep = phase_error_report(t, est, [0.0, 1.0, 2.0], warmup_strides=0)
    assert rep["coverage"] == pytest.approx(7 / 8)
    assert rep["rmse_pct"] == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------- the estimator
@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(1e-4, 0.05), st.one_of(st.floats(-1e5, 1e5), st.just(math.nan)),
                          st.one_of(st.floats(-10.0, 10.0), st.just(math.nan))),
                min_size=1, max_size=400))
def test_phase_is_in_range_and_finite_for_any_input(samples: list[tuple[float, float, float]]
                                                    ) -> None:
    est = GaitPhaseEstimator(1.0)
    t = 0.0
    for dt, heel, thigh in samples:
        t += dt
        ph = est.update(t, dt, heel, thigh)
        assert math.isfinite(ph) and 0.0 <= ph < TWO_PI
        assert math.isfinite(est.omega_rad_s) and est.omega_rad_s > 0.0


def test_heel_and_thigh_give_the_phase_in_steady_walking() -> None:
    w = _walk(40.0, 1.1)
    ph, src = _feed(GaitPhaseEstimator(1.3), w)
    late = w["t"] > 10.0
    assert _rmse_pct(ph[late], w["phase"][late]) < 1.5
    assert np.mean(src[late] == SOURCE_THIGH) > 0.95
    assert src[0] == SOURCE_NONE


def test_standing_holds_the_phase_then_restarts_at_a_strike() -> None:
    w = _walk(30.0, 1.0, stand_from_s=20.05)
    est = GaitPhaseEstimator(1.0)
    ph, src = _feed(est, w)
    t = w["t"]
    standing = t > 22.0
    assert np.all(src[standing] == SOURCE_STOPPED)
    assert np.ptp(ph[standing]) == 0.0 and ph[standing][0] > 0.99 * TWO_PI  # held near 2 pi
    # walking again: the next strike restarts the phase
    w2 = _walk(10.0, 1.0, seed=1)
    t0 = float(t[-1]) + 0.5
    prev = float(t[-1])
    for i in range(w2["t"].size):
        ti = t0 + float(w2["t"][i])
        est.update(ti, ti - prev, float(w2["heel"][i]), float(w2["thigh"][i]))
        prev = ti
        if est.strike:
            assert est.phase_rad < 0.1 and est.source in (SOURCE_HEEL, SOURCE_THIGH)
            break
    else:
        pytest.fail("no heel strike after standing")


def test_thigh_lost_falls_back_to_heel_strikes() -> None:
    w = _walk(40.0, 1.1)
    ph, src = _feed(GaitPhaseEstimator(1.3), w, thigh_nan_from=20.0)
    after = w["t"] > 21.0
    assert np.all(src[after] == SOURCE_HEEL)
    assert _rmse_pct(ph[after], w["phase"][after]) < 1.5


def test_heel_lost_coasts_on_the_thigh() -> None:
    w = _walk(40.0, 1.1)
    ph, src = _feed(GaitPhaseEstimator(1.3), w, heel_nan_from=20.0)
    after = (w["t"] > 20.5) & (w["t"] < 24.0)  # the 3 strides after the loss
    assert np.all(src[after] == SOURCE_THIGH)
    assert _rmse_pct(ph[after], w["phase"][after]) < 5.0
    # the phase keeps cycling (no strike to restart it): it wraps by itself
    assert np.count_nonzero(np.diff(ph[after]) < -math.pi) >= 3
    # control: without the thigh, a lost heel holds the phase (no information left)
    _, src0 = _feed(GaitPhaseEstimator(1.3, thigh=False), w, heel_nan_from=20.0)
    assert np.all(src0[w["t"] > 22.0] == SOURCE_STOPPED)


def test_bad_options_name_their_key() -> None:
    from exo_codmp.errors import InputError

    with pytest.raises(InputError, match="thigh_sigma"):
        GaitPhaseEstimator(1.0, thigh_sigma=0.0)
    with pytest.raises(InputError, match="max_dev"):
        GaitPhaseEstimator(1.0, max_dev=0.7)


# ---------------------------------------------------------------- real data
def _moore(moore2015_dir, leg: str) -> dict[str, np.ndarray]:  # type: ignore[no-untyped-def]
    """A small loader of the Moore 2015 export (not the importer): 100 Hz uniform grid."""
    d = np.genfromtxt(moore2015_dir / "UnpertPre_data.csv", delimiter=",", names=True)
    ev = np.genfromtxt(moore2015_dir / "UnpertPre__event.csv", delimiter=",", names=True)
    side = leg.capitalize()
    t = np.arange(0.0, float(d["time"][-1]), 0.01)
    hs = ev["lhs" if leg == "left" else "rhs"]
    return {"t": t, "heel": np.interp(t, d["time"], d[f"{side}GRF_y"]),
            "thigh": np.interp(t, d["time"], d[f"{side}HipFlexionAngle"]),
            "strikes": hs[np.isfinite(hs)]}


@pytest.mark.parametrize("leg", ["left", "right"])
def test_real_treadmill_walking_moore2015(moore2015_dir, leg: str) -> None:  # type: ignore[no-untyped-def]
    m = _moore(moore2015_dir, leg)
    ph = run_estimator(GaitPhaseEstimator(1.3), m["t"], m["heel"], m["thigh"])
    rep = phase_error_report(m["t"], ph, m["strikes"])
    assert rep["strides"] >= 40 and rep["coverage"] == 1.0
    assert rep["steady_rmse_pct"] < 4.0
    assert rep["rmse_pct"] < 4.5


# ---------------------------------------------------------------- the bench's phase scores
def test_bench_phase_scores_against_the_walkers_phase() -> None:
    """sim_bench.scoring.phase_scores on recorded columns (what bench --json reports): the
    estimator rerun on the recorded heel force and thigh; the reference's phase as recorded,
    here the truth shifted by 5 % of the cycle (so its RMSE is 5 % by construction)."""
    from types import SimpleNamespace

    from sim_bench.scoring import phase_scores

    w = _walk(30.0, 1.1, fs=1000.0)
    t = w["t"]
    cyc = np.floor(t / 1.1)
    cols = {"time_s": t, "heel_force_n": w["heel"], "hip_deg": np.degrees(w["thigh"]),
            "phase_rad": (w["phase"] + 0.05 * TWO_PI) % TWO_PI,
            "safety_state": np.full(t.size, 2)}
    truth = {"t_s": t, "walker_phase_rad": w["phase"], "gait_cycles": cyc}
    out = phase_scores(SimpleNamespace(events=()), cols, truth)
    assert out["phase_rmse_pct"] < 1.5 and out["phase_steady_rmse_pct"] < 1.0
    assert out["phase_after_change_rmse_pct"] is None and out["phase_recovery_strides"] is None
    assert out["reference_phase_rmse_pct"] == pytest.approx(5.0, abs=1e-6)
    # a cadence event: the stride in progress at its time opens the "after" window
    ev = SimpleNamespace(kind="cadence", start_s=15.0)
    out2 = phase_scores(SimpleNamespace(events=(ev,)), cols, truth)
    assert out2["phase_after_change_rmse_pct"] is not None
    assert out2["phase_recovery_strides"] == 0
