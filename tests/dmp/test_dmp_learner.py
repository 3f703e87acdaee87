"""Algorithm 1 learner (CoDMPLearner), its grid evaluation and the batch baseline."""

from __future__ import annotations

import itertools
import json
import math
import sys

import numpy as np
import pytest

from exo_codmp.dmp import (
    CoDMPLearner,
    LearnerConfig,
    PerBasisRLS,
    PeriodicDMP,
    PhaseILC,
    baseline_predict,
)
from exo_codmp.dmp.synthetic import synthetic_pair
from exo_codmp.errors import InputError

TWO_PI = 2.0 * math.pi


def rmse(pred: np.ndarray, y: np.ndarray, cycles, k: int = 5) -> float:
    m = np.zeros(y.size, bool)
    for s, e in cycles[1 : 1 + k]:
        m[s:e] = True
    return float(np.sqrt(np.mean((pred[m] - y[m]) ** 2)))


@pytest.fixture(scope="module")
def trial():
    return synthetic_pair(0, n_cycles=8, jitter=0.01)


def test_dmp_learner_outputs_nan_before_and_after_the_cycles(trial) -> None:
    res = CoDMPLearner().run(trial.t_s, trial.y1, trial.y2, trial.force,
                             trial.cycles1, trial.cycles2)
    for yh, cyc in ((res.y1_hat, trial.cycles1), (res.y2_hat, trial.cycles2)):
        assert yh.shape == trial.t_s.shape
        assert np.isnan(yh[: cyc[1][0]]).all()  # first cycle (and before): no prediction
        assert np.isfinite(yh[cyc[1][0] : cyc[-1][1]]).all()
        assert np.isnan(yh[cyc[-1][1] :]).all()
    assert isinstance(res.dmp1, PeriodicDMP) and isinstance(res.ilc, PhaseILC)


@pytest.mark.parametrize("variant", ["paper", "improved", "retrospective"])
def test_dmp_learner_is_causal(trial, variant: str) -> None:
    if variant == "retrospective":
        cfg = LearnerConfig.improved(c2=0.2, rls_phase="retrospective", tau_mode="previous")
    else:
        cfg = getattr(LearnerConfig, variant)(c2=0.2)
    lr = CoDMPLearner(cfg)
    args = (trial.t_s, trial.y1, trial.y2, trial.force, trial.cycles1, trial.cycles2)
    base = lr.run(*args)
    for j in (trial.cycles1[2][0] + 17, trial.cycles2[3][0] + 40):
        y1 = trial.y1.copy()
        y1[j] += 30.0
        y2 = trial.y2.copy()
        y2[j] -= 30.0
        f = trial.force.copy()
        f[j] += 50.0
        pert = lr.run(trial.t_s, y1, y2, f, trial.cycles1, trial.cycles2)
        for a, b in ((base.y1_hat, pert.y1_hat), (base.y2_hat, pert.y2_hat)):
            # output at n uses measurements up to n - 1 only: samples <= j are unchanged
            np.testing.assert_array_equal(a[: j + 1], b[: j + 1])
            assert np.nanmax(np.abs(a[j + 1 :] - b[j + 1 :])) > 1e-6  # and it does react


