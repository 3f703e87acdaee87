"""The frozen records of a dataset: participants, trial entries, raw and processed trials."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from exo_codmp.dataset.errors import FormatError, TrialNotUsableError
from exo_codmp.userfiles import is_finite_number

__all__ = [
    "EVENT_KEYS",
    "FORMAT",
    "KINDS",
    "KIND_PAIRS",
    "KIND_SINGLE",
    "MAX_INTERPOLATED_NAN_RUN",
    "ROLES",
    "STATUS_COMPLETE",
    "STATUS_RECORDING",
    "THIGH_COLUMNS",
    "THIGH_LIMIT_DEG",
    "THIGH_REFERENCES",
    "VERSION",
    "VERSIONS",
    "VERSION_GAIT",
    "VERSION_RECORDING",
    "NewTrial",
    "Participant",
    "ProcessedTrial",
    "RawTrial",
    "TrialEntry",
    "TrialProblem",
    "check_events_inside",
]

FORMAT = "exo-codmp/three-legged"
VERSION = 1
#: Version 1.1 adds the recording keys of a ``[[trials]]`` entry (``status``, ``samples``,
#: ``duration_s``, ``stop_reason``); a file without them is written as version 1.
VERSION_RECORDING = 1.1
#: Version 1.2 adds what a single walker and gait-phase work need: the thigh angle columns
#: (``thigh_p1_deg``, ``thigh_p2_deg``), the labelled gait events of a ``[[trials]]`` entry
#: (:data:`EVENT_KEYS`), the top-level ``kind`` and ``thigh_reference`` and the participant
#: key ``walker``. It includes 1.1 (a 1.2 file may hold recording keys).
VERSION_GAIT = 1.2
VERSIONS = (VERSION, VERSION_RECORDING, VERSION_GAIT)
#: ``status`` of a trial whose recording is still being written, or was cut short (a crash).
STATUS_RECORDING = "recording"
#: ``status`` of a trial whose recording ended with a clean stop.
STATUS_COMPLETE = "complete"
RECORDING_KEYS = ("status", "samples", "duration_s", "stop_reason")
ROLES = ("P1", "P2")
LEGS = ("L", "R")
#: Labelled gait events of a trial (format 1.2): seconds on the trial's ``time_s`` axis.
EVENT_KEYS = ("heel_strikes_p1_s", "heel_strikes_p2_s", "toe_offs_p1_s", "toe_offs_p2_s")
#: The thigh (hip flexion) angle column of each role (format 1.2).
THIGH_COLUMNS = {"P1": "thigh_p1_deg", "P2": "thigh_p2_deg"}
#: A thigh angle beyond half a turn from its reference is a wrapped or corrupt value.
THIGH_LIMIT_DEG = 180.0
#: ``kind``: pairs of people tied at one leg each (the default), or one person per "pair"
#: whose P1 and P2 are that person's two legs.
KIND_PAIRS = "three-legged"
KIND_SINGLE = "single-walker"
KINDS = (KIND_PAIRS, KIND_SINGLE)
#: ``thigh_reference``: what a thigh angle of 0 means (docs/dataset-format.md).
THIGH_REFERENCES = ("vertical", "trunk")
#: NaN runs of at most this many samples are interpolated with a warning; longer runs are
#: interpolated too (so inspect can go on) but make the trial unusable for fitting.
MAX_INTERPOLATED_NAN_RUN = 5

FloatArray = NDArray[np.float64]


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: object) -> bool:
    return is_finite_number(v)


def _fail(msg: str, key: str, source: str | None, line: int | None = None) -> FormatError:
    return FormatError(msg, source=source, key=key, line=line)


@dataclass(frozen=True)
class Participant:
    """One person of a pair (a ``[[participants]]`` entry).

    Parameters
    ----------
    id:
        Identifier, a string (e.g. ``"11"``), unique in the dataset.
    pair:
        Pair number (integer >= 1).
    role:
        ``"P1"`` or ``"P2"`` within the pair (columns ``*_p1_*`` / ``*_p2_*``).
    tied_leg:
        ``"L"`` or ``"R"``: the leg tied to the partner's.
    sex, age, height_cm, mass_kg, dominant_leg, notes:
        Optional; ``age`` in years, ``dominant_leg`` ``"L"`` or ``"R"``.
    walker:
        Format 1.2, optional: the person this entry belongs to. In a ``kind =
        "single-walker"`` dataset both entries of a pair name the same walker (they are
        that person's two legs, ``tied_leg`` naming the leg of each).
    """

    id: str
    pair: int
    role: str
    tied_leg: str
    sex: str | None = None
    age: float | None = None
    height_cm: float | None = None
    mass_kg: float | None = None
    dominant_leg: str | None = None
    notes: str | None = None
    walker: str | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, source: str | None = None, prefix: str = "") -> None:
        """Raise :class:`FormatError` naming ``prefix + field`` for any bad field."""
        if self.walker is not None and (not isinstance(self.walker, str)
                                        or not self.walker.strip()):
            raise _fail(f"walker must be a non-empty string, got {self.walker!r}",
                        prefix + "walker", source)
        if not isinstance(self.id, str) or not self.id.strip():
            raise _fail(f"id must be a non-empty string, got {self.id!r}", prefix + "id", source)
        if not _is_int(self.pair) or self.pair < 1:
            raise _fail(f"pair must be an integer >= 1, got {self.pair!r}", prefix + "pair",
                        source)
        if self.role not in ROLES:
            raise _fail(f"role must be 'P1' or 'P2', got {self.role!r}", prefix + "role", source)
        if self.tied_leg not in LEGS:
            raise _fail(f"tied_leg must be 'L' or 'R', got {self.tied_leg!r}",
                        prefix + "tied_leg", source)
        if self.dominant_leg is not None and self.dominant_leg not in LEGS:
            raise _fail(f"dominant_leg must be 'L' or 'R', got {self.dominant_leg!r}",
                        prefix + "dominant_leg", source)
        for name in ("sex", "notes"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, str):
                raise _fail(f"{name} must be a string, got {v!r}", prefix + name, source)
        for name in ("age", "height_cm", "mass_kg"):
            v = getattr(self, name)
            if v is not None and (not _is_num(v) or v <= 0):
                raise _fail(f"{name} must be a positive number, got {v!r}", prefix + name,
                            source)

    def to_toml(self) -> dict[str, Any]:
        """The ``[[participants]]`` table (optional fields left out when None)."""
        keys = ("id", "pair", "role", "tied_leg", "sex", "age", "height_cm", "mass_kg",
                "dominant_leg", "notes", "walker")
        return {k: getattr(self, k) for k in keys if getattr(self, k) is not None}


@dataclass(frozen=True)
class TrialEntry:
    """One ``[[trials]]`` entry: which pair, which trial, which CSV, and alpha_0 of Eq. 1.

    Parameters
    ----------
    pair, trial:
        Integers >= 1; ``(pair, trial)`` is unique in the dataset.
    file:
        CSV path relative to the dataset folder (must stay inside it).
    yaw0_deg:
        alpha_0 of Eq. 1 [deg]; required when the CSV has ``force_n`` and ``yaw_deg``.
    notes:
        Optional free text.
    status, samples, duration_s, stop_reason:
        Format version 1.1, written by the recorders: ``status`` is ``"recording"`` from
        the moment the trial's CSV is created until a clean stop sets it to ``"complete"``
        with the number of data rows written, the recording's duration and why it stopped.
        A trial still ``"recording"`` when read was cut short (or is being recorded).
    heel_strikes_p1_s, heel_strikes_p2_s, toe_offs_p1_s, toe_offs_p2_s:
        Format version 1.2, optional: labelled gait events of P1 / P2, seconds on the
        trial's ``time_s`` axis, strictly increasing (a list or tuple of finite numbers;
        kept as a tuple of floats). That they lie within the recording is checked when
        the trial is read. :attr:`events` holds them as arrays.
    """

    pair: int
    trial: int
    file: str
    yaw0_deg: float | None = None
    notes: str | None = None
    status: str | None = None
    samples: int | None = None
    duration_s: float | None = None
    stop_reason: str | None = None
    heel_strikes_p1_s: tuple[float, ...] | None = None
    heel_strikes_p2_s: tuple[float, ...] | None = None
    toe_offs_p1_s: tuple[float, ...] | None = None
    toe_offs_p2_s: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        for k in EVENT_KEYS:  # a list from TOML, an array or a tuple: one frozen form
            v = getattr(self, k)
            if v is not None:
                object.__setattr__(self, k, _event_times(v, k))
        self.validate()

    def validate(self, source: str | None = None, prefix: str = "") -> None:
        if not _is_int(self.pair) or self.pair < 1:
            raise _fail(f"pair must be an integer >= 1, got {self.pair!r}", prefix + "pair",
                        source)
        if not _is_int(self.trial) or self.trial < 1:
            raise _fail(f"trial must be an integer >= 1, got {self.trial!r}", prefix + "trial",
                        source)
        if not isinstance(self.file, str) or not self.file.strip():
            raise _fail(f"file must be a non-empty string, got {self.file!r}", prefix + "file",
                        source)
        if self.yaw0_deg is not None and not _is_num(self.yaw0_deg):
            raise _fail(f"yaw0_deg must be a finite number, got {self.yaw0_deg!r}",
                        prefix + "yaw0_deg", source)
        if self.notes is not None and not isinstance(self.notes, str):
            raise _fail(f"notes must be a string, got {self.notes!r}", prefix + "notes", source)
        if self.status is not None and self.status not in (STATUS_RECORDING, STATUS_COMPLETE):
            raise _fail(f"status must be {STATUS_RECORDING!r} or {STATUS_COMPLETE!r}, got "
                        f"{self.status!r}", prefix + "status", source)
        if self.samples is not None and (not _is_int(self.samples) or self.samples < 0):
            raise _fail(f"samples must be an integer >= 0, got {self.samples!r}",
                        prefix + "samples", source)
        if self.duration_s is not None and (not _is_num(self.duration_s)
                                            or self.duration_s < 0):
            raise _fail(f"duration_s must be a finite number >= 0, got {self.duration_s!r}",
                        prefix + "duration_s", source)
        if self.stop_reason is not None and not isinstance(self.stop_reason, str):
            raise _fail(f"stop_reason must be a string, got {self.stop_reason!r}",
                        prefix + "stop_reason", source)
        for k in ("samples", "duration_s", "stop_reason"):
            if getattr(self, k) is not None and self.status is None:
                raise _fail(f"{k} needs status = {STATUS_COMPLETE!r}", prefix + k, source)
        for k in EVENT_KEYS:
            v = getattr(self, k)
            if v is not None:
                _check_event_times(v, prefix + k, source)

    @property
    def cut_short(self) -> bool:
        """The recording never finished: ``status = "recording"`` (a crash, or still running)."""
        return self.status == STATUS_RECORDING

    @property
    def uses_recording_keys(self) -> bool:
        """Whether the entry needs format version 1.1."""
        return any(getattr(self, k) is not None for k in RECORDING_KEYS)

    @property
    def uses_gait_keys(self) -> bool:
        """Whether the entry needs format version 1.2 (labelled gait events)."""
        return any(getattr(self, k) is not None for k in EVENT_KEYS)

    @property
    def events(self) -> dict[str, FloatArray]:
        """The labelled gait events given (key of :data:`EVENT_KEYS` -> times [s]);
        empty when there are none."""
        out: dict[str, FloatArray] = {}
        for k in EVENT_KEYS:
            v = getattr(self, k)
            if v is not None:
                a = np.asarray(v, dtype=np.float64)
                a.setflags(write=False)
                out[k] = a
        return out

    def to_toml(self) -> dict[str, Any]:
        keys = ("pair", "trial", "file", "yaw0_deg", "notes", *RECORDING_KEYS)
        d = {k: getattr(self, k) for k in keys if getattr(self, k) is not None}
        for k in EVENT_KEYS:
            v = getattr(self, k)
            if v is not None:
                d[k] = list(v)
        return d


def _event_times(v: object, key: str) -> tuple[float, ...]:
    """A list/tuple/array of event times as a tuple of floats (checked by the validator)."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    if not isinstance(v, (list, tuple)):
        raise _fail(f"{key} must be an array of times in seconds, got {type(v).__name__}",
                    key, None)
    for i, x in enumerate(v):
        if not _is_num(x):
            raise _fail(f"{key}[{i}] must be a finite number of seconds, got {x!r}", key, None)
    return tuple(float(x) for x in v)


