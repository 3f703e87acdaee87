"""Strict reading of the files a user hands us: one implementation for every loader.

Every file ``exo_codmp`` (and the bench) reads on a user's behalf -- runtime configs, learner
configs, CAN profiles, model files, scenarios, ``dataset.toml`` and the trial CSVs -- goes
through these functions, so that bad input is always the package's
:class:`~exo_codmp.errors.InputError` (or the caller's subclass of it) with a message naming
the file, and never a foreign exception or a traceback (``docs/input-files.md``). The rules:

- **Regular files only, bounded size.** A folder, a FIFO or a device is refused; so is a file
  larger than the limit of its kind (:data:`MAX_CONFIG_BYTES` for TOML/JSON configs and model
  files, :data:`MAX_CSV_BYTES` for a trial CSV): it is refused from its size before it is
  read, so a 1 GiB file costs no memory.
- **Inside its folder.** With ``inside=FOLDER`` the file, symlinks resolved, must lie in that
  folder (a dataset's ``dataset.toml`` and CSVs may not point elsewhere).
- **UTF-8 only** (a leading byte-order mark is skipped); a bad byte is reported with its line.
- **Bounded nesting.** Arrays and tables nested deeper than :data:`MAX_NESTING` levels are
  refused (and a parser's own ``RecursionError`` is turned into the same error).
- **Finite numbers only, one rule.** :func:`finite_float` (and :func:`is_finite_number`)
  accept ``int`` and ``float`` but not ``bool`` (``True`` is not a number), never coerce
  strings, and treat an integer too large for a double (a 400-digit literal) as out of range
  rather than raising ``OverflowError``; :func:`finite_int` wants an ``int`` (``2.0`` is not
  one); both check open or closed bounds. JSON's ``NaN``/``Infinity`` are refused at parse time.
- **Keys named exactly.** :func:`check_keys` refuses unknown keys naming the dotted path
  (``pairs[0].participants.P1.dmp.period_s``), :func:`join_key` builds such paths;
  :func:`load_toml` with ``table=`` and ``known=`` reads one table of a file strictly.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
import sys
from collections.abc import Callable, Iterable, Mapping
from os import PathLike
from pathlib import Path
from typing import Any

from exo_codmp.errors import InputError

if sys.version_info >= (3, 11):  # pragma: no cover - version dependent
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "MAX_CONFIG_BYTES",
    "MAX_CSV_BYTES",
    "MAX_NESTING",
    "check_keys",
    "check_nesting",
    "decode_text",
    "finite_float",
    "finite_int",
    "is_finite_number",
    "join_key",
    "load_json",
    "load_toml",
    "parse_json",
    "parse_toml",
    "read_bytes",
    "toml_table",
]

#: Largest TOML/JSON file read (configs, profiles, scenarios, model files, dataset.toml).
MAX_CONFIG_BYTES = 16 * 1024 * 1024
#: Largest trial CSV read (about 40 minutes of a 15-column trial at 1 kHz).
MAX_CSV_BYTES = 256 * 1024 * 1024
#: Deepest nesting of arrays/tables/objects accepted in a TOML or JSON file.
MAX_NESTING = 32

_Src = str | PathLike[str] | None


def _mib(n: int) -> str:
    return f"{n / (1024 * 1024):g} MiB"


def read_bytes(path: str | PathLike[str], *, source: _Src = None,
               max_bytes: int = MAX_CONFIG_BYTES, error: type[InputError] = InputError,
               inside: str | PathLike[str] | None = None) -> bytes:
    """The bytes of a regular file of at most ``max_bytes`` (errors name ``source``).

    Parameters
    ----------
    path:
        The file.
    source:
        The name used in error messages (default: ``path``).
    max_bytes:
        Files larger than this are refused before they are read.
    error:
        The :class:`InputError` subclass raised.
    inside:
        A folder the file (symlinks resolved) must lie in.
    """
    src = str(path) if source is None else str(source)
    p = Path(path)
    if inside is not None:
        root = Path(inside).resolve()
        try:
            target = p.resolve()
        except (OSError, RuntimeError) as err:  # a symlink loop
            raise error(f"cannot resolve the path: {err}", source=src) from err
        if target != root and root not in target.parents:
            raise error(f"resolves outside its folder {str(root)!r} (a symlink?); copy the "
                        "file into the folder instead", source=src)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError as err:
        raise error("cannot read: file not found", source=src) from err
    except IsADirectoryError as err:
        raise error("is a folder, expected a file", source=src) from err
    except OSError as err:
        raise error(f"cannot read: {err.strerror or err}", source=src) from err
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise error("is a folder, expected a file", source=src)
        if not stat.S_ISREG(st.st_mode):
            raise error("not a regular file", source=src)
        if st.st_size > max_bytes:
            raise error(f"file is {st.st_size} bytes, above the {_mib(max_bytes)} limit for "
                        "this kind of file", source=src)
        chunks: list[bytes] = []
        total = 0
        while True:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:
                raise error(f"file is above the {_mib(max_bytes)} limit for this kind of file",
                            source=src)
    except OSError as err:
        raise error(f"cannot read: {err.strerror or err}", source=src) from err
    finally:
        os.close(fd)
    return b"".join(chunks)


def decode_text(raw: bytes, *, source: _Src, error: type[InputError] = InputError) -> str:
    """``raw`` as UTF-8 text (a leading byte-order mark skipped); a bad byte names its line."""
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        line = raw[: err.start].count(b"\n") + 1
        raise error(f"not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start})",
                    source=source, line=line) from err
    return text[1:] if text.startswith("\ufeff") else text


def join_key(prefix: str, key: str | int) -> str:
    """``prefix.key`` (``prefix[key]`` for an index); just ``key`` without a prefix."""
    if isinstance(key, int):
        return f"{prefix}[{key}]"
    return f"{prefix}.{key}" if prefix else str(key)


def check_nesting(obj: Any, *, source: _Src, error: type[InputError] = InputError,
                  limit: int = MAX_NESTING) -> None:
    """Refuse lists/mappings nested deeper than ``limit`` (iterative: no recursion)."""
    stack: list[tuple[Any, int, str]] = [(obj, 0, "")]
    while stack:
        node, depth, key = stack.pop()
        if isinstance(node, Mapping):
            children: Iterable[tuple[str, Any]] = ((join_key(key, str(k)), v)
                                                   for k, v in node.items())
        elif isinstance(node, list):
            children = ((f"{key}[{i}]", v) for i, v in enumerate(node))
        else:
            continue
        if depth >= limit:
            raise error(f"nested deeper than {limit} levels", source=source, key=key or None)
        stack.extend((v, depth + 1, k) for k, v in children)


_TOML_AT = re.compile(r"\s*\(at (?:line (\d+), column (\d+)|end of document)\)")


def parse_toml(text: str, *, source: _Src, error: type[InputError] = InputError
               ) -> dict[str, Any]:
    """Parse TOML text; errors name ``source`` and the line."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = str(err)
        m = _TOML_AT.search(msg)
        line = int(m.group(1)) if m and m.group(1) else None
        col = int(m.group(2)) if m and m.group(2) else None
        raise error(f"invalid TOML: {_TOML_AT.sub('', msg)}", source=source, line=line,
                    column=col) from err
    except RecursionError as err:
        raise error(f"invalid TOML: nested deeper than {MAX_NESTING} levels",
                    source=source) from err
    check_nesting(doc, source=source, error=error)
    return doc


