"""The bus guardian: a second process that stops the actuator when the controller goes silent.

``exo-codmp guard --config exo.toml`` (and ``exo-codmp run``, which starts it beside itself
unless ``[guard] enabled = false``) opens the same bus as the controller and only LISTENS: it
watches the command frames to each actuator's command id. A unit whose firmware CAN timeout is
0 (reportedly how CubeMars units ship) keeps applying the last torque command forever when the
controller dies (SIGKILL, a crash in a C extension, the OOM killer). When no command frame has
come for ``missed_periods`` control periods (3 by default) the guardian sends "exit motor
mode" to the actuator, repeats it every 2 periods until the actuator's reply shows zero torque
(the acknowledgement), logs why on stderr, and exits with :data:`EXIT_TRIPPED` (or
:data:`EXIT_NOT_ACKNOWLEDGED` after :data:`GIVE_UP_S` without one).

What it sends and why (MIT protocol, docs/deploying.md): exit motor mode alone, no zero-torque
command first. Exit disarms the firmware (setpoints zeroed, no torque) in one frame; a
zero-torque command would leave the motor in motor mode, where one late frame from a
not-quite-dead controller applies torque again, and it feeds the firmware watchdog.

When it never sends: a watch is armed by a command frame and disarmed by the controller's own
"exit motor mode" (its clean stop) or "enter motor mode" (an enable sequence, which waits for
a reply before commanding; the firmware enters motor mode with zero setpoints). While armed, it
sends only after ``missed_periods`` periods without any command frame. It wakes once per control
period and stamps the commands it then takes off the socket with the time read AFTER taking
them: a guardian that was itself descheduled (even between reading the clock and reading the
socket) sees a queued command as fresh, never as late (no false stop), and it
notices a real stop at most one period (plus its wake-up's lateness) after the deadline. Until
the first command frame it looks every 10 ms (a controller dying within 10 ms of its first
command is stopped up to that much later).

Lifetime: its own process in its own session (a Ctrl-C to the terminal's process group or a
SIGKILL of ``run`` does not reach it). SIGTERM/SIGINT ask it to stop once nothing is armed:
at once if the controller has exited motor mode (``run``'s normal end), else it keeps watching
(a second signal stops it at once, nothing sent). With ``--parent-pid`` it also stops, without
sending, when that process has gone and nothing is armed.
"""

from __future__ import annotations

import math
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

import can

from exo_codmp.errors import HardwareError, InputError
from exo_codmp.hw.codec import SPECIAL_PAYLOADS, command_id
from exo_codmp.hw.drivers import ActuatorDriver
from exo_codmp.hw.profiles import ActuatorProfile

__all__ = ["EXIT_NOT_ACKNOWLEDGED", "EXIT_TRIPPED", "GIVE_UP_S", "BusGuardian", "CommandWatch",
           "GuardianProcess", "firmware_timeout_warning"]

#: Exit status: the guardian stopped the actuator and the actuator acknowledged it.
EXIT_TRIPPED = 3
#: Exit status: the guardian tripped but no reply showed zero torque within GIVE_UP_S.
EXIT_NOT_ACKNOWLEDGED = 4
#: How long the guardian repeats "exit motor mode" without an acknowledgement (s).
GIVE_UP_S = 5.0
#: A reply at or below this torque (N m, or 3 LSB of the reply's torque field if larger)
#: acknowledges the stop: a unit out of motor mode drives no current.
ACK_TORQUE_NM = 0.1
_IDLE_WAIT_S = 0.01
_SPECIAL = {payload: kind for kind, payload in SPECIAL_PAYLOADS.items()}


