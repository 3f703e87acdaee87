"""``load_dataset``: validate ``dataset.toml`` and read trial CSVs into :class:`RawTrial`."""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from exo_codmp.dataset.csvio import CsvTable, parse_csv_text, read_csv
from exo_codmp.dataset.errors import (
    DuplicateTrialError,
    EmptyFileError,
    FormatError,
    MissingColumnError,
    MissingFileError,
    NonNumericError,
    PathEscapeError,
    TimeOrderError,
    TomlSyntaxError,
    UnknownPairError,
)
from exo_codmp.dataset.model import (
    EVENT_KEYS,
    FORMAT,
    KIND_PAIRS,
    KIND_SINGLE,
    KINDS,
    RECORDING_KEYS,
    ROLES,
    THIGH_COLUMNS,
    THIGH_LIMIT_DEG,
    THIGH_REFERENCES,
    VERSION,
    VERSION_GAIT,
    VERSION_RECORDING,
    VERSIONS,
    Participant,
    RawTrial,
    TrialEntry,
    check_events_inside,
)
from exo_codmp.userfiles import check_keys, decode_text, parse_toml, read_bytes

if TYPE_CHECKING:
    from exo_codmp.dataset.model import ProcessedTrial
    from exo_codmp.signals import HeelStrikeConfig

__all__ = ["TOML_NAME", "Dataset", "load_dataset", "required_version", "validate_columns",
           "validate_document"]

TOML_NAME = "dataset.toml"
REQUIRED_COLUMNS = ("time_s", "knee_p1_deg", "knee_p2_deg")
SMART_SHOE = ("heel", "mtp1", "mtp4", "toe")
#: Keys that need format version 1.2 (top level, ``[[participants]]``; the trials' are
#: :data:`EVENT_KEYS`).
GAIT_TOP_KEYS = ("kind", "thigh_reference")
GAIT_PARTICIPANT_KEYS = ("walker",)
TOP_KEYS = {"format", "version", "name", "description", "participants", "trials", "metadata",
            *GAIT_TOP_KEYS}
PARTICIPANT_KEYS = {"id", "pair", "role", "tied_leg", "sex", "age", "height_cm", "mass_kg",
                    "dominant_leg", "notes", *GAIT_PARTICIPANT_KEYS}
TRIAL_KEYS = {"pair", "trial", "file", "yaw0_deg", "notes", *RECORDING_KEYS, *EVENT_KEYS}
#: Largest magnitude accepted in a CSV cell, by the column's unit suffix (docs/dataset-format.md):
#: a guard against corrupt files (far beyond any human gait), so that no later arithmetic
#: overflows. ``time_s`` is bounded by :data:`TIME_LIMIT_S`.
VALUE_LIMITS = {"_deg": 3600.0, "_n": 1.0e6}
TIME_LIMIT_S = 1.0e9


# --------------------------------------------------------------------------- TOML
def _known_versions() -> str:
    """``1, 1.1 and 1.2``."""
    names = [str(v) for v in VERSIONS]
    return ", ".join(names[:-1]) + " and " + names[-1]


def _toml_line(text: str, table: str, index: int, key: str | None) -> int | None:
    """Best-effort 1-based line of ``key`` inside the ``index``-th (1-based) ``[[table]]``."""
    lines = text.splitlines()
    header = re.compile(rf"^\s*\[\[\s*{re.escape(table)}\s*\]\]")
    seen = 0
    for i, ln in enumerate(lines):
        if header.match(ln):
            seen += 1
            if seen == index:
                if key is None:
                    return i + 1
                kre = re.compile(rf"^\s*\"?{re.escape(key)}\"?\s*=")
                for j in range(i + 1, len(lines)):
                    if lines[j].lstrip().startswith("["):
                        break
                    if kre.match(lines[j]):
                        return j + 1
                return i + 1
    return None


def _top_line(text: str, key: str) -> int | None:
    kre = re.compile(rf"^\s*\"?{re.escape(key)}\"?\s*=")
    for i, ln in enumerate(text.splitlines()):
        if ln.lstrip().startswith("["):
            return None
        if kre.match(ln):
            return i + 1
    return None


