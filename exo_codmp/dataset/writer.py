"""Writing datasets: a whole folder atomically, one more trial into an existing one, or a
trial streamed as it is recorded.

Everything written is first checked by the reader's own validation, so a dataset written
here always loads. Files are written beside their destination and renamed into place: a
whole folder under the output contract (:mod:`exo_codmp.output_contract`: it replaces only
a folder it wrote itself, or an empty one), one trial with :mod:`exo_codmp._atomic`; an
existing dataset is never left half-written.

A streamed trial (format 1.1): :func:`begin_trial` creates the trial's CSV with its header
only (never over an existing file) and then adds its ``[[trials]]`` entry with
``status = "recording"``; the recorder appends complete rows to the CSV as it goes;
:func:`finish_trial` marks the entry ``"complete"`` with the rows written, the duration and
the stop reason. Killed at any moment, the dataset still loads and the reader reads the
rows the CSV holds (``docs/dataset-format.md``, "Recording").
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from exo_codmp._atomic import atomic_write_text
from exo_codmp.dataset.csvio import CsvTable, csv_header_text, format_csv
from exo_codmp.dataset.errors import (
    DuplicateTrialError,
    FormatError,
    MissingFileError,
    UnknownPairError,
)
from exo_codmp.dataset.model import (
    FORMAT,
    STATUS_COMPLETE,
    STATUS_RECORDING,
    THIGH_COLUMNS,
    VERSION,
    VERSION_GAIT,
    NewTrial,
    Participant,
    TrialEntry,
)
from exo_codmp.dataset.reader import (
    TOML_NAME,
    load_dataset,
    parse_trial_text,
    read_toml,
    required_version,
    resolve_inside,
    validate_columns,
    validate_document,
)
from exo_codmp.output_contract import OutputClaim, as_claim, output_dir

__all__ = ["abandon_trial", "append_trial", "begin_dataset", "begin_trial", "finish_trial",
           "write_dataset"]


def _participant(p: Participant | Mapping[str, Any], i: int) -> Participant:
    if isinstance(p, Participant):
        return p
    if not isinstance(p, Mapping):
        raise FormatError(f"expected a Participant or a mapping, got {type(p).__name__}",
                          key=f"participants[{i}]")
    known = {f.name for f in fields(Participant)}
    for k in p:
        if k not in known:
            raise FormatError("unknown key", key=f"participants[{i}].{k}")
    try:
        return Participant(**dict(p))
    except TypeError as err:
        raise FormatError(str(err), key=f"participants[{i}]") from None
    except FormatError as err:
        raise FormatError(err.message, key=f"participants[{i}].{err.key}") from None


def dumps_document(doc: Mapping[str, Any]) -> str:
    """``dataset.toml`` text: top-level keys, then ``[[participants]]`` and ``[[trials]]``.

    Each section is serialised by tomli_w (no hand-made escaping); entries are always
    written as ``[[...]]`` tables (tomli_w alone may inline short arrays of tables).
    """
    top = {k: v for k, v in doc.items() if k not in ("participants", "trials", "metadata")}
    parts = [tomli_w.dumps(top)]
    for table in ("participants", "trials"):
        for entry in doc.get(table, []):
            parts.append(f"[[{table}]]\n" + tomli_w.dumps(dict(entry)))
    if "metadata" in doc:
        parts.append(tomli_w.dumps({"metadata": doc["metadata"]}))
    return "\n".join(parts)


def _new_trial(t: NewTrial | Mapping[str, Any], i: int) -> NewTrial:
    if isinstance(t, NewTrial):
        return t
    if not isinstance(t, Mapping):
        raise FormatError(f"expected a NewTrial or a mapping, got {type(t).__name__}",
                          key=f"trials[{i}]")
    known = {f.name for f in fields(NewTrial)}
    for k in t:
        if k not in known:
            raise FormatError("unknown key", key=f"trials[{i}].{k}")
    d = dict(t)
    if "comments" in d:
        d["comments"] = tuple(d["comments"])
    if "events" in d and not isinstance(d["events"], Mapping):
        raise FormatError("events must be a mapping of event key -> times",
                          key=f"trials[{i}].events")
    try:
        return NewTrial(**d)
    except TypeError as err:
        raise FormatError(str(err), key=f"trials[{i}]") from None


def _entry(t: NewTrial, i: int) -> TrialEntry:
    try:
        return t.entry()
    except FormatError as err:
        raise FormatError(err.message, key=f"trials[{i}].{err.key}") from None


def _csv_text(t: NewTrial, entry: TrialEntry, float_format: str, root: Path,
              version: int | float) -> str:
    text = format_csv(t.columns, comments=t.comments, float_format=float_format)
    # refuse what the reader would refuse; errors name the file as it would be written
    parse_trial_text(text, str(root / entry.file), entry.yaw0_deg, version=version,
                     entry=entry, toml_source=str(root / TOML_NAME))
    return text


def write_dataset(
    path: str | Path | OutputClaim,
    *,
    name: str,
    participants: Sequence[Participant | Mapping[str, Any]],
    trials: Sequence[NewTrial | Mapping[str, Any]],
    description: str | None = None,
    metadata: Mapping[str, Any] | None = None,
    float_format: str = "%.10g",
    kind: str | None = None,
    thigh_reference: str | None = None,
) -> Path:
    """Write a whole dataset folder atomically; return its path.

    The file says the lowest format version that holds what is written (1; 1.2 with a
    thigh column, labelled events, ``kind``, ``thigh_reference`` or a ``walker``).

    Parameters
    ----------
    path:
        The dataset folder, or a claim of it (:func:`exo_codmp.output_contract.claim_output`).
        A path is claimed as command ``write_dataset``: it may be absent, empty or an earlier
        ``write_dataset`` output (replaced only once the new one is complete); anything else
        is refused (:class:`exo_codmp.output_contract.OutputRefused`).
    name:
        The dataset's ``name``.
    participants:
        :class:`Participant` objects or mappings of their fields.
    trials:
        :class:`NewTrial` objects or mappings of their fields (``pair``, ``trial``,
        ``columns``, optional ``file``, ``yaw0_deg``, ``notes``, ``comments``).
    description, metadata:
        Optional top-level ``description`` string and free-form ``[metadata]`` table.
    kind, thigh_reference:
        Format 1.2, optional: ``"three-legged"`` or ``"single-walker"``; what a thigh angle
        of 0 means (``"vertical"`` or ``"trunk"``). See docs/dataset-format.md.
    float_format:
        printf format of every column but ``time_s`` (written exactly, shortest ``repr``).
    """
    parts = [_participant(p, i) for i, p in enumerate(participants, start=1)]
    news = [_new_trial(t, i) for i, t in enumerate(trials, start=1)]
    entries = [_entry(t, i) for i, t in enumerate(news, start=1)]
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "name": name}
    if kind is not None:
        doc["kind"] = kind
    if thigh_reference is not None:
        doc["thigh_reference"] = thigh_reference
    if description is not None:
        doc["description"] = description
    if metadata is not None:
        doc["metadata"] = dict(metadata)
    doc["participants"] = [p.to_toml() for p in parts]
    doc["trials"] = [e.to_toml() for e in entries]
    doc["version"] = required_version(doc, thigh=any(t.has_thigh for t in news))
    claim = as_claim(path, command="write_dataset")
    root = claim.path
    validate_document(doc, str(root / TOML_NAME))
    try:
        toml_text = dumps_document(doc)
    except (TypeError, ValueError) as err:
        raise FormatError(f"cannot be written as TOML: {err}", key="metadata") from err
    texts = [(e.file, _csv_text(t, e, float_format, root, doc["version"]))
             for t, e in zip(news, entries, strict=True)]
    with output_dir(claim) as tmp:
        for i, (file, text) in enumerate(texts, start=1):
            target = resolve_inside(tmp, file, TOML_NAME, f"trials[{i}].file")
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text, encoding="utf-8")
        (tmp / TOML_NAME).write_text(toml_text, encoding="utf-8")
    return root


def append_trial(
    dataset_path: str | Path,
    trial: NewTrial | Mapping[str, Any],
    *,
    float_format: str = "%.10g",
) -> TrialEntry:
    """Add one trial (its CSV and its ``[[trials]]`` entry) to an existing dataset.

    The dataset is loaded and validated first; the trial's pair must exist and
    ``(pair, trial)`` must be new. The CSV is written atomically, then ``dataset.toml`` is
    rewritten atomically with the entry appended, so a crash leaves either the old
    ``dataset.toml`` (and at worst an unreferenced CSV, which a retry overwrites) or the new
    one, never a half-written file. A CSV that exists and belongs to another trial is never
    overwritten. ``dataset.toml`` is re-serialised (its comments are not kept).
    """
    ds = load_dataset(dataset_path)
    new = _new_trial(trial, len(ds.trials) + 1)
    entry = _entry(new, len(ds.trials) + 1)
    toml_display = str(Path(dataset_path) / TOML_NAME)
    doc, _ = read_toml(ds.toml_path, toml_display)
    doc.setdefault("trials", [])
    if not isinstance(doc["trials"], list):  # pragma: no cover - validated by load_dataset
        raise FormatError("must be an array of tables", source=toml_display, key="trials")
    for t in ds.trials:
        if Path(t.file).as_posix() == Path(entry.file).as_posix() and (t.pair, t.trial) != (
            entry.pair, entry.trial
        ):
            raise DuplicateTrialError(
                f"file {entry.file!r} already belongs to trial {t.trial} of pair {t.pair}",
                source=toml_display, key="trials.file")
    doc["trials"].append(entry.to_toml())
    doc["version"] = max(ds.version, required_version(doc, thigh=new.has_thigh))
    validate_document(doc, toml_display)
    text = _csv_text(new, entry, float_format, Path(dataset_path), doc["version"])
    toml_text = dumps_document(doc)
    target = resolve_inside(ds.root, entry.file, toml_display,
                            f"trials[{len(doc['trials'])}].file")
    if target.exists() and not target.is_file():
        raise MissingFileError("exists and is not a regular file", source=str(target))
    atomic_write_text(target, text)
    atomic_write_text(ds.toml_path, toml_text)
    return entry


def begin_dataset(
    path: str | Path,
    *,
    name: str,
    participants: Sequence[Participant | Mapping[str, Any]],
) -> Path:
    """Write the ``dataset.toml`` of a new dataset with no trials yet into the folder
    ``path`` (created if missing); an existing ``dataset.toml`` is never replaced."""
    parts = [_participant(p, i) for i, p in enumerate(participants, start=1)]
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "name": name,
                           "participants": [p.to_toml() for p in parts], "trials": []}
    root = Path(path)
    validate_document(doc, str(root / TOML_NAME))
    root.mkdir(parents=True, exist_ok=True)
    toml_path = root / TOML_NAME
    if toml_path.exists() or toml_path.is_symlink():
        raise DuplicateTrialError("exists already; a new dataset is not written over it",
                                  source=str(toml_path))
    atomic_write_text(toml_path, dumps_document(doc))
    return root


def _check_stream_columns(names: Sequence[str], source: str, yaw0_deg: float | None,
                          version: int | float) -> None:
    """The reader's column checks on a header alone (two rows of zeros stand for the data)."""
    data = np.zeros((2, len(names)))
    if "time_s" in names:
        data[1, list(names).index("time_s")] = 1.0
    table = CsvTable(list(names), data, 1, np.array([2, 3], dtype=np.int64), ())
    validate_columns(table, source, yaw0_deg=yaw0_deg, version=version)


