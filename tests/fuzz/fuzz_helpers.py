"""Mutations of valid user files, and the one check every fuzz target makes.

A fuzz input is a valid document (a model file, a config, a dataset) with one or a few
mutations: a value replaced by a wrong type or an absurd number, a key deleted or added, a
value nested 40 or 1000 levels deep, a huge array, or byte-level damage of the serialised file
(truncation, a flipped byte, a non-UTF-8 byte, a byte-order mark, CRLF line ends).

:func:`check_cli` runs ``exo_codmp.cli.main`` in-process and accepts exactly two outcomes: the
command ran (exit status other than 2, no "internal error"), or exit status 2 with exactly one
line on stderr that names the file. :func:`check_call` does the same for a library loader:
it returns, or raises the package's ``InputError`` whose message names the file.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import random
import warnings
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from hypothesis import strategies as st

from exo_codmp.errors import InputError

#: (target, outcome) -> inputs tried; printed by tests/fuzz/conftest.py.
COUNTS: Counter[tuple[str, str]] = Counter()


class Raw:
    """A value written verbatim into the serialised document (deep nesting, huge numbers)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:  # hypothesis prints failing examples with it
        return f"Raw({self.text[:60]!r}{'...' if len(self.text) > 60 else ''})"


def deep(n: int) -> Raw:
    return Raw("[" * n + "]" * n)


# values a user (or a corrupted file) could put where something else belongs
NASTY_COMMON: list[Any] = [
    "high", "1.0", "", "P3", True, False, 0, -1, 1, 2**63, -(2**63) - 1, 0.5, -0.0, 1e308,
    -1e308, 5e-324, [], [1.0], ["cadence"], {}, {"x": 1}, Raw("1" + "0" * 400),
    Raw("-" + "9" * 400), Raw("1" + "0" * 400 + ".0"), deep(40), deep(1000),
    Raw("[" + ", ".join(["0.0"] * 20000) + "]"),
]
NASTY_JSON = [*NASTY_COMMON, None, Raw("NaN"), Raw("Infinity"), Raw("-Infinity")]
NASTY_TOML = [*NASTY_COMMON, math.nan, math.inf, -math.inf, Raw("1979-05-27T07:32:00Z")]


def _paths(doc: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(
        doc, list) else ()
    for k, v in items:
        out.append((*prefix, k))
        out.extend(_paths(v, (*prefix, k)))
    return out


def _parent(doc: Any, path: tuple[Any, ...]) -> Any:
    node = doc
    for k in path[:-1]:
        node = node[k]
    return node


def mutate_tree(doc: Any, rnd: random.Random, nasty: Sequence[Any], n_ops: int) -> Any:
    """A deep copy of ``doc`` with ``n_ops`` structural mutations. The nasty values go in as
    copies: a later mutation inside one must not change ``nasty`` itself (hypothesis saw the
    next example draw differently: FlakyStrategyDefinition)."""
    doc = json.loads(json.dumps(doc))
    for _ in range(n_ops):
        paths = _paths(doc)
        if not paths:
            break
        path = rnd.choice(paths)
        parent = _parent(doc, path)
        op = rnd.random()
        old = parent[path[-1]]
        if op < 0.2 and isinstance(old, (int, float)) and not isinstance(old, bool):
            # a plausible edit: the file may well stay valid, and go deeper into the code
            parent[path[-1]] = type(old)(old * rnd.choice([0.5, 1.01, 2, -1, 0]))
        elif op < 0.55:
            parent[path[-1]] = copy.deepcopy(rnd.choice(nasty))
        elif op < 0.8:
            del parent[path[-1]]
        elif isinstance(parent, dict):
            parent[rnd.choice(["zz_extra", "Q", "period_s", "ilc", "kind"])] = copy.deepcopy(
                rnd.choice(nasty))
        else:
            parent.append(copy.deepcopy(rnd.choice(nasty)))
    return doc


def mutate_bytes(raw: bytes, rnd: random.Random) -> bytes:
    """One byte-level damage of a serialised file."""
    op = rnd.randrange(6)
    if op == 0 and raw:  # truncation
        return raw[: rnd.randrange(len(raw))]
    if op == 1 and raw:  # a flipped byte
        i = rnd.randrange(len(raw))
        return raw[:i] + bytes([raw[i] ^ (1 << rnd.randrange(8))]) + raw[i + 1:]
    if op == 2:  # a non-UTF-8 byte
        i = rnd.randrange(len(raw) + 1)
        return raw[:i] + rnd.choice([b"\xff", b"\xc3", b"\x80", b"\xed\xa0\x80"]) + raw[i:]
    if op == 3:
        return b"\xef\xbb\xbf" + raw  # byte-order mark
    if op == 4:
        return raw.replace(b"\n", b"\r\n")
    i = rnd.randrange(len(raw) + 1)  # a character that some splitters take for a line end
    return raw[:i] + rnd.choice(["\u2028", "\u0085", "\x0c", "\x00", "１"]).encode() + raw[i:]


# ------------------------------------------------------------------------- serialisers
def dump_json(doc: Any) -> str:
    if isinstance(doc, Raw):
        return doc.text
    if isinstance(doc, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))}: {dump_json(v)}"
                               for k, v in doc.items()) + "}"
    if isinstance(doc, list):
        return "[" + ", ".join(dump_json(v) for v in doc) + "]"
    return json.dumps(doc)