def read_toml(path: Path, display: str) -> tuple[dict[str, Any], str]:
    """Read ``dataset.toml``: (document, text); errors name the file and the line."""
    if not path.exists():
        raise MissingFileError("file not found", source=display)
    if not path.is_file():
        raise MissingFileError("not a regular file", source=display)
    _check_inside(path, path.parent, display)
    raw = read_bytes(path, source=display, error=FormatError)
    text = decode_text(raw, source=display, error=TomlSyntaxError)
    if text.strip() == "":
        raise EmptyFileError("empty file", source=display)
    doc = parse_toml(text, source=display, error=TomlSyntaxError)
    return doc, text


def validate_document(
    doc: Mapping[str, Any], source: str, text: str = ""
) -> tuple[str, tuple[Participant, ...], tuple[TrialEntry, ...]]:
    """Check a parsed ``dataset.toml``; return (name, participants, trials)."""

    def top_err(cls: type[FormatError] | type[UnknownPairError], msg: str, key: str
                ) -> Exception:
        return cls(msg, source=source, key=key, line=_top_line(text, key) if text else None)

    fmt = doc.get("format")
    if fmt is None:
        raise top_err(FormatError, f"missing key (expected format = {FORMAT!r})", "format")
    if fmt != FORMAT:
        raise top_err(FormatError, f"unknown format {fmt!r} (expected {FORMAT!r})", "format")
    ver = doc.get("version")
    if ver is None:
        raise top_err(FormatError, f"missing key (expected version = {VERSION})", "version")
    if isinstance(ver, bool) or not any(ver == v and type(ver) is type(v) for v in VERSIONS):
        raise top_err(FormatError, f"unknown format version {ver!r} (this reader knows "
                      f"versions {_known_versions()})", "version")
    check_keys(doc, TOP_KEYS, source=source, error=FormatError,
               line_of=lambda k: _top_line(text, k) if text else None)
    name = doc.get("name")
    if not isinstance(name, str) or not name.strip():
        raise top_err(FormatError, f"name must be a non-empty string, got {name!r}", "name")
    if "metadata" in doc and not isinstance(doc["metadata"], dict):
        raise top_err(FormatError, "metadata must be a table", "metadata")
    for k in GAIT_TOP_KEYS:
        if k in doc and ver < VERSION_GAIT:
            raise top_err(FormatError, f"{k} needs version = {VERSION_GAIT} (the file says "
                          f"version {ver})", k)
    kind = doc.get("kind", KIND_PAIRS)
    if kind not in KINDS:
        raise top_err(FormatError, f"kind must be {' or '.join(repr(k) for k in KINDS)}, got "
                      f"{kind!r}", "kind")
    ref = doc.get("thigh_reference")
    if ref is not None and ref not in THIGH_REFERENCES:
        raise top_err(FormatError, "thigh_reference must be "
                      f"{' or '.join(repr(k) for k in THIGH_REFERENCES)}, got {ref!r}",
                      "thigh_reference")

    participants = _entries(doc, "participants", PARTICIPANT_KEYS, source, text)
    if not participants:
        raise FormatError("at least one [[participants]] entry is needed", source=source,
                          key="participants")
    parts: list[Participant] = []
    ids: set[str] = set()
    roles: dict[int, list[str]] = {}
    for i, entry in enumerate(participants, start=1):
        pre = f"participants[{i}]."
        for req in ("id", "pair", "role", "tied_leg"):
            if req not in entry:
                raise FormatError("missing key", source=source, key=pre + req,
                                  line=_toml_line(text, "participants", i, None))
        try:
            p = Participant(**entry)
        except FormatError as err:
            k = err.key or ""
            raise FormatError(err.message, source=source, key=pre + k,
                              line=_toml_line(text, "participants", i, k)) from None
        if p.walker is not None and ver < VERSION_GAIT:
            raise FormatError(f"walker needs version = {VERSION_GAIT} (the file says version "
                              f"{ver})", source=source, key=pre + "walker",
                              line=_toml_line(text, "participants", i, "walker"))
        if p.id in ids:
            raise FormatError(f"duplicate participant id {p.id!r}", source=source,
                              key=pre + "id", line=_toml_line(text, "participants", i, "id"))
        ids.add(p.id)
        if p.role in roles.get(p.pair, []):
            raise FormatError(f"pair {p.pair} already has a {p.role}", source=source,
                              key=pre + "role", line=_toml_line(text, "participants", i, "role"))
        roles.setdefault(p.pair, []).append(p.role)
        parts.append(p)
    for pair, rs in sorted(roles.items()):
        for role in ROLES:
            if role not in rs:
                raise FormatError(f"pair {pair} has no participant with role {role!r}",
                                  source=source, key="participants")
    if kind == KIND_SINGLE:
        _check_single_walkers(parts, source, text)

    trials_raw = _entries(doc, "trials", TRIAL_KEYS, source, text)
    trials: list[TrialEntry] = []
    seen: dict[tuple[int, int], int] = {}
    files: dict[str, int] = {}
    for i, entry in enumerate(trials_raw, start=1):
        pre = f"trials[{i}]."
        for req in ("pair", "trial", "file"):
            if req not in entry:
                raise FormatError("missing key", source=source, key=pre + req,
                                  line=_toml_line(text, "trials", i, None))
        try:
            tr = TrialEntry(**entry)
        except FormatError as err:
            k = err.key or ""
            raise FormatError(err.message, source=source, key=pre + k,
                              line=_toml_line(text, "trials", i, k)) from None
        if tr.pair not in roles:
            raise UnknownPairError(
                f"unknown pair {tr.pair} (pairs of the participants: "
                f"{', '.join(str(p) for p in sorted(roles))})",
                source=source, key=pre + "pair", line=_toml_line(text, "trials", i, "pair"))
        if (tr.pair, tr.trial) in seen:
            raise DuplicateTrialError(
                f"duplicate trial {tr.trial} of pair {tr.pair} "
                f"(also trials[{seen[tr.pair, tr.trial]}])",
                source=source, key=pre + "trial", line=_toml_line(text, "trials", i, "trial"))
        seen[tr.pair, tr.trial] = i
        _check_relative(tr.file, source, pre + "file", _toml_line(text, "trials", i, "file"))
        norm = Path(tr.file).as_posix()
        if norm in files:
            raise DuplicateTrialError(f"file {tr.file!r} is also used by trials[{files[norm]}]",
                                      source=source, key=pre + "file",
                                      line=_toml_line(text, "trials", i, "file"))
        files[norm] = i
        if tr.uses_recording_keys and ver < VERSION_RECORDING:
            k = next(k for k in RECORDING_KEYS if getattr(tr, k) is not None)
            raise FormatError(f"{k} needs version = {VERSION_RECORDING} (the file says "
                              f"version {ver})", source=source, key=pre + k,
                              line=_toml_line(text, "trials", i, k))
        if tr.uses_gait_keys and ver < VERSION_GAIT:
            k = next(k for k in EVENT_KEYS if getattr(tr, k) is not None)
            raise FormatError(f"{k} needs version = {VERSION_GAIT} (the file says "
                              f"version {ver})", source=source, key=pre + k,
                              line=_toml_line(text, "trials", i, k))
        trials.append(tr)
    return name, tuple(parts), tuple(trials)