def _reject_constant(name: str) -> Any:
    raise ValueError(f"non-finite number {name} is not allowed")


def parse_json(text: str, *, source: _Src, error: type[InputError] = InputError) -> Any:
    """Parse JSON text (no ``NaN``/``Infinity``); errors name ``source`` and the line."""
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as err:
        raise error(f"invalid JSON: {err.msg}", source=source, line=err.lineno) from err
    except RecursionError as err:
        raise error(f"invalid JSON: nested deeper than {MAX_NESTING} levels",
                    source=source) from err
    except ValueError as err:  # NaN/Infinity, or an integer literal of > 4300 digits
        raise error(f"invalid JSON: {err}", source=source) from err
    check_nesting(data, source=source, error=error)
    return data


def load_toml(path: str | PathLike[str], *, source: _Src = None,
              error: type[InputError] = InputError, max_bytes: int = MAX_CONFIG_BYTES,
              inside: str | PathLike[str] | None = None, table: str | None = None,
              known: Iterable[str] | None = None) -> dict[str, Any]:
    """Read and parse a TOML file under the rules of this module.

    With ``table`` (a dotted name, ``"reference.options"``) the result is that table (missing,
    or not a table: ``error`` naming it); with ``known`` its keys must be among those
    (:func:`check_keys`, the dotted key of the first unknown one in the error).
    """
    src = str(path) if source is None else str(source)
    raw = read_bytes(path, source=src, max_bytes=max_bytes, error=error, inside=inside)
    doc = parse_toml(decode_text(raw, source=src, error=error), source=src, error=error)
    if table is not None:
        doc = toml_table(doc, table, source=src, error=error)
    if known is not None:
        check_keys(doc, known, source=src, prefix=table or "", error=error)
    return doc


