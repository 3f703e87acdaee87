"""The learned force coupling of ``LearnerConfig.improved()`` (``force_model="learned"``).

What the force tells the model
------------------------------
The uncoupled learner (the DMP of Eqs. 2-10 with its online regression) already learns the
part of the knee that repeats from cycle to cycle, including the mean deflection by the
repeating part of the tie force. What it cannot learn is the cycle-to-cycle variation: when
the partners' relative phase wanders (stride variability, cadence drift), the tie force
changes, and the knee, which is compliant, is deflected by that change. The coupling is the
physical model of that deflection, with few parameters so that it learns from a few cycles:

- **output coupling (the role of Eqs. 11-14)**: knee deflection = compliance x low-passed
  force, ``C_p(n) = s_p * sum_j theta_p,j * lp_j(F)(n - 1) / F_scale`` with the causal
  first-order low-passes ``lp_j`` of time constants ``force_lags_s`` (0.03 and 0.1 s: two
  lags span the knee's unknown mechanical lag, so theta is "compliance and lag", 2 numbers)
  and ``s_p = +1`` for P1, ``-1`` for P2: the partners feel opposite tie forces
  (the paper's ``C21 = -C12``), so with the sign folded in, both partners' gains have the
  same sign and can be pooled;
- optional phase coupling (``force_phase_coupling``, off by default, measured not to pay:
  ``y_dot_dmp * integral(F {1, cos phi, sin phi})`` since the last heel strike, the
  linearised entrainment ``tau phi_dot = 1 + k F``; it is confounded with the cadence error
  of the phase estimate and lets the gate open on a control).

Only what the learner cannot learn by itself: the uncoupled learner is linear in its input,
so each feature is passed through the same learner and only its unlearnable share (feature
minus the learner's causal output for it) is used (done by the caller, ``CoDMPLearner``).

Gains with sign and scale from the data (causal, held out)
----------------------------------------------------------
Each participant's gains are a ridge regression of its uncoupled learner's causal residual
``y - y_dmp`` on its features, refitted at ``force_blocks`` (8) evenly spaced points of every
gait cycle (block boundaries from the previous cycle's length, the first at the heel strike)
on the samples before that point, and held over the next block, so every block is predicted
with gains that have not seen it. Sufficient statistics ``A = sum x x^T``, ``b = sum x r``
forget with a memory of ``force_memory_cycles`` cycles; the solve is

    theta_p = (A_p + (rho + rho_0) I)^-1 (b_p + rho_0 mu_p),
    mu_p    = (A_others + rho I)^-1 b_others

with ``rho = force_ridge`` cycles of data (toward 0) and ``rho_0 = force_prior`` cycles
toward ``mu_p``, the pooled gain of every OTHER participant seen so far (the partner in this
trial, everyone of earlier trials; a population prior, causal in evaluation order).

Gate (no harm on an uninformative force)
----------------------------------------
For every held-out block the gain ``1 - SSE(with C) / SSE(without)`` (at least -1) is added
to a record pooled over all participants (the same force law applies to everyone) and kept
for the last ``force_gate_cycles`` cycles' blocks; ``C`` is applied with the gate
``clip((m - g_min) / se - z, 0, 1)`` of the record's mean ``m`` and standard error ``se``
(at least 2 blocks; ``z = force_gate_z`` = 1, ``g_min = force_gate_min_gain`` = 0): off
until the coupling has helped significantly on held-out blocks, off again when it stops
helping. Gains, statistics and the record carry from trial to trial
(:class:`CouplingState` per participant, :class:`CouplingPool` for everyone else).

Force outliers: the force the coupling sees is clipped from cycle 1 on to ``force_clip`` (3)
times the median peak |F| of the last 4 completed cycles (:func:`clip_force_outliers`), so a
one-off spike cannot buy a large deflection while the recurring tie pulses pass.

Everything is causal: ``C(n)`` uses the force up to ``n - 1``, the residual up to ``n - 1``
and the uncoupled DMP's own output at ``n`` (itself from measurements up to ``n - 1``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "CouplingPool",
    "CouplingState",
    "LearnedCoupling",
    "block_starts",
    "clip_force_outliers",
    "force_features",
    "held_out_gate",
    "learned_coupling_pair",
]

FloatArray = NDArray[np.float64]


def _solve(m: FloatArray, v: FloatArray) -> FloatArray:
    """``m x = v`` as a float64 array (numpy types solve's result as any floating dtype)."""
    return np.asarray(np.linalg.solve(m, v), dtype=np.float64)


def held_out_gate(gains: Sequence[float], z_open: float = 1.0, min_gain: float = 0.0,
                  ) -> float:
    """0 until the held-out gain is significantly above ``min_gain``: with the mean m and
    standard error se of the held-out gains (at least 2), ``clip((m - min_gain) / se -
    z_open, 0, 1)``: off below ``z_open`` standard errors, fully on one standard error
    beyond. ``min_gain`` keeps a significant but immaterial gain (noise-sized gains that
    happen to help by 0.1 % for a while) from opening it. Consecutive blocks are correlated
    (the same gains predict neighbours), so the nominal one-sided rate (16 % at z = 1) is a
    lower bound of the false opening rate (what the default lets through on an uninformative
    force is immaterial: tests/dmp/test_dmp_force_robustness.py)."""
    if len(gains) < 2:
        return 0.0
    arr = np.asarray(gains, dtype=np.float64)
    m = float(arr.mean())
    se = float(arr.std(ddof=1)) / math.sqrt(arr.size)
    if m <= min_gain:
        return 0.0
    if se == 0.0:
        return 1.0
    return min(1.0, max(0.0, (m - min_gain) / se - z_open))


@dataclass(frozen=True)
class CouplingState:
    """What one participant's coupling has learned, carried from one trial to the next
    (trials of a pair are walked in order, so this is causal)."""

    info: FloatArray      #: (d, d) forgetting-weighted sum of x x^T (without the prior)
    moment: FloatArray    #: (d,) forgetting-weighted sum of x * residual
    held_out_gains: tuple[float, ...]  #: this participant's held-out block gains (recent)
    gate: float           #: the gate at the end
    force_scale_n: float  #: the force scale of the features
    feature_names: tuple[str, ...]
    #: (d,) the gains at the end (sign-folded: x s_p); with the low-passes' unit DC gain,
    #: ``sum(gains) / force_scale_n`` is the knee's compliance [knee unit per N] felt as
    #: ``s_p F`` (P1: +F, P2: -F)
    gains: FloatArray | None = None


@dataclass(frozen=True)
class CouplingPool:
    """What everybody else has learned: the participants of earlier trials other than this
    trial's two (sums of their :class:`CouplingState` statistics) and the pooled held-out
    record of every participant so far (the gate's evidence)."""

    info: FloatArray      #: (d, d) sum of the others' ``info``
    moment: FloatArray    #: (d,) sum of the others' ``moment``
    held_out_gains: tuple[float, ...]  #: pooled held-out block gains, oldest first
    force_scale_n: float  #: the force scale every participant's features use
    feature_names: tuple[str, ...]
    n_participants: int = 0  #: how many participants the sums hold


@dataclass(frozen=True)
class LearnedCoupling:
    """Result for one participant (arrays (N,))."""

    coupling: FloatArray        #: C(n) applied (gated), same unit as the knee
    ungated: FloatArray         #: theta . x(n) before the gate
    gate: FloatArray            #: the gate in [0, 1]
    gains: FloatArray           #: (n_features,) final gains theta (sign-folded: x s_p)
    feature_names: tuple[str, ...]
    state: CouplingState | None = None  #: to carry into the participant's next trial


def _lowpass(x: FloatArray, dt: float, tau: float) -> FloatArray:
    """Causal first-order low-pass ``s[n] = a s[n-1] + (1 - a) x[n]``, a = exp(-dt / tau)."""
    from scipy.signal import lfilter

    a = math.exp(-dt / tau)
    return np.asarray(lfilter([1.0 - a], [1.0, -a], x), dtype=np.float64)


def clip_force_outliers(force: FloatArray, cycles: Sequence[tuple[int, int]], k: float,
                        n_cycles: int = 4, floor_n: float = 1.0) -> FloatArray:
    """The force with one-off outliers clipped, causally (the tie force's pulses kept).

    From the start of gait cycle j >= 1 up to the next cycle's start, ``|F|`` is clipped to
    ``k * max(floor_n, median of the peak |F| of the last n_cycles completed cycles)``
    (cycles that ENDED before cycle j starts). The tie force's pulses recur every cycle, so
    the bound follows them; a one-off spike (a stumble jerking the cable) exceeds the
    recent peaks and is cut to ``k`` times them, so it cannot buy a large deflection.
    Samples before cycle 1 (the demonstration) are untouched."""
    out = np.asarray(force, dtype=np.float64).copy()
    n = out.size
    peaks: list[float] = []
    for j, (s, e) in enumerate(cycles):
        if j >= 1:
            nxt = cycles[j + 1][0] if j + 1 < len(cycles) else n
            done = [pk for (ps, pe), pk in zip(cycles[:j], peaks, strict=True) if pe <= s]
            if done:
                bound = k * max(floor_n, float(np.median(done[-n_cycles:])))
                np.clip(out[s:nxt], -bound, bound, out=out[s:nxt])
        seg = np.asarray(force[s:e], dtype=np.float64)
        peaks.append(float(np.max(np.abs(seg))) if seg.size else 0.0)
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
    force_scale_n: float,
    sign: float = 1.0,
    phase_coupling: bool = False,
) -> tuple[FloatArray, tuple[str, ...]]:
    """The raw coupling features (N, d) of one participant and their names.

    Row n uses the force up to n - 1 and the uncoupled output up to n. Output pathway:
    ``sign * lp_tau(F)(n - 1) / force_scale_n`` for every tau in ``lags_s``; phase pathway
    (``phase_coupling``): ``sign * y_dot_dmp(n) / v_scale * integral since the last heel
    strike of F {1, cos phi, sin phi} dt / (T force_scale_n)``.
    """
    n = y.size
    names = [f"lp{lag:g}s" for lag in lags_s]
    if phase_coupling:
        names += ["dphi", "dphi_cos", "dphi_sin"]
    fi = sign * force / force_scale_n
    feats = np.zeros((n, len(names)))
    for j, lag in enumerate(lags_s):
        feats[1:, j] = _lowpass(fi, dt, float(lag))[:-1]
    if phase_coupling:
        s0, e0 = cycles[0]
        spc = float(e0 - s0)
        yd = np.gradient(y[s0:e0], dt)
        v_scale = float(np.sqrt(np.mean(yd * yd))) or 1.0
        v = np.zeros(n)
        ok = np.isfinite(y_dmp)
        v[1:] = np.where(ok[1:] & ok[:-1], np.diff(np.where(ok, y_dmp, 0.0)) / dt, 0.0)
        ph = np.where(np.isfinite(phase), phase, 0.0)
        terms = fi[:, None] * np.column_stack([np.ones(n), np.cos(ph), np.sin(ph)]) / spc
        integ = np.zeros((n, 3))
        seg_starts = sorted({s for s, _ in cycles} | {0})
        bounds = [*seg_starts, n]
        for a, b in itertools.pairwise(bounds):
            # the phase is re-anchored at heel strikes: the integral restarts there
            integ[a + 1 : b + 1] = np.cumsum(terms[a:b], axis=0)[: max(0, min(b, n - 1) - a)]
        feats[:, -3:] = (v / v_scale)[:, None] * integ
    return feats, tuple(names)