def begin_trial(
    dataset_path: str | Path,
    *,
    pair: int,
    trial: int,
    columns: Sequence[str],
    file: str | None = None,
    yaw0_deg: float | None = None,
    notes: str | None = None,
    comments: Sequence[str] = (),
) -> tuple[TrialEntry, Path]:
    """Start a streamed trial; return its entry and the path of its CSV.

    The CSV is created with its comments and header row only (flushed to disk; an existing
    file of that name is never overwritten), then ``dataset.toml`` is rewritten atomically
    with the trial's entry, ``status = "recording"`` (format version 1.1). Rows are then
    appended to the CSV by the caller (complete lines only, see
    :class:`exo_codmp.runtime.stream.TrialStream`) and :func:`finish_trial` completes the
    entry. The pair must exist and ``(pair, trial)`` must be new.
    """
    ds = load_dataset(dataset_path)
    i = len(ds.trials) + 1
    if pair not in ds.pairs:
        raise UnknownPairError(f"unknown pair {pair}", source=str(ds.toml_path),
                               key="participants")
    entry = TrialEntry(pair=pair, trial=trial,
                       file=file if file is not None else f"pair{pair}_trial{trial}.csv",
                       yaw0_deg=yaw0_deg, notes=notes, status=STATUS_RECORDING)
    toml_display = str(Path(dataset_path) / TOML_NAME)
    doc, _ = read_toml(ds.toml_path, toml_display)
    doc.setdefault("trials", [])
    doc["trials"].append(entry.to_toml())
    doc["version"] = max(ds.version, required_version(
        doc, thigh=any(c in columns for c in THIGH_COLUMNS.values())))
    validate_document(doc, toml_display)  # duplicates, unknown pair, file outside...
    target = resolve_inside(ds.root, entry.file, toml_display, f"trials[{i}].file")
    _check_stream_columns(columns, str(Path(dataset_path) / entry.file), yaw0_deg,
                          doc["version"])
    header = csv_header_text(columns, comments).encode("utf-8")
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        raise DuplicateTrialError("exists already and is not overwritten (choose another "
                                  "--trial, or move the file away)",
                                  source=str(Path(dataset_path) / entry.file)) from None
    try:
        os.write(fd, header)
        os.fsync(fd)
    finally:
        os.close(fd)
    atomic_write_text(ds.toml_path, dumps_document(doc))
    # the new names (the CSV, the renamed dataset.toml) survive a power cut only once their
    # folders are on disk too
    for folder in {target.parent, ds.root}:
        _fsync_dir(folder)
    return entry, target


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:  # pragma: no cover - e.g. a platform without directory descriptors
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on a folder
        pass
    finally:
        os.close(fd)