@dataclass
class CommandWatch:
    """The decision for one actuator id: armed by a command frame, disarmed by the
    controller's enter/exit motor mode; :meth:`expired` once ``deadline_s`` passed without a
    command frame while armed."""

    deadline_s: float
    last_command_s: float = math.nan  # NaN: not armed
    commands: int = 0

    @property
    def armed(self) -> bool:
        return self.last_command_s == self.last_command_s

    def on_payload(self, data: bytes, now_s: float) -> None:
        kind = _SPECIAL.get(data)
        if kind is None:
            if len(data) == 8:
                self.last_command_s = now_s
                self.commands += 1
        else:  # enter, exit or set zero from the controller: no torque pending
            self.last_command_s = math.nan

    def expired(self, now_s: float) -> bool:
        return now_s - self.last_command_s > self.deadline_s  # False while NaN

    def due_s(self, now_s: float) -> float:
        """Seconds until :meth:`expired` (inf when not armed)."""
        if not self.armed:
            return math.inf
        return max(0.0, self.last_command_s + self.deadline_s - now_s)


class _CommandTap:
    """A :class:`~exo_codmp.hw.bus.CanNode` handler on one command id feeding a watch."""

    def __init__(self, name: str, key: tuple[int, bool], watch: CommandWatch) -> None:
        self.name = name
        self._key = key
        self.watch = watch
        self.tripped = False

    def arbitration_ids(self) -> list[tuple[int, bool]]:
        return [self._key]

    def claims(self, msg: can.Message) -> bool:
        return True

    def on_frame(self, msg: can.Message, now_s: float) -> None:
        if not self.tripped:  # after a trip our own exit frames come back (udp_multicast)
            self.watch.on_payload(bytes(msg.data), now_s)


def _ack_torque_nm(profile: ActuatorProfile) -> float:
    lo, hi = profile.t_range_nm
    if profile.current_range_a is not None:
        k = profile.torque_constant_nm_per_a * profile.gear_ratio
        lo, hi = profile.current_range_a[0] * k, profile.current_range_a[1] * k
    return max(ACK_TORQUE_NM, 3.0 * (hi - lo) / 4095.0)