def _check_event_times(v: tuple[float, ...], key: str, source: str | None) -> None:
    for i in range(1, len(v)):
        if not v[i] > v[i - 1]:
            raise _fail(f"event times must be strictly increasing ({key}[{i}] = {v[i]!r} "
                        f"after {v[i - 1]!r})", key, source)


def check_events_inside(events: Mapping[str, FloatArray], t0_s: float, t1_s: float
                        ) -> tuple[str, int, float] | None:
    """The first event outside the recording ``[t0_s, t1_s]``: (key, index, time), or None."""
    for k, a in events.items():
        bad = np.flatnonzero((a < t0_s) | (a > t1_s))
        if bad.size:
            i = int(bad[0])
            return k, i, float(a[i])
    return None


@dataclass(frozen=True)
class NewTrial:
    """A trial to write: its entry fields and its columns (name -> array, all length n).

    ``columns`` must hold at least ``time_s``, ``knee_p1_deg``, ``knee_p2_deg`` and one gait
    event channel per participant (see ``docs/dataset-format.md``); columns are written in
    the mapping's order. ``file`` defaults to ``pair{pair}_trial{trial}.csv``. ``comments``
    are written as ``# ...`` lines before the header. ``events`` (format 1.2): labelled gait
    events, keys of :data:`EVENT_KEYS` -> times [s] on the ``time_s`` axis.
    """

    pair: int
    trial: int
    columns: Mapping[str, ArrayLike]
    file: str | None = None
    yaw0_deg: float | None = None
    notes: str | None = None
    comments: tuple[str, ...] = ()
    events: Mapping[str, ArrayLike] = field(default_factory=dict)

    def entry(self) -> TrialEntry:
        name = self.file if self.file is not None else f"pair{self.pair}_trial{self.trial}.csv"
        for k in self.events:
            if k not in EVENT_KEYS:
                raise _fail(f"unknown event key (known: {', '.join(EVENT_KEYS)})", k, None)
        ev = {k: _event_times(np.asarray(v, dtype=np.float64).tolist()
                              if not isinstance(v, (list, tuple)) else v, k)
              for k, v in self.events.items()}
        return TrialEntry(pair=self.pair, trial=self.trial, file=name, yaw0_deg=self.yaw0_deg,
                          notes=self.notes, **ev)  # type: ignore[arg-type]

    @property
    def has_thigh(self) -> bool:
        """Whether the trial has a thigh angle column (format 1.2)."""
        return any(c in self.columns for c in THIGH_COLUMNS.values())


