"""The paper's evaluation (Section IV, Table II), made exact and causal.

Protocol
--------
For every pair, trial and participant of a dataset:

1. The trial is processed by :meth:`exo_codmp.dataset.Dataset.process_trial` (uniform time grid,
   heel strikes of each participant, gait cycles ``[start, end)`` from one heel strike to the
   next). A trial that cannot be evaluated (long NaN runs, fewer than 2 cycles) is refused with
   :class:`exo_codmp.dataset.TrialNotUsableError`.
2. The interaction force fed to the Co-DMP is the Eq. 1 projection of the raw load-cell tension
   and IMU yaw, resampled onto the same grid and low-pass filtered with the **causal** form of
   the 10 Hz Butterworth filter (the zero-phase filter of the offline processing would let the
   model see up to a few samples of future force). See :func:`causal_sagittal_force`.
3. Co-DMP with learning (Algorithm 1, :class:`exo_codmp.dmp.CoDMPLearner`) with the method's
   configuration (``LearnerConfig.paper()`` or ``LearnerConfig.improved()``, or the Q, L, c given)
   and the baseline (:func:`exo_codmp.dmp.baseline_predict`: a batch DMP fitted on cycle k-1
   predicts cycle k; ``method="lwr"`` for ``paper`` -- the paper's baseline -- and ``"global"``
   for ``improved`` so that the comparison isolates coupling and learning, not the regression).
   Both are causal: the output at a sample uses measurements up to the previous one only.
4. RMSE (degrees) over the **first N predicted cycles**: cycles 2 .. N+1 of the participant
   (1-based; cycle 1 is the demonstration and has no prediction). If the trial has fewer
   cycles, all predicted cycles are used and ``cycles_used`` says how many (>= 1). The RMSE pools
   all samples of those cycles, on the samples where both models give a prediction, so both
   columns are computed over exactly the same samples.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from exo_codmp.errors import InputError

if TYPE_CHECKING:  # pragma: no cover
    from exo_codmp.dataset import Dataset, ProcessedTrial
    from exo_codmp.dmp import LearnerConfig, PeriodicDMP, PhaseILC
    from exo_codmp.dmp.force_coupling import CouplingPool, CouplingState

__all__ = [
    "METHODS",
    "ROLES",
    "EvalConfig",
    "EvaluationResult",
    "ResultRow",
    "TrialEvaluation",
    "causal_sagittal_force",
    "evaluate_dataset",
    "evaluate_trial",
    "learner_config",
    "prepare_inputs",
    "rmse_over_cycles",
    "scored_cycles",
]

F64 = NDArray[np.float64]
Method = Literal["paper", "improved"]
METHODS: tuple[str, ...] = ("paper", "improved")
ROLES: tuple[str, str] = ("P1", "P2")


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate.

    Parameters
    ----------
    cycles:
        N, the number of predicted cycles scored per participant (paper: 5), >= 1.
    method:
        ``"paper"`` (Eqs. 2-17 as printed; the choices where the paper is silent are in
        docs/formulation.md) or ``"improved"``.
    Q, L, c:
        Override the learner's ILC parameters (Eqs. 15-16); ``None`` keeps the method's.
    causal_force:
        Feed the Co-DMP the causally filtered force (default, see the module docstring);
        ``False`` uses the zero-phase filtered ``force_sagittal_n`` of the processed trial.
    baseline:
        Regression of the baseline DMP, ``"lwr"`` or ``"global"``; ``None`` (default): the
        method's own (``paper`` -> ``lwr``, ``improved`` -> ``global``).
    learner:
        A complete :class:`exo_codmp.dmp.LearnerConfig` to use instead of the method's
        (``method`` then only chooses the default baseline); Q, L, c still override it.
    """

    cycles: int = 5
    method: str = "paper"
    Q: float | None = None
    L: float | None = None
    c: float | None = None
    causal_force: bool = True
    baseline: str | None = None
    learner: LearnerConfig | None = None
    #: carry each participant's learned force coupling from one trial to the next (in trial
    #: order, so causal); False: every trial starts from nothing
    carry_coupling: bool = True

    def __post_init__(self) -> None:
        if self.baseline not in (None, "lwr", "global"):
            raise InputError(f"baseline must be lwr or global, got {self.baseline!r}",
                             key="baseline")
        if isinstance(self.cycles, bool) or not isinstance(self.cycles, int) or self.cycles < 1:
            raise InputError(f"cycles must be an integer >= 1, got {self.cycles!r}", key="cycles")
        if self.method not in METHODS:
            raise InputError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}",
                             key="method")
        for name in ("Q", "L", "c"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v >= 0.0):
                raise InputError(f"{name} must be a finite number >= 0, got {v!r}", key=name)


