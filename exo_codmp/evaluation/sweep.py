"""The paper's parameter search over (Q, L, c) (Section IV), vectorised and in parallel.

For every trial the grid-independent part of Algorithm 1 is prepared once
(:meth:`exo_codmp.dmp.CoDMPLearner.prepare`) and the whole grid -- or a chunk of it -- is
integrated at once (:meth:`~exo_codmp.dmp.CoDMPLearner.integrate`, vectorised over the grid).
Tasks (trial x grid chunk) are spread over processes with
:class:`concurrent.futures.ProcessPoolExecutor`. The score of a grid point is the mean, over
every (trial, participant) cell, of the Co-DMP RMSE of the evaluation protocol
(:mod:`exo_codmp.evaluation.protocol`: first N predicted cycles, the same samples as ``fit``),
so the sweep's value at (Q, L, c) equals the mean of the Co-DMP column of ``exo-codmp fit``
with those parameters.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

import numpy as np
from numpy.typing import NDArray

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
    "MAX_GRID",
    "SweepResult",
    "grid_points",
    "parse_range",
    "run_sweep",
    "surface_csv_text",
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


def _prepared(path: str, pair: int, trial: int, cycles: int, method: str, learner: Any
              ) -> tuple[TrialInputs, Any, dict[str, Any]]:
    key = (path, pair, trial, cycles, method, learner)
    hit = _CACHE.get(key)
    if hit is not None:
        return hit
    from exo_codmp.dataset import load_dataset
    from exo_codmp.dmp import CoDMPLearner, baseline_predict

    cfg = EvalConfig(cycles=cycles, method=method, learner=learner)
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


def _task(path: str, pair: int, trial: int, cycles: int, method: str, learner: Any,
          Q: F64, L: F64, c: F64) -> F64:
    """RMSE (2, G) of P1 and P2 for a chunk of the grid on one trial."""
    inp, prep, extra = _prepared(path, pair, trial, cycles, method, learner)
    y1h, y2h = extra["learner"].integrate(prep, Q, L, c)
    out = np.empty((2, Q.size))
    for i, (role, y, yh) in enumerate((("P1", inp.y1, y1h), ("P2", inp.y2, y2h))):
        yh = np.asarray(yh, dtype=np.float64).reshape(Q.size, -1)
        mask = np.isfinite(yh).all(axis=0) & np.isfinite(extra[f"base_{role}"])
        out[i] = rmse_over_cycles(y, yh, extra[f"scored_{role}"], mask)
    return out


# -- driver ------------------------------------------------------------------------------------


@dataclass
class SweepResult:
    """RMSE surface: ``rmse[cell, g]`` for cells ``(pair, trial, role, participant)``."""

    Q: F64
    L: F64
    c: F64
    cells: list[tuple[int, int, str, str]]
    rmse: F64                 #: (n_cells, G) degrees
    elapsed_s: float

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


class _Progress:
    def __init__(self, total: int, clock: _Clock | None, stream: IO[str] | None) -> None:
        self.total = total
        self.done = 0
        self.clock = clock
        self.t0 = clock.now() if clock is not None else 0.0
        self.stream = stream
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def elapsed(self) -> float:
        return self.clock.now() - self.t0 if self.clock is not None else 0.0

    def step(self) -> None:
        self.done += 1
        if self.stream is None:
            return
        width = 30
        k = int(width * self.done / self.total)
        el = self.elapsed()
        eta = el / self.done * (self.total - self.done)
        line = (f"sweep [{'#' * k}{'.' * (width - k)}] {self.done}/{self.total} tasks "
                f"{el:6.1f} s elapsed, ~{eta:5.1f} s left")
        if self.tty:
            end = "\n" if self.done == self.total else ""
            self.stream.write("\r" + line + end)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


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
    clock: _Clock | None = None,
    progress: IO[str] | None = None,
    out: str | os.PathLike[str] | OutputClaim | None = None,
) -> SweepResult:
    """Evaluate the grid ``Q x L x c`` on every trial of ``dataset``.

    Parameters
    ----------
    Q, L, c:
        1-D arrays of values (the grid is their Cartesian product, :func:`grid_points`).
    learner:
        A :class:`exo_codmp.dmp.LearnerConfig` replacing the method's (its Q, L, c are the
        grid's).
    jobs:
        Worker processes (1: in this process, no pool).
    clock:
        Supplies elapsed time for the progress bar and the result (anything with ``now()``,
        e.g. :class:`exo_codmp.runtime.clock.MonotonicClock`); ``None``: elapsed reported as 0.
    progress:
        Stream for the progress bar (``sys.stderr`` in the CLI), ``None`` for silence.
    out:
        If given, the surface CSV is written there under the output contract
        (:mod:`exo_codmp.output_contract`; a path is claimed as command ``sweep``, the
        dataset as input).
    """
    from exo_codmp.dataset import load_dataset

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InputError(f"jobs must be an integer >= 1, got {jobs!r}", key="--jobs")
    cfg = EvalConfig(cycles=cycles, method=method, learner=learner)  # validates
    ds = load_dataset(Path(dataset))
    claim = out if isinstance(out, OutputClaim) or out is None else claim_output(
        out, command="sweep", kind="file", inputs=(ds.root,))  # refused before the work
    path = str(Path(ds.root).resolve())
    trials = sorted((t.pair, t.trial) for t in ds.trials)
    if not trials:
        raise InputError("the dataset has no trials", source=ds.toml_path, key="trials")
    # Refuse unusable trials up front, in this process, with the dataset's own message.
    for p, k in trials:
        ds.process_trial(p, k).validate_for_fit()
    qg, lg, cg = grid_points(np.asarray(Q, float), np.asarray(L, float), np.asarray(c, float))
    G = qg.size
    n_chunks = max(1, min(G, math.ceil(2 * jobs / len(trials)))) if jobs > 1 else 1
    bounds = np.linspace(0, G, n_chunks + 1).astype(int)
    tasks = [(p, k, int(bounds[j]), int(bounds[j + 1]))
             for p, k in trials for j in range(n_chunks) if bounds[j + 1] > bounds[j]]
    cells: list[tuple[int, int, str, str]] = []
    for p, k in trials:
        for role in ROLES:
            cells.append((p, k, role, ds.participant(p, role).id))
    rmse = np.full((len(cells), G), np.nan)
    bar = _Progress(len(tasks), clock, progress)

    def store(task: tuple[int, int, int, int], val: F64) -> None:
        p, k, a, b = task
        i = trials.index((p, k))
        rmse[2 * i : 2 * i + 2, a:b] = val

    def call(task: tuple[int, int, int, int]) -> tuple[Callable[..., F64], tuple[Any, ...]]:
        p, k, a, b = task
        return _task, (path, p, k, cycles, cfg.method, learner, qg[a:b], lg[a:b], cg[a:b])

    if jobs == 1:
        for task in tasks:
            fn, args = call(task)
            store(task, fn(*args))
            bar.step()
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            pending: dict[Future[F64], tuple[int, int, int, int]] = {}
            for task in tasks:
                fn, args = call(task)
                pending[pool.submit(fn, *args)] = task
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    store(pending.pop(fut), fut.result())
                    bar.step()
    res = SweepResult(Q=qg, L=lg, c=cg, cells=cells, rmse=rmse, elapsed_s=bar.elapsed())
    if claim is not None:
        write_output_bytes(claim, surface_csv_text(res).encode("utf-8"))
    return res


def _default_progress() -> IO[str]:  # pragma: no cover - convenience for interactive use
    return sys.stderr