def _check_single_walkers(parts: list[Participant], source: str, text: str) -> None:
    """``kind = "single-walker"``: the two entries of a pair are one person's two legs."""
    by_pair: dict[int, list[tuple[int, Participant]]] = {}
    for i, p in enumerate(parts, start=1):
        by_pair.setdefault(p.pair, []).append((i, p))
    for pair, entries in sorted(by_pair.items()):
        for i, p in entries:
            if p.walker is None:
                raise FormatError("a single-walker dataset names the walker of every entry",
                                  source=source, key=f"participants[{i}].walker",
                                  line=_toml_line(text, "participants", i, None))
        (_, a), (i, b) = entries
        if a.walker != b.walker:
            raise FormatError(f"pair {pair} of a single-walker dataset is one person: walker "
                              f"{b.walker!r} differs from {a.walker!r}", source=source,
                              key=f"participants[{i}].walker",
                              line=_toml_line(text, "participants", i, "walker"))
        if a.tied_leg == b.tied_leg:
            raise FormatError(f"pair {pair} of a single-walker dataset is one person's two "
                              f"legs: both entries say tied_leg = {b.tied_leg!r}",
                              source=source, key=f"participants[{i}].tied_leg",
                              line=_toml_line(text, "participants", i, "tied_leg"))


def required_version(doc: Mapping[str, Any], *, thigh: bool = False) -> int | float:
    """The lowest format version that holds ``doc`` (and thigh columns, if ``thigh``):
    1.2 for any format-1.2 key or a thigh column, 1.1 for a recording key, else 1."""
    parts = doc.get("participants", [])
    trials = doc.get("trials", [])
    if (thigh or any(k in doc for k in GAIT_TOP_KEYS)
            or any(k in p for p in parts for k in GAIT_PARTICIPANT_KEYS)
            or any(k in t for t in trials for k in EVENT_KEYS)):
        return VERSION_GAIT
    if any(k in t for t in trials for k in RECORDING_KEYS):
        return VERSION_RECORDING
    return VERSION


