"""The paper's parameter search over (Q, L, c) (Section IV), vectorised and in parallel.

For every trial the grid-independent part of Algorithm 1 is prepared once
(:meth:`exo_codmp.dmp.CoDMPLearner.prepare`) and the whole grid -- or a chunk of it -- is
integrated at once (:meth:`~exo_codmp.dmp.CoDMPLearner.integrate`, vectorised over the grid).
Tasks (trial x chunk of :data:`CHUNK_POINTS` grid points) form a campaign
(:mod:`exo_codmp.campaign`): local processes or a Dask cluster, resumable in a folder.
The score of a grid point is the mean, over every (trial, participant) cell, of the
Co-DMP RMSE of the evaluation protocol (:mod:`exo_codmp.evaluation.protocol`: first N
predicted cycles, the same samples as ``fit``), so the sweep's value at (Q, L, c) equals
the mean of the Co-DMP column of ``exo-codmp fit`` with those parameters.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from exo_codmp.campaign import CampaignFolder, CampaignResult, Task, file_sha256, run_campaign
from exo_codmp.errors import InputError
from exo_codmp.evaluation.protocol import (
    ROLES,
    EvalConfig,
    TrialInputs,
    baseline_method,
    learner_config,
    prepare_inputs,
    rmse_over_cycles,
    scored_cycles,
)
from exo_codmp.output_contract import OutputClaim, claim_output, write_output_bytes

__all__ = [
    "CHUNK_POINTS",
    "MAX_GRID",
    "SURFACE_NAME",
    "SweepResult",
    "grid_points",
    "parse_range",
    "run_sweep",
    "surface_csv_text",
    "sweep_task",
]

F64 = NDArray[np.float64]
MAX_GRID = 1_000_000


class _Clock(Protocol):
    def now(self) -> float: ...


def parse_range(text: str, name: str) -> F64:
    """Parse ``a:b:step`` (inclusive of ``b`` when it lies on the grid) or a single value ``a``.

    Raises
    ------
    InputError
        One line naming the argument (``key=--Q`` etc.) for malformed or out-of-range text.
    """
    key = f"--{name}"
    parts = text.strip().split(":")
    if len(parts) not in (1, 3):
        raise InputError(f"expected a:b:step or a single value, got {text!r}", key=key)
    try:
        vals = [float(p) for p in parts]
    except ValueError as err:
        raise InputError(f"not a number in {text!r}", key=key) from err
    if not all(math.isfinite(v) for v in vals):
        raise InputError(f"values must be finite, got {text!r}", key=key)
    if len(vals) == 1:
        a = vals[0]
        if a < 0.0:
            raise InputError(f"values must be >= 0, got {text!r}", key=key)
        return np.array([a])
    a, b, step = vals
    if a < 0.0:
        raise InputError(f"values must be >= 0, got {text!r}", key=key)
    if not step > 0.0:
        raise InputError(f"step must be > 0, got {text!r}", key=key)
    if b < a:
        raise InputError(f"end must be >= start, got {text!r}", key=key)
    n = math.floor((b - a) / step + 1e-9) + 1
    if n > 10_000:
        raise InputError(f"{n} values is too many (at most 10000)", key=key)
    return np.round(a + step * np.arange(n), 12)


def grid_points(Q: F64, L: F64, c: F64) -> tuple[F64, F64, F64]:
    """Flattened Cartesian grid, Q slowest and c fastest; each (G,)."""
    g = int(Q.size * L.size * c.size)
    if g > MAX_GRID:
        raise InputError(f"grid of {g} points is too large (at most {MAX_GRID})", key="grid")
    qq, ll, cc = np.meshgrid(Q, L, c, indexing="ij")
    return qq.ravel(), ll.ravel(), cc.ravel()


# -- worker side -------------------------------------------------------------------------------

_CACHE: dict[tuple[Any, ...], tuple[TrialInputs, Any, dict[str, Any]]] = {}


def _learner_from(doc: Any) -> Any:
    if doc is None:
        return None
    from exo_codmp.dmp import LearnerConfig

    return LearnerConfig(**doc)


def _prepared(path: str, pair: int, trial: int, cycles: int, method: str, learner_doc: Any
              ) -> tuple[TrialInputs, Any, dict[str, Any]]:
    key = (path, pair, trial, cycles, method, json.dumps(learner_doc, sort_keys=True))
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    from exo_codmp.dataset import load_dataset
    from exo_codmp.dmp import CoDMPLearner, baseline_predict

    cfg = EvalConfig(cycles=cycles, method=method, learner=_learner_from(learner_doc))
    ds = load_dataset(path)
    inp = prepare_inputs(ds, pair, trial, cfg)
    lc = learner_config(cfg)
    learner = CoDMPLearner(lc)
    prep = learner.prepare(inp.t_s, inp.y1, inp.y2, inp.force, inp.cycles1, inp.cycles2)
    knee = {"P1": inp.y1, "P2": inp.y2}
    cyc = {"P1": inp.cycles1, "P2": inp.cycles2}
    extra: dict[str, Any] = {"learner": learner, "prep": prep}
    for role in ROLES:
        base = np.asarray(baseline_predict(inp.t_s, knee[role], cyc[role],
                                           method=baseline_method(cfg), n_basis=lc.n_basis,
                                           alpha=lc.alpha, beta=lc.beta), dtype=np.float64)
        extra[f"base_{role}"] = base
        extra[f"scored_{role}"] = scored_cycles(cyc[role], cycles)
    _CACHE.clear()  # keep one trial per process: memory stays small
    _CACHE[key] = (inp, prep, extra)
    return inp, prep, extra


def sweep_task(inputs: dict[str, Any], settings: dict[str, Any], seed: int) -> dict[str, Any]:
    """One campaign task (:mod:`exo_codmp.campaign`): the RMSE of P1 and P2 [deg] for a chunk
    of the grid on one trial. ``inputs``: dataset path (and its trial file's SHA-256, part of
    the key only), pair, trial and the chunk's Q, L, c values; ``settings``: cycles, method and
    the learner's fields (or None). ``seed`` is unused (the sweep has no randomness)."""
    del seed
    Q = np.asarray(inputs["Q"], dtype=np.float64)
    L = np.asarray(inputs["L"], dtype=np.float64)
    c = np.asarray(inputs["c"], dtype=np.float64)
    inp, prep, extra = _prepared(str(inputs["dataset"]), int(inputs["pair"]),
                                 int(inputs["trial"]), int(settings["cycles"]),
                                 str(settings["method"]), settings["learner"])
    y1h, y2h = extra["learner"].integrate(prep, Q, L, c)
    out = np.empty((2, Q.size))
    for i, (role, y, yh) in enumerate((("P1", inp.y1, y1h), ("P2", inp.y2, y2h))):
        yh = np.asarray(yh, dtype=np.float64).reshape(Q.size, -1)
        mask = np.isfinite(yh).all(axis=0) & np.isfinite(extra[f"base_{role}"])
        out[i] = rmse_over_cycles(y, yh, extra[f"scored_{role}"], mask)
    return {"rmse_deg": out.tolist()}


