"""Three-legged walking datasets: a folder of ``dataset.toml`` and one CSV per trial.

Reads them strictly (every error an :class:`exo_codmp.errors.InputError` naming the file and
the line, column or key), processes trials with :mod:`exo_codmp.signals` and writes datasets
atomically. Start with :func:`load_dataset`; ``docs/dataset-format.md`` is the format.
"""

from __future__ import annotations

from exo_codmp.dataset.errors import (
    DatasetError,
    DuplicateTrialError,
    EmptyFileError,
    FormatError,
    MissingColumnError,
    MissingFileError,
    NonNumericError,
    PathEscapeError,
    TimeOrderError,
    TomlSyntaxError,
    TrialNotUsableError,
    UnknownPairError,
)
from exo_codmp.dataset.model import (
    EVENT_KEYS,
    FORMAT,
    KINDS,
    MAX_INTERPOLATED_NAN_RUN,
    THIGH_COLUMNS,
    THIGH_REFERENCES,
    VERSION,
    VERSION_GAIT,
    NewTrial,
    Participant,
    ProcessedTrial,
    RawTrial,
    TrialEntry,
    TrialProblem,
)
from exo_codmp.dataset.reader import Dataset, load_dataset
from exo_codmp.dataset.writer import (
    abandon_trial,
    append_trial,
    begin_dataset,
    begin_trial,
    finish_trial,
    write_dataset,
)

__all__ = [
    "EVENT_KEYS",
    "FORMAT",
    "KINDS",
    "MAX_INTERPOLATED_NAN_RUN",
    "THIGH_COLUMNS",
    "THIGH_REFERENCES",
    "VERSION",
    "VERSION_GAIT",
    "Dataset",
    "DatasetError",
    "DuplicateTrialError",
    "EmptyFileError",
    "FormatError",
    "MissingColumnError",
    "MissingFileError",
    "NewTrial",
    "NonNumericError",
    "Participant",
    "PathEscapeError",
    "ProcessedTrial",
    "RawTrial",
    "TimeOrderError",
    "TomlSyntaxError",
    "TrialEntry",
    "TrialNotUsableError",
    "TrialProblem",
    "UnknownPairError",
    "abandon_trial",
    "append_trial",
    "begin_dataset",
    "begin_trial",
    "finish_trial",
    "load_dataset",
    "write_dataset",
]