def _entries(doc: Mapping[str, Any], table: str, allowed: set[str], source: str, text: str
             ) -> list[dict[str, Any]]:
    raw = doc.get(table, [])
    if not isinstance(raw, list):
        raise FormatError(f"must be an array of tables ([[{table}]])", source=source, key=table)
    out = []
    for i, entry in enumerate(raw, start=1):
        if not isinstance(entry, dict):
            raise FormatError("must be a table", source=source, key=f"{table}[{i}]")
        check_keys(entry, allowed, source=source, prefix=f"{table}[{i}]", error=FormatError,
                   line_of=functools.partial(_toml_line, text, table, i))
        out.append(dict(entry))
    return out


def _check_relative(file: str, source: str, key: str, line: int | None) -> None:
    p = Path(file)
    if p.is_absolute() or file.startswith(("/", "\\")) or re.match(r"^[A-Za-z]:", file):
        raise PathEscapeError(f"file {file!r} must be relative to the dataset folder",
                              source=source, key=key, line=line)
    if ".." in p.parts:
        raise PathEscapeError(f"file {file!r} leads outside the dataset folder",
                              source=source, key=key, line=line)


def _check_inside(path: Path, root: Path, display: str) -> None:
    """Refuse a file (a symlink) that resolves outside the dataset folder ``root``."""
    try:
        target = path.resolve()
        target.relative_to(root.resolve())
    except (OSError, RuntimeError) as err:  # a symlink loop
        raise PathEscapeError(f"cannot resolve the path: {err}", source=display) from err
    except ValueError:
        raise PathEscapeError("resolves outside the dataset folder (a symlink?); copy the file "
                              "into the folder instead", source=display) from None


def resolve_inside(root: Path, file: str, source: str, key: str) -> Path:
    """``root / file`` after checking it stays inside ``root`` (symlinks resolved)."""
    _check_relative(file, source, key, None)
    target = (root / file).resolve()
    try:
        target.relative_to(root.resolve())
    except ValueError:
        raise PathEscapeError(f"file {file!r} resolves outside the dataset folder",
                              source=source, key=key) from None
    return target


