"""The paper's evaluation (Section IV, Table II): Co-DMP with learning against the baseline.

Scores fitted models on a dataset cycle by cycle and writes the result folder (and the
``model.json`` the exoskeleton runs). Start with :func:`evaluate_dataset`;
``docs/fitting.md`` and ``docs/outputs.md`` describe the procedure and the files.
"""

from __future__ import annotations

from exo_codmp.evaluation.model_file import (
    FittedModel,
    FittedPair,
    FittedParticipant,
    load_model,
    load_participant_model,
)
from exo_codmp.evaluation.outputs import RMSE_COLUMNS, rmse_csv_text, write_evaluation
from exo_codmp.evaluation.protocol import (
    METHODS,
    EvalConfig,
    EvaluationResult,
    ResultRow,
    TrialEvaluation,
    causal_sagittal_force,
    evaluate_dataset,
    evaluate_trial,
    prepare_inputs,
    rmse_over_cycles,
    scored_cycles,
)
from exo_codmp.evaluation.sweep import SweepResult, parse_range, run_sweep, surface_csv_text

__all__ = [
    "METHODS",
    "RMSE_COLUMNS",
    "EvalConfig",
    "EvaluationResult",
    "FittedModel",
    "FittedPair",
    "FittedParticipant",
    "ResultRow",
    "SweepResult",
    "TrialEvaluation",
    "causal_sagittal_force",
    "evaluate_dataset",
    "evaluate_trial",
    "load_model",
    "load_participant_model",
    "parse_range",
    "prepare_inputs",
    "rmse_csv_text",
    "rmse_over_cycles",
    "run_sweep",
    "scored_cycles",
    "surface_csv_text",
    "write_evaluation",
]
