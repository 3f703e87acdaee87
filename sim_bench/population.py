"""A population of wearers on the bench: ``exo-codmp bench --population N --seed S``.

Walker ``i`` of population seed ``S`` is drawn from its own generator
``numpy.random.default_rng([S, i, POPULATION_STREAM])``, uniformly over :data:`RANGES`
(cadence, knee amplitude, muscle stiffness, hip scale, stride-time CV), with a cadence step
of :data:`CADENCE_STEPS` (none with probability 1/2, +20 % or -20 % with 1/4 each) at half
the run; its bench seed (sensor noise, stride variability) comes from the same generator. So
walker ``i`` is the same in any population of that seed, whatever ``N`` and in any order.

:func:`score_walker` runs ONE walker (the deployable controller against the bench, lockstep,
the bundled ``nominal`` scenario's devices and plant with the walker replaced) and returns a
plain dict of its scores and verdicts: a top-level, picklable, pure function of
``(spec, settings, seed)`` (plain dicts and an int in, a plain dict out), which a campaign
layer calls in other processes. :func:`run_population` draws and scores them as a campaign
(local processes or Dask, resumable: docs/campaigns.md); :func:`worst_walker` names the worst.

Scores (docs/bench.md, "A population of wearers"): the tracking RMSE (deg) while ACTIVE; the
RMS interaction torque of the last 5 gait cycles over the first 5 (judged on steady walkers
only: a cadence step changes the gait it has to relearn); torque-limit violations (commanded
or applied beyond the limit); the share of ACTIVE ticks after the first 5 s whose commanded
torque is at the limit (within :data:`AT_LIMIT_FRACTION` of it: the wire's quantisation puts
a saturated command a few mN under the limit); and any safety fault latched. :data:`TARGETS`
holds the limits.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from exo_codmp.errors import InputError

__all__ = ["AT_LIMIT_FRACTION", "CADENCE_STEPS", "DEFAULT_SETTINGS", "POPULATION_STREAM",
           "RANGES", "TARGETS", "PopulationRun", "WalkerStopped", "draw_population",
           "draw_walker", "run_population", "score_walker", "walker_badness", "worst_walker"]

#: The generator stream of a population's walkers: ``default_rng([S, i, POPULATION_STREAM])``.
POPULATION_STREAM = 0x9091
#: Uniform ranges of the drawn walker fields (``sim_bench.walker.WalkerParams`` names, SI).
RANGES: dict[str, tuple[float, float]] = {
    "cadence_hz": (0.7, 1.1),
    "knee_amplitude_rad": (0.75, 1.15),
    "muscle_stiffness_nm_rad": (30.0, 100.0),
    "hip_scale": (0.8, 1.2),
    "stride_cv": (0.01, 0.03),
}
#: The cadence step (relative change of the preferred cadence at half the run) and its
#: probability: none 1/2, +20 % 1/4, -20 % 1/4.
CADENCE_STEPS: tuple[tuple[float, float], ...] = ((0.0, 0.5), (0.2, 0.25), (-0.2, 0.25))
#: The targets every walker must meet (issue 16).
TARGETS: dict[str, float] = {
    "tracking_rmse_deg_max": 2.0,
    "interaction_ratio_max": 0.5,        # last 5 cycles / first 5, steady walkers only
    "torque_limit_violations_max": 0,
    "at_limit_pct_max": 2.0,             # % of ACTIVE ticks after at_limit_after_s
}
#: A command within this fraction of the torque limit counts as at the limit.
AT_LIMIT_FRACTION = 0.005
#: The settings :func:`score_walker` uses for a key the caller leaves out.
DEFAULT_SETTINGS: dict[str, Any] = {
    "duration_s": 60.0,       # run length (the scenarios' 60 s)
    "at_limit_after_s": 5.0,  # the at-limit share counts ticks after this time
    "bus": "lockstep",        # virtual or lockstep (the same frames, lockstep is faster)
    "controller": {},         # BenchSettings fields to override (e.g. {"ilc_L": 0.4})
}
_SETTINGS_KEYS = set(DEFAULT_SETTINGS)


def draw_walker(seed: int, index: int) -> dict[str, Any]:
    """Walker ``index`` of population ``seed``: a plain dict (the :data:`RANGES` fields,
    ``cadence_step``, ``bench_seed``, ``index``)."""
    rng = np.random.default_rng([int(seed), int(index), POPULATION_STREAM])
    spec: dict[str, Any] = {"index": int(index)}
    for name, (lo, hi) in RANGES.items():
        spec[name] = float(rng.uniform(lo, hi))
    steps = [s for s, _ in CADENCE_STEPS]
    probs = [p for _, p in CADENCE_STEPS]
    spec["cadence_step"] = float(steps[int(rng.choice(len(steps), p=probs))])
    spec["bench_seed"] = int(rng.integers(0, 2 ** 31 - 1))
    return spec


def draw_population(n: int, seed: int) -> list[dict[str, Any]]:
    """The first ``n`` walkers of population ``seed`` (:func:`draw_walker`)."""
    return [draw_walker(seed, i) for i in range(int(n))]


def _settings(settings: Mapping[str, Any] | None) -> dict[str, Any]:
    out = dict(DEFAULT_SETTINGS)
    for key, value in (settings or {}).items():
        if key not in _SETTINGS_KEYS:
            raise InputError(f"unknown population setting (known: "
                             f"{', '.join(sorted(_SETTINGS_KEYS))})", key=key)
        out[key] = value
    dur = out["duration_s"]
    if isinstance(dur, bool) or not isinstance(dur, (int, float)) or not (
            math.isfinite(dur) and dur > 0):
        raise InputError(f"must be > 0 s, got {dur!r}", key="duration_s")
    return out


def _scenario(spec: Mapping[str, Any], settings: Mapping[str, Any], seed: int) -> Any:
    from sim_bench.scenario import EventSpec, load_scenario

    base = load_scenario("nominal")
    fields: dict[str, Any] = {k: float(spec[k]) for k in RANGES}
    walker = dataclasses.replace(base.walker, **fields)
    dur = float(settings["duration_s"])
    step = float(spec.get("cadence_step", 0.0))
    events = (EventSpec("cadence", dur / 2.0, math.inf, {"scale": 1.0 + step}),) if step \
        else ()
    return base.with_changes(name=f"walker-{int(spec.get('index', 0))}", duration_s=dur,
                             seed=int(seed), walker=walker, events=events, expectations={},
                             description="a drawn walker (sim_bench.population)")


def score_walker(spec: Mapping[str, Any], settings: Mapping[str, Any] | None,
                 seed: int) -> dict[str, Any]:
    """Run one walker and score it (module docstring): plain dicts and an int in, a plain
    dict out, the same for the same arguments (the run is lockstep and seeded).

    Parameters
    ----------
    spec:
        A walker (:func:`draw_walker`: the :data:`RANGES` fields, optional ``cadence_step``
        and ``index``).
    settings:
        :data:`DEFAULT_SETTINGS` keys to override (None: the defaults).
    seed:
        The bench seed (sensor noise, the walker's stride variability); a population uses
        the walker's ``bench_seed``.
    """
    from sim_bench.bench_config import BENCH
    from sim_bench.orchestrate import run_bench

    st = _settings(settings)
    sc = _scenario(spec, st, seed)
    ctl = dataclasses.replace(BENCH, **dict(st["controller"]))
    run = run_bench(sc, bus=str(st["bus"]), settings=ctl, twin=False)
    s, a = run.summary, run.arrays
    t = a["time_s"]
    active = a["safety_state"] == 2
    late = active & (t >= float(st["at_limit_after_s"]))
    at_limit = late & (np.abs(a["tau_cmd_nm"]) >= (1.0 - AT_LIMIT_FRACTION) * a["tau_limit_nm"])
    n_late = int(late.sum())
    at_pct = 100.0 * float(at_limit.sum()) / n_late if n_late else None
    steady = not float(spec.get("cadence_step", 0.0))
    scores: dict[str, Any] = {
        "index": int(spec.get("index", 0)),
        "seed": int(seed),
        "walker": {k: float(spec[k]) for k in RANGES},
        "cadence_step": float(spec.get("cadence_step", 0.0)),
        "duration_s": float(st["duration_s"]),
        "tracking_rmse_deg": s["tracking_rmse_deg"],
        "interaction_ratio": s["interaction_rms_last5_over_first5"],
        "torque_limit_violations": int(s["torque_limit_violations"]),
        "at_limit_pct": at_pct,
        "max_abs_torque_nm": float(s["max_abs_torque_nm"]),
        "torque_limit_nm": float(s["torque_limit_nm"]),
        "faults": sorted({f["reason"] for f in s["faults_detected"]}),
        "ilc_feedforward_max_abs": s["reference"].get("ilc_feedforward_max_abs"),
    }
    stopped = _signal_stop(s)
    if stopped is not None:  # a clean stop on SIGINT/SIGTERM: the run is not whole
        raise WalkerStopped(stopped)
    checks = {
        "tracking": _at_most(scores["tracking_rmse_deg"], TARGETS["tracking_rmse_deg_max"]),
        "interaction": (_at_most(scores["interaction_ratio"], TARGETS["interaction_ratio_max"])
                        if steady else None),
        "violations": scores["torque_limit_violations"] <= TARGETS[
            "torque_limit_violations_max"],
        "at_limit": _at_most(at_pct, TARGETS["at_limit_pct_max"]),
        "no_fault": not scores["faults"],
    }
    scores["checks"] = checks
    scores["failed"] = [k for k, v in checks.items() if v is False]
    scores["pass"] = not scores["failed"]
    scores["badness"] = walker_badness(scores)
    return scores


def _signal_stop(summary: Mapping[str, Any]) -> str | None:
    """The stop reason of a run a signal ended (``"signal SIGTERM"``), else None."""
    reason = (summary.get("stopped") or {}).get("reason")
    return reason if isinstance(reason, str) and reason.startswith("signal") else None


def _at_most(value: float | None, limit: float) -> bool | None:
    """``value <= limit``; None (not judged) when the run could not compute it."""
    return None if value is None else bool(value <= limit)


def walker_badness(scores: Mapping[str, Any]) -> float:
    """How far a walker is from failing: the largest of its judged scores over their
    targets (tracking / 2 deg, ratio / 0.5 on a steady walker, at-limit share / 2 %); a
    violation, a fault or a run stopped by a signal is infinite. Above 1: the walker fails."""
    if scores["torque_limit_violations"] or scores["faults"] or scores.get("stopped"):
        return math.inf
    parts = [v / lim if lim > 0 else (math.inf if v > 0 else 0.0) for v, lim in (
        (scores["tracking_rmse_deg"], TARGETS["tracking_rmse_deg_max"]),
        (scores["interaction_ratio"] if not scores["cadence_step"] else None,
         TARGETS["interaction_ratio_max"]),
        (scores["at_limit_pct"], TARGETS["at_limit_pct_max"])) if v is not None]
    return max(parts) if parts else 0.0


def worst_walker(results: Sequence[Mapping[str, Any]]) -> Mapping[str, Any] | None:
    """The walker with the largest :func:`walker_badness` (the lowest index on a tie)."""
    if not results:
        return None
    return max(results, key=lambda r: (r["badness"], -r["index"]))


class WalkerStopped(BaseException):
    """A walker's run was ended by SIGINT/SIGTERM (the bench's clean stop): not a result.

    A ``BaseException`` like :class:`KeyboardInterrupt`, so the campaign layer neither
    records it as a finished task (a rerun computes that walker again) nor as a task that
    raised: it ends the population."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclasses.dataclass(frozen=True)