# --------------------------------------------------------------------------- CSV columns
def validate_columns(table: CsvTable, source: str, *, yaw0_deg: float | None,
                     yaw0_key: str = "yaw0_deg", toml_source: str | None = None,
                     version: int | float = VERSION
                     ) -> tuple[str | None, dict[str, str], dict[str, str]]:
    """Check the columns of a trial CSV; return (force_kind, events_kind, events_columns).

    In a format 1.2 file (``version``) the thigh columns are checked too (:func:`thigh_columns`).
    """
    names = table.names
    hl = table.header_line
    for req in REQUIRED_COLUMNS:
        if req not in names:
            raise MissingColumnError("missing required column", source=source, line=hl,
                                     column=req)
    data = table.data
    col = {n: j for j, n in enumerate(names)}
    t = data[:, col["time_s"]]
    nan_t = np.flatnonzero(np.isnan(t))
    if nan_t.size:
        raise NonNumericError("time_s must not be empty or NaN", source=source,
                              line=int(table.line_numbers[nan_t[0]]), column="time_s")
    _check_magnitudes(table, source)
    thigh_columns(table, source, version)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise TimeOrderError(
            f"time_s is not strictly increasing ({t[k]:.9g} after {t[k - 1]:.9g})",
            source=source, line=int(table.line_numbers[k]), column="time_s")
    if t.size < 2:
        raise EmptyFileError("a trial needs at least 2 samples", source=source,
                             line=int(table.line_numbers[0]))
    # force
    force_kind: str | None = None
    if "force_sagittal_n" in col:
        force_kind = "force_sagittal_n"
    elif "force_n" in col:
        if "yaw_deg" not in col:
            raise MissingColumnError("force_n needs yaw_deg (Eq. 1)", source=source, line=hl,
                                     column="yaw_deg")
        if yaw0_deg is None:
            raise FormatError("the CSV has force_n and yaw_deg: yaw0_deg (alpha_0 of Eq. 1) "
                              "is required", source=toml_source or source, key=yaw0_key)
        force_kind = "force_n+yaw_deg"
    elif "yaw_deg" in col:
        raise MissingColumnError("yaw_deg without force_n", source=source, line=hl,
                                 column="force_n")
    # gait events
    events_kind: dict[str, str] = {}
    events_col: dict[str, str] = {}
    for k, role in ((1, "P1"), (2, "P2")):
        shoe = [f"{s}_p{k}_n" for s in SMART_SHOE]
        present = [c for c in shoe if c in col]
        if f"heel_strike_p{k}" in col:
            c = f"heel_strike_p{k}"
            v = data[:, col[c]]
            badv = np.flatnonzero(~((v == 0) | (v == 1)))
            if badv.size:
                r = int(badv[0])
                raise NonNumericError(f"heel_strike_p{k} must be 0 or 1, got {v[r]:g}",
                                      source=source, line=int(table.line_numbers[r]), column=c)
            events_kind[role], events_col[role] = "heel_strike", c
        elif present:
            for c in shoe:
                if c not in col:
                    raise MissingColumnError(
                        f"smart-shoe channels need all of {', '.join(shoe)}", source=source,
                        line=hl, column=c)
            events_kind[role], events_col[role] = "smart_shoe", f"heel_p{k}_n"
        elif f"grf_p{k}_n" in col:
            events_kind[role], events_col[role] = "grf", f"grf_p{k}_n"
        else:
            raise MissingColumnError(
                f"no gait-event channel for {role}: need heel_p{k}_n (+ mtp1/mtp4/toe), "
                f"grf_p{k}_n or heel_strike_p{k}", source=source, line=hl,
                column=f"heel_p{k}_n")
    return force_kind, events_kind, events_col


def thigh_columns(table: CsvTable, source: str, version: int | float) -> dict[str, str]:
    """Role -> thigh column of a format 1.2 table, each value checked against
    :data:`THIGH_LIMIT_DEG` (NaN is a missing value). In a version 1 or 1.1 file a column of
    that name is an ordinary extra column, as it always was: ``{}``."""
    if version < VERSION_GAIT:
        return {}
    out: dict[str, str] = {}
    for role, name in THIGH_COLUMNS.items():
        if name not in table.names:
            continue
        col = table.data[:, table.names.index(name)]
        with np.errstate(invalid="ignore"):
            bad = np.flatnonzero(np.abs(col) > THIGH_LIMIT_DEG)
        if bad.size:
            r = int(bad[0])
            raise NonNumericError(f"thigh angle {col[r]:.6g} deg is beyond +-{THIGH_LIMIT_DEG:g} "
                                  "deg from its reference", source=source,
                                  line=int(table.line_numbers[r]), column=name)
        out[role] = name
    return out