# -- driver ------------------------------------------------------------------------------------


@dataclass
class SweepResult:
    """RMSE surface: ``rmse[cell, g]`` for cells ``(pair, trial, role, participant)``.

    ``failures``: the campaign's tasks that produced no result (their cells are NaN and no
    surface was written); ``reused``: task results taken from the campaign folder."""

    Q: F64
    L: F64
    c: F64
    cells: list[tuple[int, int, str, str]]
    rmse: F64                 #: (n_cells, G) degrees
    elapsed_s: float
    campaign: CampaignResult | None = None

    @property
    def mean_rmse(self) -> F64:
        return np.mean(self.rmse, axis=0)  # type: ignore[no-any-return]

    @property
    def best_index(self) -> int:
        m = self.mean_rmse
        return int(np.nanargmin(m)) if np.isfinite(m).any() else 0

    def best(self) -> dict[str, float]:
        i = self.best_index
        return {"Q": float(self.Q[i]), "L": float(self.L[i]), "c": float(self.c[i]),
                "mean_rmse_deg": float(self.mean_rmse[i])}


def surface_csv_text(res: SweepResult) -> str:
    """CSV: ``Q,L,c,mean_rmse_deg`` then one column per cell ``p{pair}_t{trial}_{role}``."""
    head = ["Q", "L", "c", "mean_rmse_deg"] + [f"p{p}_t{t}_{r}" for p, t, r, _ in res.cells]
    lines = [",".join(head)]
    m = res.mean_rmse
    for g in range(res.Q.size):
        vals = [f"{res.Q[g]:.6g}", f"{res.L[g]:.6g}", f"{res.c[g]:.6g}", f"{m[g]:.6f}"]
        vals += [f"{res.rmse[k, g]:.6f}" for k in range(len(res.cells))]
        lines.append(",".join(vals))
    return "\n".join(lines) + "\n"


#: Grid points per task: the grid is cut into chunks of this size (independent of where the
#: tasks run, so a campaign has the same tasks, keys and results on any number of workers).
CHUNK_POINTS = 2048
#: The surface's name inside a campaign folder.
SURFACE_NAME = "surface.csv"


