"""Algorithm 1 (Co-DMP with learning) as a causal, grid-vectorised learner, and the baseline.

For each participant p (own gait cycles ``cycles_p = [(start, end), ...]``, [start, end)
sample indices):

1. first gait cycle: batch regression (``regression``: "lwr" = paper, "global") of a
   :class:`PeriodicDMP` on cycle 0, period = its duration; no prediction (NaN) during it;
2. every later sample n (from the start of cycle 1): the weights are updated by RLS
   (``rls``: "per_basis" = Eqs. 8-10, "full") with the sample n - 2, whose f_goal (Eq. 7,
   central differences) needs y[n - 3 .. n - 1]; the coupling C12 (Eqs. 15-17) uses the
   force up to n - 1; the Co-DMP (Eqs. 11-14, C21 = -C12) is integrated one step to give
   the output at n. So the output at n uses measurements up to n - 1 only (causal).

The ILC feedforward F_c is indexed by participant 1's phase and updated at the end of each
of participant 1's cycles (Eq. 16); both participants receive ``+C12`` and ``-C12``.

Everything that does not depend on (Q, L, c) -- phases, weights (RLS), the uncoupled DMP
output, the per-cycle binned force errors -- is computed once by :meth:`CoDMPLearner.prepare`;
:meth:`CoDMPLearner.integrate` then runs only the coupled integration, vectorised over a
grid of (Q, L, c) (arrays of shape (n_grid,)). The coupled system is linear, so
``y_hat = y_dmp + (response to the coupling)``, integrated with the same exact
discretisation as :meth:`PeriodicDMP.step`.

Variants (``LearnerConfig.paper()`` / ``LearnerConfig.improved()``), see
``docs/formulation.md`` for what each choice measured.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from exo_codmp.dmp._validate import DMPInputError, as_finite_1d, check_uniform
from exo_codmp.dmp.force_coupling import (
    CouplingPool,
    CouplingState,
    LearnedCoupling,
    clip_force_outliers,
    force_features,
    learned_coupling_pair,
)
from exo_codmp.dmp.ilc import PhaseILC, bin_interp, fill_bins, phase_bin
from exo_codmp.dmp.periodic import TWO_PI, PeriodicDMP, discretize
from exo_codmp.dmp.rls import FullRLS, PerBasisRLS
from exo_codmp.errors import InputError
from exo_codmp.userfiles import check_keys, finite_float, load_toml

__all__ = [
    "CoDMPLearner",
    "CoDMPPrediction",
    "LearnerConfig",
    "PreparedTrial",
    "baseline_predict",
    "causal_hampel",
]

FloatArray = NDArray[np.float64]
_MIN_CYCLE = 8

_CHOICES: dict[str, tuple[str, ...]] = {
    "variant": ("paper", "improved", "custom"),
    "regression": ("lwr", "global"),
    "rls": ("per_basis", "full"),
    "rls_init": ("paper", "continue"),
    "phase_mode": ("free", "heel_strike"),
    "tau_mode": ("first", "previous", "average"),
    "rls_phase": ("online", "retrospective"),
    "force_model": ("ilc", "learned"),
}


@dataclass(frozen=True)
class LearnerConfig:
    """Configuration of :class:`CoDMPLearner` (frozen, validated).

    Attributes
    ----------
    variant : str
        Label: "paper", "improved" or "custom" (informational; the fields decide).
    Q, L, c : float
        ILC gains of Eqs. 15-16 (paper: 0.9, 0.1, 0.1).
    c1, c2 : float
        Co-DMP gains of Eqs. 11-14 (velocity and acceleration terms; paper gives none).
    n_basis, alpha, beta : DMP shape (paper: 25, 8, 2); h_i = n_basis.
    n_bins : int
        Phase bins of the ILC feedforward.
    regression : "lwr" | "global"
        Batch regression of the first cycle.
    rls : "per_basis" | "full"
        Incremental regression (Eqs. 8-10 or the full-covariance RLS).
    rls_init : "paper" | "continue"
        "paper": P_0 = 1 (per-basis) or 1e3 I (full) after the batch fit; "continue": P from
        the batch fit's information (as if the RLS had processed cycle 0).
    memory_cycles : float
        RLS forgetting memory in gait cycles (lambda = exp(-dphase / (2 pi M))).
    phase_mode : "free" | "heel_strike"
        "free": the canonical system of Eq. 6 runs on from cycle 1; "heel_strike": the
        phase is re-anchored to 0 at every heel strike (start of a cycle).
    tau_mode : "first" | "previous" | "average"
        tau from the first cycle (fixed), from the previous cycle's duration, or from the
        mean duration of the last ``tau_cycles`` cycles. When tau changes, z is rescaled so
        that y' = z / tau stays continuous.
    tau_cycles : int
        Number of past cycles averaged by ``tau_mode="average"``.
    rls_phase : "online" | "retrospective"
        "online" (paper): every sample n - 2 is learned at step n with the model's running
        phase; "retrospective": a cycle's samples are learned right after it ends, with
        their exact phase (its duration is then known) -- still causal.
    phase_hold : bool
        With "heel_strike": hold the phase just below 2 pi when a cycle lasts longer than
        expected, instead of wrapping into the next cycle.
    spike_rejection : bool
        Causal Hampel filter on the force before the ILC (window ``spike_window_s``,
        threshold ``spike_k`` scaled MADs, floor ``spike_floor_n`` newtons).
    ff_bound : float or None
        Bound of |F_c| (ILC feedforward); None: unbounded.
    c_bound : float or None
        Bound of |C12|; None: unbounded.
    rls_psi_min : float
        Wind-up protection of the per-basis RLS: a kernel with psi_i below this is frozen for
        the sample (P_i, w_i untouched). Paper: 0 (Eq. 9 as printed: every kernel forgets on
        every sample). ``improved`` keeps 1e-6 available (it runs the full RLS).
    rls_p_max : float or None
        Bound of P (per-basis: clip of every P_i; full: largest diagonal entry). None: no bound
        (the paper).
    coupled_target : bool
        False (paper): the RLS target is Eq. 7 of the measured y, so the weights also learn
        the part of the gait the coupling already explains. True: the target of the coupled
        system, ``f_goal - alpha c1 C - (tau c1 + c2) C_dot`` (Eqs. 11-12 solved for f), so
        the weights learn the gait without the coupling's share (grid-dependent, but linear:
        computed as a correction vectorised over the grid).
    force_model : "ilc" | "learned"
        "ilc": the fixed-gain coupling of Eqs. 15-17 (paper); "learned": the learned, gated
        compliance coupling of :mod:`exo_codmp.dmp.force_coupling` (improved).
    force_ridge, force_memory_cycles, force_prior : float
        Learned coupling: ridge toward 0 (cycles of data), memory of its statistics (gait
        cycles), strength of the prior toward the other participants' pooled gain (cycles).
    force_gate : bool
        Apply the learned coupling only once it has helped on held-out blocks.
    force_phase_coupling : bool
        Add the entrainment features (measured not to pay; off).
    force_lags_s : tuple of float
        Time constants of the force low-passes (the knee's lag) [s].
    force_blocks : int
        Refits (held-out blocks) per gait cycle.
    force_gate_cycles : float
        How many cycles of held-out blocks the gate judges.
    force_clip : float or None
        Learned coupling: the force it sees is clipped, from cycle 1 on, to ``force_clip``
        times the median peak |F| of the last 4 completed cycles (P1's), so a one-off spike
        cannot buy a large deflection (:func:`~exo_codmp.dmp.force_coupling.
        clip_force_outliers`); None: no clip.
    force_gate_z : float
        The gate opens when the mean held-out block gain exceeds ``force_gate_min_gain`` by
        more than ``force_gate_z`` standard errors (fully on one more beyond); default 1
        (z = 2 measured: -0.6 points of coupling gain on the development seeds, no change
        on the controls).
    force_gate_min_gain : float
        The smallest held-out gain (fraction of the SSE) the gate must see; default 0
        (0.01 measured: no change on the development seeds).
    """

    variant: str = "paper"
    Q: float = 0.9
    L: float = 0.1
    c: float = 0.1
    c1: float = 1.0
    c2: float = 0.0
    n_basis: int = 25
    alpha: float = 8.0
    beta: float = 2.0
    n_bins: int = 50
    regression: str = "lwr"
    rls: str = "per_basis"
    rls_init: str = "paper"
    memory_cycles: float = 2.0
    phase_mode: str = "free"
    tau_mode: str = "first"
    tau_cycles: int = 3
    rls_phase: str = "online"
    phase_hold: bool = False
    spike_rejection: bool = False
    spike_window_s: float = 1.0
    spike_k: float = 4.0
    spike_floor_n: float = 1.0
    ff_bound: float | None = None
    c_bound: float | None = None
    coupled_target: bool = False
    # --- issue 15 (coupling that matters): all new fields are declared in this one block ---
    rls_psi_min: float = 0.0
    rls_p_max: float | None = None
    force_model: str = "ilc"
    force_ridge: float = 0.3
    force_memory_cycles: float = 10.0
    force_gate: bool = True
    force_phase_coupling: bool = False
    force_lags_s: tuple[float, ...] = (0.03, 0.1)
    force_blocks: int = 8
    force_prior: float = 1.0
    force_gate_cycles: float = 32.0
    force_clip: float | None = 3.0
    force_gate_z: float = 1.0
    force_gate_min_gain: float = 0.0

    def __post_init__(self) -> None:
        for name, choices in _CHOICES.items():
            v = getattr(self, name)
            if v not in choices:
                raise DMPInputError(f"must be one of {', '.join(choices)}; got {v!r}", key=name)
        for name in ("Q", "L", "c", "c1", "c2"):
            _num(getattr(self, name), name, lo=0.0)
        for name in ("alpha", "beta", "memory_cycles", "spike_window_s", "spike_k",
                     "spike_floor_n"):
            _num(getattr(self, name), name, lo=0.0, strict=True)
        for name in ("ff_bound", "c_bound", "force_clip"):
            if getattr(self, name) is not None:
                _num(getattr(self, name), name, lo=0.0, strict=True)
        for name in ("n_basis", "n_bins", "tau_cycles", "force_blocks"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise DMPInputError(f"must be an integer >= 1, got {v!r}", key=name)
        _num(self.rls_psi_min, "rls_psi_min", lo=0.0)
        _num(self.force_prior, "force_prior", lo=0.0)
        _num(self.force_gate_z, "force_gate_z", lo=0.0)
        _num(self.force_gate_min_gain, "force_gate_min_gain", lo=0.0)
        for name in ("rls_p_max", "force_ridge", "force_memory_cycles", "force_gate_cycles"):
            if getattr(self, name) is not None:
                _num(getattr(self, name), name, lo=0.0, strict=True)
        lags = self.force_lags_s
        if (not isinstance(lags, tuple) or not lags
                or any(isinstance(v, bool) or not isinstance(v, (int, float))
                       or not math.isfinite(v) or v <= 0 for v in lags)):
            raise DMPInputError("must be a non-empty list of time constants > 0 [s]",
                                key="force_lags_s")
        for name in ("phase_hold", "spike_rejection", "coupled_target", "force_gate",
                     "force_phase_coupling"):
            if not isinstance(getattr(self, name), bool):
                raise DMPInputError("must be true or false", key=name)

    @classmethod
    def paper(cls, **overrides: Any) -> LearnerConfig:
        """The paper's formulation: lwr batch fit, per-basis RLS, scalar unbounded ILC,
        free-running phase with tau from the first cycle."""
        return replace(cls(), **overrides)

    @classmethod
    def improved(cls, **overrides: Any) -> LearnerConfig:
        """Measured improvements: global fit, full RLS (continued from the batch fit), phase
        re-anchored at heel strikes with tau from the mean of the last 3 cycles, and the
        learned, gated force coupling (``force_model="learned"``,
        :mod:`exo_codmp.dmp.force_coupling`) instead of the fixed-gain ILC of Eqs. 15-17;
        the force is not spike-filtered (the filter strips the pulse-like tie force)."""
        base = cls(
            variant="improved",
            regression="global",
            rls="full",
            rls_init="continue",
            memory_cycles=2.0,
            phase_mode="heel_strike",
            tau_mode="average",
            phase_hold=True,
            spike_rejection=False,
            coupled_target=True,
            rls_psi_min=1e-6,
            rls_p_max=1e6,
            force_model="learned",
        )
        return replace(base, **overrides)

    @classmethod
    def from_mapping(cls, d: Mapping[str, Any], *, source: str | None = None) -> LearnerConfig:
        """Build from a mapping (e.g. a TOML table); ``variant`` selects the base defaults."""
        check_keys(d, (f.name for f in fields(cls)), source=source, error=DMPInputError)
        kw = dict(d)
        if isinstance(kw.get("force_lags_s"), list):
            kw["force_lags_s"] = tuple(kw["force_lags_s"])
        variant = kw.get("variant", "paper")
        try:
            if variant == "improved":
                return cls.improved(**kw)
            return cls(**kw)
        except InputError as err:
            raise DMPInputError(err.message, source=source, key=err.key) from err
        except TypeError as err:  # pragma: no cover - defensive
            raise DMPInputError(str(err), source=source) from err

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str], table: str | None = None) -> LearnerConfig:
        """Read a config from a TOML file (optionally from ``[table]``)."""
        data = load_toml(path, error=DMPInputError, table=table)
        return cls.from_mapping(data, source=str(path))


def _num(v: Any, key: str, *, lo: float, strict: bool = False) -> float:
    return finite_float(v, key, lo=lo, lo_open=strict, error=DMPInputError)


@dataclass(frozen=True)
class CoDMPPrediction:
    """Output of :meth:`CoDMPLearner.run` / :meth:`CoDMPLearner.run_grid`.

    Attributes
    ----------
    y1_hat, y2_hat : arrays (N,) or (n_grid, N)
        Causal Co-DMP predictions; NaN where there is none (a participant's first cycle,
        samples outside its cycles).
    y1_dmp, y2_dmp : arrays (N,)
        The same learned DMPs without coupling (C = 0).
    dmp1, dmp2 : PeriodicDMP or None
        Final learned models (weights, tau, state at the end); None without a first cycle.
    ilc : PhaseILC or None
        Final ILC state (``run`` with a force only).
    """

    y1_hat: FloatArray
    y2_hat: FloatArray
    y1_dmp: FloatArray
    y2_dmp: FloatArray
    dmp1: PeriodicDMP | None
    dmp2: PeriodicDMP | None
    ilc: PhaseILC | None = None
    coupling_states: tuple[CouplingState | None, CouplingState | None] = (None, None)
    #: the pooled held-out record of the learned coupling after this trial (for the next
    #: trial's :class:`~exo_codmp.dmp.force_coupling.CouplingPool`)
    coupling_record: tuple[float, ...] = ()


@dataclass
class _Participant:
    n0: int  # index of the initial state (last sample of cycle 0); -1 if no prediction
    out_mask: NDArray[np.bool_]
    y_dmp: FloatArray  # uncoupled output (NaN before n0 + 1)
    disc: FloatArray  # (8, N) discretisation per step n (from n-1 to n)
    tau: FloatArray  # (N,)
    phase: FloatArray  # (N,) model phase at each sample
    dmp: PeriodicDMP | None
    z_dmp_end: float
    upd_step: NDArray[np.intp] | None = None  # step n at which an RLS update happened
    upd_m: NDArray[np.intp] | None = None  # the sample m it used
    upd_gain: FloatArray | None = None  # (n_upd, m) gain vectors
    upd_reg: FloatArray | None = None  # (n_upd, m) regressors (full RLS)
    upd_tau: FloatArray | None = None  # (n_upd,) tau used in the update's f_goal
    phi_mid: FloatArray | None = None  # (N, m) r * normalised basis at the step midpoints
    full_rls: bool = False


@dataclass
class PreparedTrial:
    """Everything of one trial that does not depend on (Q, L, c) (see the module docs)."""

    n: int
    dt: float
    parts: tuple[_Participant, _Participant]
    has_force: bool
    e: FloatArray  # (N,) e = -force after optional spike rejection
    versions: NDArray[np.intp]  # (N,) ILC version used at step n
    errors: FloatArray  # (n_versions - 1, n_bins) binned e of participant 1's cycles
    j0: NDArray[np.intp]  # (N,) interpolation of F_c at participant 1's phase of n - 1
    j1: NDArray[np.intp]
    a: FloatArray
    config: LearnerConfig
    ys: tuple[FloatArray, FloatArray] | None = None
    cycles: tuple[list[tuple[int, int]], list[tuple[int, int]]] | None = None


def causal_hampel(x: FloatArray, window: int, k: float, floor: float) -> FloatArray:
    """Causal Hampel filter: a sample farther than ``k`` scaled MADs (at least ``floor``)
    from the median of the last ``window`` samples (itself included) is replaced by it."""
    n = x.size
    w = max(3, int(window))
    out = x.copy()
    if n == 0:
        return out
    pad = np.concatenate([np.full(w - 1, np.nan), x])
    win = np.lib.stride_tricks.sliding_window_view(pad, w)
    med = np.nanmedian(win, axis=1)
    mad = np.nanmedian(np.abs(win - med[:, None]), axis=1)
    thr = np.maximum(k * 1.4826 * mad, floor)
    bad = np.abs(x - med) > thr
    bad[: min(n, 3)] = False
    out[bad] = med[bad]
    return out


def _check_cycles(cycles: Any, n: int, key: str) -> list[tuple[int, int]]:
    if cycles is None:
        return []
    out: list[tuple[int, int]] = []
    try:
        items = list(cycles)
    except TypeError as err:
        raise DMPInputError("must be a list of (start, end) pairs", key=key) from err
    prev_end = 0
    for i, item in enumerate(items):
        try:
            s, e = item
        except (TypeError, ValueError) as err:
            raise DMPInputError("must be a (start, end) pair", key=f"{key}[{i}]") from err
        if isinstance(s, bool) or isinstance(e, bool) or not (
            isinstance(s, (int, np.integer)) and isinstance(e, (int, np.integer))
        ):
            raise DMPInputError("start and end must be integers", key=f"{key}[{i}]")
        s, e = int(s), int(e)
        if not 0 <= s < e <= n:
            raise DMPInputError(f"({s}, {e}) is outside [0, {n}]", key=f"{key}[{i}]")
        if e - s < _MIN_CYCLE:
            raise DMPInputError(
                f"cycle of {e - s} samples is too short (need {_MIN_CYCLE})", key=f"{key}[{i}]"
            )
        if s < prev_end:
            raise DMPInputError("cycles must be sorted and must not overlap", key=f"{key}[{i}]")
        prev_end = e
        out.append((s, e))
    return out


def _fit_first(y: FloatArray, s: int, e: int, dt: float, cfg: LearnerConfig, key: str,
               check_whole: bool = True) -> PeriodicDMP:
    dmp = PeriodicDMP(cfg.n_basis, cfg.alpha, cfg.beta)
    try:
        dmp.fit(np.arange(e - s) * dt, y[s:e], period_s=(e - s) * dt, method=cfg.regression,
                check_whole=check_whole)
    except InputError as err:
        raise DMPInputError(f"first cycle: {err.message}", key=f"{key}[0]") from err
    return dmp


def _phases(cycles: list[tuple[int, int]], n: int, dt: float, cfg: LearnerConfig,
            tau0: float) -> tuple[FloatArray, FloatArray]:
    """Model phase and tau at every sample from the start of cycle 1 (grid-independent).

    ``tau0`` is the fitted first-cycle DMP's tau (its period is the cycle's duration).
    """
    s0, e0 = cycles[0]
    phase = np.full(n, np.nan)
    tau = np.full(n, tau0)
    # cycle 0 (exact: its length is known once it is over)
    idx0 = np.arange(s0, e0)
    phase[idx0] = TWO_PI * (idx0 - s0) / (e0 - s0)
    s1 = cycles[1][0]
    if s1 > e0:  # gap between cycle 0 and 1: continue counting
        g = np.arange(e0, s1)
        phase[g] = np.mod(TWO_PI * (g - s0) / (e0 - s0), TWO_PI)
    if cfg.phase_mode == "free":
        idx = np.arange(s1, n)
        phase[idx] = np.mod((idx - s1) * (dt / tau0), TWO_PI)
        return phase, tau
    hold = TWO_PI * (1.0 - 1e-9)
    for k in range(1, len(cycles)):
        sk = cycles[k][0]
        end = cycles[k + 1][0] if k + 1 < len(cycles) else n
        if cfg.tau_mode == "previous":
            ps, pe = cycles[k - 1]
            tk = (pe - ps) * dt / TWO_PI
        elif cfg.tau_mode == "average":
            past = cycles[max(0, k - cfg.tau_cycles) : k]
            tk = float(np.mean([e_ - s_ for s_, e_ in past])) * dt / TWO_PI
        else:
            tk = tau0
        idx = np.arange(sk, end)
        ph = (idx - sk) * (dt / tk)
        ph = np.minimum(ph, hold) if cfg.phase_hold else np.mod(ph, TWO_PI)
        phase[idx] = ph
        tau[idx] = tk
    return phase, tau


def _rls_schedule(cycles: list[tuple[int, int]], phase: FloatArray, tau: FloatArray, n: int,
                  dt: float, cfg: LearnerConfig) -> dict[int, list[tuple[int, float, float]]]:
    """Which samples (m, phase, tau) the RLS learns at each step n (all with m + 1 < n).

    "online" (paper): at step n the sample n - 2 with the model's phase and tau;
    "retrospective": at step e + 1 after a cycle [s, e) ends, all its samples with their
    exact phase 2 pi (m - s) / (e - s) and tau = (e - s) dt / (2 pi).
    """
    out: dict[int, list[tuple[int, float, float]]] = {}
    s1 = cycles[1][0]
    if cfg.rls_phase == "online":
        for m in range(s1, n - 2):
            out[m + 2] = [(m, float(phase[m]), float(tau[m]))]
        return out
    for s, e in cycles[1:]:
        if e + 1 >= n:
            break
        tk = (e - s) * dt / TWO_PI
        out[e + 1] = [(m, TWO_PI * (m - s) / (e - s), tk) for m in range(max(s, 1), e)]
    return out


def _prepare_participant(y: FloatArray, cycles: list[tuple[int, int]], dt: float,
                         cfg: LearnerConfig, key: str, check_whole: bool = True,
                         ) -> _Participant:
    n = y.size
    out_mask = np.zeros(n, dtype=bool)
    for s, e in cycles[1:]:
        out_mask[s:e] = True
    nan = np.full(n, np.nan)
    if not cycles:
        return _Participant(-1, out_mask, nan, np.zeros((8, n)), np.ones(n), nan.copy(),
                            None, math.nan)
    dmp = _fit_first(y, cycles[0][0], cycles[0][1], dt, cfg, key, check_whole)
    if len(cycles) < 2:
        return _Participant(-1, out_mask, nan, np.zeros((8, n)), np.full(n, dmp.tau),
                            nan.copy(), dmp, math.nan)
    phase, tau = _phases(cycles, n, dt, cfg, dmp.tau)
    s1 = cycles[1][0]
    n0 = s1 - 1
    alpha, beta, g, r = dmp.alpha, dmp.beta, dmp.goal, dmp.r
    # incremental regression (grid-independent)
    s0, e0 = cycles[0]
    rls: PerBasisRLS | FullRLS
    mem = cfg.memory_cycles
    # rls_p_max None: no bound (Eq. 9 as printed); the largest finite float never binds
    p_max = sys.float_info.max if cfg.rls_p_max is None else cfg.rls_p_max
    if cfg.rls == "per_basis":
        if cfg.rls_init == "continue":
            ph0 = TWO_PI * np.arange(e0 - s0) / (e0 - s0)
            p0: Any = 1.0 / (r * r * dmp.basis(ph0).sum(axis=0))
        else:
            p0 = 1.0
        rls = PerBasisRLS(dmp.centers, dmp.h, r, weights=dmp.weights, p0=p0,
                          memory_cycles=mem, psi_min=cfg.rls_psi_min, p_max=p_max)
    else:
        if cfg.rls_init == "continue":
            ph0 = TWO_PI * np.arange(e0 - s0) / (e0 - s0)
            psi = dmp.basis(ph0)
            phi = r * psi / psi.sum(axis=1, keepdims=True)
            pm = np.linalg.inv(phi.T @ phi + 1e-9 * np.eye(dmp.n_basis))
            rls = FullRLS(dmp.centers, dmp.h, r, weights=dmp.weights, P=pm, memory_cycles=mem,
                          p_max=p_max)
        else:
            rls = FullRLS(dmp.centers, dmp.h, r, weights=dmp.weights, p0=1e3,
                          memory_cycles=mem, p_max=p_max)
    # midpoint phases of the steps n-1 -> n
    mid = np.full(n, np.nan)
    dph = np.mod(phase[n0 + 1:] - phase[n0:-1], TWO_PI)
    mid[n0 + 1:] = np.mod(phase[n0:-1] + 0.5 * dph, TWO_PI)
    psi_mid = dmp.basis(mid[n0 + 1:])
    phi_mid = r * psi_mid / psi_mid.sum(axis=1, keepdims=True)
    f_mid = np.zeros(n)
    inv2 = 1.0 / (2.0 * dt)
    invsq = 1.0 / (dt * dt)
    w = rls.weights
    upd_step: list[int] = []
    upd_m: list[int] = []
    gains: list[FloatArray] = []
    regs: list[FloatArray] = []
    upd_tau: list[float] = []
    keep = cfg.coupled_target
    schedule = _rls_schedule(cycles, phase, tau, n, dt, cfg)
    for n_ in range(n0 + 1, n):
        for m, ph_m, tm in schedule.get(n_, ()):
            yd = (y[m + 1] - y[m - 1]) * inv2
            ydd = (y[m + 1] - 2.0 * y[m] + y[m - 1]) * invsq
            fg = tm * tm * ydd - alpha * (beta * (g - y[m]) - tm * yd)
            if rls.update(ph_m, float(fg), dt) and keep:
                upd_step.append(n_)
                upd_m.append(m)
                upd_tau.append(tm)
                gains.append(rls.last_gain.copy())
                regs.append(rls.last_regressor.copy())
            w = rls.weights
        f_mid[n_] = float(phi_mid[n_ - n0 - 1] @ w)
    # discretisation per step and the uncoupled integration
    disc = np.zeros((8, n))
    cache: dict[float, tuple[float, ...]] = {}
    for tk in np.unique(tau[n0 + 1:]):
        cache[float(tk)] = discretize(alpha, beta, float(tk), dt)
    for n_ in range(n0 + 1, n):
        disc[:, n_] = cache[float(tau[n_])]
    y_dmp = np.full(n, np.nan)
    ey = float(y[n0] - g)
    z = float(tau[n0] * (y[n0] - y[n0 - 1]) / dt)
    y_dmp[n0] = y[n0]
    for n_ in range(n0 + 1, n):
        if tau[n_] != tau[n_ - 1]:  # keep y' = z / tau continuous when tau changes
            z *= tau[n_] / tau[n_ - 1]
        p11, p12, p21, p22, _g11, g12, _g21, g22 = disc[:, n_]
        u2 = f_mid[n_] / tau[n_]
        ey, z = p11 * ey + p12 * z + g12 * u2, p21 * ey + p22 * z + g22 * u2
        y_dmp[n_] = g + ey
    final = PeriodicDMP(cfg.n_basis, cfg.alpha, cfg.beta)
    final.weights = rls.weights.copy()
    final.goal, final.period_s = g, float(tau[n - 1] * TWO_PI)
    final.y0, final.z0, final.fitted, final.method = dmp.y0, dmp.z0, True, dmp.method
    final._refresh()
    final.y, final.z = float(y_dmp[n - 1]), z
    final.phase = float(np.mod(phase[n - 1], TWO_PI))
    part = _Participant(n0, out_mask, y_dmp, disc, tau, phase, final, z)
    if keep:
        mb = dmp.n_basis
        part.upd_step = np.array(upd_step, dtype=np.intp)
        part.upd_m = np.array(upd_m, dtype=np.intp)
        part.upd_tau = np.array(upd_tau, dtype=np.float64)
        part.upd_gain = np.array(gains).reshape(-1, mb)
        part.upd_reg = np.array(regs).reshape(-1, mb)
        pm_ = np.zeros((n, mb))
        pm_[n0 + 1:] = phi_mid
        part.phi_mid = pm_
        part.full_rls = cfg.rls == "full"
    return part


class CoDMPLearner:
    """Algorithm 1: Co-DMP with learning, causal, vectorised over a (Q, L, c) grid.

    Parameters
    ----------
    config : LearnerConfig, optional
        Default ``LearnerConfig.paper()``.
    """

    def __init__(self, config: LearnerConfig | None = None) -> None:
        if config is not None and not isinstance(config, LearnerConfig):
            raise DMPInputError("must be a LearnerConfig", key="config")
        self.config = config if config is not None else LearnerConfig.paper()
        self._last_dw: list[FloatArray | None] = []
        self._last_uncoupled: list[FloatArray] | None = None
        self._states_in: list[CouplingState | None] | None = None
        self._states_out: list[CouplingState | None] = [None, None]
        self._pool_in: CouplingPool | None = None
        self._record_out: tuple[float, ...] = ()

    def prepare(
        self,
        t_s: Any,
        y1: Any,
        y2: Any,
        force: Any,
        cycles1: Sequence[tuple[int, int]],
        cycles2: Sequence[tuple[int, int]],
    ) -> PreparedTrial:
        """Compute everything independent of (Q, L, c) for one trial.

        Parameters
        ----------
        t_s : array (N,)
            Uniform time [s].
        y1, y2 : arrays (N,)
            Knee angles of participants 1 and 2 (any unit, the same for both).
        force : array (N,) or None
            Sagittal interaction force [N]; None for a solo trial (no coupling).
        cycles1, cycles2 : lists of (start, end)
            Gait cycles per participant, sample indices [start, end) on ``t_s``.
        """
        cfg = self.config
        t = as_finite_1d(t_s, "t_s", min_len=2 * _MIN_CYCLE)
        dt = check_uniform(t)
        n = t.size
        ys = []
        for key, yv in (("y1", y1), ("y2", y2)):
            arr = as_finite_1d(yv, key)
            if arr.size != n:
                raise DMPInputError(f"length {arr.size} differs from t_s ({n})", key=key)
            ys.append(arr)
        c1 = _check_cycles(cycles1, n, "cycles1")
        c2 = _check_cycles(cycles2, n, "cycles2")
        p1 = _prepare_participant(ys[0], c1, dt, cfg, "cycles1")
        p2 = _prepare_participant(ys[1], c2, dt, cfg, "cycles2")
        has_force = force is not None
        e = np.zeros(n)
        if force is not None:
            fa = as_finite_1d(force, "force")
            if fa.size != n:
                raise DMPInputError(f"length {fa.size} differs from t_s ({n})", key="force")
            if cfg.spike_rejection:
                fa = causal_hampel(fa, round(cfg.spike_window_s / dt), cfg.spike_k,
                                   cfg.spike_floor_n)
            e = -fa  # Eq. 17
        # ILC bookkeeping on participant 1's cycles (grid-independent)
        nb = cfg.n_bins
        versions = np.zeros(n, dtype=np.intp)
        errors: list[FloatArray] = []
        read_phase = np.zeros(n)
        if has_force and c1:
            exact = cfg.phase_mode == "heel_strike"
            for k, (s, en) in enumerate(c1):
                idx = np.arange(s, en)
                if k == 0 or exact or p1.n0 < 0:
                    rph = TWO_PI * (idx - s) / (en - s)
                else:
                    rph = np.mod(p1.phase[idx], TWO_PI)
                b = phase_bin(rph, nb)
                sums = np.bincount(b, weights=e[idx], minlength=nb).astype(np.float64)
                cnt = np.bincount(b, minlength=nb).astype(np.float64)
                eb = fill_bins(sums, cnt)
                errors.append(np.zeros(nb) if eb is None else eb)
                versions[en:] += 1
            ph1 = p1.phase.copy()
            ph1[~np.isfinite(ph1)] = 0.0
            read_phase[1:] = ph1[:-1]
        j0, j1, a = bin_interp(read_phase, nb)
        err_arr = np.array(errors) if errors else np.zeros((0, nb))
        return PreparedTrial(n, dt, (p1, p2), has_force, e, versions, err_arr, j0, j1, a, cfg,
                             ys=(ys[0], ys[1]), cycles=(c1, c2))

    def coupling(self, prep: PreparedTrial, Q: Any, L: Any, c: Any,
                 ) -> tuple[FloatArray, FloatArray]:
        """C12 per step and the final feedforward for a grid: ((n_grid, N), (n_grid, n_bins)).

        ``C12[:, n]`` is the coupling applied on the step n-1 -> n (Eqs. 15-17), computed
        from the force up to n - 1 and participant 1's phase at n - 1.
        """
        cfg = prep.config
        q, l_, cc = _grid(Q, L, c)
        ng = q.size
        n = prep.n
        nb = cfg.n_bins
        C = np.zeros((ng, n))
        ff = np.zeros((ng, nb))
        if not prep.has_force:
            return C, ff
        e_prev = np.zeros(n)
        e_prev[1:] = prep.e[:-1]
        C[:] = cc[:, None] * e_prev[None, :]
        nver = prep.errors.shape[0]
        for v in range(nver + 1):
            if v > 0:
                ff = q[:, None] * (ff + l_[:, None] * prep.errors[v - 1][None, :])
                if cfg.ff_bound is not None:
                    np.clip(ff, -cfg.ff_bound, cfg.ff_bound, out=ff)
            sel = np.flatnonzero(prep.versions == v)
            sel = sel[sel >= 1]
            if v == 0 or sel.size == 0:
                continue
            a = prep.a[sel]
            C[:, sel] += (1.0 - a)[None, :] * ff[:, prep.j0[sel]] + a[None, :] * ff[:, prep.j1[sel]]
        if cfg.c_bound is not None:
            np.clip(C, -cfg.c_bound, cfg.c_bound, out=C)
        return C, ff

    def integrate(self, prep: PreparedTrial, Q: Any, L: Any, c: Any,
                  ) -> tuple[FloatArray, FloatArray]:
        """Coupled outputs of both participants for a grid: two arrays (n_grid, N)."""
        return self._integrate(prep, Q, L, c)[:2]

    def learned(self, prep: PreparedTrial, *,
                states: Sequence[CouplingState | None] | None = None,
                pool: CouplingPool | None = None,
                ) -> tuple[list[LearnedCoupling | None], tuple[float, ...]]:
        """The learned, gated force coupling of both participants (``force_model=
        "learned"``, :mod:`exo_codmp.dmp.force_coupling`) and the pooled held-out record
        after the trial; None for a participant without output or a trial without force."""
        cfg = prep.config
        if prep.ys is None or prep.cycles is None or not prep.has_force:
            return [None, None], (() if pool is None else pool.held_out_gains)
        force = -prep.e
        if cfg.force_clip is not None:  # one-off spikes cut to the recent cycles' peaks
            ref = prep.cycles[0] if len(prep.cycles[0]) >= 2 else prep.cycles[1]
            force = clip_force_outliers(force, ref, cfg.force_clip)
        sts = list(states) if states is not None else [None, None]
        if pool is not None:
            f_scale = pool.force_scale_n
        elif any(st is not None for st in sts):
            f_scale = next(st.force_scale_n for st in sts if st is not None)
        else:  # the first trial: the force's RMS over the first cycle (both partners alike)
            s0, e0 = prep.cycles[0][0] if prep.cycles[0] else prep.cycles[1][0]
            f_scale = float(np.sqrt(np.mean(force[s0:e0] ** 2)))
            f_scale = f_scale if f_scale > 1e-6 else 1.0
        shadow = replace(cfg, coupled_target=False)
        feats: list[FloatArray | None] = []
        names: tuple[str, ...] = ()
        for sign, part, y, cyc in zip((1.0, -1.0), prep.parts, prep.ys, prep.cycles,
                                      strict=True):
            if part.n0 < 0:
                feats.append(None)
                continue
            # C21 = -C12: each partner's features carry its sign, so the gains share theirs
            raw, names = force_features(
                y, part.y_dmp, force, part.phase, cyc, prep.dt, lags_s=cfg.force_lags_s,
                force_scale_n=f_scale, sign=sign, phase_coupling=cfg.force_phase_coupling)
            fe = np.zeros_like(raw)
            for j in range(raw.shape[1]):
                # what the uncoupled learner would learn of this feature (it is linear in its
                # input): only the rest is information it does not already have
                col = raw[:, j]
                try:
                    learnt = _prepare_participant(col, cyc, prep.dt, shadow, "feature",
                                                  check_whole=False).y_dmp
                except InputError:  # a feature constant over the first cycle
                    learnt = np.zeros_like(col)
                fe[:, j] = col - np.where(np.isfinite(learnt), learnt, 0.0)
            feats.append(fe)
        return learned_coupling_pair(
            list(prep.ys), [p.y_dmp for p in prep.parts], feats, names, prep.cycles,
            [p.out_mask for p in prep.parts], ridge=cfg.force_ridge,
            memory_cycles=cfg.force_memory_cycles, prior=cfg.force_prior,
            blocks=cfg.force_blocks, gate_cycles=cfg.force_gate_cycles, force_scale_n=f_scale,
            gate=cfg.force_gate, gate_z=cfg.force_gate_z,
            gate_min_gain=cfg.force_gate_min_gain, states=sts, pool=pool)

    def _integrate_learned(self, prep: PreparedTrial, ng: int,
                           ) -> tuple[FloatArray, FloatArray, FloatArray,
                                      list[tuple[float, float]]]:
        lc, self._record_out = self.learned(prep, states=self._states_in, pool=self._pool_in)
        self._states_out = [None if r is None else r.state for r in lc]
        outs: list[FloatArray] = []
        ends: list[tuple[float, float]] = []
        for part, res in zip(prep.parts, lc, strict=True):
            out = np.full((ng, prep.n), np.nan)
            if part.n0 >= 0:
                y = part.y_dmp if res is None else part.y_dmp + res.coupling
                out[:] = y[None, :]
                out[:, ~part.out_mask] = np.nan
                ends.append((float(y[prep.n - 1]), float(part.z_dmp_end)))
            else:
                ends.append((math.nan, math.nan))
            outs.append(out)
        self._last_dw = [None, None]
        return outs[0], outs[1], np.zeros((ng, prep.config.n_bins)), ends

    def _integrate(self, prep: PreparedTrial, Q: Any, L: Any, c: Any,
                   ) -> tuple[FloatArray, FloatArray, FloatArray, list[tuple[float, float]]]:
        cfg = prep.config
        if cfg.force_model == "learned":
            return self._integrate_learned(prep, _grid(Q, L, c)[0].size)
        C, ff = self.coupling(prep, Q, L, c)
        ng, n = C.shape
        dt = prep.dt
        Cd = np.zeros_like(C)
        Cd[:, 2:] = (C[:, 2:] - C[:, 1:-1]) / dt
        outs: list[FloatArray] = []
        ends: list[tuple[float, float]] = []
        dws: list[FloatArray | None] = []
        for sign, part in zip((1.0, -1.0), prep.parts, strict=True):
            out = np.full((ng, n), np.nan)
            if part.n0 < 0:
                outs.append(out)
                ends.append((math.nan, math.nan))
                dws.append(None)
                continue
            dy = np.zeros(ng)
            dz = np.zeros(ng)
            k1 = sign * cfg.c1
            k2 = sign * cfg.c2
            use_c = prep.has_force and (cfg.c1 != 0.0 or cfg.c2 != 0.0)
            disc = part.disc
            tau = part.tau
            dw: FloatArray | None = None
            if use_c:
                upd_m = part.upd_m
                gain = part.upd_gain
                reg = part.upd_reg
                phi_mid = part.phi_mid
                empty_i = np.zeros(0, dtype=np.intp)
                empty_f = np.zeros((0, 0))
                if (part.upd_step is not None and upd_m is not None and gain is not None
                        and reg is not None and phi_mid is not None and part.dmp is not None):
                    dw = np.zeros((ng, part.dmp.n_basis))
                    bounds = np.searchsorted(part.upd_step, np.arange(n + 1))
                    utau = part.upd_tau if part.upd_tau is not None else np.zeros(0)
                    r = part.dmp.r
                else:
                    upd_m, gain, reg, phi_mid = empty_i, empty_f, empty_f, empty_f
                    bounds = np.zeros(n + 1, dtype=np.intp)
                    utau = np.zeros(0)
                    r = 1.0
                alpha = cfg.alpha
                for n_ in range(part.n0 + 1, n):
                    if tau[n_] != tau[n_ - 1]:
                        dz = dz * (tau[n_] / tau[n_ - 1])
                    p11, p12, p21, p22, g11, g12, g21, g22 = disc[:, n_]
                    it = 1.0 / tau[n_]
                    u1 = (k1 * it) * C[:, n_]
                    if dw is not None:
                        for j in range(bounds[n_], bounds[n_ + 1]):
                            m = upd_m[j]
                            dt_target = -(utau[j] * cfg.c1 + cfg.c2) * sign * Cd[:, m] - (
                                alpha * cfg.c1 * sign) * C[:, m]
                            if part.full_rls:
                                innov = dt_target - dw @ reg[j]
                                dw += innov[:, None] * gain[j][None, :]
                            else:
                                dw += (dt_target[:, None] - r * dw) * gain[j][None, :]
                        u2 = (dw @ phi_mid[n_]) * it
                        if k2 != 0.0:
                            u2 = u2 + (k2 * it) * Cd[:, n_]
                        dy, dz = (p11 * dy + p12 * dz + g11 * u1 + g12 * u2,
                                  p21 * dy + p22 * dz + g21 * u1 + g22 * u2)
                    elif k2 != 0.0:
                        u2 = (k2 * it) * Cd[:, n_]
                        dy, dz = (p11 * dy + p12 * dz + g11 * u1 + g12 * u2,
                                  p21 * dy + p22 * dz + g21 * u1 + g22 * u2)
                    else:
                        dy, dz = p11 * dy + p12 * dz + g11 * u1, p21 * dy + p22 * dz + g21 * u1
                    out[:, n_] = dy
            else:
                out[:, part.n0 + 1:] = 0.0
            dws.append(dw)
            out += part.y_dmp[None, :]
            ends.append((float(out[0, n - 1]), float(part.z_dmp_end + dz[0])))
            out[:, ~part.out_mask] = np.nan
            outs.append(out)
        self._last_dw = dws
        return outs[0], outs[1], ff, ends

    def run_grid(self, t_s: Any, y1: Any, y2: Any, force: Any,
                 cycles1: Sequence[tuple[int, int]], cycles2: Sequence[tuple[int, int]],
                 Q: Any, L: Any, c: Any) -> CoDMPPrediction:
        """:meth:`prepare` then :meth:`integrate` for a grid (arrays (n_grid,))."""
        prep = self.prepare(t_s, y1, y2, force, cycles1, cycles2)
        self._last_uncoupled = None
        y1h, y2h = self.integrate(prep, Q, L, c)
        return self._result(prep, y1h, y2h, None, self._last_uncoupled)

    def run(self, t_s: Any, y1: Any, y2: Any, force: Any,
            cycles1: Sequence[tuple[int, int]], cycles2: Sequence[tuple[int, int]],
            *, coupling_states: Sequence[CouplingState | None] | None = None,
            coupling_pool: CouplingPool | None = None,
            ) -> CoDMPPrediction:
        """Run Algorithm 1 on one trial with the config's (Q, L, c); outputs (N,).

        ``coupling_states``: what each participant's learned coupling (``force_model=
        "learned"``) learned in earlier trials; ``coupling_pool``: what the other
        participants of earlier trials learned and the pooled held-out record. The result's
        ``coupling_states`` and ``coupling_record`` carry on."""
        cfg = self.config
        if coupling_pool is not None and not isinstance(coupling_pool, CouplingPool):
            raise DMPInputError("must be a CouplingPool or None", key="coupling_pool")
        self._states_in = None if coupling_states is None else list(coupling_states)
        self._states_out = [None, None]
        self._pool_in = coupling_pool
        self._record_out = () if coupling_pool is None else coupling_pool.held_out_gains
        prep = self.prepare(t_s, y1, y2, force, cycles1, cycles2)
        self._last_uncoupled = None
        y1h, y2h, ff, ends = self._integrate(prep, cfg.Q, cfg.L, cfg.c)
        ilc = None
        if prep.has_force:
            ilc = PhaseILC(cfg.n_bins, cfg.Q, cfg.L, cfg.c, bound=cfg.ff_bound)
            ilc.feedforward = ff[0].copy()
            ilc.cycles = int(prep.errors.shape[0])
        res = self._result(prep, y1h[0], y2h[0], ilc, self._last_uncoupled)
        res = replace(res, coupling_states=(self._states_out[0], self._states_out[1]),
                      coupling_record=self._record_out)
        self._states_in = None
        self._pool_in = None
        for dmp, (ye, ze), dw in zip((res.dmp1, res.dmp2), ends, self._last_dw, strict=True):
            if dmp is not None and math.isfinite(ye):
                dmp.y, dmp.z = ye, ze
            if dmp is not None and dw is not None:
                dmp.set_weights(dmp.weights + dw[0])
        return res

    @staticmethod
    def _result(prep: PreparedTrial, y1h: FloatArray, y2h: FloatArray,
                ilc: PhaseILC | None, uncoupled: list[FloatArray] | None = None,
                ) -> CoDMPPrediction:
        p1, p2 = prep.parts
        u1, u2 = (p1.y_dmp, p2.y_dmp) if uncoupled is None else uncoupled
        d1 = np.where(p1.out_mask, u1, np.nan)
        d2 = np.where(p2.out_mask, u2, np.nan)
        return CoDMPPrediction(y1h, y2h, d1, d2, p1.dmp, p2.dmp, ilc)


def _grid(Q: Any, L: Any, c: Any) -> tuple[FloatArray, FloatArray, FloatArray]:
    arrs = []
    for key, v in (("Q", Q), ("L", L), ("c", c)):
        a = np.atleast_1d(np.asarray(v, dtype=np.float64))
        if a.ndim != 1 or not np.isfinite(a).all() or (a < 0).any():
            raise DMPInputError("must be finite values >= 0, shape (n_grid,)", key=key)
        arrs.append(a)
    try:
        q, l_, cc = np.broadcast_arrays(*arrs)
    except ValueError as err:
        raise DMPInputError("Q, L and c must have the same length (or be scalars)",
                            key="Q") from err
    return q.astype(np.float64), l_.astype(np.float64), cc.astype(np.float64)


def baseline_predict(t_s: Any, y: Any, cycles: Sequence[tuple[int, int]], method: str = "lwr",
                     n_basis: int = 25, alpha: float = 8.0, beta: float = 2.0) -> FloatArray:
    """The paper's baseline: a batch DMP fitted on cycle k-1 predicts cycle k.

    Parameters
    ----------
    t_s : array (N,)
        Uniform time [s].
    y : array (N,)
        Knee angle (any unit).
    cycles : list of (start, end)
        Gait cycles, sample indices [start, end).
    method : "lwr" | "global"
        Batch regression (paper: "lwr").

    Returns
    -------
    array (N,)
        For each cycle k >= 1, the rollout (from the fitted cycle's initial state, period =
        duration of cycle k-1) over cycle k's samples; NaN on cycle 0 and outside cycles.
        Causal: cycle k's prediction uses only samples of cycle k-1.
    """
    t = as_finite_1d(t_s, "t_s", min_len=2)
    dt = check_uniform(t)
    yy = as_finite_1d(y, "y")
    if yy.size != t.size:
        raise DMPInputError(f"length {yy.size} differs from t_s ({t.size})", key="y")
    if method not in ("lwr", "global"):
        raise DMPInputError(f"unknown method {method!r} (use 'lwr' or 'global')", key="method")
    cyc = _check_cycles(cycles, t.size, "cycles")
    cfg = LearnerConfig(n_basis=n_basis, alpha=alpha, beta=beta, regression=method)
    out = np.full(t.size, np.nan)
    for k in range(1, len(cyc)):
        ps, pe = cyc[k - 1]
        s, e = cyc[k]
        try:
            dmp = _fit_first(yy, ps, pe, dt, cfg, f"cycles[{k - 1}]")
        except DMPInputError as err:  # name the cycle by its place and time
            why = err.message.removeprefix("first cycle: ")
            raise DMPInputError(f"cycle {k - 1} ({t[ps]:.2f}-{t[pe - 1] + dt:.2f} s): {why}",
                                key=f"cycles[{k - 1}]") from err
        out[s:e] = dmp.rollout(np.arange(e - s) * dt)
    return out
