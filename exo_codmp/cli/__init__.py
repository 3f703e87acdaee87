"""The ``exo-codmp`` command line: a thin shell over the library.

Sub-commands live one per module (each exposes ``register(subparsers)`` which adds its
parser and sets ``func``); other installed packages (the virtual bench) contribute more
through the ``exo_codmp.cli`` entry-point group, so this package never imports them.

Exit status: 0 success, 1 failure of the run itself, 2 a user mistake (bad file, bad
argument), printed as one line on stderr without a traceback, 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

from exo_codmp import __version__
from exo_codmp.errors import ExoCodmpError, InputError

__all__ = ["build_parser", "main"]

# Modules inside exo_codmp that provide sub-commands, in help order.
BUILTIN_COMMANDS: tuple[str, ...] = (
    "exo_codmp.cli.inspect",
    "exo_codmp.cli.fit",
    "exo_codmp.cli.sweep",
    "exo_codmp.cli.can",
    "exo_codmp.cli.run",
    "exo_codmp.cli.guard",
    "exo_codmp.cli.record",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="exo-codmp",
        description="Co-DMP knee exoskeleton controller: fit, inspect, drive, emulate.",
    )
    parser.add_argument("--version", action="version", version=f"exo-codmp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in BUILTIN_COMMANDS:
        importlib.import_module(name).register(sub)
    for ep in sorted(entry_points(group="exo_codmp.cli"), key=lambda e: e.name):
        ep.load()(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        rc = func(args)
    except InputError as err:
        print(f"exo-codmp: error: {err}", file=sys.stderr)
        return 2
    except ExoCodmpError as err:
        print(f"exo-codmp: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("exo-codmp: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of stdout went away (``exo-codmp inspect D | head``): not an error of
        # ours. Point stdout at /dev/null so the interpreter's final flush stays quiet.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
