"""The ``exo-codmp`` command line: a thin shell over the library.

One sub-command per module, each with ``register(subparsers)``; other installed packages (the
virtual bench) add theirs through the ``exo_codmp.cli`` entry-point group. Every command
shares one exit-status table (:class:`exo_codmp.cli.exit_codes.ExitCode`): a user's mistake
is one line on stderr and status 2, an unexpected exception one line naming it and status 1
(``EXO_CODMP_DEBUG=1`` shows the traceback). Start at :func:`main`; README.md lists the
commands.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from collections.abc import Sequence
from importlib.metadata import entry_points

from exo_codmp import __version__
from exo_codmp.cli.exit_codes import ExitCode
from exo_codmp.errors import ExoCodmpError, InputError

__all__ = ["build_parser", "main"]

# Modules inside exo_codmp that provide sub-commands, in help order.
BUILTIN_COMMANDS: tuple[str, ...] = (
    "exo_codmp.cli.import_data",
    "exo_codmp.cli.inspect",
    "exo_codmp.cli.phase",
    "exo_codmp.cli.fit",
    "exo_codmp.cli.sweep",
    "exo_codmp.cli.model",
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
        return ExitCode.USAGE
    try:
        rc = func(args)
    except InputError as err:
        print(f"exo-codmp: error: {err}", file=sys.stderr)
        return ExitCode.USAGE
    except ExoCodmpError as err:
        print(f"exo-codmp: {type(err).__name__}: {err}", file=sys.stderr)
        return ExitCode.FAILURE
    except KeyboardInterrupt:
        print("exo-codmp: interrupted", file=sys.stderr)
        return ExitCode.INTERRUPTED_SIGINT
    except BrokenPipeError:
        # The reader of stdout went away (``exo-codmp inspect D | head``): not an error of
        # ours. Point stdout at /dev/null so the interpreter's final flush stays quiet.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return ExitCode.FAILURE
    except Exception as err:  # a bug: one line naming it (EXO_CODMP_DEBUG=1: the traceback)
        if os.environ.get(DEBUG_ENV, "") not in ("", "0"):
            raise
        print(f"exo-codmp: {internal_error_line(err)}", file=sys.stderr)
        return ExitCode.FAILURE
    return int(rc or 0)


#: Set to 1 to let unexpected exceptions propagate with their traceback.
DEBUG_ENV = "EXO_CODMP_DEBUG"


def internal_error_line(err: BaseException) -> str:
    """One line for an unexpected exception: type, message and where it was raised."""
    frames = traceback.extract_tb(err.__traceback__)
    where = ""
    if frames:
        f = frames[-1]
        path = f.filename
        for marker in ("/exo_codmp/", "/sim_bench/"):
            if marker in path:
                path = path[path.rindex(marker) + 1:]
                break
        where = f" (at {path}:{f.lineno} in {f.name})"
    msg = " ".join(str(err).split())
    if len(msg) > 300:
        msg = msg[:300] + "..."
    return (f"internal error: {type(err).__name__}: {msg}{where}; this is a bug, please "
            f"report it (set {DEBUG_ENV}=1 for the traceback)")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
