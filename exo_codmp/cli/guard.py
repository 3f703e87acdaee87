"""``exo-codmp guard``: the bus guardian (:mod:`exo_codmp.runtime.guard`) as a command.

``exo-codmp guard --config exo.toml [--parent-pid PID] [--ready-fd FD]``

Opens the configuration's bus, watches the controller's command frames to the configured
actuator and, when they stop for ``[guard] missed_periods`` control periods, sends "exit motor
mode" until the actuator acknowledges, then exits with status 3 (4: never acknowledged).
Exit status 0 when it stops cleanly (a signal after the controller's own exit motor mode, or
its parent process gone with nothing pending). ``exo-codmp run`` starts it beside itself.
"""

from __future__ import annotations

import argparse
import os
import signal
from contextlib import nullcontext
from typing import Any

__all__ = ["register", "run_guard"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "guard",
        help="the bus guardian: stop the actuator when the controller goes silent",
        description="Listen to the controller's command frames on the configured bus and, "
        "when they stop for [guard] missed_periods control periods (default 3 with realtime "
        "= true, 20 without), send exit motor mode to the actuator until its reply shows "
        "zero torque; exit status 3 after "
        "such a stop (4 if never acknowledged), 0 after a clean stop. It never sends while "
        "command frames flow. exo-codmp run starts it beside itself unless [guard] enabled "
        "= false.",
    )
    p.add_argument("--config", required=True, metavar="TOML",
                   help="the runtime configuration exo-codmp run uses")
    p.add_argument("--parent-pid", type=int, default=None, metavar="PID",
                   help="also stop (sending nothing) once this process, our parent, has ended "
                   "with no command pending (default: not watched)")
    p.add_argument("--ready-fd", type=int, default=None, metavar="FD",
                   help="write 'ready' to this file descriptor once listening (used by run; "
                   "default: none)")
    p.set_defaults(func=run_guard)


def run_guard(args: argparse.Namespace) -> int:
    from exo_codmp.hw.bus import CanNode, open_bus
    from exo_codmp.hw.profiles import load_actuator_profile
    from exo_codmp.runtime.clock import MonotonicClock
    from exo_codmp.runtime.config import load_runtime_config
    from exo_codmp.runtime.guard import BusGuardian
    from exo_codmp.runtime.loop import realtime_priority

    cfg = load_runtime_config(args.config)
    profile = load_actuator_profile(cfg.actuator.profile)
    motor_id = profile.default_motor_id if cfg.actuator.motor_id is None \
        else cfg.actuator.motor_id
    node = CanNode(open_bus(**cfg.bus.kwargs()), owns_bus=True, send_errors="count")
    try:
        guardian = BusGuardian(node, [(profile, motor_id)], period_s=cfg.dt_s,
                               missed_periods=cfg.guard_missed_periods,
                               clock=MonotonicClock().now)
        guardian.parent_pid = args.parent_pid
        guardian.handle_signals()
        with realtime_priority(lock_memory=False) if cfg.realtime else nullcontext():
            if args.ready_fd is not None:
                os.write(args.ready_fd, b"ready\n")
                os.close(args.ready_fd)
            guardian.say(f"watching {profile.name}#{motor_id} on "
                         f"{cfg.bus.interface or 'the configured bus'}: exit motor mode after "
                         f"{cfg.guard_missed_periods:g} periods "
                         f"({guardian.deadline_s * 1e3:.1f} ms) without a command frame")
            rc = guardian.run()
        # what follows must not be cut short by a SIGTERM (run's stop) landing in the
        # interpreter's exit, after Python has put the default handlers back
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})
        return rc
    finally:
        node.close()
