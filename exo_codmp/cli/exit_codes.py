"""The exit statuses of every ``exo-codmp`` command: one table, used by all of them.

=====  ==================  ===========================================================
code   name                meaning
=====  ==================  ===========================================================
0      OK                  the command did what was asked and no fault latched
1      FAILURE             the command itself failed (a bus or device error, a bug)
2      USAGE               a user mistake: bad argument, file or field (one line)
3      ENABLE_FAILED       enable failed / nothing answered: a device never replied
                           (``run``: within ``enable.timeout_s``; ``record``: no frame
                           from the rig within ``--timeout``)
4      FAULT_LATCHED       a safety fault latched during the session (even if it was
                           reset later); for ``bench``/``demo``: a fault the scenario
                           did not expect
5      CHECK_FAILED        a check failed: ``run --check`` (a device did not answer or
                           reported an error), a ``bench`` scenario expectation
130    INTERRUPTED_SIGINT  stopped cleanly on SIGINT (Ctrl-C), nothing else wrong
143    INTERRUPTED_SIGTERM stopped cleanly on SIGTERM, nothing else wrong
=====  ==================  ===========================================================

The signal convention is the shell's (128 + the signal number): a session that was told to
stop by a signal and stopped cleanly (fade-out, motor mode exited, outputs written) exits
130 or 143, so a script can tell it from one that reached ``--duration`` (0). A supervisor
that stops the controller with SIGTERM on purpose lists 143 as a success (systemd:
``SuccessExitStatus=143``). When several apply, the first in this order wins:
ENABLE_FAILED, FAULT_LATCHED, CHECK_FAILED, the signal, OK.

The last line a command prints (on stderr) names the outcome and the status, through
:func:`finish`, e.g. ``exo-codmp run: stopped: fault latched (stale_actuator at 0.044 s)
[exit 4]``.
"""

from __future__ import annotations

import enum
import signal
import sys
from collections.abc import Sequence
from typing import Any

__all__ = ["ExitCode", "finish", "session_exit", "signal_exit_code", "signal_from_reason"]


class ExitCode(enum.IntEnum):
    """The exit statuses (module docstring has the table)."""

    OK = 0
    FAILURE = 1
    USAGE = 2
    ENABLE_FAILED = 3
    FAULT_LATCHED = 4
    CHECK_FAILED = 5
    INTERRUPTED_SIGINT = 128 + signal.SIGINT
    INTERRUPTED_SIGTERM = 128 + signal.SIGTERM


#: The words of the last line for each status.
_VERDICT = {
    ExitCode.OK: "ok",
    ExitCode.FAILURE: "failed",
    ExitCode.USAGE: "error",
    ExitCode.ENABLE_FAILED: "enable failed",
    ExitCode.FAULT_LATCHED: "fault latched",
    ExitCode.CHECK_FAILED: "check failed",
    ExitCode.INTERRUPTED_SIGINT: "interrupted by SIGINT",
    ExitCode.INTERRUPTED_SIGTERM: "interrupted by SIGTERM",
}


def signal_exit_code(signum: int) -> ExitCode:
    """The status of a clean stop on ``signum`` (SIGINT or SIGTERM; others count as SIGTERM)."""
    return ExitCode.INTERRUPTED_SIGINT if signum == signal.SIGINT else (
        ExitCode.INTERRUPTED_SIGTERM)


def signal_from_reason(reason: str | None) -> ExitCode | None:
    """The interrupted status for a loop's stop reason (``"signal SIGINT"``), else None."""
    if reason == "signal SIGINT":
        return ExitCode.INTERRUPTED_SIGINT
    if reason == "signal SIGTERM":
        return ExitCode.INTERRUPTED_SIGTERM
    return None


def session_exit(*, stop_reason: str | None, enable_failed: str | None = None,
                 faults: Sequence[tuple[str, float]] = (), t0_s: float = 0.0,
                 checks_failed: Sequence[str] = ()) -> tuple[ExitCode, str]:
    """The status of a session and the detail for its last line, by the table's precedence.

    Parameters
    ----------
    stop_reason:
        Why the loop ended (``"duration"``, ``"signal SIGINT"``, ...).
    enable_failed:
        The enable sequence's reason for giving up, or None.
    faults:
        ``(reason, t_s)`` of every fault latched during the session (times on the loop's
        clock; reported relative to ``t0_s``).
    checks_failed:
        Names of the checks that failed.
    """
    if enable_failed:
        return ExitCode.ENABLE_FAILED, enable_failed
    if faults:
        shown = ", ".join(f"{r} at {t - t0_s:.3f} s" for r, t in faults[:3])
        if len(faults) > 3:
            shown += f" and {len(faults) - 3} more"
        return ExitCode.FAULT_LATCHED, shown
    if checks_failed:
        return ExitCode.CHECK_FAILED, ", ".join(checks_failed)
    sig = signal_from_reason(stop_reason)
    if sig is not None:
        return sig, "stopped cleanly, no fault"
    return ExitCode.OK, f"{stop_reason or 'done'}, no fault"


def finish(command: str, code: ExitCode, detail: str = "", *, stopped: bool = False,
           file: Any = None) -> int:
    """Print the command's last line, naming the outcome, and return ``int(code)``.

    ``exo-codmp COMMAND: [stopped: ]VERDICT[ (DETAIL)] [exit N]``; ``stopped`` for a session
    that ran and then ended (``run``, ``record``, ``sim``)."""
    file = sys.stderr if file is None else file
    words = _VERDICT[code]
    text = f"exo-codmp {command}: {'stopped: ' if stopped else ''}{words}"
    if detail:
        text += f" ({' '.join(detail.split())})"
    print(f"{text} [exit {int(code)}]", file=file, flush=True)
    return int(code)