def learner_config(config: EvalConfig) -> LearnerConfig:
    """The :class:`exo_codmp.dmp.LearnerConfig` of ``config.method`` with its overrides."""
    from dataclasses import replace

    from exo_codmp.dmp import LearnerConfig

    gains = (("Q", config.Q), ("L", config.L), ("c", config.c))
    over: dict[str, Any] = {k: float(v) for k, v in gains if v is not None}
    if config.learner is not None:
        return replace(config.learner, **over)
    if config.method == "paper":
        return LearnerConfig.paper(**over)
    return LearnerConfig.improved(**over)


def baseline_method(config: EvalConfig) -> str:
    """Regression of the baseline: ``"lwr"`` (paper) or ``"global"`` (improved)."""
    if config.baseline is not None:
        return config.baseline
    return "lwr" if config.method == "paper" else "global"


@dataclass(frozen=True)
class ResultRow:
    """One cell pair of Table II: a participant in a trial (the ``--json`` row)."""

    pair: int
    trial: int
    participant: str
    role: str
    rmse_codmp_deg: float
    rmse_baseline_deg: float
    cycles_used: int
    #: the same learner with the force removed (zero coupling): the ablation
    rmse_uncoupled_deg: float = float("nan")

    def to_json(self) -> dict[str, Any]:
        return {"pair": self.pair, "trial": self.trial, "participant": self.participant,
                "role": self.role, "rmse_codmp_deg": float(self.rmse_codmp_deg),
                "rmse_uncoupled_deg": float(self.rmse_uncoupled_deg),
                "rmse_baseline_deg": float(self.rmse_baseline_deg),
                "cycles_used": int(self.cycles_used)}


@dataclass
class TrialEvaluation:
    """Everything computed for one trial (arrays of shape (N,) on ``t_s``)."""

    pair: int
    trial: int
    file: str
    t_s: F64
    knee_deg: dict[str, F64]
    force_n: F64 | None                  #: the force the Co-DMP saw (causal), N
    codmp_deg: dict[str, F64]
    baseline_deg: dict[str, F64]
    uncoupled_deg: dict[str, F64]
    cycles: dict[str, list[tuple[int, int]]]
    scored: dict[str, list[tuple[int, int]]]
    rows: list[ResultRow]
    dmp: dict[str, PeriodicDMP]
    ilc: PhaseILC | None
    force_rms_per_cycle_n: F64
    warnings: list[str] = field(default_factory=list)
    coupling_states: tuple[CouplingState | None, CouplingState | None] = (None, None)
    coupling_record: tuple[float, ...] = ()  #: pooled held-out record after this trial


@dataclass
class EvaluationResult:
    """The whole dataset's evaluation: rows in (pair, trial, role) order, and per trial."""

    dataset: str
    config: EvalConfig
    trials: list[TrialEvaluation]

    @property
    def rows(self) -> list[ResultRow]:
        return [r for t in self.trials for r in t.rows]

    def to_json(self) -> dict[str, Any]:
        """The ``exo-codmp fit --json`` document."""
        return {"dataset": self.dataset, "cycles": int(self.config.cycles),
                "rows": [r.to_json() for r in self.rows]}


def scored_cycles(cycles: Sequence[tuple[int, int]], n: int) -> list[tuple[int, int]]:
    """The cycles scored: the 2nd .. (n+1)-th (the first has no prediction)."""
    return [tuple(c) for c in list(cycles)[1 : 1 + n]]  # type: ignore[misc]


def rmse_over_cycles(
    y: F64, y_hat: F64, cycles: Sequence[tuple[int, int]], mask: NDArray[np.bool_] | None = None
) -> float | F64:
    """RMSE of ``y_hat`` against ``y`` pooled over the samples of ``cycles``.

    Parameters
    ----------
    y, y_hat:
        (N,) measured and predicted; ``y_hat`` may be (G, N) (one row per grid point), then the
        result is (G,).
    cycles:
        ``[start, end)`` sample ranges.
    mask:
        (N,) samples to use (default: where ``y`` and ``y_hat`` are finite).
    """
    idx = np.zeros(y.shape[-1], dtype=bool)
    for a, b in cycles:
        idx[a:b] = True
    ok = idx & np.isfinite(y)
    if mask is not None:
        ok &= mask
    yh = np.asarray(y_hat)
    if yh.ndim == 1:
        ok &= np.isfinite(yh)
    if not ok.any():
        return float("nan")
    err = yh[..., ok] - y[ok]
    out = np.sqrt(np.mean(err * err, axis=-1))
    return float(out) if yh.ndim == 1 else np.asarray(out, dtype=np.float64)


