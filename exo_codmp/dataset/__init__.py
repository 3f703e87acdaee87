"""Three-legged walking datasets, format version 1 (see ``docs/dataset-format.md``).

A dataset is a folder with ``dataset.toml`` and one CSV per trial. This package reads it
with strict validation (every error is an :class:`exo_codmp.errors.InputError` subclass
naming the file and the line, column or key), processes trials with
:mod:`exo_codmp.signals`, and writes datasets atomically.

Public API
----------
::

    FORMAT = "exo-codmp/three-legged"; VERSION = 1

    load_dataset(path) -> Dataset        # path: the folder (or its dataset.toml)

    class Dataset:
        name: str; root: Path; toml_path: Path
        participants: tuple[Participant, ...]; trials: tuple[TrialEntry, ...]
        pairs -> tuple[int, ...]
        participant(pair, role) -> Participant
        trial_entry(pair, trial) -> TrialEntry          # InputError if unknown
        read_trial(pair, trial) -> RawTrial
        process_trial(pair, trial, fs_hz=None, *, heel_strike=None) -> ProcessedTrial
            # heel_strike: exo_codmp.signals.HeelStrikeConfig (thresholds in N)
        process_all(fs_hz=None) -> list[ProcessedTrial]   # every trial, in file order

    @dataclass(frozen=True)
    class Participant:
        id: str; pair: int; role: "P1" | "P2"; tied_leg: "L" | "R"
        sex: str | None = None; age: float | None = None; height_cm: float | None = None
        mass_kg: float | None = None; dominant_leg: "L" | "R" | None = None
        notes: str | None = None

    @dataclass(frozen=True)
    class TrialEntry:
        pair: int; trial: int; file: str; yaw0_deg: float | None = None
        notes: str | None = None
        # format 1.1, written by the recorders:
        status: "recording" | "complete" | None = None; samples: int | None = None
        duration_s: float | None = None; stop_reason: str | None = None
        cut_short -> bool                 # status == "recording": a crash (or still running)

    @dataclass(frozen=True)
    class RawTrial:                       # the CSV as read, validated, NaN kept
        pair: int; trial: int; path: Path; yaw0_deg: float | None
        columns: dict[str, ndarray]       # every column of the file, float64, shape (n,)
        header_line: int                  # 1-based line of the header row
        line_numbers: ndarray             # 1-based file line of each data row, shape (n,)
        comments: tuple[str, ...]         # the '#' lines before the header, '#' stripped
        force_kind: "force_n+yaw_deg" | "force_sagittal_n" | None
        events_kind: dict[str, "smart_shoe" | "grf" | "heel_strike"]   # keyed "P1"/"P2"
        cut_short: bool                   # entry "recording": complete rows only were read
        ignored_tail_bytes: int           # the incomplete last row left out
        t_s -> ndarray (= columns["time_s"])

    @dataclass(frozen=True)
    class ProcessedTrial:
        pair: int; trial: int; file: str
        t_s: ndarray (n,)                   # uniform, t_s[0] = first time stamp of the file
        fs_hz: float
        knee_deg: dict[str, ndarray]        # "P1"/"P2", shape (n,), flexion positive
        force_sagittal_n: ndarray | None    # Eq. 1 projection, then zero-phase 10 Hz filter
        heel_strikes_s: dict[str, ndarray]  # "P1"/"P2", times [s]
        cycles: dict[str, list[tuple[int, int]]]   # [start, end) sample indices on t_s
        warnings: list[str]                 # short NaN runs interpolated, < 2 cycles, ...
        problems: list[TrialProblem]        # what fit cannot evaluate; str(p) is one line;
                                            # p.message, p.source, p.line, p.column
        channels: list[str]                 # the CSV's columns, in file order
        usable_for_fit -> bool
        validate_for_fit() -> None          # raises TrialNotUsableError (first problem)
        events_kind: dict[str, str]; force_kind: str | None

    write_dataset(path, *, name, participants, trials, description=None, metadata=None,
                  float_format="%.10g") -> Path
        # participants: Participant or mapping; trials: NewTrial or mapping with keys of
        # NewTrial. Atomic: the folder is built beside path and swapped in.
    append_trial(dataset_path, trial: NewTrial | mapping, *, float_format="%.10g") -> TrialEntry
        # writes the CSV (atomic), then rewrites dataset.toml atomically with the new
        # [[trials]] entry; pair must exist; (pair, trial) must be new.
    begin_dataset(path, *, name, participants) -> Path   # dataset.toml, no trials
    begin_trial(dataset_path, *, pair, trial, columns, file=None, yaw0_deg=None, notes=None,
                comments=()) -> (TrialEntry, Path)
        # a streamed trial: the CSV's header (never over a file), then its entry
        # status = "recording"; the caller appends complete rows to the CSV
    finish_trial(dataset_path, *, pair, trial, samples, duration_s, stop_reason,
                 columns=None, comments=()) -> TrialEntry   # status = "complete"
    abandon_trial(dataset_path, *, pair, trial)   # undo begin_trial of a trial with no row

    @dataclass(frozen=True)
    class NewTrial:
        pair: int; trial: int; columns: Mapping[str, ArrayLike]  # must include time_s, ...
        file: str | None = None           # default "pair{pair}_trial{trial}.csv"
        yaw0_deg: float | None = None; notes: str | None = None
        comments: tuple[str, ...] = ()    # written as '# ...' lines before the header

Errors (all subclass DatasetError(InputError)): MissingFileError, EmptyFileError,
TomlSyntaxError, FormatError (unknown format/version, bad or unknown key), MissingColumnError,
NonNumericError, TimeOrderError, UnknownPairError, DuplicateTrialError, PathEscapeError,
TrialNotUsableError.

MAX_INTERPOLATED_NAN_RUN = 5: NaN runs of at most this many samples are interpolated
(warning); longer runs are interpolated too but listed in ``problems`` (fit refuses them).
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
    FORMAT,
    MAX_INTERPOLATED_NAN_RUN,
    VERSION,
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
    "FORMAT",
    "MAX_INTERPOLATED_NAN_RUN",
    "VERSION",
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
