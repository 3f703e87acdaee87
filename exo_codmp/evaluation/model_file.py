"""The fitted-model files ``exo-codmp fit`` writes, and their loader (versioned JSON).

Layout (``docs/fitting.md``, section "Model files"):

``model.json`` -- one file the runtime loads::

    {"format": "exo-codmp/model", "version": 1,
     "dataset": str, "method": "paper" | "improved", "cycles": int,
     "learner": {...LearnerConfig fields...},
     "pairs": [{"pair": int, "trial": int,          # the pair's LAST trial: its final state
                "ilc": PhaseILC.to_dict() | null,   # coupling C12 learned per phase bin
                "participants": {"P1": PARTICIPANT, "P2": PARTICIPANT}}]}

    PARTICIPANT = {"id": str, "role": "P1" | "P2", "tied_leg": "L" | "R" | null,
                   "height_cm": float | null, "mass_kg": float | null,
                   "coupling_sign": 1 | -1,            # C for this participant = sign * C12
                   "dmp": PeriodicDMP.to_dict()}

``models/pair{P}_trial{K}_{ID}.json`` -- one per participant and trial::

    {"format": "exo-codmp/participant-model", "version": 1, "pair", "trial", "participant",
     "role", "coupling_sign", "dmp": PeriodicDMP.to_dict(), "ilc": PhaseILC.to_dict() | null}

Loading validates the format, the version and every key, rebuilds the DMPs with
``PeriodicDMP.from_dict`` (which validates them) and never executes code.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from exo_codmp.errors import InputError
from exo_codmp.userfiles import check_keys, is_finite_number, load_json

if TYPE_CHECKING:  # pragma: no cover
    from exo_codmp.dmp import PeriodicDMP, PhaseILC

__all__ = [
    "MODEL_FORMAT",
    "MODEL_VERSION",
    "PARTICIPANT_FORMAT",
    "FittedModel",
    "FittedPair",
    "FittedParticipant",
    "load_model",
    "load_participant_model",
]

MODEL_FORMAT = "exo-codmp/model"
PARTICIPANT_FORMAT = "exo-codmp/participant-model"
MODEL_VERSION = 1
ROLES = ("P1", "P2")


@dataclass(frozen=True)
class FittedParticipant:
    id: str
    role: str
    coupling_sign: int
    dmp: PeriodicDMP
    tied_leg: str | None = None
    height_cm: float | None = None
    mass_kg: float | None = None


@dataclass(frozen=True)
class FittedPair:
    pair: int
    trial: int
    ilc: PhaseILC | None
    participants: dict[str, FittedParticipant]


@dataclass(frozen=True)
class FittedModel:
    dataset: str
    method: str
    cycles: int
    learner: dict[str, Any]
    pairs: tuple[FittedPair, ...]

    def participant(self, participant_id: str) -> tuple[FittedPair, FittedParticipant]:
        """The pair and the participant with this id (``KeyError`` if absent)."""
        for p in self.pairs:
            for fp in p.participants.values():
                if fp.id == participant_id:
                    return p, fp
        raise KeyError(participant_id)


def _read_json(path: Path) -> Any:
    return load_json(path)


def _get(d: Any, key: str, kind: type | tuple[type, ...], src: Path, where: str,
         optional: bool = False) -> Any:
    if not isinstance(d, dict):
        raise InputError("expected an object", source=src, key=where or "<root>")
    if key not in d:
        if optional:
            return None
        raise InputError("missing key", source=src, key=f"{where}.{key}" if where else key)
    v = d[key]
    if v is None and optional:
        return None
    k = f"{where}.{key}" if where else key
    if (isinstance(v, bool) and kind is not bool) or not isinstance(v, kind):
        raise InputError(f"wrong type {type(v).__name__}, expected {_kind_name(kind)}",
                         source=src, key=k)
    if isinstance(v, float) and not is_finite_number(v):
        raise InputError(f"must be a finite number, got {v!r}", source=src, key=k)
    if isinstance(v, int) and float in (kind if isinstance(kind, tuple) else (kind,)) \
            and not is_finite_number(v):
        raise InputError("must be a finite number, got an integer out of range", source=src,
                         key=k)
    return v


def _kind_name(kind: type | tuple[type, ...]) -> str:
    names = {"str": "a string", "int": "an integer", "float": "a number", "dict": "an object",
             "list": "an array", "bool": "true or false"}
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if float in kinds:
        return "a number"
    return " or ".join(names.get(t.__name__, t.__name__) for t in kinds)


def _nested(err: InputError, src: Path, where: str) -> InputError:
    """``err`` of a nested object, its key prefixed with the object's dotted path."""
    key = f"{where}.{err.key}" if err.key else where
    return InputError(err.message, source=src, key=key)


def _dmp(d: Any, src: Path, where: str) -> PeriodicDMP:
    from exo_codmp.dmp import PeriodicDMP

    try:
        return PeriodicDMP.from_dict(d)
    except InputError as err:
        raise _nested(err, src, where) from err


def _ilc(d: Any, src: Path, where: str) -> PhaseILC | None:
    from exo_codmp.dmp import PhaseILC

    if d is None:
        return None
    try:
        return PhaseILC.from_dict(d)
    except InputError as err:
        raise _nested(err, src, where) from err


def _check_header(d: Any, fmt: str, src: Path) -> None:
    got = _get(d, "format", str, src, "")
    if got != fmt:
        raise InputError(f"format is {got!r}, expected {fmt!r}", source=src, key="format")
    ver = _get(d, "version", int, src, "")
    if ver != MODEL_VERSION:
        raise InputError(f"unsupported version {ver} (this reader knows {MODEL_VERSION})",
                         source=src, key="version")