def causal_sagittal_force(ds: Dataset, pt: ProcessedTrial) -> F64 | None:
    """Eq. 1 projection of the raw force onto ``pt.t_s``, then the causal 10 Hz low-pass.

    Returns ``None`` for a trial without interaction force.
    """
    from exo_codmp.signals import (
        fill_nan_linear,
        lowpass_causal,
        sagittal_force_from_deg,
    )

    if pt.force_sagittal_n is None:
        return None
    raw = ds.read_trial(pt.pair, pt.trial)
    t_raw = np.asarray(raw.columns["time_s"], dtype=np.float64)
    if raw.force_kind == "force_n+yaw_deg":
        fn = sagittal_force_from_deg(raw.columns["force_n"], raw.columns["yaw_deg"],
                                     0.0 if raw.yaw0_deg is None else raw.yaw0_deg)
    else:
        fn = np.asarray(raw.columns["force_sagittal_n"], dtype=np.float64)
    fn = fill_nan_linear(t_raw, fn)
    on_grid = np.interp(pt.t_s, t_raw, fn)
    out, _state = lowpass_causal(on_grid, pt.fs_hz)
    return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True)
class TrialInputs:
    """What the learner needs for one trial (grid-independent)."""

    pair: int
    trial: int
    file: str
    t_s: F64
    y1: F64
    y2: F64
    force: F64 | None
    cycles1: list[tuple[int, int]]
    cycles2: list[tuple[int, int]]
    ids: tuple[str, str]
    warnings: tuple[str, ...]


def prepare_inputs(ds: Dataset, pair: int, trial: int, config: EvalConfig) -> TrialInputs:
    """Process and validate one trial; raise ``TrialNotUsableError`` if it cannot be scored."""
    pt = ds.process_trial(pair, trial)
    pt.validate_for_fit()
    if config.causal_force:
        force = causal_sagittal_force(ds, pt)
    else:
        force = None if pt.force_sagittal_n is None else np.asarray(pt.force_sagittal_n)
    ids = (ds.participant(pair, "P1").id, ds.participant(pair, "P2").id)
    return TrialInputs(
        pair=pair, trial=trial, file=pt.file, t_s=np.asarray(pt.t_s, dtype=np.float64),
        y1=np.asarray(pt.knee_deg["P1"], dtype=np.float64),
        y2=np.asarray(pt.knee_deg["P2"], dtype=np.float64), force=force,
        cycles1=[tuple(c) for c in pt.cycles["P1"]],  # type: ignore[misc]
        cycles2=[tuple(c) for c in pt.cycles["P2"]],  # type: ignore[misc]
        ids=ids, warnings=tuple(pt.warnings),
    )