def _check_magnitudes(table: CsvTable, source: str) -> None:
    """Refuse a cell beyond :data:`VALUE_LIMITS` / :data:`TIME_LIMIT_S` (NaN is allowed)."""
    for j, name in enumerate(table.names):
        limit: float | None = TIME_LIMIT_S if name == "time_s" else next(
            (v for suf, v in VALUE_LIMITS.items() if name.endswith(suf)), None)
        if limit is None:
            continue
        col = table.data[:, j]
        with np.errstate(invalid="ignore"):
            bad = np.flatnonzero(np.abs(col) > limit)
        if bad.size:
            r = int(bad[0])
            raise NonNumericError(f"value {col[r]:.6g} is beyond the plausible range "
                                  f"+-{limit:g} for this column", source=source,
                                  line=int(table.line_numbers[r]), column=name)


# --------------------------------------------------------------------------- Dataset
class Dataset:
    """A validated dataset folder (see :func:`load_dataset`)."""

    def __init__(self, root: Path, name: str, participants: tuple[Participant, ...],
                 trials: tuple[TrialEntry, ...], toml_path: Path, display_root: str, *,
                 version: int | float = VERSION, kind: str = KIND_PAIRS,
                 thigh_reference: str | None = None, toml_text: str = "") -> None:
        self.root = root
        self.name = name
        self.participants = participants
        self.trials = trials
        self.toml_path = toml_path
        self._display_root = display_root
        #: The file's format version (1, 1.1 or 1.2).
        self.version = version
        #: ``"three-legged"`` (pairs of people) or ``"single-walker"`` (one person per pair,
        #: P1 and P2 that person's legs).
        self.kind = kind
        #: What a thigh angle of 0 means (``"vertical"``, ``"trunk"``), None if not stated.
        self.thigh_reference = thigh_reference
        self._toml_text = toml_text

    def __repr__(self) -> str:
        return (f"Dataset(name={self.name!r}, root={str(self.root)!r}, kind={self.kind!r}, "
                f"pairs={list(self.pairs)}, trials={len(self.trials)})")

    @property
    def pairs(self) -> tuple[int, ...]:
        return tuple(sorted({p.pair for p in self.participants}))

    def participant(self, pair: int, role: str) -> Participant:
        for p in self.participants:
            if p.pair == pair and p.role == role:
                return p
        raise UnknownPairError(f"no participant {role} in pair {pair}",
                               source=self._display(TOML_NAME), key="participants")

    def trial_entry(self, pair: int, trial: int) -> TrialEntry:
        for t in self.trials:
            if t.pair == pair and t.trial == trial:
                return t
        raise UnknownPairError(f"no trial {trial} of pair {pair} in the dataset",
                               source=self._display(TOML_NAME), key="trials")

    def _display(self, file: str) -> str:
        return str(Path(self._display_root) / file)

    def trial_path(self, entry: TrialEntry) -> Path:
        i = self.trials.index(entry) + 1
        return resolve_inside(self.root, entry.file, self._display(TOML_NAME),
                              f"trials[{i}].file")

    def read_trial(self, pair: int, trial: int) -> RawTrial:
        """Read and validate one trial CSV (NaN cells kept)."""
        entry = self.trial_entry(pair, trial)
        path = self.trial_path(entry)
        src = self._display(entry.file)
        table = read_csv(path, src, complete_rows_only=entry.cut_short)
        i = self.trials.index(entry) + 1
        force_kind, events_kind, events_col = validate_columns(
            table, src, yaw0_deg=entry.yaw0_deg, yaw0_key=f"trials[{i}].yaw0_deg",
            toml_source=self._display(TOML_NAME), version=self.version)
        events = entry.events
        check_events(events, table, self._display(TOML_NAME), f"trials[{i}].",
                     lambda k: _toml_line(self._toml_text, "trials", i, k)
                     if self._toml_text else None)
        return RawTrial(pair=pair, trial=trial, path=path, yaw0_deg=entry.yaw0_deg,
                        columns=table.columns(), header_line=table.header_line,
                        line_numbers=table.line_numbers, comments=table.comments,
                        force_kind=force_kind, events_kind=events_kind,
                        events_columns=events_col, cut_short=entry.cut_short,
                        ignored_tail_bytes=table.ignored_tail_bytes,
                        thigh_columns=thigh_columns(table, src, self.version), events=events)

    def process_trial(self, pair: int, trial: int, fs_hz: float | None = None, *,
                      heel_strike: HeelStrikeConfig | None = None) -> ProcessedTrial:
        """Read one trial and post-process it (``docs/dataset-format.md``, paper II-B)."""
        raw = self.read_trial(pair, trial)  # CSV errors surface before scipy is imported
        from exo_codmp.dataset.processing import process_raw

        return process_raw(raw, self.trial_entry(pair, trial).file,
                           self._display(raw.path.relative_to(self.root.resolve()).as_posix()),
                           fs_hz=fs_hz, heel_strike=heel_strike)

    def process_all(self, fs_hz: float | None = None) -> list[ProcessedTrial]:
        return [self.process_trial(t.pair, t.trial, fs_hz) for t in self.trials]


