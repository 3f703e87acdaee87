"""Writing datasets: a whole folder atomically, or one more trial into an existing one.

Everything written is first checked by the reader's own validation, so a dataset written
here always loads. Files are written beside their destination and renamed into place: a
whole folder under the output contract (:mod:`exo_codmp.output_contract`: it replaces only
a folder it wrote itself, or an empty one), one trial with :mod:`exo_codmp._atomic`; an
existing dataset is never left half-written.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import tomli_w

from exo_codmp._atomic import atomic_write_text
from exo_codmp.dataset.csvio import format_csv
from exo_codmp.dataset.errors import DuplicateTrialError, FormatError, MissingFileError
from exo_codmp.dataset.model import FORMAT, VERSION, NewTrial, Participant, TrialEntry
from exo_codmp.dataset.reader import (
    TOML_NAME,
    load_dataset,
    parse_trial_text,
    read_toml,
    resolve_inside,
    validate_document,
)
from exo_codmp.output_contract import OutputClaim, as_claim, output_dir

__all__ = ["append_trial", "write_dataset"]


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
    try:
        return NewTrial(**d)
    except TypeError as err:
        raise FormatError(str(err), key=f"trials[{i}]") from None


def _entry(t: NewTrial, i: int) -> TrialEntry:
    try:
        return t.entry()
    except FormatError as err:
        raise FormatError(err.message, key=f"trials[{i}].{err.key}") from None


def _csv_text(t: NewTrial, entry: TrialEntry, float_format: str, root: Path) -> str:
    text = format_csv(t.columns, comments=t.comments, float_format=float_format)
    # refuse what the reader would refuse; errors name the file as it would be written
    parse_trial_text(text, str(root / entry.file), entry.yaw0_deg)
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
) -> Path:
    """Write a whole dataset folder atomically; return its path.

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
    float_format:
        printf format of every column but ``time_s`` (written exactly, shortest ``repr``).
    """
    parts = [_participant(p, i) for i, p in enumerate(participants, start=1)]
    news = [_new_trial(t, i) for i, t in enumerate(trials, start=1)]
    entries = [_entry(t, i) for i, t in enumerate(news, start=1)]
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION, "name": name}
    if description is not None:
        doc["description"] = description
    if metadata is not None:
        doc["metadata"] = dict(metadata)
    doc["participants"] = [p.to_toml() for p in parts]
    doc["trials"] = [e.to_toml() for e in entries]
    claim = as_claim(path, command="write_dataset")
    root = claim.path
    validate_document(doc, str(root / TOML_NAME))
    try:
        toml_text = dumps_document(doc)
    except (TypeError, ValueError) as err:
        raise FormatError(f"cannot be written as TOML: {err}", key="metadata") from err
    texts = [(e.file, _csv_text(t, e, float_format, root))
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
    validate_document(doc, toml_display)
    text = _csv_text(new, entry, float_format, Path(dataset_path))
    toml_text = dumps_document(doc)
    target = resolve_inside(ds.root, entry.file, toml_display,
                            f"trials[{len(doc['trials'])}].file")
    if target.exists() and not target.is_file():
        raise MissingFileError("exists and is not a regular file", source=str(target))
    atomic_write_text(target, text)
    atomic_write_text(ds.toml_path, toml_text)
    return entry