def evaluate_trial(inputs: TrialInputs, config: EvalConfig,
                   coupling_states: Sequence[CouplingState | None] | None = None,
                   coupling_pool: CouplingPool | None = None,
                   ) -> TrialEvaluation:
    """Co-DMP with learning and the baseline on one trial, scored per participant.

    ``coupling_states``: (P1, P2) learned couplings from the participants' earlier trials;
    ``coupling_pool``: what everybody else learned before this trial (the population)."""
    from exo_codmp.dmp import CoDMPLearner, baseline_predict
    from exo_codmp.signals import cycle_rms

    lc = learner_config(config)
    pred = CoDMPLearner(lc).run(inputs.t_s, inputs.y1, inputs.y2, inputs.force,
                                inputs.cycles1, inputs.cycles2,
                                coupling_states=coupling_states,
                                coupling_pool=coupling_pool)
    knee = {"P1": inputs.y1, "P2": inputs.y2}
    cyc = {"P1": inputs.cycles1, "P2": inputs.cycles2}
    codmp = {"P1": np.asarray(pred.y1_hat, dtype=np.float64),
             "P2": np.asarray(pred.y2_hat, dtype=np.float64)}
    uncoupled = {"P1": np.asarray(pred.y1_dmp, dtype=np.float64),
                 "P2": np.asarray(pred.y2_dmp, dtype=np.float64)}
    bm = baseline_method(config)

    def baseline(role: str) -> Any:
        try:
            return baseline_predict(inputs.t_s, knee[role], cyc[role], method=bm,
                                    n_basis=lc.n_basis, alpha=lc.alpha, beta=lc.beta)
        except InputError as err:
            if err.source is not None:
                raise
            # name the trial and the participant: the learner's message names only the cycle
            raise InputError(f"pair {inputs.pair} trial {inputs.trial} {role}: baseline: "
                             f"{err.message}", source=inputs.file) from err

    base = {r: np.asarray(baseline(r), dtype=np.float64) for r in ROLES}
    rows: list[ResultRow] = []
    scored: dict[str, list[tuple[int, int]]] = {}
    for i, role in enumerate(ROLES):
        sc = scored_cycles(cyc[role], config.cycles)
        scored[role] = sc
        both = (np.isfinite(codmp[role]) & np.isfinite(base[role])
                & np.isfinite(uncoupled[role]))
        rows.append(ResultRow(
            pair=inputs.pair, trial=inputs.trial, participant=inputs.ids[i], role=role,
            rmse_codmp_deg=float(rmse_over_cycles(knee[role], codmp[role], sc, both)),
            rmse_baseline_deg=float(rmse_over_cycles(knee[role], base[role], sc, both)),
            cycles_used=len(sc),
            rmse_uncoupled_deg=float(rmse_over_cycles(knee[role], uncoupled[role], sc, both)),
        ))
    if pred.dmp1 is None or pred.dmp2 is None:  # pragma: no cover - validated: >= 2 cycles
        raise InputError("a participant has no complete first cycle", source=inputs.file)
    frms = (np.asarray(cycle_rms(inputs.force, inputs.cycles1), dtype=np.float64)
            if inputs.force is not None else np.zeros(0))
    return TrialEvaluation(
        pair=inputs.pair, trial=inputs.trial, file=inputs.file, t_s=inputs.t_s, knee_deg=knee,
        force_n=inputs.force, codmp_deg=codmp, baseline_deg=base, uncoupled_deg=uncoupled,
        cycles=cyc, scored=scored,
        rows=rows, dmp={"P1": pred.dmp1, "P2": pred.dmp2}, ilc=pred.ilc,
        force_rms_per_cycle_n=frms, warnings=list(inputs.warnings),
        coupling_states=pred.coupling_states, coupling_record=pred.coupling_record,
    )


def evaluate_dataset(
    ds: Dataset, config: EvalConfig | None = None, *, label: str | None = None
) -> EvaluationResult:
    """Evaluate every trial of ``ds`` in (pair, trial) order; refuse unusable trials.

    ``label`` is what the result calls the dataset (default: its folder).
    """
    cfg = config or EvalConfig()
    trials = sorted((t.pair, t.trial) for t in ds.trials)
    if not trials:
        raise InputError("the dataset has no trials", source=ds.toml_path, key="trials")
    # Validate every trial first so that nothing is computed for a dataset that will fail.
    inputs = [prepare_inputs(ds, p, k, cfg) for p, k in trials]
    done: list[TrialEvaluation] = []
    learned: dict[str, CouplingState] = {}  # by participant id, in trial order
    record: tuple[float, ...] = ()  # the pooled held-out record of the learned coupling
    for x in inputs:
        states = [learned.get(pid) for pid in x.ids] if cfg.carry_coupling else None
        pool = _coupling_pool(learned, x.ids, record) if cfg.carry_coupling else None
        ev = evaluate_trial(x, cfg, states, pool)
        for pid, st in zip(x.ids, ev.coupling_states, strict=True):
            if st is not None:
                learned[pid] = st
        record = ev.coupling_record
        done.append(ev)
    return EvaluationResult(dataset=str(ds.root) if label is None else label, config=cfg,
                            trials=done)


def _coupling_pool(learned: Mapping[str, CouplingState], ids: Sequence[str],
                   record: tuple[float, ...]) -> CouplingPool | None:
    """What the participants other than ``ids`` learned in earlier trials (the population
    prior of the learned coupling), with the pooled held-out record; None before any."""
    from exo_codmp.dmp.force_coupling import CouplingPool

    if not learned:
        return None
    ref = next(iter(learned.values()))
    others = [st for pid, st in learned.items()
              if pid not in ids and st.feature_names == ref.feature_names]
    d = len(ref.feature_names)
    info = sum((st.info for st in others), np.zeros((d, d)))
    moment = sum((st.moment for st in others), np.zeros(d))
    return CouplingPool(np.asarray(info, dtype=np.float64), np.asarray(moment, dtype=np.float64),
                        record, ref.force_scale_n, ref.feature_names, len(others))