class PopulationRun:
    """What :func:`run_population` gives: the walkers' scores in index order (the walkers
    whose task failed are missing) and the campaign's own result (reused, failures)."""

    walkers: list[dict[str, Any]]
    campaign: Any  # exo_codmp.campaign.CampaignResult


def run_population(n: int, seed: int, settings: Mapping[str, Any] | None = None, *,
                   jobs: int = 1, scheduler: str | None = None, folder: Any = None,
                   progress: Any = None, clock: Any = None) -> PopulationRun:
    """Draw ``n`` walkers of population ``seed`` and score each (:func:`score_walker`) as a
    campaign (:func:`exo_codmp.campaign.run_campaign`, docs/campaigns.md): ``jobs`` local
    processes (1: in this process) or a Dask ``scheduler``; ``folder``, a claimed
    :class:`~exo_codmp.campaign.CampaignFolder`, keeps every finished walker so a rerun
    computes only the missing ones; ``progress`` a text stream for the progress lines (elapsed
    time from ``clock``, anything with ``now()``). The
    same results in any mode and order. A run stopped by SIGINT/SIGTERM raises
    :class:`WalkerStopped` (in this process) or :class:`KeyboardInterrupt`."""
    from exo_codmp.campaign import Task, run_campaign

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"must be an integer >= 1, got {n!r}", key="--population")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"must be an integer >= 0, got {seed!r}", key="--seed")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InputError(f"must be an integer >= 1, got {jobs!r}", key="--jobs")
    st = _settings(settings)
    specs = draw_population(n, seed)
    tasks = [Task(inputs=spec, seed=int(spec["bench_seed"])) for spec in specs]
    res = run_campaign(score_walker, tasks, st, jobs=jobs, scheduler=scheduler, folder=folder,
                       progress=progress, clock=clock, label=f"bench population seed {seed}")
    walkers = [r for r in res.ordered() if r is not None]
    return PopulationRun(walkers=walkers, campaign=res)