def _reference_paper(trial, Q, L, c, c1, c2):
    """Algorithm 1, paper variant, assembled plainly from the package's public building blocks.

    A wiring check of the vectorised learner, not an oracle (it reuses PerBasisRLS, step and
    PhaseILC); the independent oracle is tests/dmp/paper_reference.py."""
    t, force = trial.t_s, trial.force
    dt = float(t[1] - t[0])
    n = t.size
    ys = (trial.y1, trial.y2)
    cyc = (trial.cycles1, trial.cycles2)
    dmps, phases = [], []
    for y, cy in zip(ys, cyc, strict=True):
        s0, e0 = cy[0]
        d = PeriodicDMP().fit(np.arange(e0 - s0) * dt, y[s0:e0], period_s=(e0 - s0) * dt)
        dmps.append(d)
        ph = np.full(n, np.nan)
        ph[s0:e0] = TWO_PI * np.arange(e0 - s0) / (e0 - s0)
        s1 = cy[1][0]
        ph[s1:] = np.mod((np.arange(s1, n) - s1) * (dt / d.tau), TWO_PI)
        phases.append(ph)
    # ILC on participant 1's cycles and phase: C[n] acts on the step n-1 -> n
    ilc = PhaseILC(50, Q, L, c)
    ends = {e for _, e in trial.cycles1}
    in_cycle = np.zeros(n, bool)
    for s, e in trial.cycles1:
        in_cycle[s:e] = True
    C = np.zeros(n)
    for k in range(1, n):
        if in_cycle[k - 1]:
            ilc.record(float(phases[0][k - 1]), float(-force[k - 1]))
        if k in ends:
            ilc.end_cycle()
        C[k] = ilc.coupling(float(phases[0][k - 1]) if k - 1 >= trial.cycles1[0][0] else 0.0,
                            float(-force[k - 1]))
    Cd = np.zeros(n)
    Cd[2:] = np.diff(C)[1:] / dt
    outs = []
    for p, (y, cy, d, ph) in enumerate(zip(ys, cyc, dmps, phases, strict=True)):
        sign = 1.0 if p == 0 else -1.0
        s1 = cy[1][0]
        n0 = s1 - 1
        rls = PerBasisRLS(d.centers, d.h, weights=d.weights, p0=1.0, memory_cycles=2.0,
                          psi_min=0.0, p_max=sys.float_info.max)  # Eq. 9 as printed
        d.reset(y0=float(y[n0]), z0=float(d.tau * (y[n0] - y[n0 - 1]) / dt),
                phase=float(np.mod(-dt / d.tau, TWO_PI)))
        out = np.full(n, np.nan)
        for k in range(n0 + 1, n):
            m = k - 2
            if m >= s1:
                yd = (y[m + 1] - y[m - 1]) / (2 * dt)
                ydd = (y[m + 1] - 2 * y[m] + y[m - 1]) / dt**2
                fg = d.tau**2 * ydd - 8.0 * (2.0 * (d.goal - y[m]) - d.tau * yd)  # Eq. 7
                rls.update(float(ph[m]), float(fg), dt)  # Eqs. 8-10
                d.weights = rls.weights.copy()
                d._refresh()
                d._cache_key = (math.nan, math.nan)
            out[k] = d.step(dt, sign * C[k], sign * Cd[k], c1, c2)  # Eqs. 11-14
        mask = np.zeros(n, bool)
        for s, e in cy[1:]:
            mask[s:e] = True
        out[~mask] = np.nan
        outs.append(out)
    return outs


def test_dmp_learner_paper_variant_matches_a_plain_reimplementation(trial) -> None:
    cfg = LearnerConfig.paper(c2=0.2, c1=0.8)
    res = CoDMPLearner(cfg).run(trial.t_s, trial.y1, trial.y2, trial.force,
                                trial.cycles1, trial.cycles2)
    ref1, ref2 = _reference_paper(trial, 0.9, 0.1, 0.1, 0.8, 0.2)
    np.testing.assert_allclose(res.y1_hat, ref1, atol=1e-7, equal_nan=True)
    np.testing.assert_allclose(res.y2_hat, ref2, atol=1e-7, equal_nan=True)


@pytest.mark.parametrize("variant", ["paper", "improved"])
def test_dmp_learner_grid_equals_single_runs(trial, variant: str) -> None:
    # the (Q, L, c) grid is the ILC coupling's: improved is run with force_model="ilc" here
    # (its default "learned" coupling does not depend on Q, L, c; checked below)
    ilc = {"force_model": "ilc"} if variant == "improved" else {}
    lr = CoDMPLearner(getattr(LearnerConfig, variant)(c2=0.1, **ilc))
    args = (trial.t_s, trial.y1, trial.y2, trial.force, trial.cycles1, trial.cycles2)
    Q = np.array([0.9, 0.0, 1.0])
    L = np.array([0.1, 0.0, 0.05])
    c = np.array([0.1, 0.0, 0.4])
    grid = lr.run_grid(*args, Q, L, c)
    assert grid.y1_hat.shape == (3, trial.t_s.size) == grid.y2_hat.shape
    for i in (0, 2):
        single = CoDMPLearner(getattr(LearnerConfig, variant)(c2=0.1, Q=Q[i], L=L[i], c=c[i],
                                                              **ilc))
        r = single.run(*args)
        np.testing.assert_allclose(grid.y1_hat[i], r.y1_hat, atol=1e-9, equal_nan=True)
        np.testing.assert_allclose(grid.y2_hat[i], r.y2_hat, atol=1e-9, equal_nan=True)
    # no coupling at all (Q = L = c = 0): the uncoupled learned DMP
    np.testing.assert_allclose(grid.y1_hat[1], grid.y1_dmp, atol=1e-12, equal_nan=True)
    # prepare once, integrate chunks: the sweep's pattern
    prep = lr.prepare(*args)
    a, b = lr.integrate(prep, Q[:2], L[:2], c[:2])
    np.testing.assert_allclose(a, grid.y1_hat[:2], rtol=1e-13, equal_nan=True)
    np.testing.assert_allclose(b, grid.y2_hat[:2], rtol=1e-13, equal_nan=True)
    if variant == "improved":
        learned = CoDMPLearner(LearnerConfig.improved()).run_grid(*args, Q, L, c)
        np.testing.assert_array_equal(learned.y1_hat[0], learned.y1_hat[2])