def load_dataset(path: str | Path) -> Dataset:
    """Open a dataset folder (or its ``dataset.toml``) and validate ``dataset.toml``.

    Trial CSVs are read on demand by :meth:`Dataset.read_trial`; their existence is checked
    here so a missing file is reported at once.
    """
    p = Path(path)
    if p.name == TOML_NAME and not p.is_dir():
        root = p.parent
        display_root = str(Path(path).parent)
    else:
        root = p
        display_root = str(path)
    if not root.exists():
        raise MissingFileError("dataset folder not found", source=str(path))
    if not root.is_dir():
        raise MissingFileError("not a dataset folder (expected a folder holding "
                               f"{TOML_NAME})", source=str(path))
    toml_path = root / TOML_NAME
    toml_display = str(Path(display_root) / TOML_NAME)
    doc, text = read_toml(toml_path, toml_display)
    name, parts, trials = validate_document(doc, toml_display, text)
    root = root.resolve()
    ds = Dataset(root, name, parts, trials, toml_path, display_root, version=doc["version"],
                 kind=doc.get("kind", KIND_PAIRS), thigh_reference=doc.get("thigh_reference"),
                 toml_text=text)
    for i, t in enumerate(trials, start=1):
        target = resolve_inside(root, t.file, toml_display, f"trials[{i}].file")
        if not target.is_file():
            raise MissingFileError("trial file not found", source=ds._display(t.file),
                                   key=f"trials[{i}].file")
    return ds


def check_events(events: Mapping[str, Any], table: CsvTable, source: str, prefix: str,
                 line_of: Any = None) -> None:
    """Refuse a labelled event outside the recording (the first to the last ``time_s``),
    naming the key ``prefix + key`` of ``dataset.toml`` (``source``)."""
    if not events:
        return
    t = table.data[:, table.names.index("time_s")]
    bad = check_events_inside(events, float(t[0]), float(t[-1]))
    if bad is not None:
        k, j, v = bad
        raise FormatError(f"{k}[{j}] = {v!r} s is outside the recording (time_s "
                          f"{t[0]:.9g} to {t[-1]:.9g} s)", source=source, key=prefix + k,
                          line=None if line_of is None else line_of(k))


def parse_trial_text(text: str, source: str, yaw0_deg: float | None, *,
                     version: int | float = VERSION, entry: TrialEntry | None = None,
                     toml_source: str | None = None) -> CsvTable:
    """Parse and validate CSV text as the reader would (used by the writer): with
    ``entry``, its labelled events must lie within the recording."""
    table = parse_csv_text(text, source)
    validate_columns(table, source, yaw0_deg=yaw0_deg, version=version)
    if entry is not None:
        check_events(entry.events, table, toml_source or source, "trials.")
    return table