def run_sweep(
    dataset: str | os.PathLike[str],
    Q: F64,
    L: F64,
    c: F64,
    *,
    cycles: int = 5,
    method: str = "paper",
    learner: Any = None,
    jobs: int = 1,
    scheduler: str | None = None,
    campaign: CampaignFolder | None = None,
    chunk_points: int = CHUNK_POINTS,
    clock: _Clock | None = None,
    progress: IO[str] | None = None,
    out: str | os.PathLike[str] | OutputClaim | None = None,
) -> SweepResult:
    """Evaluate the grid ``Q x L x c`` on every trial of ``dataset``.

    The work is a campaign (:func:`exo_codmp.campaign.run_campaign`) of one task per trial
    and chunk of ``chunk_points`` grid points (:func:`sweep_task`).

    Parameters
    ----------
    Q, L, c:
        1-D arrays of values (the grid is their Cartesian product, :func:`grid_points`).
    learner:
        A :class:`exo_codmp.dmp.LearnerConfig` replacing the method's (its Q, L, c are the
        grid's).
    jobs:
        Local worker processes (1: in this process, no pool).
    scheduler:
        A running Dask scheduler's address instead of local processes (docs/campaigns.md).
    campaign:
        A claimed :class:`exo_codmp.campaign.CampaignFolder` (command ``sweep``): task results
        are reused from it and written to it as they arrive, and the surface goes to
        ``surface.csv`` in it; ``None``: nothing is kept between runs.
    clock:
        Supplies elapsed time for the progress bar and the result (anything with ``now()``,
        e.g. :class:`exo_codmp.runtime.clock.MonotonicClock`); ``None``: elapsed reported as 0.
    progress:
        Stream for the progress bar (``sys.stderr`` in the CLI), ``None`` for silence.
    out:
        If given, the surface CSV is written there under the output contract
        (:mod:`exo_codmp.output_contract`; a path is claimed as command ``sweep``, the
        dataset as input). Nothing is written when a task failed (``result.campaign``).
    """
    from exo_codmp.dataset import load_dataset

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InputError(f"jobs must be an integer >= 1, got {jobs!r}", key="--jobs")
    if isinstance(chunk_points, bool) or not isinstance(chunk_points, int) or chunk_points < 1:
        raise InputError(f"chunk_points must be an integer >= 1, got {chunk_points!r}",
                         key="chunk_points")
    cfg = EvalConfig(cycles=cycles, method=method, learner=learner)  # validates
    ds = load_dataset(Path(dataset))
    claim = out if isinstance(out, OutputClaim) or out is None else claim_output(
        out, command="sweep", kind="file", inputs=(ds.root,))  # refused before the work
    path = str(Path(ds.root).resolve())
    entries = {(t.pair, t.trial): t for t in ds.trials}
    trials = sorted(entries)
    if not trials:
        raise InputError("the dataset has no trials", source=ds.toml_path, key="trials")
    # Refuse unusable trials up front, in this process, with the dataset's own message.
    for p, k in trials:
        ds.process_trial(p, k).validate_for_fit()
    qg, lg, cg = grid_points(np.asarray(Q, float), np.asarray(L, float), np.asarray(c, float))
    G = qg.size
    bounds = [*range(0, G, chunk_points), G]
    settings = {"cycles": int(cycles), "method": cfg.method,
                "learner": None if learner is None else dataclasses.asdict(learner)}
    spans: list[tuple[int, int, int, int]] = []
    tasks: list[Task] = []
    for p, k in trials:
        digest = file_sha256(Path(ds.root) / entries[(p, k)].file)
        for a, b in itertools.pairwise(bounds):
            spans.append((p, k, a, b))
            tasks.append(Task(inputs={"dataset": path, "data_sha256": digest, "pair": p,
                                      "trial": k, "Q": qg[a:b].tolist(),
                                      "L": lg[a:b].tolist(), "c": cg[a:b].tolist()}))
    cells: list[tuple[int, int, str, str]] = []
    for p, k in trials:
        for role in ROLES:
            cells.append((p, k, role, ds.participant(p, role).id))
    camp = run_campaign(sweep_task, tasks, settings, jobs=jobs, scheduler=scheduler,
                        folder=campaign, progress=progress, clock=clock, label="sweep")
    rmse = np.full((len(cells), G), np.nan)
    for (p, k, a, b), val in zip(spans, camp.ordered(), strict=True):
        if val is not None:
            i = trials.index((p, k))
            rmse[2 * i : 2 * i + 2, a:b] = np.asarray(val["rmse_deg"], dtype=np.float64)
    res = SweepResult(Q=qg, L=lg, c=cg, cells=cells, rmse=rmse, elapsed_s=camp.elapsed_s,
                      campaign=camp)
    if camp.ok:
        text = surface_csv_text(res).encode("utf-8")
        if campaign is not None:
            campaign.write_output(SURFACE_NAME, text)
        if claim is not None:
            write_output_bytes(claim, text)
    if campaign is not None:
        campaign.write_output("summary.json", (json.dumps(
            {**camp.summary_json(), "best": res.best() if camp.ok else None},
            indent=1) + "\n").encode("utf-8"))
        campaign.finish()
    return res


def _default_progress() -> IO[str]:  # pragma: no cover - convenience for interactive use
    return sys.stderr
