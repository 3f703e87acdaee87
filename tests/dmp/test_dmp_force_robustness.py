"""Robustness of the learned coupling (issue 15): a one-off force spike cannot buy a large
deflection, and the gate stays shut on a force that says nothing about the knee, for any seed
and force scale. Seeded; hypothesis derandomised and bounded; not timed."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.dmp import CoDMPLearner, LearnerConfig
from exo_codmp.dmp.force_coupling import clip_force_outliers, learned_coupling_pair

# the sibling test module's dyad maker, by its own folder (the suite also runs from outside
# the checkout, against the compiled core, where ``tests`` is no package on the path)
sys.path.insert(0, str(Path(__file__).parent))
from test_dmp_force_coupling import FS, _dyad


def _pulses(n_cycles: int = 10, length: int = 100, peak: float = 40.0) -> np.ndarray:
    """A tie force of one tension pulse per cycle (the pulse-like force the clip must keep)."""
    u = np.arange(length) / length
    one = peak * np.exp(-0.5 * ((u - 0.6) / 0.05) ** 2)
    return np.tile(one, n_cycles)


def test_clip_keeps_recurring_pulses_cuts_a_one_off_spike_and_is_causal() -> None:
    f = _pulses()
    cyc = [(k * 100, (k + 1) * 100) for k in range(10)]
    np.testing.assert_array_equal(clip_force_outliers(f, cyc, 2.0), f)  # pulses untouched
    g = f.copy()
    g[530] = 500.0  # a stumble in cycle 5: 12 x the pulse
    out = clip_force_outliers(g, cyc, 2.0)
    assert out[530] == 2.0 * f.max()
    np.testing.assert_array_equal(np.delete(out, 530), np.delete(g, 530))
    # causal: a change at sample j moves nothing before j
    for j in (150, 420, 777):
        h = g.copy()
        h[j] += 1e3
        np.testing.assert_array_equal(clip_force_outliers(h, cyc, 2.0)[:j], out[:j])
    # the demonstration (cycle 0) is never clipped
    g0 = f.copy()
    g0[50] = 1e4
    assert clip_force_outliers(g0, cyc, 2.0)[50] == 1e4


def _spike_case(seed: int, clip: float | str | None = "default") -> tuple[float, float]:
    """The dyad of test_dmp_force_coupling (knees deflected by a known compliance), with a
    stumble: a 0.1 s, 20x force pulse in cycle 12 that the knees do NOT follow (the cable
    jerks, the legs do not). RMSE over that cycle and the next: (coupled, uncoupled)."""
    t, y1, y2, force, c1, c2 = _dyad(seed, (0.05, 0.08))
    s, e = c1[12]
    j = s + (e - s) // 3
    f = force.copy()
    f[j : j + round(0.1 * FS)] += 20.0 * float(np.max(np.abs(force)))
    cfg = LearnerConfig.improved() if clip == "default" else LearnerConfig.improved(
        force_clip=clip)
    pred = CoDMPLearner(cfg).run(t, y1, y2, f, c1, c2)
    idx = np.arange(s, c1[13][1])
    err_c = np.concatenate([(y1 - pred.y1_hat)[idx], (y2 - pred.y2_hat)[idx]])
    err_u = np.concatenate([(y1 - pred.y1_dmp)[idx], (y2 - pred.y2_dmp)[idx]])
    ok = np.isfinite(err_c) & np.isfinite(err_u)
    return (float(np.sqrt(np.mean(err_c[ok] ** 2))), float(np.sqrt(np.mean(err_u[ok] ** 2))))


def test_a_force_spike_cannot_make_the_coupled_reference_much_worse_than_uncoupled() -> None:
    for seed in (0, 1):
        coupled, uncoupled = _spike_case(seed)
        # measured: seed 0 6.05 vs 6.28, seed 1 6.87 vs 8.28 deg (the coupling still pays;
        # the knees' deflection by the 200-400 N tie force is large here)
        assert coupled <= uncoupled + 0.1, (seed, coupled, uncoupled)
    # without the clip, the same spike buys a large deflection (measured 53.0 vs 6.3 deg)
    raw_c, raw_u = _spike_case(0, None)
    assert raw_c > raw_u + 1.0, (raw_c, raw_u)


@settings(max_examples=25, deadline=None, derandomize=True, database=None)
@given(seed=st.integers(0, 10_000), log_scale=st.floats(-3.0, 3.0), d=st.integers(1, 3))
def test_gate_stays_shut_on_an_uninformative_force_for_any_seed_and_scale(
        seed: int, log_scale: float, d: int) -> None:
    """Features of a force unrelated to the residual (any scale, 1-3 of them): the held-out
    gate stays shut, so the coupled output stays the uncoupled one."""
    rng = np.random.default_rng(seed)
    n, length = 2400, 100
    cyc = [(s, s + length) for s in range(0, n - length + 1, length)]
    scale = 10.0 ** log_scale
    # smooth, cycle-varying "force" features (low-passed noise), independent of the knee
    a = math.exp(-1.0 / 8.0)
    feats = []
    for _p in (0, 1):
        x = rng.normal(size=(n, d))
        for j in range(1, n):
            x[j] = a * x[j - 1] + (1.0 - a) * x[j]
        feats.append(scale * x)
    mask = np.zeros(n, dtype=bool)
    mask[length:] = True
    ys = [np.where(mask, rng.normal(0.0, 1.0, n), 0.0) for _ in (0, 1)]
    yd = [np.where(mask, 0.0, np.nan) for _ in (0, 1)]
    names = tuple(f"f{k}" for k in range(d))
    out, _rec = learned_coupling_pair(
        ys, yd, feats, names, [cyc, cyc], [mask, mask], ridge=0.3, memory_cycles=10.0,
        prior=1.0, blocks=8, gate_cycles=32.0, force_scale_n=1.0)
    for y, res in zip(ys, out, strict=True):
        assert res is not None
        r0 = y[mask]
        r1 = y[mask] - res.coupling[mask]
        # what the gate lets through is immaterial: at most 5 % of the residual's RMS ...
        rms_c = float(np.sqrt(np.mean(res.coupling[mask] ** 2)))
        assert rms_c <= 0.05 * float(np.sqrt(np.mean(r0 ** 2))), rms_c
        # ... and the coupled residual is no worse than the uncoupled one by more than 0.5 %
        assert float(r1 @ r1) <= 1.005 * float(r0 @ r0)
