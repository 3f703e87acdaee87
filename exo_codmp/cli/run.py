"""``exo-codmp run``: drive the exoskeleton (the deployment entry point).

``exo-codmp run --config exo.toml [--check] [--duration S] [--record DIR]``

The configuration (:class:`exo_codmp.runtime.config.RuntimeConfig`) names the bus, the
actuator and sensor profiles, the model file, the limits and the rate. Without ``--check`` it
runs the 1 kHz loop: enable sequence (motor mode, reply, soft start), the controller tick,
until ``--duration`` or SIGINT/SIGTERM, then the stop sequence (fade out, exit motor mode).
SIGUSR1 asks for a reset of a latched fault and a new enable (refused while its cause
persists). ``--check`` validates the configuration, loads the model, opens the bus and listens,
asks the actuator for its state with an "exit motor mode" frame (which never enables it) and
reports what answered; exit status 0 only if the actuator and every configured sensor did.

Exit status (:mod:`exo_codmp.cli.exit_codes`, the table in docs/runtime.md): 0 the session
ran to ``--duration`` with no fault latched; 3 enable failed (a device did not answer within
``enable.timeout_s``; the last line names it); 4 a fault latched during the session (the last
line names the first ones and when, in s from the start); 5 ``--check`` failed; 130/143 a
clean stop on SIGINT/SIGTERM with no fault; 2 a bad argument or configuration; 1 the bus
guardian stopped the actuator while this process was alive (it names why on its 'guard:' lines).

The config must state the unit's firmware CAN timeout (``[actuator] firmware_timeout_s``; a
one-line error, exit 2, otherwise); 0 (off) or above 100 ms prints a warning and runs. Without
``--check``, ``run`` starts the bus guardian (``exo-codmp guard``, :mod:`exo_codmp.runtime.guard`)
as a separate process in its own session before enabling the motor and stops it (SIGTERM) after
its own stop sequence; ``[guard] enabled = false`` opts out.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from exo_codmp.cli.exit_codes import ExitCode, finish, session_exit
from exo_codmp.errors import InputError
from exo_codmp.output_contract import FORCE_HELP

__all__ = ["check", "register", "run"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "run",
        help="run the exoskeleton controller on a real bus (or --check the setup)",
        description="Run the Co-DMP exoskeleton controller: CAN drivers, knee reference, "
        "tracking QP and safety at the configured rate (enable sequence, control loop, then "
        "fade out and exit motor mode) until --duration or SIGINT/SIGTERM, with the bus "
        "guardian (exo-codmp guard) started beside it unless [guard] enabled = false. With "
        "--check it validates the configuration, loads the model and asks every configured "
        "device for its state without enabling the motor. Exit status: 0 done, 1 the bus "
        "guardian stopped the actuator, 2 a bad argument or configuration, 3 enable failed, 4 "
        "a fault latched, 5 --check failed, "
        "130/143 a clean stop on SIGINT/SIGTERM (docs/runtime.md).",
    )
    p.add_argument("--config", required=True, metavar="TOML",
                   help="runtime configuration (docs/runtime.md)")
    p.add_argument("--check", action="store_true",
                   help="validate the config and talk to the bus without enabling the motor")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop after S seconds (default: until SIGINT/SIGTERM)")
    p.add_argument("--record", default=None, metavar="DIR",
                   help="write the session (dataset format + session.json) to DIR (default: not "
                   "recorded)")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--listen", type=float, default=0.5, metavar="S",
                   help="--check: how long to listen to the bus (default 0.5 s)")
    p.set_defaults(func=run)


def check(cfg: Any, *, listen_s: float = 0.5, bus: Any = None, out: Any = None,
          clock: Any = None) -> int:
    """``--check``: report what is on the bus; 0 if the actuator and every sensor answered."""
    out = sys.stdout if out is None else out
    from exo_codmp.runtime.clock import MonotonicClock
    from exo_codmp.runtime.config import naming_config_key
    from exo_codmp.runtime.controller import ExoController
    from exo_codmp.runtime.reference import find_reference_generator

    clock = clock or MonotonicClock()
    # which code the config makes us run, before anything of it runs
    with naming_config_key(cfg, "reference"):
        gen = find_reference_generator(cfg.reference.generator,
                                       allow_import_path=cfg.reference.allow_import_path)
    print(f"reference generator: {gen.describe()}", file=out, flush=True)
    ctl = ExoController.from_config(cfg, bus=bus, record=False)
    ok = True
    missing: list[str] = []
    try:
        t0 = clock.now()
        t = t0
        sent = 0
        while t - t0 < listen_s:
            if sent < 3 and t - t0 >= sent * (listen_s / 4):
                ctl.actuator.exit_motor_mode(t)  # a state request that never enables it
                sent += 1
            clock.sleep_until(t + 1e-3)
            t = clock.now()
            ctl.node.poll(t)
        a = ctl.actuator.state
        name = ctl.actuator.profile.name
        if a is None:
            print(f"actuator {name} (id {ctl.actuator.motor_id}): NO REPLY", file=out)
            ok = False
            missing.append(f"no reply from actuator {name}")
        else:
            print(f"actuator {name} (id {ctl.actuator.motor_id}): p {math.degrees(a.p_rad):.2f}"
                  f" deg, v {a.v_rad_s:.3f} rad/s, tau {a.tau_nm:.3f} N·m, temperature "
                  f"{a.temperature_c} °C, error {a.error_name or a.error_code}", file=out)
            if a.error_code:
                ok = False
                missing.append(f"actuator {name} reports error {a.error_name or a.error_code}")
        for role in ("interaction", "foot", "imu"):
            drv = getattr(ctl, role)
            if drv is None:
                print(f"{role}: not configured", file=out)
                continue
            st = drv.state
            n = drv.counters.frames
            if st is None:
                print(f"{role} {drv.profile.name}: NO FRAMES", file=out)
                ok = False
                missing.append(f"no frames from {role} sensor {drv.profile.name}")
                continue
            vals = ", ".join(f"{k} {v:.4g}" for k, v in st.values.items())
            flags = ", ".join(sorted(st.flags)) or "none"
            print(f"{role} {drv.profile.name}: {n / listen_s:.0f} frames/s, {vals}; flags "
                  f"{flags}; lost {drv.counters.lost_frames}", file=out)
        c = ctl.node.counters
        print(f"bus: {c.rx_frames} frames received, {c.unknown_id} unknown ids, "
              f"{c.error_frames} error frames; motor left disabled", file=out)
    finally:
        ctl.close()
    print("check: OK" if ok else "check: FAILED", file=out)
    if ok:
        return finish("run --check", ExitCode.OK, "every device answered; motor left disabled")
    return finish("run --check", ExitCode.CHECK_FAILED, "; ".join(missing))


def run(args: argparse.Namespace) -> int:
    from exo_codmp.runtime.config import load_runtime_config
    from exo_codmp.runtime.guard import firmware_timeout_warning

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"must be > 0, got {args.duration}", key="--duration")
    if not (math.isfinite(args.listen) and 0.0 < args.listen <= 3600.0):
        raise InputError(f"must be a number of seconds in (0, 3600], got {args.listen}",
                         key="--listen")
    cfg = _urdf_beside_config(load_runtime_config(args.config))
    warning = firmware_timeout_warning(cfg)  # InputError when the config does not state it
    if warning is not None:
        print(warning, file=sys.stderr)
    if args.check:
        return check(cfg, listen_s=args.listen)
    from exo_codmp.output_contract import claim_output

    record = None if args.record is None else claim_output(
        args.record, command="run", force=args.force)  # refused before the motor is enabled
    guard = _start_guardian(cfg, args.config)
    try:
        code, detail = _drive(args, cfg, guard, record)
    finally:
        grc = 0 if guard is None else guard.stop()
    if grc != 0 and guard is not None:
        from exo_codmp.runtime.guard import EXIT_NOT_ACKNOWLEDGED, EXIT_TRIPPED

        what = {None: "is still running (it was watching commands)",
                EXIT_TRIPPED: "stopped the actuator (exit status 3)",
                EXIT_NOT_ACKNOWLEDGED: "sent exit motor mode, NOT acknowledged (exit status 4)"
                }.get(grc, f"ended with exit status {grc}")
        code = ExitCode.FAILURE
        detail = f"the bus guardian (pid {guard.pid}) {what}: see its 'guard:' lines"
    return finish("run", code, detail, stopped=True)


#: What a second SIGINT/SIGTERM during the stop sequence prints (the first prints
#: :func:`stop_signal_line`): the fade is skipped.
SECOND_SIGNAL_LINE = ("second signal: fade skipped: zero torque now, then exit motor mode "
                      "until acknowledged")


def stop_signal_line(fade_out_s: float) -> str:
    """What the first SIGINT/SIGTERM prints (after the signal's name)."""
    return (f"the torque limit fades to 0 over {fade_out_s:g} s, then exit motor mode "
            "(Ctrl-C again: zero torque at once)")


def _hold_signals(received: list[int]) -> dict[int, Any]:
    """SIGINT/SIGTERM after the loop (its stop sequence done) only append to
    ``received`` while the session's recording and summary are finished, rather than cut
    them short with a KeyboardInterrupt. Returns the handlers to put back."""
    import signal

    old: dict[int, Any] = {}
    for signum in (signal.SIGINT, signal.SIGTERM):
        try:
            old[signum] = signal.signal(signum, lambda n, f: received.append(n))
        except ValueError:  # not the main thread: nothing to hold
            pass
    return old


def _urdf_beside_config(cfg: Any) -> Any:
    """``[model] urdf`` given relative: against the config file's folder, as the docs say of
    every relative model path (``load_runtime_config`` resolves ``reference.model`` only; this
    belongs there, and is a no-op once it does it)."""
    import dataclasses
    from pathlib import Path

    urdf = cfg.model.urdf
    if urdf is None or cfg.source is None:
        return cfg
    path = Path(urdf).expanduser()
    if not path.is_absolute():
        path = (Path(cfg.source).parent / path).resolve()
    if not path.is_file():
        raise InputError(f"no such URDF file {urdf!r} (a relative path is relative to this "
                         "file's folder)", source=cfg.source, key="model.urdf")
    return dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, urdf=str(path)))