@dataclass(frozen=True)
class RawTrial:
    """A trial CSV as read and validated; NaN cells kept as NaN (see docstring of package)."""

    pair: int
    trial: int
    path: Path
    yaw0_deg: float | None
    columns: dict[str, FloatArray]
    header_line: int
    line_numbers: NDArray[np.int64]
    comments: tuple[str, ...]
    force_kind: str | None
    events_kind: dict[str, str]
    events_columns: dict[str, str] = field(default_factory=dict)
    #: The entry says ``status = "recording"``: the rows complete on disk were read and an
    #: incomplete last line (``ignored_tail_bytes`` bytes) was left out.
    cut_short: bool = False
    ignored_tail_bytes: int = 0
    #: Format 1.2: role -> its thigh angle column (only the roles that have one).
    thigh_columns: dict[str, str] = field(default_factory=dict)
    #: Format 1.2: the entry's labelled gait events (key of :data:`EVENT_KEYS` -> times [s]
    #: on ``time_s``, read-only arrays); empty when the entry has none.
    events: Mapping[str, FloatArray] = field(default_factory=dict)

    @property
    def t_s(self) -> FloatArray:
        return self.columns["time_s"]

    @property
    def thigh_deg(self) -> dict[str, FloatArray]:
        """Role -> thigh (hip flexion) angle [deg] as read (NaN kept); only the roles that
        have a thigh column in a format 1.2 dataset."""
        return {role: self.columns[c] for role, c in self.thigh_columns.items()}

    @property
    def channels(self) -> list[str]:
        return list(self.columns)