def test_dmp_learner_participant_without_enough_cycles(trial) -> None:
    lr = CoDMPLearner()
    res = lr.run(trial.t_s, trial.y1, trial.y2, trial.force, trial.cycles1, [])
    assert np.isnan(res.y2_hat).all() and res.dmp2 is None
    assert np.isfinite(res.y1_hat[trial.cycles1[1][0]:trial.cycles1[-1][1]]).all()
    res = lr.run(trial.t_s, trial.y1, trial.y2, trial.force, trial.cycles1[:1], trial.cycles2)
    assert np.isnan(res.y1_hat).all() and res.dmp1 is not None  # fitted, nothing to predict
    assert np.isfinite(res.y2_hat[trial.cycles2[1][0]:trial.cycles2[-1][1]]).all()


def test_dmp_learner_solo_trial_has_no_coupling(trial) -> None:
    res = CoDMPLearner(LearnerConfig.improved()).run(
        trial.t_s, trial.y1, trial.y2, None, trial.cycles1, trial.cycles2)
    np.testing.assert_array_equal(res.y1_hat, res.y1_dmp)
    assert res.ilc is None


def test_dmp_learner_improved_beats_paper_on_cadence_change_and_spike() -> None:
    e = {"paper": [], "improved": [], "baseline": []}
    for seed in range(2):
        tr = synthetic_pair(seed, jitter=0.01, cadence_change=-0.15, spike_n=80.0)
        for v in ("paper", "improved"):
            r = CoDMPLearner(getattr(LearnerConfig, v)()).run(
                tr.t_s, tr.y1, tr.y2, tr.force, tr.cycles1, tr.cycles2)
            e[v] += [rmse(r.y1_hat, tr.y1, tr.cycles1), rmse(r.y2_hat, tr.y2, tr.cycles2)]
        e["baseline"] += [rmse(baseline_predict(tr.t_s, tr.y1, tr.cycles1), tr.y1, tr.cycles1),
                          rmse(baseline_predict(tr.t_s, tr.y2, tr.cycles2), tr.y2, tr.cycles2)]
    m = {k: float(np.mean(v)) for k, v in e.items()}
    # measured (mean over 2 seeds x 2 participants, first 5 predicted cycles):
    # paper 10.71, improved 7.95, baseline 8.44 deg
    assert m["improved"] < 0.85 * m["paper"]
    assert m["improved"] < m["baseline"]


def test_dmp_learner_final_models_save_and_reload(trial, tmp_path) -> None:
    res = CoDMPLearner(LearnerConfig.improved()).run(
        trial.t_s, trial.y1, trial.y2, trial.force, trial.cycles1, trial.cycles2)
    assert res.dmp1 is not None and res.ilc is not None
    res.dmp1.save(tmp_path / "p1.json")
    back = PeriodicDMP.load(tmp_path / "p1.json")
    assert back.to_dict() == res.dmp1.to_dict()
    ilc = PhaseILC.from_dict(json.loads(json.dumps(res.ilc.to_dict())))
    assert ilc.feedforward.tobytes() == res.ilc.feedforward.tobytes()


# --------------------------------------------------------------------------- baseline
def test_dmp_baseline_predicts_each_cycle_from_the_previous(trial) -> None:
    t, y, cyc = trial.t_s, trial.y1, trial.cycles1
    pred = baseline_predict(t, y, cyc, method="lwr")
    dt = float(t[1] - t[0])
    assert np.isnan(pred[: cyc[1][0]]).all() and np.isnan(pred[cyc[-1][1] :]).all()
    for k in (1, 4):
        (ps, pe), (s, e) = cyc[k - 1], cyc[k]
        d = PeriodicDMP().fit(np.arange(pe - ps) * dt, y[ps:pe], period_s=(pe - ps) * dt)
        np.testing.assert_array_equal(pred[s:e], d.rollout(np.arange(e - s) * dt))
    # perfectly periodic data, cycles of whole samples: the global baseline is near exact
    tt = np.arange(1000) / 100.0
    yy = 30 + 20 * np.sin(TWO_PI * tt / 1.25)
    cc = [(i * 125, (i + 1) * 125) for i in range(8)]
    p = baseline_predict(tt, yy, cc, method="global")
    assert np.nanmax(np.abs(p - yy)) < 0.05


