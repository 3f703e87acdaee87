"""The learned, gated force coupling (improved): recovers a known compliance, stays shut on a
control, helps on the package generator's informative setting and does no harm on its control.

Seeded, not timed. The dyads of the first tests are built here from first principles (two
phase oscillators with stride variability, a spring tie between the ankles, each knee deflected
by a known compliance through a 60 ms lag), not by the package's generators.
Measured on the package generator (fit protocol, seed 0): informative 1.636 vs 1.869 deg
uncoupled (-12 %); control 1.867 vs 1.867 deg.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from exo_codmp.dataset import load_dataset
from exo_codmp.dmp import CoDMPLearner, LearnerConfig, knee_like
from exo_codmp.evaluation import EvalConfig, evaluate_dataset
from sim_bench.synth import SynthConfig, write_synth
from sim_bench.synth.generate import COUPLING_PRESETS

TWO_PI = 2.0 * math.pi
FS = 100.0


def _walk(rng: np.random.Generator, dur_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two walkers' unwrapped phases (stride 1.05 / 1.15 s, 3 % stride-to-stride wander) and
    the sagittal tie force of a spring between their ankles (signed, N)."""
    n = int(dur_s * FS)
    dt = 1.0 / FS
    om = np.array([TWO_PI / 1.05, TWO_PI / 1.15])
    ph = np.zeros((2, n))
    th = np.array([0.0, rng.uniform(0.5, 1.5)])
    w = om.copy()
    for j in range(n):
        ph[:, j] = th
        w += -0.5 * dt * (w - om) + 0.03 * om * math.sqrt(dt) * rng.normal(size=2)
        th = th + dt * w
    x = 0.3 * np.sin(ph)
    force = 600.0 * (x[0] - x[1]) + rng.normal(0.0, 0.5, n)
    return np.arange(n) * dt, ph, force


def _cycles(ph: np.ndarray) -> list[tuple[int, int]]:
    k = np.floor(ph / TWO_PI)
    hs = np.flatnonzero(np.diff(k) > 0) + 1
    return [(int(a), int(b)) for a, b in itertools.pairwise(hs)]