@dataclass(frozen=True)
class TrialProblem:
    """Something that makes a trial unusable for fitting; ``str()`` is one line."""

    message: str
    source: str
    line: int | None = None
    column: str | None = None

    def error(self) -> TrialNotUsableError:
        return TrialNotUsableError(self.message, source=self.source, line=self.line,
                                   column=self.column)

    def __str__(self) -> str:
        return str(self.error())


@dataclass(frozen=True)
class ProcessedTrial:
    """A trial resampled on a uniform grid, with force projected and filtered, and cycles.

    Attributes
    ----------
    t_s:
        Uniform time [s], shape (n,); ``t_s[0]`` is the file's first time stamp.
    fs_hz:
        Sample rate of ``t_s`` [Hz].
    knee_deg:
        ``{"P1": (n,), "P2": (n,)}`` knee flexion [deg], linearly resampled, not filtered.
    force_sagittal_n:
        Eq. 1 projection ``F sin(alpha - alpha_0)`` [N] (or the file's ``force_sagittal_n``),
        then the zero-phase 2nd-order 10 Hz Butterworth; shape (n,); None for solo trials.
    heel_strikes_s:
        ``{"P1": (m1,), "P2": (m2,)}`` heel-strike times [s].
    cycles:
        ``{"P1": [(start, end), ...], ...}`` sample indices on ``t_s``, ``[start, end)``.
    warnings:
        One-line messages (NaN runs interpolated, fewer than 2 cycles, ...).
    problems:
        What makes the trial unusable for fitting (:meth:`validate_for_fit` raises the first).
    channels:
        The CSV's columns in file order.
    thigh_deg:
        Format 1.2: ``{"P1": (n,), ...}`` thigh (hip flexion) angle [deg], NaN runs filled
        and linearly resampled like the knee, not filtered; only the roles with a thigh
        column (empty otherwise).
    events:
        Format 1.2: the trial's labelled gait events (key -> times [s]); empty when none.
    """

    pair: int
    trial: int
    file: str
    t_s: FloatArray
    fs_hz: float
    knee_deg: dict[str, FloatArray]
    force_sagittal_n: FloatArray | None
    heel_strikes_s: dict[str, FloatArray]
    cycles: dict[str, list[tuple[int, int]]]
    warnings: list[str]
    problems: list[TrialProblem]
    channels: list[str]
    events_kind: dict[str, str] = field(default_factory=dict)
    force_kind: str | None = None
    thigh_deg: dict[str, FloatArray] = field(default_factory=dict)
    events: Mapping[str, FloatArray] = field(default_factory=dict)

    @property
    def usable_for_fit(self) -> bool:
        return not self.problems

    def validate_for_fit(self) -> None:
        """Raise :class:`TrialNotUsableError` (an InputError) if the trial has problems."""
        if self.problems:
            raise self.problems[0].error()
