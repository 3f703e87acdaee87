"""Periodic DMP, incremental regression, Co-DMP and iterative learning (paper Eqs. 2-17).

numpy/scipy only: no CAN, no Pinocchio, no clock, no I/O beyond ``save``/``load``.
The DMP is unit-agnostic (use degrees for knee data); time is in seconds.
See ``docs/formulation.md`` for the equations, the timing semantics and measured figures.

Public API (exact signatures)
-----------------------------
Periodic DMP (``exo_codmp.dmp.periodic``), Eqs. 2-7::

    PeriodicDMP(n_basis=25, alpha=8.0, beta=2.0, *, h=None, centers=None, r=1.0)
        # h: float or (n_basis,) widths, default h_i = n_basis; centers: (n_basis,) in [0, 2 pi),
        # default evenly spaced 2 pi i / n_basis; r: amplitude gain of Eq. 4.
    .fit(t_s, y, period_s=None, method="lwr", *, check_whole=True) -> PeriodicDMP
        # method "lwr" | "global"; t_s (N,) uniform, y (N,) whole cycles (check_whole=False:
        # any signal); period estimated (autocorrelation) if None.
    .rollout(t_s, *, y0=None, z0=None, phase0=None) -> ndarray (N,)
        # from the demonstration's initial state unless y0/z0/phase0 are given;
        # phase(t) = phase0 + (t - t_s[0]) / tau.
    .step(dt, C=0.0, C_dot=0.0) -> float          # online, Eqs. 11-14 form; returns new y
    .get_state() -> DMPState ; .set_state(state: DMPState) -> None     # exact
    .reset(y0=None, z0=None, phase=0.0) -> None   # None: the demonstration's initial y / z
    .forcing(phase) -> float | ndarray             # Eq. 4, phase scalar or (N,)
    .basis(phase) -> ndarray (N, n_basis)          # raw von Mises psi_i, Eq. 5
    .to_dict() -> dict ; PeriodicDMP.from_dict(d) -> PeriodicDMP
    .save(path) -> None ; PeriodicDMP.load(path) -> PeriodicDMP        # versioned JSON
    attributes: period_s, tau (= period_s / (2 pi)), goal, weights (n_basis,), phase, y, z,
                n_basis, alpha, beta, h (n_basis,), centers (n_basis,), r, fitted (bool)
    DMPState(y: float, z: float, phase: float)     # frozen dataclass
    f_goal(y, dt, tau, alpha, beta, goal) -> ndarray (N,)   # Eq. 7, circular central differences
    estimate_period(t_s, y) -> float               # seconds, whole cycles assumed

Incremental regression (``exo_codmp.dmp.rls``), Eqs. 8-10::

    forgetting_factor(dt_s, memory_s) -> float     # lambda = exp(-dt / memory_s)
    PerBasisRLS(centers, h, r=1.0, *, weights=None, p0=1.0, memory_s=None, memory_cycles=None,
                p_max=1e6, psi_min=1e-6, min_phase_step=1e-9)
        .update(phase, f_target, dt=0.0) -> bool   # Eqs. 8-10 per kernel, e with the OLD w;
                                                   # False if frozen (phase not advancing)
        .weights (n_basis,), .P (n_basis,), .last_gain (n_basis,), .to_dict(),
        PerBasisRLS.from_dict(d)
    FullRLS(centers, h, r=1.0, *, weights=None, P=None, p0=1e3, memory_s=None,
            memory_cycles=None, p_max=1e6, min_phase_step=1e-9)
        .update(phase, f_target, dt=0.0) -> bool   # full covariance, converges to "global"
        .weights (n_basis,), .P (n_basis, n_basis), .last_gain, .last_regressor,
        .to_dict(), FullRLS.from_dict(d)
    # memory_cycles: lambda = exp(-dphase / (2 pi memory_cycles)) (forgets per phase advanced);
    # memory_s: lambda = exp(-dt / memory_s); neither: lambda = 1.
    # Updates are frozen while the phase does not advance and per kernel while psi_i < psi_min;
    # P is bounded by p_max (no wind-up).

Co-DMP and ILC (``exo_codmp.dmp.codmp``, ``exo_codmp.dmp.ilc``), Eqs. 11-17::

    CoDMP(dmp1: PeriodicDMP, dmp2: PeriodicDMP, c1=1.0, c2=0.0)
        .step(dt, C12=0.0, C12_dot=0.0) -> tuple[float, float]   # C21 = -C12
        .get_state() -> tuple[DMPState, DMPState] ; .set_state(states) -> None
        .to_dict() ; CoDMP.from_dict(d)
        # DC gain from C to y: c1 / beta (docs/formulation.md)
    PhaseILC(n_bins=50, Q=0.9, L=0.1, c=0.1, *, bound=None)
        .coupling(phase, e) -> float       # Eq. 15: C_k = c e_k + F_c,k(phase), interpolated
        .record(phase, e) -> None          # accumulate e_k of the running cycle per phase bin
        .coupling_record(phase, e) -> float  # .coupling then .record, in one call
        .end_cycle() -> None               # Eq. 16: F_c,k+1 = Q (F_c,k + L e_k), clipped to bound
        .reset() -> None ; .feedforward (n_bins,) ; .to_dict() ; PhaseILC.from_dict(d)
        # Eq. 17: e_k = -F_k (the caller passes e = -force)

Algorithm 1 (``exo_codmp.dmp.learner``)::

    LearnerConfig(variant="paper", Q=0.9, L=0.1, c=0.1, c1=1.0, c2=0.0, n_basis=25,
                  alpha=8.0, beta=2.0, n_bins=50, regression="lwr", rls="per_basis",
                  rls_init="paper", memory_cycles=2.0, phase_mode="free", tau_mode="first",
                  tau_cycles=3, rls_phase="online", phase_hold=False, spike_rejection=False,
                  spike_window_s=1.0, spike_k=4.0, spike_floor_n=1.0, ff_bound=None,
                  c_bound=None, coupled_target=False, rls_psi_min=0.0, rls_p_max=None,
                  force_model="ilc", force_ridge=0.3, force_memory_cycles=10.0,
                  force_gate=True, force_phase_coupling=False, force_lags_s=(0.03, 0.1),
                  force_blocks=8, force_prior=1.0, force_gate_cycles=32.0)
                  # frozen, validated
        LearnerConfig.paper(**overrides)      # Eqs. 2-17 as printed (the defaults above;
            # choices where the paper is silent: docs/formulation.md)
        LearnerConfig.improved(**overrides)   # regression="global", rls="full",
            # rls_init="continue", phase_mode="heel_strike", tau_mode="average",
            # phase_hold=True, coupled_target=True, rls_psi_min=1e-6, rls_p_max=1e6,
            # force_model="learned" (exo_codmp.dmp.force_coupling)
        LearnerConfig.from_toml(path, table=None) ; LearnerConfig.from_mapping(d, source=None)
    CoDMPLearner(config: LearnerConfig | None = None)
        .run(t_s, y1, y2, force, cycles1, cycles2, *, coupling_states=None,
             coupling_pool=None) -> CoDMPPrediction
            # coupling_states: (P1, P2) CouplingState from the participants' earlier trials;
            # coupling_pool: CouplingPool, what the other participants learned before
        .run_grid(t_s, y1, y2, force, cycles1, cycles2, Q, L, c) -> CoDMPPrediction
        .prepare(t_s, y1, y2, force, cycles1, cycles2) -> PreparedTrial   # grid-independent
        .integrate(prepared, Q, L, c) -> tuple[ndarray, ndarray]          # (n_grid, N) each
        # t_s (N,) uniform seconds; y1, y2 (N,) knee angles (any unit); force (N,) sagittal
        # interaction force in N or None (solo trial: no coupling); cycles1/cycles2: list of
        # (start, end) sample indices [start, end) per participant (they differ).
        # Q, L, c: arrays of shape (n_grid,) (scalars broadcast).
        # Causal: the output at sample n uses measurements up to n - 1 only.
    CoDMPPrediction (frozen dataclass):
        y1_hat, y2_hat: ndarray (N,) for run(), (n_grid, N) for run_grid(); NaN where no
                        prediction (before the end of the participant's first cycle, after its
                        last cycle)
        y1_dmp, y2_dmp: ndarray (N,)  the same model without coupling (C = 0)
        coupling_states: (CouplingState | None, CouplingState | None)  learned couplings
        coupling_record: tuple[float, ...]  the pooled held-out record after the trial
        dmp1, dmp2: PeriodicDMP  the final learned models; ilc: PhaseILC | None (run() only)
        .coupling(prepared, Q, L, c) -> (C12 (n_grid, N), F_c (n_grid, n_bins))
    CouplingState (frozen dataclass, exo_codmp.dmp.force_coupling): what a participant's
        learned coupling has learned (info, moment, held_out_gains, gate, force_scale_n,
        feature_names, gains), carried from trial to trial
    CouplingPool (frozen dataclass): the other participants' summed info and moment, the
        pooled held-out record, force_scale_n, feature_names, n_participants
    baseline_predict(t_s, y, cycles, method="lwr", n_basis=25, alpha=8.0, beta=2.0) -> ndarray
        # (N,): for each cycle k >= 1 a batch DMP fitted on cycle k-1 predicts cycle k
        # (rollout from that cycle's initial state, its period); NaN on cycle 0 and outside.

Synthetic data (``exo_codmp.dmp.synthetic``, for examples/tests/benchmarks)::

    knee_like(phase) -> ndarray        # knee flexion [deg], 5..65 deg, swing peak at 72 %
    synthetic_pair(seed=0, *, fs_hz=100.0, n_cycles=12, period_s=1.1, cadence_change=0.0,
                   change_cycle=5, spike_n=0.0, spike_cycle=3, response=0.08,
                   noise_deg=0.3, jitter=0.02) -> SyntheticPair(t_s, y1, y2, force,
                                                                 cycles1, cycles2)

Errors: bad arguments raise ``exo_codmp.errors.InputError`` (``DMPInputError`` subclass,
with ``key=`` naming the argument); using an unfitted DMP raises ``NotFittedError``.
"""

from __future__ import annotations

from exo_codmp.dmp._validate import DMPInputError
from exo_codmp.dmp.codmp import CoDMP
from exo_codmp.dmp.force_coupling import CouplingPool, CouplingState
from exo_codmp.dmp.ilc import PhaseILC
from exo_codmp.dmp.learner import (
    CoDMPLearner,
    CoDMPPrediction,
    LearnerConfig,
    PreparedTrial,
    baseline_predict,
)
from exo_codmp.dmp.periodic import DMPState, PeriodicDMP, estimate_period, f_goal
from exo_codmp.dmp.rls import FullRLS, PerBasisRLS, forgetting_factor
from exo_codmp.dmp.synthetic import knee_like

__all__ = [
    "CoDMP",
    "CoDMPLearner",
    "CoDMPPrediction",
    "CouplingPool",
    "CouplingState",
    "DMPInputError",
    "DMPState",
    "FullRLS",
    "LearnerConfig",
    "PerBasisRLS",
    "PeriodicDMP",
    "PhaseILC",
    "PreparedTrial",
    "baseline_predict",
    "estimate_period",
    "f_goal",
    "forgetting_factor",
    "knee_like",
]