def _sign(d: Any, src: Path, where: str) -> int:
    s = _get(d, "coupling_sign", int, src, where)
    if s not in (1, -1):
        raise InputError("coupling_sign must be 1 or -1", source=src, key=f"{where}.coupling_sign")
    return int(s)


_MODEL_KEYS = ("format", "version", "dataset", "method", "cycles", "learner", "pairs")
_PAIR_KEYS = ("pair", "trial", "ilc", "participants")
_PARTICIPANT_KEYS = ("id", "role", "tied_leg", "height_cm", "mass_kg", "coupling_sign", "dmp")
_PARTICIPANT_FILE_KEYS = ("format", "version", "pair", "trial", "participant", "role",
                          "coupling_sign", "dmp", "ilc")


def _count(d: Any, key: str, src: Path, where: str) -> int:
    v = _get(d, key, int, src, where)
    if v < 1:
        raise InputError(f"must be an integer >= 1, got {v}", source=src,
                         key=f"{where}.{key}" if where else key)
    return int(v)


def _required_ilc(d: dict[str, Any], src: Path, where: str) -> PhaseILC | None:
    """``ilc`` must be present: an object, or ``null`` for "no learned state"."""
    if "ilc" not in d:
        raise InputError("missing key (write null for a pair without a learned ILC state)",
                         source=src, key=f"{where}.ilc" if where else "ilc")
    return _ilc(d["ilc"], src, f"{where}.ilc" if where else "ilc")


def _learner(d: Any, src: Path) -> dict[str, Any]:
    from exo_codmp.dmp import LearnerConfig

    raw = _get(d, "learner", dict, src, "")
    try:
        LearnerConfig.from_mapping(raw, source=str(src))
    except InputError as err:
        raise _nested(err, src, "learner") from err
    return dict(raw)


def load_model(path: str | os.PathLike[str]) -> FittedModel:
    """Load and validate a ``model.json`` written by ``exo-codmp fit``.

    Every key is checked (unknown keys are refused, errors name the dotted field). Optional
    per participant, default ``null``: ``tied_leg``, ``height_cm``, ``mass_kg`` (information
    only). ``pairs[i].ilc`` is required; ``null`` means the pair has no learned ILC state
    (the runtime then starts the ILC at zero with the learner's ``Q``, ``L``, ``c``).
    """
    src = Path(path)
    d = _read_json(src)
    _check_header(d, MODEL_FORMAT, src)
    check_keys(d, _MODEL_KEYS, source=src)
    pairs = []
    raw_pairs = _get(d, "pairs", list, src, "")
    if not raw_pairs:
        raise InputError("must hold at least one pair", source=src, key="pairs")
    seen: set[int] = set()
    for i, p in enumerate(raw_pairs):
        w = f"pairs[{i}]"
        if not isinstance(p, dict):
            raise InputError("expected an object", source=src, key=w)
        check_keys(p, _PAIR_KEYS, source=src, prefix=w)
        parts = {}
        raw_parts = _get(p, "participants", dict, src, w)
        check_keys(raw_parts, ROLES, source=src, prefix=f"{w}.participants")
        for role in ROLES:
            pw = f"{w}.participants.{role}"
            q = _get(raw_parts, role, dict, src, f"{w}.participants")
            check_keys(q, _PARTICIPANT_KEYS, source=src, prefix=pw)
            if "role" in q and q["role"] != role:
                raise InputError(f"must be {role!r} (the participant's slot), got {q['role']!r}",
                                 source=src, key=f"{pw}.role")
            parts[role] = FittedParticipant(
                id=_get(q, "id", str, src, pw), role=role, coupling_sign=_sign(q, src, pw),
                dmp=_dmp(_get(q, "dmp", dict, src, pw), src, f"{pw}.dmp"),
                tied_leg=_get(q, "tied_leg", str, src, pw, optional=True),
                height_cm=_get(q, "height_cm", (int, float), src, pw, optional=True),
                mass_kg=_get(q, "mass_kg", (int, float), src, pw, optional=True),
            )
        number = _count(p, "pair", src, w)
        if number in seen:
            raise InputError(f"pair {number} appears twice", source=src, key=f"{w}.pair")
        seen.add(number)
        pairs.append(FittedPair(
            pair=number, trial=_count(p, "trial", src, w),
            ilc=_required_ilc(p, src, w), participants=parts,
        ))
    method = _get(d, "method", str, src, "")
    if method not in ("paper", "improved"):
        raise InputError(f"unknown method {method!r}", source=src, key="method")
    return FittedModel(
        dataset=_get(d, "dataset", str, src, ""), method=method,
        cycles=_count(d, "cycles", src, ""), learner=_learner(d, src),
        pairs=tuple(pairs),
    )


def load_participant_model(
    path: str | os.PathLike[str],
) -> tuple[dict[str, Any], PeriodicDMP, PhaseILC | None]:
    """Load ``models/pair*_trial*_*.json``: (header fields, DMP, ILC or None)."""
    src = Path(path)
    d = _read_json(src)
    _check_header(d, PARTICIPANT_FORMAT, src)
    check_keys(d, _PARTICIPANT_FILE_KEYS, source=src)
    head = {
        "pair": _count(d, "pair", src, ""), "trial": _count(d, "trial", src, ""),
        "participant": _get(d, "participant", str, src, ""),
        "role": _get(d, "role", str, src, ""), "coupling_sign": _sign(d, src, ""),
    }
    if head["role"] not in ROLES:
        raise InputError(f"must be 'P1' or 'P2', got {head['role']!r}", source=src, key="role")
    return head, _dmp(_get(d, "dmp", dict, src, ""), src, "dmp"), _required_ilc(d, src, "")
