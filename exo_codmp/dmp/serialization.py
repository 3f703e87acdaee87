"""Versioned JSON for DMP models and learner state: strict readers, atomic writer.

Floats are written by Python's ``json`` (``float.__repr__``: the shortest string that reads
back to the same double), so a save/load round trip is bit-exact. NaN and infinities are
refused on both sides. Loading parses plain JSON only and validates every field's type and
shape; nothing is ever executed or imported from a file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any

from exo_codmp._atomic import atomic_write_text
from exo_codmp.dmp._validate import DMPInputError
from exo_codmp.userfiles import is_finite_number
from exo_codmp.userfiles import load_json as _load_json_file

__all__ = [
    "check_format",
    "get_bool",
    "get_float",
    "get_float_list",
    "get_int",
    "get_mapping",
    "load_json",
    "save_json",
]


def save_json(path: str | os.PathLike[str], data: Mapping[str, Any]) -> None:
    """Write ``data`` as JSON (finite floats only) atomically, with a trailing newline."""
    try:
        text = json.dumps(data, indent=1, allow_nan=False, sort_keys=False)
    except ValueError as err:
        raise DMPInputError(f"cannot save non-finite values ({err})", source=str(path)) from err
    atomic_write_text(path, text + "\n")


def load_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a JSON object from ``path`` (:func:`exo_codmp.userfiles.load_json`: bounded size
    and nesting, no NaN/Infinity); errors name the file (and line for syntax errors)."""
    data = _load_json_file(path, error=DMPInputError)
    if not isinstance(data, dict):
        raise DMPInputError("top level must be a JSON object", source=str(path))
    return data


def check_format(d: Any, fmt: str, version: int, *, source: str | None = None) -> None:
    """Check ``d["format"] == fmt`` and a supported ``d["version"]``."""
    if not isinstance(d, Mapping):
        raise DMPInputError("must be a JSON object", source=source)
    if d.get("format") != fmt:
        raise DMPInputError(
            f"format must be {fmt!r}, got {d.get('format')!r}", source=source, key="format"
        )
    v = d.get("version")
    if isinstance(v, bool) or not isinstance(v, int):
        raise DMPInputError("version must be an integer", source=source, key="version")
    if v != version:
        raise DMPInputError(
            f"unsupported version {v} (this reader knows version {version})",
            source=source,
            key="version",
        )


def _missing(key: str, source: str | None) -> DMPInputError:
    return DMPInputError("missing", source=source, key=key)


def get_float(d: Mapping[str, Any], key: str, *, source: str | None = None,
              prefix: str = "") -> float:
    """A finite float field (ints accepted, bools refused)."""
    if key not in d:
        raise _missing(prefix + key, source)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise DMPInputError(
            f"must be a number, got {type(v).__name__}", source=source, key=prefix + key
        )
    if not is_finite_number(v):
        raise DMPInputError("must be finite", source=source, key=prefix + key)
    return float(v)


def get_int(d: Mapping[str, Any], key: str, *, source: str | None = None, minimum: int = 0,
            prefix: str = "") -> int:
    """An integer field >= ``minimum``."""
    if key not in d:
        raise _missing(prefix + key, source)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int):
        raise DMPInputError(
            f"must be an integer, got {type(v).__name__}", source=source, key=prefix + key
        )
    if v < minimum:
        raise DMPInputError(f"must be >= {minimum}, got {v}", source=source, key=prefix + key)
    return v


def get_bool(d: Mapping[str, Any], key: str, *, source: str | None = None,
             prefix: str = "") -> bool:
    """A boolean field."""
    if key not in d:
        raise _missing(prefix + key, source)
    v = d[key]
    if not isinstance(v, bool):
        raise DMPInputError(
            f"must be true or false, got {type(v).__name__}", source=source, key=prefix + key
        )
    return v


def get_mapping(d: Mapping[str, Any], key: str, *, source: str | None = None,
                prefix: str = "") -> Mapping[str, Any]:
    """A nested JSON object field."""
    if key not in d:
        raise _missing(prefix + key, source)
    v = d[key]
    if not isinstance(v, Mapping):
        raise DMPInputError("must be an object", source=source, key=prefix + key)
    return v


def get_float_list(d: Mapping[str, Any], key: str, length: int | None, *,
                   source: str | None = None, prefix: str = "") -> list[float]:
    """A list of finite floats, of exactly ``length`` entries if given."""
    if key not in d:
        raise _missing(prefix + key, source)
    v = d[key]
    if not isinstance(v, list):
        raise DMPInputError("must be a list of numbers", source=source, key=prefix + key)
    if length is not None and len(v) != length:
        raise DMPInputError(
            f"must have {length} entries, got {len(v)}", source=source, key=prefix + key
        )
    out: list[float] = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not is_finite_number(x):
            raise DMPInputError(
                "must be a finite number", source=source, key=f"{prefix}{key}[{i}]"
            )
        out.append(float(x))
    return out