class BusGuardian:
    """Watches the command frames to ``actuators`` on ``node`` (module docstring).

    Parameters
    ----------
    node:
        A :class:`~exo_codmp.hw.bus.CanNode` on the controller's bus (not polled elsewhere).
    actuators:
        ``(profile, motor_id)`` of every actuator to guard.
    period_s, missed_periods:
        The controller's period and how many may pass without a command frame.
    clock, sleep:
        ``now() -> s`` (``MonotonicClock().now``) and ``sleep(s)`` (``time.sleep``); a test
        passes a simulated pair.
    log:
        Where the one-line reports go (stderr).
    """

    def __init__(self, node: Any, actuators: Sequence[tuple[ActuatorProfile, int]], *,
                 period_s: float, missed_periods: float = 3.0,
                 clock: Callable[[], float], sleep: Callable[[float], None] = time.sleep,
                 log: TextIO | None = None) -> None:
        self.node = node
        self.period_s = float(period_s)
        self.deadline_s = float(missed_periods) * self.period_s
        self.clock = clock
        self.sleep = sleep
        self.log = log if log is not None else sys.stderr
        self.stop_requested = 0
        self.parent_pid: int | None = None
        self.taps: list[_CommandTap] = []
        self.drivers: list[ActuatorDriver] = []
        for profile, motor_id in actuators:
            drv = ActuatorDriver(node, profile, motor_id=motor_id,
                                 reply_timeout_s=max(0.02, 2 * self.period_s))
            key = (command_id(profile, motor_id), profile.command_extended)
            tap = _CommandTap(f"{profile.name}#{motor_id}", key, CommandWatch(self.deadline_s))
            node.add(tap)
            self.drivers.append(drv)
            self.taps.append(tap)

    def say(self, text: str) -> None:
        try:
            print(f"guard: {text}", file=self.log, flush=True)
        except (OSError, ValueError):  # a closed stderr must not stop the guardian
            pass

    # -- the loop ----------------------------------------------------------------------
    def _drain(self) -> float:
        """Take every waiting frame off the bus; return the time AFTER it, which is also the
        stamp of the commands just taken: a clock read before the drain could be older than a
        frame that arrived while this process was descheduled in between."""
        before = [t.watch.commands for t in self.taps]
        self.node.poll(self.clock())
        after = self.clock()
        for tap, n in zip(self.taps, before, strict=True):
            if tap.watch.commands != n and tap.watch.armed:
                tap.watch.last_command_s = after
        return after

    def run(self) -> int:
        """Watch until a trip (returns EXIT_TRIPPED / EXIT_NOT_ACKNOWLEDGED) or a clean stop
        (returns 0).

        One wake-up per control period while armed (every ``_IDLE_WAIT_S`` otherwise): sleep,
        then drain what the socket holds, the commands stamped with the time read after the
        drain. A stamp is never earlier than the frame's arrival, so a trip means a real gap
        longer than the deadline; it comes at most one period (plus the wake-up's lateness)
        after it.
        """
        next_parent_check = -math.inf
        period = self.period_s
        while True:
            now = self.clock()
            due = min(t.watch.due_s(now) for t in self.taps)
            # at least 50 us: at the deadline itself ``expired`` needs time to pass
            self.sleep(min(max(due, 50e-6), period) if due < math.inf else _IDLE_WAIT_S)
            now = self._drain()
            late = [t for t in self.taps if t.watch.expired(now)]
            if late:
                # a last look, so that a command that came while deciding cancels the stop
                # (it is stamped later than ``now``: the watch is no longer expired)
                self._drain()
                if all(t.watch.expired(now) for t in late):
                    return self.trip(now, late)
                self.say("commands resumed just at the deadline: nothing sent")
            armed = any(t.watch.armed for t in self.taps)
            if self.stop_requested > 1 or (self.stop_requested and not armed):
                self.say("stopping: " + ("the controller had stopped commanding (no motor "
                                         "mode pending); nothing sent" if not armed else
                                         "second signal while the controller was commanding;"
                                         " nothing sent"))
                return 0 if not armed else 1
            if self.parent_pid is not None and not armed and now >= next_parent_check:
                next_parent_check = now + _IDLE_WAIT_S
                if os.getppid() != self.parent_pid:  # re-parented: it has ended
                    self.say(f"stopping: process {self.parent_pid} has ended with no motor "
                             "mode pending; nothing sent")
                    return 0

    def trip(self, now_s: float, late: Sequence[_CommandTap]) -> int:
        """Stop every guarded actuator: exit motor mode, every 2 periods, until each reply shows
        zero torque or GIVE_UP_S passes."""
        n = self.deadline_s / self.period_s
        why = [f"no command frame to {tap.name} for "
               f"{(now_s - tap.watch.last_command_s) * 1e3:.1f} ms (limit "
               f"{self.deadline_s * 1e3:.1f} ms = {n:g} periods) after {tap.watch.commands} "
               "commands: the controller is gone; sending exit motor mode" for tap in late]
        for tap in self.taps:
            tap.tripped = True
        t_first = now_s
        pending = {i: -math.inf for i in range(len(self.drivers))}
        limits = [_ack_torque_nm(d.profile) for d in self.drivers]
        t = now_s
        resend_s = 2.0 * self.period_s  # a reply normally comes within one period
        while pending and t - t_first <= GIVE_UP_S:
            for i, sent in list(pending.items()):
                if t - sent >= resend_s:
                    try:
                        if self.drivers[i].exit_motor_mode(t):
                            pending[i] = t
                    except Exception as err:  # a failing bus: keep trying until GIVE_UP_S
                        self.say(f"sending exit motor mode failed: {err}")
                        pending[i] = t
            for line in why:  # logged after the first frames are out, not before
                self.say(line)
            why = []
            self.sleep(self.period_s)
            t = self.clock()
            try:
                self.node.poll(t)
            except Exception as err:
                self.say(f"receive failed: {err}")
            for i in list(pending):
                rec = self.drivers[i].latest
                if rec is not None and rec.rx_time_s > t_first and abs(rec.tau_nm) <= limits[i]:
                    del pending[i]
                    last = self.taps[i].watch.last_command_s
                    rx = rec.rx_time_s
                    self.say(f"{self.taps[i].name} acknowledged: reply torque "
                             f"{rec.tau_nm:+.3f} N m {(rx - t_first) * 1e3:.1f} ms after the "
                             f"first exit frame, {(rx - last) * 1e3:.1f} ms after the last "
                             "command")
        if pending:
            names = ", ".join(self.taps[i].name for i in pending)
            self.say(f"NOT acknowledged after {GIVE_UP_S:g} s: {names}")
            return EXIT_NOT_ACKNOWLEDGED
        return EXIT_TRIPPED

    def handle_signals(self) -> None:
        """SIGTERM/SIGINT: stop once nothing is armed (a second one: at once)."""
        def on_signal(signum: int, frame: Any) -> None:
            self.stop_requested += 1

        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, on_signal)


