"""The package's error tree.

Every error raised on purpose by ``exo_codmp`` derives from :class:`ExoCodmpError`.
Errors caused by what a user handed us (a file, a field, an argument) derive from
:class:`InputError`; the command-line interface prints those as one line and exits
with status 2. Foreign errors are wrapped with ``raise ... from err``.

Subsystems define their own subclasses next to their code (for example the CAN
profile loader's ``ProfileError``); they derive from the bases here.
"""

from __future__ import annotations

from os import PathLike

__all__ = [
    "ExoCodmpError",
    "HardwareError",
    "InputError",
    "NotFittedError",
    "SolverError",
]


class ExoCodmpError(Exception):
    """Base class of every error ``exo_codmp`` raises on purpose."""


class InputError(ExoCodmpError, ValueError):
    """Bad input: a file, a line, a column, a key or an argument the user gave.

    ``str(err)`` is a single line that names where the problem is, e.g.
    ``data/dataset.toml: key 'trials[2].pair': unknown pair 7``.

    Parameters
    ----------
    message:
        What is wrong, without the location.
    source:
        The file (or other named input) the problem is in.
    line:
        1-based line number inside ``source``.
    column:
        Column name (CSV) or 1-based column number.
    key:
        Dotted key path (TOML/JSON), or an argument/field name.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | PathLike[str] | None = None,
        line: int | None = None,
        column: str | int | None = None,
        key: str | None = None,
    ) -> None:
        self.message = " ".join(str(message).split())  # always one line
        self.source = None if source is None else str(source)
        self.line = line
        self.column = column
        self.key = key
        super().__init__(self._format())

    def _format(self) -> str:
        where: list[str] = []
        if self.source is not None:
            src = _printable(self.source)
            where.append(src if self.line is None else f"{src}:{self.line}")
        elif self.line is not None:
            where.append(f"line {self.line}")
        if self.column is not None:
            where.append(f"column {self.column!r}")
        if self.key is not None:
            where.append(f"key {self.key!r}")
        return ": ".join([*where, self.message]) if where else self.message


def _printable(text: str) -> str:
    """``text`` with line breaks and other unprintable characters escaped (a file name may hold
    a U+2028 or a newline: the message must stay one line)."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii")
                   for c in text)


class NotFittedError(ExoCodmpError, RuntimeError):
    """A model was used before it was fitted or loaded."""


class SolverError(ExoCodmpError, RuntimeError):
    """A numerical solver failed in a way the caller must handle."""


class HardwareError(ExoCodmpError, OSError):
    """A bus, driver or device failure (not a user mistake)."""
