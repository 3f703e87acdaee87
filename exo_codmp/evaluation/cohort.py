"""A cohort fit: the evaluation of ``exo-codmp fit`` on several datasets, as one campaign.

Each dataset is one task of the campaign layer (:mod:`exo_codmp.campaign`):
:func:`cohort_fit_task` evaluates it exactly as ``fit`` does (optionally after ``--tune``'s
leave-one-pair-out choice of gains) and returns the ``fit --json`` document. The task's key
names the dataset's folder and the SHA-256 of its ``dataset.toml`` and trial files, so an
edited dataset is computed again. The cohort's outputs: ``cohort.csv`` (one row per dataset,
pair, trial and participant) and ``cohort.json`` (every dataset's document) in the campaign
folder (docs/campaigns.md). The fitted models themselves come from a single-dataset ``fit``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Protocol

from exo_codmp.campaign import CampaignFolder, CampaignResult, Task, file_sha256, run_campaign
from exo_codmp.errors import InputError

__all__ = ["COHORT_COLUMNS", "CohortResult", "cohort_csv_text", "cohort_fit_task", "run_cohort"]

COHORT_COLUMNS = ("dataset", "pair", "trial", "role", "participant", "rmse_codmp_deg",
                  "rmse_uncoupled_deg", "rmse_baseline_deg", "cycles_used")


class _Clock(Protocol):
    def now(self) -> float: ...


def cohort_fit_task(inputs: dict[str, Any], settings: dict[str, Any], seed: int
                    ) -> dict[str, Any]:
    """One dataset's evaluation (the ``fit --json`` document, with ``tune`` if asked)."""
    del seed  # the evaluation is deterministic
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation.protocol import EvalConfig, evaluate_dataset

    learner = None
    if settings["learner"] is not None:
        from exo_codmp.dmp import LearnerConfig

        learner = LearnerConfig(**settings["learner"])
    cfg = EvalConfig(cycles=settings["cycles"], method=settings["method"],
                     baseline=settings["baseline"], learner=learner)
    ds = load_dataset(inputs["dataset"])
    tuned = None
    if settings["tune"]:
        from exo_codmp.evaluation.tune import tune

        tuned, cfg = tune(ds, cfg)
    doc = evaluate_dataset(ds, cfg, label=str(inputs["dataset"])).to_json()
    if tuned is not None:
        doc["tune"] = tuned.to_json()
    return doc


def dataset_sha256(ds: Any) -> str:
    """One digest of a dataset's ``dataset.toml`` and every trial file (sorted by name)."""
    h = hashlib.sha256(file_sha256(ds.toml_path).encode())
    for entry in sorted(ds.trials, key=lambda e: e.file):
        h.update(f"\n{entry.file}:{file_sha256(Path(ds.root) / entry.file)}".encode())
    return h.hexdigest()


@dataclass
class CohortResult:
    """Every dataset's ``fit --json`` document (None where its task failed)."""

    datasets: list[str]
    docs: list[dict[str, Any] | None]
    campaign: CampaignResult

    def to_json(self) -> dict[str, Any]:
        return {"datasets": [d for d in self.docs if d is not None],
                **self.campaign.summary_json()}


def cohort_csv_text(docs: Sequence[dict[str, Any]]) -> str:
    """One row per (dataset, pair, trial, participant); RMSE in degrees, 6 decimals."""
    lines = [",".join(COHORT_COLUMNS)]
    for doc in docs:
        for r in doc["rows"]:
            lines.append(",".join([
                str(doc["dataset"]), str(r["pair"]), str(r["trial"]), r["role"],
                r["participant"], f"{r['rmse_codmp_deg']:.6f}", f"{r['rmse_uncoupled_deg']:.6f}",
                f"{r['rmse_baseline_deg']:.6f}", str(r["cycles_used"])]))
    return "\n".join(lines) + "\n"


def run_cohort(
    datasets: Sequence[str | os.PathLike[str]],
    *,
    cycles: int = 5,
    method: str = "paper",
    baseline: str | None = None,
    learner: Any = None,
    tune: bool = False,
    jobs: int = 1,
    scheduler: str | None = None,
    folder: CampaignFolder | None = None,
    progress: IO[str] | None = None,
    clock: _Clock | None = None,
) -> CohortResult:
    """Evaluate every dataset (one campaign task each); write ``cohort.csv`` and
    ``cohort.json`` into ``folder`` (when given and every task succeeded)."""
    import json

    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation.protocol import EvalConfig

    EvalConfig(cycles=cycles, method=method, baseline=baseline, learner=learner)  # validates
    tasks: list[Task] = []
    names: list[str] = []
    for d in datasets:
        ds = load_dataset(Path(d))
        for p, k in sorted((t.pair, t.trial) for t in ds.trials):
            ds.process_trial(p, k).validate_for_fit()  # refused here, one line, before work
        root = str(Path(ds.root).resolve())
        if root in names:
            raise InputError(f"the dataset {d} is given twice", key="DATASET")
        names.append(root)
        tasks.append(Task(inputs={"dataset": root, "data_sha256": dataset_sha256(ds)}))
    settings = {"cycles": int(cycles), "method": method, "baseline": baseline, "tune": bool(tune),
                "learner": None if learner is None else dataclasses.asdict(learner)}
    camp = run_campaign(cohort_fit_task, tasks, settings, jobs=jobs, scheduler=scheduler,
                        folder=folder, progress=progress, clock=clock, label="fit")
    res = CohortResult(datasets=names, docs=camp.ordered(), campaign=camp)
    if folder is not None:
        if camp.ok:
            good = [d for d in res.docs if d is not None]
            folder.write_output("cohort.csv", cohort_csv_text(good).encode("utf-8"))
            folder.write_output("cohort.json", (json.dumps(res.to_json(), indent=1)
                                                + "\n").encode("utf-8"))
        folder.write_output("summary.json", (json.dumps(camp.summary_json(), indent=1)
                                             + "\n").encode("utf-8"))
        folder.finish()
    return res