# -- what ``exo-codmp run`` uses ----------------------------------------------------------------
def firmware_timeout_warning(config: Any) -> str | None:
    """The unit's stated firmware CAN timeout, checked: ``InputError`` when the config does
    not state it; a one-line warning when it is 0 (off) or above 100 ms; else None."""
    from exo_codmp.runtime.config import FIRMWARE_TIMEOUT_WARN_S

    tmo = config.actuator.firmware_timeout_s
    if tmo is None:
        raise InputError("must state the unit's firmware CAN timeout in seconds (0 = off, as "
                         "reportedly on units from the factory; docs/deploying.md)",
                         source=config.source, key="actuator.firmware_timeout_s")
    if 0 < tmo <= FIRMWARE_TIMEOUT_WARN_S:
        return None
    guard = ("the bus guardian is the only stop if this process dies" if config.guard.enabled
             else "and [guard] enabled = false: NOTHING stops the motor if this process dies")
    what = "0 (off)" if tmo == 0 else f"{tmo * 1e3:g} ms (> {FIRMWARE_TIMEOUT_WARN_S * 1e3:g} ms)"
    return (f"warning: the unit's firmware CAN timeout is {what}: the last torque stays "
            f"applied {'indefinitely' if tmo == 0 else 'that long'} after a controller crash; "
            f"{guard}; set it on the unit (docs/deploying.md)")


class GuardianProcess:
    """``exo-codmp guard --config PATH`` started beside the calling process (``run``).

    Its own session (``start_new_session``): the terminal's Ctrl-C and a SIGKILL of the caller
    do not reach it; it learns of the caller's end from its re-parenting (``--parent-pid``).
    :meth:`wait_ready` blocks until it listens on the bus.
    """

    def __init__(self, config_path: str) -> None:
        r, w = os.pipe()
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "exo_codmp", "guard", "--config", str(config_path),
                 "--parent-pid", str(os.getpid()), "--ready-fd", str(w)],
                pass_fds=(w,), stdin=subprocess.DEVNULL, start_new_session=True)
        finally:
            os.close(w)
        self._ready_r = r

    @property
    def pid(self) -> int:
        return self.proc.pid

    def wait_ready(self, timeout_s: float = 15.0) -> None:
        """Raises ``HardwareError`` if it did not report ready (it is then stopped)."""
        try:
            ok, _, _ = select.select([self._ready_r], [], [], timeout_s)
            line = os.read(self._ready_r, 16) if ok else b""
        finally:
            os.close(self._ready_r)
        if line != b"ready\n":
            if self.proc.poll() is None:
                self.proc.kill()
            rc = self.proc.wait()
            raise HardwareError(f"the bus guardian did not start (exit status {rc}; its error "
                                "is on stderr above); set [guard] enabled = false to run "
                                "without it")

    def poll(self) -> int | None:
        return self.proc.poll()

    def stop(self, timeout_s: float = 2.0) -> int | None:
        """SIGTERM (it exits at once when the controller left motor mode); its exit status
        (negative: killed by that signal), None if it is still running (left watching)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                return self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                return None  # still armed: commands were pending; it keeps watching
        return int(self.proc.returncode)