def finish_trial(
    dataset_path: str | Path,
    *,
    pair: int,
    trial: int,
    samples: int,
    duration_s: float,
    stop_reason: str,
    columns: Mapping[str, Any] | None = None,
    comments: Sequence[str] = (),
    float_format: str = "%.10g",
) -> TrialEntry:
    """Complete a streamed trial's entry: ``status = "complete"``, ``samples`` (data rows in
    the CSV), ``duration_s`` and ``stop_reason``; ``dataset.toml`` is rewritten atomically.

    ``columns``, if given, replace the trial's CSV (atomically, checked by the reader first):
    for a recorder that leaves out, at the end, channels that never carried a value.
    """
    ds = load_dataset(dataset_path)
    toml_display = str(Path(dataset_path) / TOML_NAME)
    doc, _ = read_toml(ds.toml_path, toml_display)
    old = ds.trial_entry(pair, trial)
    i = ds.trials.index(old) + 1
    if not old.cut_short:
        raise FormatError(f"trial {trial} of pair {pair} is not being recorded (status "
                          f"{old.status!r})", source=toml_display, key=f"trials[{i}].status")
    entry = replace(old, status=STATUS_COMPLETE, samples=int(samples),
                    duration_s=round(float(duration_s), 6), stop_reason=stop_reason)
    doc["trials"][i - 1] = entry.to_toml()
    validate_document(doc, toml_display)
    if columns is not None:
        text = format_csv(columns, comments=comments, float_format=float_format)
        parse_trial_text(text, str(Path(dataset_path) / entry.file), entry.yaw0_deg,
                         version=ds.version, entry=entry, toml_source=toml_display)
        atomic_write_text(ds.trial_path(old), text)
    atomic_write_text(ds.toml_path, dumps_document(doc))
    return entry


