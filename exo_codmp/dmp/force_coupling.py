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
Every coupling output is first a prediction of a sample not yet seen: the learner keeps the
forgetting-weighted squared errors of the residual without (``S0``) and with (``S1``) the
coupling on those held-out samples, and applies ``C`` with the gain
``clip((1 - S1 / S0) / 0.05, 0, 1)``: off until the coupling has reduced the held-out error
on at least half a cycle, fully on when it reduces it by 5 %.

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

__all__ = ["LearnedCoupling", "learned_coupling"]

FloatArray = NDArray[np.float64]
_GATE_MARGIN = 0.05
_N_BINS = 50


@dataclass(frozen=True)
class LearnedCoupling:
    """Result for one participant (arrays (N,))."""

    coupling: FloatArray        #: C(n) applied (gated), same unit as the knee
    ungated: FloatArray         #: theta . x(n) before the gate
    gate: FloatArray            #: the gate in [0, 1]
    gains: FloatArray           #: (n_features,) final gains theta
    feature_names: tuple[str, ...]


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


def learned_coupling(
    y: FloatArray,
    y_dmp: FloatArray,
    force: FloatArray | None,
    phase: FloatArray,
    cycles: Sequence[tuple[int, int]],
    out_mask: NDArray[np.bool_],
    dt: float,
    *,
    ridge: float,
    memory_cycles: float,
    lags_s: Sequence[float],
    phase_coupling: bool = True,
    gate: bool = True,
) -> LearnedCoupling:
    """The learned, gated force coupling of one participant (see the module docs).

    Parameters
    ----------
    y, y_dmp : arrays (N,)
        Measured knee and the uncoupled learner's causal output (NaN where it has none).
    force : array (N,)
        Interaction force as the learner sees it [N] (sign as measured).
    phase : array (N,)
        The participant's model phase [rad] (NaN before its first cycle).
    cycles : list of (start, end)
        The participant's gait cycles.
    out_mask : bool array (N,)
        Samples with an output (cycles 2 ..).
    """
    n = y.size
    names: list[str] = []
    if force is not None:
        names += [f"lp{lag:g}s" for lag in lags_s]
        if phase_coupling:
            names += ["dphi", "dphi_cos", "dphi_sin"]
    d = len(names)
    zeros = np.zeros(n)
    if len(cycles) < 2 or d == 0:
        return LearnedCoupling(zeros, zeros.copy(), zeros.copy(), np.zeros(d), tuple(names))
    s0, e0 = cycles[0]
    spc = float(e0 - s0)
    feats = np.zeros((n, d))
    yd = np.gradient(y[s0:e0], dt)
    v_scale = float(np.sqrt(np.mean(yd * yd))) or 1.0
    v = np.zeros(n)
    ok = np.isfinite(y_dmp)
    v[1:] = np.where(ok[1:] & ok[:-1], np.diff(np.where(ok, y_dmp, 0.0)) / dt, 0.0)
    if force is not None:
        f_scale = float(np.sqrt(np.mean(force[s0:e0] ** 2)))
        f_scale = f_scale if f_scale > 1e-6 else 1.0
        fi = _innovation(force, phase, cycles) / f_scale
        # features at n from data up to n - 1: shift every force-derived signal by one sample
        for j, lag in enumerate(lags_s):
            feats[1:, j] = _lowpass(fi, dt, float(lag))[:-1]
    if force is not None and phase_coupling:
        ph = np.where(np.isfinite(phase), phase, 0.0)
        cyc_per = spc * dt
        integ = np.zeros((n, 3))
        starts = {s for s, _ in cycles}
        acc = np.zeros(3)
        for m in range(n - 1):
            if m in starts:  # the phase is re-anchored at heel strikes: restart the integral
                acc[:] = 0.0
            acc += fi[m] * np.array([1.0, math.cos(ph[m]), math.sin(ph[m])]) * (dt / cyc_per)
            integ[m + 1] = acc
        feats[:, -3:] = (v / v_scale)[:, None] * integ
    # Gains are refitted at every heel strike on the completed cycles only and held over the
    # cycle, so every cycle's coupling is an out-of-sample prediction (no within-cycle
    # tracking of the residual); the gate compares those held-out predictions.
    lam = math.exp(-1.0 / memory_cycles)  # per cycle
    rho = float(ridge) * spc              # prior precision, in cycles of data
    eye = np.eye(d)
    A = np.zeros((d, d))
    b = np.zeros(d)
    theta = np.zeros(d)
    ok_r = out_mask & np.isfinite(y_dmp)
    resid = np.where(ok_r, y - np.where(np.isfinite(y_dmp), y_dmp, 0.0), 0.0)
    raw = np.zeros(n)
    gate_v = np.zeros(n)
    s_0 = 0.0
    s_1 = 0.0
    held = 0
    g = 0.0
    for k, (s, _e) in enumerate(cycles):
        nxt = cycles[k + 1][0] if k + 1 < len(cycles) else n
        seg = np.arange(s, nxt)
        raw[seg] = feats[seg] @ theta
        if gate:
            gate_v[seg] = g
        else:
            gate_v[seg] = 1.0
        use = seg[ok_r[seg]]
        if use.size == 0:
            continue
        x = feats[use]
        r = resid[use]
        if held > 0:  # this cycle was predicted with gains it did not see: score it
            s_0 = lam * s_0 + float(r @ r)
            e1 = r - raw[use]
            s_1 = lam * s_1 + float(e1 @ e1)
        if np.any(theta != 0.0) or held > 0:
            held += 1
        A = lam * A + x.T @ x
        b = lam * b + x.T @ r
        theta = np.linalg.solve(A + rho * eye, b)
        if held > 0 and s_0 > 0.0:
            g = min(1.0, max(0.0, (1.0 - s_1 / s_0) / _GATE_MARGIN))
    return LearnedCoupling(gate_v * raw, raw, gate_v, theta, tuple(names))