def _dyad(seed: int, gammas: tuple[float, float], informative: bool = True, dur_s: float = 40.0):
    """Knees ``knee_like(phi_i) - / + gamma_i lp60ms(F)``: the tie pulls P1 back (-F) and P2
    forward (+F). The control (``informative=False``) records the force of another walk."""
    rng = np.random.default_rng(seed)
    t, ph, force = _walk(rng, dur_s)
    a = math.exp(-1.0 / (FS * 0.06))
    lp = np.zeros_like(force)
    for j in range(1, force.size):
        lp[j] = a * lp[j - 1] + (1.0 - a) * force[j - 1]
    knees = [knee_like(np.mod(ph[i], TWO_PI)) + s * g * lp + rng.normal(0.0, 0.1, t.size)
             for i, (s, g) in enumerate(zip((-1.0, 1.0), gammas, strict=True))]
    if not informative:
        _t, _ph, force = _walk(rng, dur_s)
    return t, knees[0], knees[1], force, _cycles(ph[0]), _cycles(ph[1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_learned_coupling_recovers_a_known_compliance_with_the_sign_of_each_partner(
        seed: int) -> None:
    gammas = (0.05, 0.08)  # deg/N: a few deg of deflection for tens of N
    t, y1, y2, force, c1, c2 = _dyad(seed, gammas)
    pred = CoDMPLearner(LearnerConfig.improved()).run(t, y1, y2, force, c1, c2)
    for st, sign, gamma in zip(pred.coupling_states, (1.0, -1.0), gammas, strict=True):
        assert st is not None and st.gains is not None
        # the gains act on s_p F (P1: +F, P2: -F); the knee moves by -gamma F (P1), +gamma F (P2)
        felt = float(np.sum(st.gains)) / st.force_scale_n  # deg per N of s_p F
        physical = sign * felt                                # deg per N of +F
        truth = -gamma if sign > 0 else gamma
        assert np.sign(physical) == np.sign(truth), (physical, truth)
        # measured: P1 -0.0515, -0.0551, -0.0543; P2 0.0846, 0.0879, 0.0815 deg/N (seeds 0-2)
        assert abs(physical - truth) < 0.15 * gamma, (physical, truth)
        assert st.gate == 1.0
    # and it pays: the coupled prediction is much closer than the uncoupled one
    for y, yh, yd in ((y1, pred.y1_hat, pred.y1_dmp), (y2, pred.y2_hat, pred.y2_dmp)):
        ok = np.isfinite(yh)
        rmse_c = np.sqrt(np.mean((y[ok] - yh[ok]) ** 2))
        assert rmse_c < 0.8 * np.sqrt(np.mean((y[ok] - yd[ok]) ** 2))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_learned_coupling_gate_stays_shut_on_an_uninformative_force(seed: int) -> None:
    t, y1, y2, force, c1, c2 = _dyad(seed, (0.0, 0.0), informative=False)
    pred = CoDMPLearner(LearnerConfig.improved()).run(t, y1, y2, force, c1, c2)
    for y, yh, yd in ((y1, pred.y1_hat, pred.y1_dmp), (y2, pred.y2_hat, pred.y2_dmp)):
        ok = np.isfinite(yh)
        # the gate stays shut (seed 2: open on 0.3 % of the samples, by at most 0.01 deg)
        assert np.mean(yh[ok] != yd[ok]) < 0.02
        assert np.max(np.abs(yh[ok] - yd[ok])) < 0.05
        assert (np.sqrt(np.mean((y[ok] - yh[ok]) ** 2))
                <= 1.001 * np.sqrt(np.mean((y[ok] - yd[ok]) ** 2)))
    for st in pred.coupling_states:
        assert st is not None and st.gate == 0.0


def test_learned_coupling_without_force_is_the_uncoupled_learner() -> None:
    t, y1, y2, _force, c1, c2 = _dyad(0, (0.05, 0.08), dur_s=15.0)
    pred = CoDMPLearner(LearnerConfig.improved()).run(t, y1, y2, None, c1, c2)
    ok = np.isfinite(pred.y1_hat)
    assert np.array_equal(pred.y1_hat[ok], pred.y1_dmp[ok])
    assert pred.coupling_states == (None, None)


def _means(tmp_path, coupling: str, seed: int) -> tuple[float, float]:
    d = tmp_path / coupling
    write_synth(d, SynthConfig(seed=seed, **COUPLING_PRESETS[coupling]))
    rows = evaluate_dataset(load_dataset(d), EvalConfig(method="improved")).rows
    return (float(np.mean([r.rmse_codmp_deg for r in rows])),
            float(np.mean([r.rmse_uncoupled_deg for r in rows])))


@pytest.mark.slow
def test_force_coupling_does_no_harm_on_the_control(tmp_path) -> None:
    c, u = _means(tmp_path, "control", 0)
    assert c <= 1.001 * u, (c, u)


@pytest.mark.slow
def test_force_coupling_helps_when_the_force_is_informative(tmp_path) -> None:
    c, u = _means(tmp_path, "informative", 0)
    assert c < 0.9 * u, (c, u)


def _pair_inputs(seed: int):
    rng = np.random.default_rng(seed)
    n = 1200
    cyc = [(s, s + 100) for s in range(0, n - 99, 100)]
    feats = [rng.normal(size=(n, 2)), rng.normal(size=(n, 2))]
    ys = [feats[p] @ np.array([0.8, 0.3]) + 0.3 * rng.normal(size=n) for p in (0, 1)]
    mask = np.zeros(n, dtype=bool)
    mask[100:] = True
    yd = [np.where(mask, 0.0, np.nan) for _ in (0, 1)]
    return ys, yd, feats, [cyc, cyc], [mask, mask]


def _pair(ys, yd, feats, cyc, masks, **kw):
    from exo_codmp.dmp.force_coupling import learned_coupling_pair

    opts = {"ridge": 0.3, "memory_cycles": 10.0, "prior": 1.0, "blocks": 8,
            "gate_cycles": 32.0, "force_scale_n": 1.0}
    opts.update(kw)
    return learned_coupling_pair(ys, yd, feats, ("a", "b"), cyc, masks, **opts)


def test_learned_coupling_pair_is_causal_and_learns_a_shared_gain() -> None:
    ys, yd, feats, cyc, masks = _pair_inputs(0)
    out, record = _pair(ys, yd, feats, cyc, masks)
    for res in out:
        assert res is not None and res.state is not None
        np.testing.assert_allclose(res.gains, [0.8, 0.3], atol=0.1)
    assert len(record) > 0 and np.mean(record) > 0.5
    for j in (150, 437, 1000):
        for p in (0, 1):
            y2 = [y.copy() for y in ys]
            y2[p][j] += 50.0
            f2 = [f.copy() for f in feats]
            f2[p][j] += 50.0
            for ys_, fs_, upto in ((y2, feats, j + 1), (ys, f2, j)):
                o2, _ = _pair(ys_, yd, fs_, cyc, masks)
                for q in (0, 1):
                    a, b = out[q], o2[q]
                    assert a is not None and b is not None
                    # nothing before sample j (y: up to and including j) changes
                    np.testing.assert_array_equal(a.coupling[:upto], b.coupling[:upto])


def test_learned_coupling_pool_prior_and_record_carry_to_new_participants() -> None:
    from exo_codmp.dmp.force_coupling import CouplingPool

    ys, yd, feats, cyc, masks = _pair_inputs(1)
    out, record = _pair(ys, yd, feats, cyc, masks)
    st = out[0].state if out[0] is not None else None
    assert st is not None
    pool = CouplingPool(st.info, st.moment, record, 1.0, ("a", "b"), 1)
    fresh, _ = _pair(*_pair_inputs(2), pool=pool)
    alone, _ = _pair(*_pair_inputs(2))
    for a, b in zip(fresh, alone, strict=True):
        assert a is not None and b is not None
        # with the population's evidence the gate is open from the first predicted sample;
        # alone it is shut until held-out blocks have shown the gain (here: in cycle 1)
        assert a.gate[100:200].min() == 1.0
        assert b.gate[100:112].max() == 0.0 and b.gate[150:200].min() == 1.0
        assert np.any(a.coupling[100:112] != 0.0) and not np.any(b.coupling[100:112])