def abandon_trial(dataset_path: str | Path, *, pair: int, trial: int) -> None:
    """Undo :func:`begin_trial` for a recording that got no sample: remove the trial's
    entry (``dataset.toml`` rewritten atomically) and then its CSV, which must still hold
    nothing but its header (anything more is kept and refused)."""
    ds = load_dataset(dataset_path)
    entry = ds.trial_entry(pair, trial)
    i = ds.trials.index(entry) + 1
    toml_display = str(Path(dataset_path) / TOML_NAME)
    if not entry.cut_short:
        raise FormatError(f"trial {trial} of pair {pair} is not being recorded",
                          source=toml_display, key=f"trials[{i}].status")
    path = ds.trial_path(entry)
    lines = [ln for ln in path.read_text(encoding="utf-8").splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) > 1:
        raise FormatError("holds data rows: not removed", source=str(path))
    doc, _ = read_toml(ds.toml_path, toml_display)
    del doc["trials"][i - 1]
    if ds.version < VERSION_GAIT and not any(t.uses_recording_keys for t in ds.trials
                                             if t is not entry):
        doc["version"] = VERSION  # as it was before begin_trial (a 1.2 file stays 1.2: its
        # CSVs may hold thigh columns)
    validate_document(doc, toml_display)
    atomic_write_text(ds.toml_path, dumps_document(doc))
    path.unlink()