def toml_table(doc: Mapping[str, Any], table: str, *, source: _Src,
               error: type[InputError] = InputError) -> dict[str, Any]:
    """The table ``doc[a][b]...`` for the dotted name ``table`` (``"a.b"``); ``error`` naming
    ``table`` when it is missing or not a table."""
    node: Any = doc
    for part in table.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise error("missing table", source=source, key=table)
        node = node[part]
    if not isinstance(node, dict):
        raise error(f"must be a table, got {type(node).__name__}", source=source, key=table)
    return node


def load_json(path: str | PathLike[str], *, source: _Src = None,
              error: type[InputError] = InputError, max_bytes: int = MAX_CONFIG_BYTES) -> Any:
    """Read and parse a JSON file under the rules of this module."""
    src = str(path) if source is None else str(source)
    raw = read_bytes(path, source=src, max_bytes=max_bytes, error=error)
    text = decode_text(raw, source=src, error=error)
    if not text.strip():
        raise error("file is empty", source=src)
    return parse_json(text, source=src, error=error)


def is_finite_number(value: Any) -> bool:
    """True for a finite ``int``/``float`` (numpy scalars included); never for ``bool``.

    An integer too large for a double is not finite here (no ``OverflowError``).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np
        except ImportError:  # pragma: no cover
            return False
        if isinstance(value, np.bool_) or not isinstance(value, (np.integer, np.floating)):
            return False
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _shown(value: Any) -> str:
    what = type(value).__name__
    if isinstance(value, (str, bool)):
        return f"{what} {value!r}"
    if isinstance(value, int):
        return "an integer out of range"
    return f"{value!r}" if isinstance(value, float) else what


def _check_number(value: Any, key: str | None, source: _Src, error: type[InputError],
                  integer: bool, lo: float | None, hi: float | None, lo_open: bool,
                  hi_open: bool) -> float | int:
    """The one number rule (module docstring): finite, ``int`` where ``integer``, within
    the bounds, ``bool`` never; the value as ``int`` or ``float``."""
    if integer:
        if isinstance(value, bool) or not isinstance(value, int):
            raise error(f"must be an integer, got {_shown(value)}", source=source, key=key)
        v: float | int = value
    else:
        if not is_finite_number(value):
            raise error(f"must be a finite number, got {_shown(value)}", source=source, key=key)
        v = float(value)
    if lo is not None and (v <= lo if lo_open else v < lo):
        raise error(f"must be {'>' if lo_open else '>='} {lo}, got {v!r}", source=source,
                    key=key)
    if hi is not None and (v >= hi if hi_open else v > hi):
        raise error(f"must be {'<' if hi_open else '<='} {hi}, got {v!r}", source=source,
                    key=key)
    return v


def finite_float(value: Any, key: str | None = None, *, source: _Src = None,
                 error: type[InputError] = InputError, lo: float | None = None,
                 hi: float | None = None, lo_open: bool = False, hi_open: bool = False
                 ) -> float:
    """``value`` as a float if it is a finite number within ``[lo, hi]``, else ``error``.

    Strings are refused, not converted; ``True``/``False`` are not numbers. ``lo_open`` /
    ``hi_open`` make a bound strict (``> lo``, ``< hi``).
    """
    return float(_check_number(value, key, source, error, False, lo, hi, lo_open, hi_open))


def finite_int(value: Any, key: str | None = None, *, source: _Src = None,
               error: type[InputError] = InputError, lo: int | None = None,
               hi: int | None = None) -> int:
    """``value`` if it is an ``int`` (not a ``bool``, not a float such as ``2.0``) within
    ``[lo, hi]``, else ``error`` naming ``key``."""
    return int(_check_number(value, key, source, error, True, lo, hi, False, False))


def check_keys(table: Mapping[str, Any], known: Iterable[str], *, source: _Src,
               prefix: str = "", error: type[InputError] = InputError,
               line_of: Callable[[str], int | None] | None = None) -> None:
    """Refuse the first key of ``table`` not in ``known``, naming its dotted path (and, with
    ``line_of``, the line ``line_of(key)`` of the file it stands on)."""
    allowed = set(known)
    for k in table:
        if k not in allowed:
            raise error(f"unknown key (known: {', '.join(sorted(allowed))})", source=source,
                        key=join_key(prefix, str(k)),
                        line=None if line_of is None else line_of(str(k)))