def _toml_key(k: Any) -> str:
    k = str(k)
    return k if k and all(c.isalnum() or c in "_-" for c in k) and k.isascii() else \
        json.dumps(k)


def _toml_value(v: Any) -> str:
    if isinstance(v, Raw):
        return v.text
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def dump_toml(doc: dict[str, Any], prefix: str = "") -> str:
    """TOML text of ``doc``: tables as [headers], lists of tables as [[headers]]."""
    lines: list[str] = []
    later: list[str] = []
    for k, v in doc.items():
        key = _toml_key(k)
        full = f"{prefix}.{key}" if prefix else key
        if isinstance(v, dict) and v and all(not isinstance(x, Raw) for x in v.values()):
            later.append(f"[{full}]\n" + dump_toml(v, full))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                later.append(f"[[{full}]]\n" + dump_toml(item, full))
        else:
            lines.append(f"{key} = {_toml_value(v)}")
    return "\n".join(lines) + ("\n" if lines else "") + "\n".join(later)


# ------------------------------------------------------------------------- checks
def run_cli(argv: list[str]) -> tuple[int, str, str]:
    from exo_codmp.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
            warnings.catch_warnings():
        warnings.simplefilter("always")  # a warning printed is a failure of the one-line rule
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def check_cli(target: str, argv: list[str], file_names: Sequence[str]) -> str:
    """Run the CLI; assert "ran" or "one line naming one of ``file_names``, exit 2"."""
    rc, _out, err = run_cli(argv)
    assert "Traceback" not in err and "internal error" not in err, err
    if rc == 2:
        lines = err.splitlines()
        assert len(lines) == 1, f"stderr is not one line:\n{err}"
        assert any(name in lines[0] for name in file_names), lines[0]
        outcome = "input error"
    else:
        assert "Warning" not in err, err
        outcome = "valid" if rc == 0 else f"ran, exit {rc}"
    COUNTS[target, outcome] += 1
    return outcome


def check_call(target: str, fn: Callable[[], Any], file_name: str) -> str:
    """Call a loader; it returns, or raises InputError naming ``file_name``."""
    try:
        fn()
    except InputError as err:
        msg = str(err)
        assert "\n" not in msg, msg
        assert file_name in msg, msg
        outcome = "input error"
    else:
        outcome = "valid"
    COUNTS[target, outcome] += 1
    return outcome


#: The random source of a mutation: drawn by hypothesis (derandomised, shrinkable).
RANDOMS = st.randoms(use_true_random=False)


def write(path: Path, data: bytes | str) -> Path:
    path.write_bytes(data.encode("utf-8") if isinstance(data, str) else data)
    return path
