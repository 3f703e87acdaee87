"""``exo-codmp fit --tune``: gains chosen by leave-one-pair-out cross-validation.

For every candidate of the method's grid the whole dataset is evaluated (the ``fit``
protocol); for each pair held out, the candidate with the smallest mean Co-DMP RMSE over the
OTHER pairs' cells is chosen and scored on the held-out pair's cells. The reported held-out
score is the mean over the folds, so it never looks at the cells it scores. The gains used
for the final fit are the candidate best over all pairs (what a new pair would get).

Pairs, not trials, are held out because ``improved`` carries each participant's learned
coupling from one trial to the next: a held-out trial would leak into its pair's later
trials. With a single pair the folds are its trials (``paper``: trials are independent).

Grids: ``paper``: (Q, L, c) over {0.5, 0.9, 1.0} x {0.05, 0.1, 0.5} x {0, 0.01, 0.1}
(the paper's 0.9, 0.1, 0.1 included); ``improved``: (force_ridge, force_memory_cycles) over
{0.1, 0.3, 1} x {4, 10, 30} (the defaults 0.3 and 10 included).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from exo_codmp.evaluation.protocol import EvalConfig, evaluate_dataset, learner_config

if TYPE_CHECKING:  # pragma: no cover
    from exo_codmp.dataset import Dataset

__all__ = ["TuneResult", "candidates", "tune"]


def candidates(method: str) -> list[dict[str, Any]]:
    """The grid of ``method`` (see the module docs)."""
    if method == "paper":
        return [{"Q": q, "L": lr, "c": c} for q, lr, c in
                itertools.product((0.5, 0.9, 1.0), (0.05, 0.1, 0.5), (0.0, 0.01, 0.1))]
    return [{"force_ridge": r, "force_memory_cycles": m}
            for r, m in itertools.product((0.1, 0.3, 1.0), (4.0, 10.0, 30.0))]


@dataclass(frozen=True)
class TuneResult:
    """Chosen gains, per-fold choices and the held-out score."""

    chosen: dict[str, Any]
    folds: list[dict[str, Any]]
    held_out_rmse_deg: float
    default_held_out_rmse_deg: float
    #: per cell, scored with its fold's choice: pair, trial, role and the three RMSEs (deg)
    held_out_cells: list[dict[str, Any]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {"chosen": self.chosen, "folds": self.folds,
                "held_out_rmse_deg": float(self.held_out_rmse_deg),
                "default_held_out_rmse_deg": float(self.default_held_out_rmse_deg),
                "held_out_cells": self.held_out_cells,
                "scheme": "leave-one-pair-out"}


def tune(ds: Dataset, config: EvalConfig) -> tuple[TuneResult, EvalConfig]:
    """Cross-validate the method's grid; returns the result and the config to fit with."""
    grid = candidates(config.method)
    base = learner_config(config)
    scores = []  # per candidate: {(pair, trial): [cell rmse]}
    rows_of = []  # per candidate: its result rows
    keys: list[tuple[int, int]] = []
    for cand in grid:
        res = evaluate_dataset(ds, replace(config, learner=replace(base, **cand),
                                           Q=None, L=None, c=None))
        cell: dict[tuple[int, int], list[float]] = {}
        for r in res.rows:
            cell.setdefault((r.pair, r.trial), []).append(r.rmse_codmp_deg)
        scores.append(cell)
        rows_of.append(res.rows)
        keys = sorted(cell)
    pairs = sorted({p for p, _ in keys})
    groups = ([[k for k in keys if k[0] == p] for p in pairs] if len(pairs) > 1
              else [[k] for k in keys])

    def mean_over(ci: int, ks: list[tuple[int, int]]) -> float:
        return float(np.mean([v for k in ks for v in scores[ci][k]]))

    default = next((i for i, c in enumerate(grid)
                    if all(getattr(base, k) == v for k, v in c.items())), None)
    folds = []
    held, held_default = [], []
    cells: list[dict[str, Any]] = []
    for g in groups:
        rest = [k for k in keys if k not in g]
        best = int(np.argmin([mean_over(i, rest) for i in range(len(grid))]))
        score = mean_over(best, g)
        cells += [{"pair": r.pair, "trial": r.trial, "role": r.role,
                   "rmse_codmp_deg": r.rmse_codmp_deg,
                   "rmse_uncoupled_deg": r.rmse_uncoupled_deg,
                   "rmse_baseline_deg": r.rmse_baseline_deg}
                  for r in rows_of[best] if (r.pair, r.trial) in g]
        held.append(score)
        if default is not None:
            held_default.append(mean_over(default, g))
        folds.append({"held_out": [list(k) for k in g], "chosen": grid[best],
                      "held_out_rmse_deg": score})
    best_all = int(np.argmin([mean_over(i, keys) for i in range(len(grid))]))
    chosen = grid[best_all]
    out = TuneResult(chosen, folds, float(np.mean(held)),
                     float(np.mean(held_default)) if held_default else float("nan"), cells)
    return out, replace(config, learner=replace(base, **chosen), Q=None, L=None, c=None)