def _start_guardian(cfg: Any, config_path: str) -> Any:
    """The bus guardian beside this process (docs/deploying.md), or None when ``[guard]
    enabled = false`` or the bus is python-can's in-process ``virtual`` one."""
    import can

    from exo_codmp.runtime.guard import GuardianProcess

    if not cfg.guard.enabled:
        print("guard: not started ([guard] enabled = false)", file=sys.stderr)
        return None
    try:
        interface = can.util.load_config(config=cfg.bus.kwargs()).get("interface")
    except (can.CanInterfaceNotImplementedError, ValueError):
        interface = None  # ExoController.from_config reports it
    if interface == "virtual":
        print("guard: not started: python-can's virtual bus does not cross processes",
              file=sys.stderr)
        return None
    return GuardianProcess(config_path)


def _drive(args: argparse.Namespace, cfg: Any, guard: Any, record: Any
           ) -> tuple[ExitCode, str]:
    """Enable, run the loop, stop, write the recording: the session's exit code and detail."""
    import signal
    import threading

    from exo_codmp.runtime.clock import MonotonicClock
    from exo_codmp.runtime.controller import ExoController, RecoveryConfig
    from exo_codmp.runtime.loop import FixedRateLoop
    from exo_codmp.runtime.stream import CATCH_UP_EVERY, begin_session, finish_claimed_session

    ctl = ExoController.from_config(cfg, recovery=RecoveryConfig(), record=True)
    session = None
    try:
        if guard is not None:
            guard.wait_ready()
        if record is not None:
            assert ctl.recorder is not None
            # the session is streamed into --record's folder as it runs (a crash loses at
            # most ~0.5 s); the manifest is written at the clean stop
            record.make_room()
            session = begin_session(record.path, ctl.recorder, name="exo-codmp run",
                                    comments=("recorded by exo-codmp run",))
    except BaseException:
        ctl.close()
        raise
    clock = MonotonicClock()
    period = cfg.dt_s
    reset_requested = threading.Event()
    loop: FixedRateLoop
    status_every = max(1, round(1.0 / period))

    catch_up = session.stream.catch_up if session is not None else None
    guard_exited: list[int | None] = []  # the guardian ended during the session: not a success

    def tick(t_s: float, dt_s: float) -> None:
        ctl.tick(t_s, dt_s)
        if catch_up is not None and ctl.counters.ticks % CATCH_UP_EVERY == 0:
            catch_up(t_s)  # only works when the loop left no idle time to write the rows
        if reset_requested.is_set():
            reset_requested.clear()
            if ctl.safe.reset(t_s):
                ctl.start(t_s)
        if ctl.enable_failed is not None:
            loop.request_stop(f"enable failed: {ctl.enable_failed}")
        if guard is not None and ctl.counters.ticks % 100 == 0 and guard.poll() is not None:
            guard_exited.append(guard.poll())
            loop.request_stop(f"the bus guardian exited (status {guard.poll()})")
        if ctl.counters.ticks % status_every == 0:
            tau = ctl.last_tau_nm
            print(f"\r{t_s - t0:8.1f} s  {ctl.state:<9}  tau {tau:+7.3f} N·m  faults "
                  f"{len(ctl.faults)}   ", end="", file=sys.stderr, flush=True)

    stop_info: dict[str, Any] = {}
    fade_s = float(cfg.safety.fade_out_s)

    def second_signal() -> bool:
        """The stop sequence's abort: a second SIGINT/SIGTERM skips the fade (said once)."""
        if loop.signals_received <= 1:
            return False
        if not stop_info.get("fade_skipped"):
            stop_info["fade_skipped"] = True
            print(f"\n{SECOND_SIGNAL_LINE}", file=sys.stderr, flush=True)
        return True

    def on_stop(reason: str) -> None:
        if reason.startswith("signal "):
            print(f"\n{reason[7:]}: stopping: {stop_signal_line(fade_s)}", file=sys.stderr,
                  flush=True)
        stop_info.update(ctl.stop_sequence(clock, period, abort=second_signal))
        stop_info["reason"] = reason

    # receive and decode the frames that arrive while the loop waits, so the tick's own poll
    # finds little left to do (docs/runtime.md, "Real time over udp_multicast"); then write
    # the recording's rows (never in the tick)
    idle: Any = None if ctl.threaded else ctl.node.prefetch
    if session is not None:
        prefetch, pump = idle, session.pump
        idle = pump if prefetch is None else (lambda now: prefetch(now) or pump(now))
    loop = FixedRateLoop(tick, rate_hz=cfg.rate_hz, clock=clock, on_stop=on_stop,
                         realtime=cfg.realtime, idle=idle)
    old = None
    if hasattr(signal, "SIGUSR1"):
        old = signal.signal(signal.SIGUSR1, lambda s, f: reset_requested.set())
    t0 = clock.now()
    finished = False
    late: list[int] = []  # signals after the stop sequence (the loop's handlers are gone)
    held: dict[int, Any] = {}
    try:
        ctl.start(t0)
        res = loop.run(duration_s=args.duration)
        finished = True
    finally:
        held = _hold_signals(late)
        if old is not None:
            signal.signal(signal.SIGUSR1, old)
        print("", file=sys.stderr)
        ctl.close()
        if session is not None and not finished:
            session.stream.close()  # the rows so far stay on disk, the entry "recording"
        if not finished:  # an exception propagates: nothing more to finish
            for signum, handler in held.items():
                signal.signal(signum, handler)
    try:
        summary = {**ctl.summary(), "stop": stop_info, "loop": res.stats,
                   "realtime": res.realtime.to_dict()}
        lat = res.stats["tick_latency_us"]
        skipped = "; fade skipped (second signal)" if stop_info.get("fade_skipped") else ""
        print(f"stopped ({stop_info.get('reason')}{skipped}): {res.stats['ticks']} ticks, "
              f"{res.stats['deadline_misses']} deadline misses, latency median/p99/max "
              f"{lat['median']:.0f}/{lat['p99']:.0f}/{lat['max']:.0f} µs; faults: "
              f"{', '.join(f['reason'] for f in summary['faults_detected']) or 'none'}; "
              f"motor mode exit acknowledged: {stop_info.get('exit_acknowledged')}",
              file=sys.stderr)
        if session is not None and record is not None:
            rows = session.finish(str(stop_info.get("reason", res.stop_reason)), summary)
            finish_claimed_session(record)  # a clean stop: the folder is now run's output
            print(f"wrote {args.record} ({rows} samples)", file=sys.stderr)
        code, detail = session_exit(
            stop_reason=stop_info.get("reason", res.stop_reason), enable_failed=ctl.enable_failed,
            faults=[(f.reason, f.t_s) for f in ctl.faults], t0_s=t0)
        if late:
            print(f"{signal.Signals(late[0]).name} again after the stop sequence had ended: "
                  "held until the summary and the recording were written", file=sys.stderr)
        if guard_exited and code == ExitCode.OK:  # stopped early because the guardian went away
            return ExitCode.FAILURE, f"the bus guardian exited during the session (status " \
                                     f"{guard_exited[0]}); the session stopped"
        return code, detail
    finally:
        for signum, handler in held.items():
            signal.signal(signum, handler)
