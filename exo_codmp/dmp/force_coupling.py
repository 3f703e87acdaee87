"""The learned force coupling of ``LearnerConfig.improved()`` (``force_model="learned"``).

What the force tells the model
------------------------------
The uncoupled learner (the DMP of Eqs. 2-10 with its online regression) already learns the
part of the knee that repeats from cycle to cycle, including the mean deflection by the
repeating part of the tie force. What it cannot learn is the cycle-to-cycle variation: when
the partners' relative phase wanders (stride variability, cadence drift), the tie force
changes, and in an entrained dyad that change (a) deflects the knee directly (compliance)
and (b) speeds up or slows down the partner's phase (entrainment, a Kuramoto-like phase
coupling ``tau phi_dot = 1 + k_phi F``). So the coupling is driven by the force INNOVATION
``F_i = F - Fbar(phase)``, the force minus its phase-binned mean over the previous cycles
(an ILC-style memory per phase bin, updated at the end of each cycle), through two pathways:

- output coupling (the role of Eqs. 11-14): causal first-order low-passes of ``F_i`` with the
  time constants ``force_lags_s`` (the knee's mechanical lag is not known in advance);
- phase coupling (linearised ``tau phi_dot = 1 + k_phi F``): the phase offset since the last
  heel strike is ``k_phi / tau`` times the integral of the force, and it moves the knee by
  ``y_dot * dphi``; features ``y_dot_dmp(n) * integral(F_i {1, cos phi, sin phi} dt)``
  (the phase sensitivity of the force law is unknown: its first harmonic is learned).

Gains with sign and scale from the data
---------------------------------------
The gains ``theta`` of ``C(n) = theta . x(n)`` are a ridge regression of the uncoupled
learner's causal residual ``y - y_dmp`` on the features, recursive over the trial with a
forgetting memory of ``force_memory_cycles`` gait cycles and a prior of precision
``force_ridge`` (in samples) toward 0, kept through the forgetting (regularised forgetting:
``A <- lambda A + (1 - lambda) rho I + x x^T``), so an uninformative force gives gains near 0.

Gate (no harm on an uninformative force)
----------------------------------------
The gains are refitted at every heel strike on the completed cycles and held over the next
cycle, so every cycle's coupling is a prediction of data the gains have not seen (held out).
For each held-out cycle the learner records the gain ``1 - SSE(with C) / SSE(without)``
(at least -1: one bad cycle cannot dominate);
``C`` is applied with the gate ``clip(m / se - 1, 0, 1)`` of the mean ``m`` and standard
error ``se`` of the last 8 held-out gains (at least 2): off until the coupling has helped
significantly on held-out cycles, and off again as soon as it stops helping. Gains and held-out
record are carried from a participant's trial to its next (``CouplingState``).

Everything is causal: ``C(n)`` uses the force up to ``n - 1``, the residual up to ``n - 1``
and the uncoupled DMP's own output at ``n`` (itself from measurements up to ``n - 1``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from exo_codmp.dmp.ilc import fill_bins, phase_bin
from exo_codmp.dmp.periodic import TWO_PI

__all__ = ["CouplingState", "LearnedCoupling", "force_features", "learned_coupling"]

FloatArray = NDArray[np.float64]


def _solve(m: FloatArray, v: FloatArray) -> FloatArray:
    """``m x = v`` as a float64 array (numpy types solve's result as any floating dtype)."""
    return np.asarray(np.linalg.solve(m, v), dtype=np.float64)
_GATE_CYCLES = 8  # the gate judges the last 8 held-out cycles


def _gate(gains: list[float]) -> float:
    """0 until the held-out gain is significant: with the mean m and standard error se of
    the per-cycle held-out gains (at least 2 cycles), ``clip(m / se - 1, 0, 1)``: off below
    one standard error, fully on at two."""
    if len(gains) < 2:
        return 0.0
    arr = np.asarray(gains)
    m = float(arr.mean())
    se = float(arr.std(ddof=1)) / math.sqrt(arr.size)
    if m <= 0.0:
        return 0.0
    if se == 0.0:
        return 1.0
    return min(1.0, max(0.0, m / se - 1.0))
_N_BINS = 50


@dataclass(frozen=True)
class CouplingState:
    """What one participant's coupling has learned, carried from one trial to the next
    (trials of a pair are walked in order, so this is causal)."""

    info: FloatArray      #: (d, d) forgetting-weighted sum of x x^T (without the prior)
    moment: FloatArray    #: (d,) forgetting-weighted sum of x * residual
    held_out_gains: tuple[float, ...]  #: per held-out cycle, 1 - SSE(coupled)/SSE(uncoupled)
    gate: float           #: the gate at the end
    force_scale_n: float  #: the force scale of the features (from the first trial's cycle 0)
    feature_names: tuple[str, ...]


@dataclass(frozen=True)
class LearnedCoupling:
    """Result for one participant (arrays (N,))."""

    coupling: FloatArray        #: C(n) applied (gated), same unit as the knee
    ungated: FloatArray         #: theta . x(n) before the gate
    gate: FloatArray            #: the gate in [0, 1]
    gains: FloatArray           #: (n_features,) final gains theta
    feature_names: tuple[str, ...]
    state: CouplingState | None = None  #: to carry into the participant's next trial


def _lowpass(x: FloatArray, dt: float, tau: float) -> FloatArray:
    a = math.exp(-dt / tau)
    out = np.empty_like(x)
    s = 0.0
    for i, v in enumerate(x):
        s = a * s + (1.0 - a) * v
        out[i] = s
    return out


def _innovation(force: FloatArray, phase: FloatArray, cycles: Sequence[tuple[int, int]],
                ) -> FloatArray:
    """F - Fbar(phase): Fbar per phase bin, the mean of the previous cycles (halved weight per
    cycle), updated when a cycle ends; 0 before the first cycle has ended."""
    n = force.size
    out = np.zeros(n)
    fbar: FloatArray | None = None
    bins = phase_bin(np.where(np.isfinite(phase), phase, 0.0), _N_BINS)
    starts = [s for s, _ in cycles]
    for k, (s, e) in enumerate(cycles):
        nxt = starts[k + 1] if k + 1 < len(cycles) else n
        idx = np.arange(s, nxt)
        if fbar is not None:
            out[idx] = force[idx] - fbar[bins[idx]]
        cyc = np.arange(s, e)
        b = phase_bin(TWO_PI * (cyc - s) / (e - s), _N_BINS)
        sums = np.bincount(b, weights=force[cyc], minlength=_N_BINS).astype(np.float64)
        cnt = np.bincount(b, minlength=_N_BINS).astype(np.float64)
        mean = fill_bins(sums, cnt)
        if mean is not None:
            fbar = mean if fbar is None else 0.5 * (fbar + mean)
    return out


def force_features(
    y: FloatArray,
    y_dmp: FloatArray,
    force: FloatArray,
    phase: FloatArray,
    cycles: Sequence[tuple[int, int]],
    dt: float,
    *,
    lags_s: Sequence[float],
    phase_coupling: bool = True,
    force_scale_n: float | None = None,
) -> tuple[FloatArray, tuple[str, ...], float]:
    """The raw coupling features (N, d), their names and the force scale used [N].

    Row n uses the force up to n - 1 and the uncoupled output up to n. Output pathway: the
    force (divided by its scale) through causal first-order low-passes ``lags_s``; phase
    pathway: ``y_dot_dmp(n) / scale * integral since the last heel strike of
    F {1, cos phi, sin phi} dt / T``.
    """
    n = y.size
    names = [f"lp{lag:g}s" for lag in lags_s]
    if phase_coupling:
        names += ["dphi", "dphi_cos", "dphi_sin"]
    s0, e0 = cycles[0]
    spc = float(e0 - s0)
    if force_scale_n is None:
        f_scale = float(np.sqrt(np.mean(force[s0:e0] ** 2)))
        f_scale = f_scale if f_scale > 1e-6 else 1.0
    else:
        f_scale = force_scale_n
    fi = force / f_scale
    feats = np.zeros((n, len(names)))
    for j, lag in enumerate(lags_s):
        feats[1:, j] = _lowpass(fi, dt, float(lag))[:-1]
    if phase_coupling:
        yd = np.gradient(y[s0:e0], dt)
        v_scale = float(np.sqrt(np.mean(yd * yd))) or 1.0
        v = np.zeros(n)
        ok = np.isfinite(y_dmp)
        v[1:] = np.where(ok[1:] & ok[:-1], np.diff(np.where(ok, y_dmp, 0.0)) / dt, 0.0)
        ph = np.where(np.isfinite(phase), phase, 0.0)
        integ = np.zeros((n, 3))
        starts = {s for s, _ in cycles}
        acc = np.zeros(3)
        for m in range(n - 1):
            if m in starts:  # the phase is re-anchored at heel strikes: restart the integral
                acc[:] = 0.0
            acc += fi[m] * np.array([1.0, math.cos(ph[m]), math.sin(ph[m])]) / spc
            integ[m + 1] = acc
        feats[:, -3:] = (v / v_scale)[:, None] * integ
    return feats, tuple(names), f_scale


def learned_coupling(
    y: FloatArray,
    y_dmp: FloatArray,
    feats: FloatArray,
    names: tuple[str, ...],
    cycles: Sequence[tuple[int, int]],
    out_mask: NDArray[np.bool_],
    *,
    ridge: float,
    memory_cycles: float,
    force_scale_n: float,
    gate: bool = True,
    state: CouplingState | None = None,
) -> LearnedCoupling:
    """The learned, gated coupling of one participant (see the module docs).

    Parameters
    ----------
    y, y_dmp : arrays (N,)
        Measured knee and the uncoupled learner's causal output (NaN where it has none).
    feats : array (N, d)
        Features (:func:`force_features`), as the uncoupled learner leaves them: each one
        minus what the same learner would have learned of it (the learner is linear, so
        that is the share of the force-driven knee it cannot learn by itself).
    cycles : list of (start, end)
        The participant's gait cycles.
    out_mask : bool array (N,)
        Samples with an output (cycles 2 ..).
    state : CouplingState, optional
        What the participant's coupling learned in its earlier trials (same features).
    """
    n = y.size
    d = len(names)
    zeros = np.zeros(n)
    if len(cycles) < 2 or d == 0:
        return LearnedCoupling(zeros, zeros.copy(), zeros.copy(), np.zeros(d), tuple(names))
    if state is not None and state.feature_names != tuple(names):
        state = None
    s0, e0 = cycles[0]
    spc = float(e0 - s0)
    f_scale = force_scale_n
    # Gains are refitted at every heel strike on the completed cycles only and held over the
    # cycle, so every cycle's coupling is an out-of-sample prediction (no within-cycle
    # tracking of the residual); the gate compares those held-out predictions.
    lam = math.exp(-1.0 / memory_cycles)  # per cycle
    rho = float(ridge) * spc              # prior precision, in cycles of data
    eye = np.eye(d)
    A = np.zeros((d, d))
    b = np.zeros(d)
    theta: FloatArray = np.zeros(d)
    ok_r = out_mask & np.isfinite(y_dmp)
    resid = np.where(ok_r, y - np.where(np.isfinite(y_dmp), y_dmp, 0.0), 0.0)
    raw = np.zeros(n)
    gate_v = np.zeros(n)
    gains_held: list[float] = []  # per held-out cycle: 1 - SSE(coupled) / SSE(uncoupled)
    g = 0.0
    if state is not None:
        A, b = state.info.copy(), state.moment.copy()
        gains_held = list(state.held_out_gains)
        g = state.gate
        theta = _solve(A + rho * eye, b)
    fitted = state is not None
    for k, (s, _e) in enumerate(cycles):
        nxt = cycles[k + 1][0] if k + 1 < len(cycles) else n
        seg = np.arange(s, nxt)
        raw[seg] = feats[seg] @ theta
        gate_v[seg] = g if gate else 1.0
        use = seg[ok_r[seg]]
        if use.size == 0:
            continue
        x = feats[use]
        r = resid[use]
        if fitted:  # this cycle was predicted with gains it did not see: score it
            sse0 = float(r @ r)
            e1 = r - raw[use]
            if sse0 > 0.0:
                gain_k = max(-1.0, 1.0 - float(e1 @ e1) / sse0)  # a bad cycle counts as -1
                gains_held = [*gains_held, gain_k][-_GATE_CYCLES:]
        A = lam * A + x.T @ x
        b = lam * b + x.T @ r
        theta = _solve(A + rho * eye, b)
        fitted = True
        g = _gate(gains_held)
    st = CouplingState(A, b, tuple(gains_held), g, f_scale, tuple(names))
    return LearnedCoupling(gate_v * raw, raw, gate_v, theta, tuple(names), st)