# --------------------------------------------------------------------------- bad input
def test_dmp_learner_rejects_bad_cycles_and_arrays(trial) -> None:
    lr = CoDMPLearner()
    t, y1, y2, f = trial.t_s, trial.y1, trial.y2, trial.force
    c1, c2 = trial.cycles1, trial.cycles2
    cases = [
        (dict(cycles1=[*c1[:2], (c1[1][0], c1[2][1])]), "cycles1[2]", "overlap"),
        (dict(cycles2=[(0, 5), *c2[1:]]), "cycles2[0]", "too short"),
        (dict(cycles1=[(0, t.size + 5)]), "cycles1[0]", "outside"),
        (dict(cycles1=[(0.5, 100)]), "cycles1[0]", "integers"),
        (dict(force=f[:-1]), "force", "differs"),
        (dict(y1=np.where(t > 3, np.nan, y1)), "y1", "NaN"),
        (dict(t_s=t[::-1]), "t_s", "increasing"),
    ]
    base = dict(t_s=t, y1=y1, y2=y2, force=f, cycles1=c1, cycles2=c2)
    for edit, key, needle in cases:
        kw = {**base, **edit}
        with pytest.raises(InputError) as info:
            lr.run(**kw)
        assert f"key {key!r}" in str(info.value) and needle in str(info.value), str(info.value)
    with pytest.raises(InputError, match="same length"):
        lr.run_grid(t, y1, y2, f, c1, c2, [0.9, 0.8], [0.1, 0.1, 0.1], 0.1)
    with pytest.raises(InputError, match="'method'"):
        baseline_predict(t, y1, c1, method="batch")


def test_dmp_learner_config_validation_and_toml(tmp_path) -> None:
    with pytest.raises(InputError, match="'variant'"):
        LearnerConfig(variant="best")
    with pytest.raises(InputError, match="'Q'"):
        LearnerConfig(Q=-1.0)
    cfg = LearnerConfig.improved(Q=0.5)
    assert cfg.regression == "global" and cfg.rls == "full" and cfg.Q == 0.5
    path = tmp_path / "learner.toml"
    path.write_text('[learner]\nvariant = "improved"\nc = 0.2\n')
    got = LearnerConfig.from_toml(path, table="learner")
    assert got == LearnerConfig.improved(c=0.2)
    path.write_text('variant = "paper"\nQQ = 1.0\n')
    with pytest.raises(InputError) as info:
        LearnerConfig.from_toml(path)
    assert str(path) in str(info.value) and "'QQ'" in str(info.value)
    path.write_text('rls = "kalman"\n')
    with pytest.raises(InputError) as info:
        LearnerConfig.from_toml(path)
    assert str(path) in str(info.value) and "'rls'" in str(info.value)
    path.write_text("c = [\n")
    with pytest.raises(InputError, match="invalid TOML"):
        LearnerConfig.from_toml(path)


def test_dmp_learner_on_real_walking(moore2015_dir) -> None:
    """Solo trial on real data: right and left knee of one walker, labelled heel strikes."""
    data = np.genfromtxt(moore2015_dir / "UnpertPre_data.csv", delimiter=",", names=True)
    ev = np.genfromtxt(moore2015_dir / "UnpertPre__event.csv", delimiter=",", names=True)
    t_raw = data["time"]
    keep = np.concatenate([[True], np.diff(t_raw) > 0])
    fs = 100.0
    t = np.arange(5.0, 40.0, 1 / fs)  # uniform grid, resampled by linear interpolation
    y_r = np.interp(t, t_raw[keep], np.degrees(data["RightKneeFlexionAngle"][keep]))
    y_l = np.interp(t, t_raw[keep], np.degrees(data["LeftKneeFlexionAngle"][keep]))

    def cycles(hs: np.ndarray) -> list[tuple[int, int]]:
        idx = np.round((hs[np.isfinite(hs)] - t[0]) * fs).astype(int)
        idx = idx[(idx >= 0) & (idx < t.size)]
        return [(int(a), int(b)) for a, b in itertools.pairwise(idx)]

    c_r, c_l = cycles(ev["rhs"]), cycles(ev["lhs"])
    assert len(c_r) >= 20 and len(c_l) >= 20
    e = {}
    for v in ("paper", "improved"):
        r = CoDMPLearner(getattr(LearnerConfig, v)()).run(t, y_r, y_l, None, c_r, c_l)
        e[v] = (rmse(r.y1_hat, y_r, c_r), rmse(r.y2_hat, y_l, c_l), rmse(r.y1_hat, y_r, c_r, 99))
    b = (rmse(baseline_predict(t, y_r, c_r), y_r, c_r),
         rmse(baseline_predict(t, y_l, c_l), y_l, c_l))
    # measured (first 5 predicted cycles, right / left; right over all 25 cycles):
    # paper 3.58 / 4.94 (all: 9.96, the free-running phase drifts; 3.99 / 5.21 / 14.0 with
    # the former psi < 1e-6 freeze, which is not Eq. 9), improved 3.13 / 3.91
    # (all: 3.63), baseline lwr 4.53 / 5.84 deg
    assert e["improved"][0] < 3.4 and e["improved"][1] < 4.2 and e["improved"][2] < 4.0
    assert e["paper"][0] < b[0] and e["paper"][1] < b[1] and e["paper"][2] > 8.0
    assert 4.3 < b[0] < 4.8 and 5.6 < b[1] < 6.1