def block_starts(cycles: Sequence[tuple[int, int]], n: int, blocks: int) -> list[tuple[int, int]]:
    """Blocks ``(start, end)`` covering ``[cycles[0][0], n)``: every cycle (up to the next
    cycle's start) cut into ``blocks`` pieces at evenly spaced points of the PREVIOUS cycle's
    length (known when the cycle starts; the first cycle uses its own)."""
    out: list[tuple[int, int]] = []
    for k, (s, e) in enumerate(cycles):
        nxt = cycles[k + 1][0] if k + 1 < len(cycles) else n
        length = (cycles[k - 1][1] - cycles[k - 1][0]) if k > 0 else (e - s)
        cuts = [s + round(j * length / blocks) for j in range(1, blocks)]
        pts = [s, *[c for c in cuts if s < c < nxt], nxt]
        out += [(a, b) for a, b in itertools.pairwise(pts) if b > a]
    return out


@dataclass
class _Learner:
    """One participant's running statistics inside a trial."""

    feats: FloatArray
    resid: FloatArray
    ok: NDArray[np.bool_]
    A: FloatArray
    b: FloatArray
    own: list[float]
    theta: FloatArray
    prev: tuple[int, int] | None = None


def learned_coupling_pair(
    ys: Sequence[FloatArray | None],
    y_dmps: Sequence[FloatArray | None],
    feats: Sequence[FloatArray | None],
    names: tuple[str, ...],
    cycles: Sequence[Sequence[tuple[int, int]]],
    out_masks: Sequence[NDArray[np.bool_]],
    *,
    ridge: float,
    memory_cycles: float,
    prior: float,
    blocks: int,
    gate_cycles: float,
    force_scale_n: float,
    gate: bool = True,
    gate_z: float = 1.0,
    gate_min_gain: float = 0.0,
    states: Sequence[CouplingState | None] = (None, None),
    pool: CouplingPool | None = None,
) -> tuple[list[LearnedCoupling | None], tuple[float, ...]]:
    """The learned, gated coupling of the two participants of a trial (see the module docs).

    ``feats[p]`` (N, d): participant p's features with its sign folded in and the share its
    uncoupled learner learns removed (None: no output for p). Returns one
    :class:`LearnedCoupling` per participant (None where ``feats`` is None) and the pooled
    held-out record after the trial (to carry in the next :class:`CouplingPool`).
    """
    d = len(names)
    if pool is not None and (pool.feature_names != tuple(names) or pool.info.shape != (d, d)):
        pool = None
    record: list[float] = list(pool.held_out_gains) if pool is not None else []
    active = [p for p in range(len(feats)) if feats[p] is not None and len(cycles[p]) >= 2]
    out: list[LearnedCoupling | None] = [None] * len(feats)
    if not active or d == 0:
        return out, tuple(record)
    eye = np.eye(d)
    first = cycles[active[0]][0]
    spc = float(first[1] - first[0])
    rho = float(ridge) * spc
    rho0 = float(prior) * spc
    lam = math.exp(-1.0 / (memory_cycles * blocks))  # per block
    keep = max(2, round(gate_cycles * blocks))
    runs: dict[int, _Learner] = {}
    for p in active:
        y, yd, f = ys[p], y_dmps[p], feats[p]
        assert y is not None and yd is not None and f is not None
        ok = out_masks[p] & np.isfinite(yd)
        resid = np.where(ok, y - np.where(np.isfinite(yd), yd, 0.0), 0.0)
        st = states[p] if p < len(states) else None
        if st is not None and st.feature_names != tuple(names):
            st = None
        A = st.info.copy() if st is not None else np.zeros((d, d))
        b = st.moment.copy() if st is not None else np.zeros(d)
        own = list(st.held_out_gains) if st is not None else []
        runs[p] = _Learner(f, resid, ok, A, b, own, np.zeros(d))
    base_a = pool.info if pool is not None else np.zeros((d, d))
    base_b = pool.moment if pool is not None else np.zeros(d)
    has_pool = pool is not None and pool.n_participants > 0

    def solve(p: int) -> FloatArray:
        me = runs[p]
        oth_a = base_a + sum((runs[q].A for q in runs if q != p), np.zeros((d, d)))
        oth_b = base_b + sum((runs[q].b for q in runs if q != p), np.zeros(d))
        others = has_pool or any(np.any(runs[q].A) for q in runs if q != p)
        if rho0 > 0.0 and others:
            mu = _solve(oth_a + rho * eye, oth_b)
            return _solve(me.A + (rho + rho0) * eye, me.b + rho0 * mu)
        if not np.any(me.A):
            return np.zeros(d)
        return _solve(me.A + rho * eye, me.b)

    n_of = {p: feats[p].shape[0] for p in active}  # type: ignore[union-attr]
    events = sorted((a, p, bnd) for p in active
                    for a, bnd in block_starts(cycles[p], n_of[p], blocks))
    raw = {p: np.zeros(n_of[p]) for p in active}
    gv = {p: np.zeros(n_of[p]) for p in active}
    def learn_previous(me: _Learner) -> None:
        # the block that just ended: score it (held out: its gains did not see it), learn it
        nonlocal record
        if me.prev is None:
            return
        seg = np.arange(*me.prev)
        use = seg[me.ok[seg]]
        if use.size == 0:
            return
        x = me.feats[use]
        r = me.resid[use]
        if np.any(me.theta):
            sse0 = float(r @ r)
            e1 = r - x @ me.theta
            if sse0 > 0.0:
                gk = max(-1.0, 1.0 - float(e1 @ e1) / sse0)  # a bad block counts as -1
                me.own = [*me.own, gk][-keep:]
                record = [*record, gk][-keep:]
        me.A = lam * me.A + x.T @ x
        me.b = lam * me.b + x.T @ r

    for a, p, bnd in events:
        me = runs[p]
        learn_previous(me)
        me.theta = solve(p)
        g = held_out_gate(record, gate_z, gate_min_gain) if gate else 1.0
        sl = slice(a, bnd)
        raw[p][sl] = me.feats[sl] @ me.theta
        gv[p][sl] = g
        me.prev = (a, bnd)
    for p in active:  # the trial's last blocks, for the next trial
        learn_previous(runs[p])
        runs[p].prev = None
    for p in active:
        me = runs[p]
        me.theta = solve(p)  # with the last blocks learned
        st = CouplingState(me.A, me.b, tuple(me.own), float(gv[p][-1]), force_scale_n,
                           tuple(names), me.theta.copy())
        out[p] = LearnedCoupling(gv[p] * raw[p], raw[p], gv[p], me.theta.copy(), tuple(names),
                                 st)
    return out, tuple(record)
