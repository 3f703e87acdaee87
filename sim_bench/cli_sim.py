"""``exo-codmp sim actuator|sensors|rig|leg``: emulated devices on a CAN bus for any CAN client.

- ``sim actuator``: one emulated MIT-mode actuator (a profile name or file) driving an
  unloaded output (rotor + gearbox inertia, friction) or a pendulum, in real time.
- ``sim sensors``: the exoskeleton's own sensors alone (cuff torque, foot insole, thigh IMU)
  for a walker with no exoskeleton attached, in real time; with ``sim actuator`` the devices
  ``exo-codmp run`` needs, each in its own process as on the hardware.
- ``sim rig``: a recorded or synthetic three-legged trial streamed as the rig's sensors.
- ``sim leg``: the whole bench (plant, walker, actuator, sensors, faults) of a scenario in real
  time, for a controller in another process (``exo-codmp bench --bus udp_multicast``).

``--interface udp_multicast`` is refused unless the network namespace has no interface but
loopback (one line on stderr, exit status 2): run it under ``unshare -n`` with multicast routed
to ``lo`` (``sim_bench.netns``).

Exit status (:mod:`exo_codmp.cli.exit_codes`): 0 ran to ``--duration`` (the scenario's or the
trial's end); 130/143 stopped cleanly on SIGINT/SIGTERM; 2 a bad argument. The last line names
the outcome. ``sim actuator``, ``sim sensors`` and ``sim leg`` print one line once they are on
the bus (``sim leg on udp_multicast 239.74.163.7: running ...``), ask for SCHED_FIFO (priority
40, below the controller's 50) and freeze the garbage collector, as the bench's own device
process does:
an emulated device stands in for hardware with its own processor, and on a loaded machine a
normal-priority emulator is starved for tens of ms, which the controller rightly reads as
stale devices (measured: ``benchmarks/startup.py``). Tried, never required.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any

from exo_codmp.cli.exit_codes import ExitCode, finish, signal_exit_code
from exo_codmp.errors import InputError

__all__ = ["register", "run_actuator", "run_leg", "run_rig", "run_sensors"]

#: SCHED_FIFO priority the emulators ask for (tried, never required): below the controller's
#: default 50, above every normal process, so a loaded machine does not starve the emulated
#: devices (real ones have their own processors)
_SIM_RT_PRIORITY = 40
#: A gap between two emulator steps longer than this is reported as a stall (s).
STALL_S = 5e-3
_PENDULUM_MASS_KG = 2.0
_PENDULUM_LENGTH_M = 0.3
#: The pendulum load's extension end stop (rad; a spring-damper of these N m/rad, N m s/rad),
#: as an exoskeleton's hard stop: released at the stop's side of its swing (the stop sequence's
#: fade-out) a free pendulum would swing past the safety's range of motion (-0.15 rad).
_END_STOP_RAD = -0.05
_END_STOP_NM_RAD = 1000.0
_END_STOP_NMS_RAD = 10.0


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "sim", help="emulated actuator, exo sensors, rig sensors or the whole bench on a CAN bus",
        description="Put emulated devices on a CAN bus for any CAN client: one actuator, "
        "the exoskeleton's own sensors, the rig's sensors replaying a trial, or the whole "
        "bench of a scenario. Buses: "
        "python-can virtual, udp_multicast (refused with one line, exit status 2, unless the "
        "network namespace has no interface but loopback, e.g. under unshare -n) or "
        "socketcan. Exit status: 0 ran to the end, 130/143 stopped cleanly on SIGINT/SIGTERM, "
        "2 a bad argument.")
    sub = p.add_subparsers(dest="sim_command", metavar="DEVICE")
    sub.required = True

    a = sub.add_parser("actuator", help="one emulated MIT-mode actuator",
                       description="One emulated MIT-mode actuator in real time answering "
                       "every frame addressed to it, with the firmware's impedance law, "
                       "command watchdog and blackout, driving an unloaded output (rotor and "
                       "gearbox inertia, friction) or a pendulum. It asks for SCHED_FIFO "
                       "priority 40 (below the controller's 50) when allowed.")
    a.add_argument("--profile", required=True, metavar="P",
                   help="actuator profile name or .toml path")
    _bus_args(a)
    a.add_argument("--motor-id", type=int, default=None, metavar="N",
                   help="CAN motor id (default: the profile's default id)")
    a.add_argument("--load", choices=("none", "pendulum"), default="none",
                   help="unloaded output (rotor+gearbox inertia, friction) or a "
                   f"{_PENDULUM_MASS_KG:g} kg, {_PENDULUM_LENGTH_M:g} m pendulum hanging at 0 rad "
                   f"with an extension end stop at {_END_STOP_RAD:g} rad (default: none)")
    a.add_argument("--duration", type=float, default=None, dest="duration_s", metavar="S",
                   help="seconds to run (default: until SIGINT/SIGTERM)")
    _firmware_timeout_arg(a)
    a.set_defaults(func=run_actuator)

    s = sub.add_parser(
        "sensors", help="the exoskeleton's sensors alone: cuff torque, foot insole, thigh IMU",
        description="Stream the exoskeleton's own sensors in real time, as a walker with no "
        "exoskeleton attached would make them: the thigh IMU and the foot insole follow the "
        "bench's walker at --cadence, the cuff torque sensor reads --interaction-torque "
        "(no wearer pushes against the exoskeleton). With sim actuator in another process "
        "these are the devices exo-codmp run needs, each its own process as on the hardware; "
        "sim leg instead emulates the whole coupled leg.")
    _bus_args(s)
    s.add_argument("--interaction", default="interaction_torque", metavar="PROFILE",
                   help="cuff torque sensor profile name or .toml path (default "
                   "interaction_torque)")
    s.add_argument("--foot", default="foot_insole", metavar="PROFILE",
                   help="foot insole profile name or .toml path (default foot_insole)")
    s.add_argument("--imu", default="thigh_imu", metavar="PROFILE",
                   help="thigh IMU profile name or .toml path (default thigh_imu)")
    s.add_argument("--cadence", type=float, default=None, metavar="HZ", dest="cadence_hz",
                   help="gait cycles per second of the walker (default "
                   f"{_default_cadence_hz():g} Hz, the bench's)")
    s.add_argument("--interaction-torque", type=float, default=0.0, metavar="NM",
                   dest="interaction_nm",
                   help="what the cuff torque sensor reads, in N m (default 0: no wearer)")
    s.add_argument("--no-noise", dest="noise", action="store_false",
                   help="exact values (default: the bench's sensor noise, e.g. 0.05 N m on "
                   "the cuff torque)")
    s.add_argument("--seed", type=int, default=1,
                   help="seed of the sensor noise (default 1)")
    s.add_argument("--duration", type=float, default=None, dest="duration_s", metavar="S",
                   help="seconds to run (default: until SIGINT/SIGTERM)")
    s.set_defaults(func=run_sensors)

    r = sub.add_parser("rig", help="stream a three-legged trial as the rig's sensors",
                       description="Stream a recorded or synthetic trial of a dataset "
                       "(docs/dataset-format.md) onto the bus as the rig's load cell, IMU yaw, "
                       "knee encoders and smart shoes, at their real rates or as fast as "
                       "possible, for exo-codmp record or any CAN client; it stops at the "
                       "trial's end.")
    r.add_argument("--dataset", required=True, metavar="DATASET",
                   help="dataset folder (or its dataset.toml)")
    r.add_argument("--pair", type=int, required=True, metavar="K", help="pair of the trial")
    r.add_argument("--trial", type=int, required=True, metavar="N", help="trial number")
    _bus_args(r)
    mode = r.add_mutually_exclusive_group()
    mode.add_argument("--realtime", dest="realtime", action="store_true", default=True,
                      help="pace frames at their real rates (default)")
    mode.add_argument("--lockstep", dest="realtime", action="store_false",
                      help="as fast as possible, frames stamped with trial time")
    r.set_defaults(func=run_rig)

    g = sub.add_parser("leg", help="the whole bench of a scenario, in real time",
                       description="Run the whole bench of a scenario (leg plant, walker, "
                       "emulated actuator and sensors, injected faults) in real time for a "
                       "controller in another process, e.g. exo-codmp run with the same bus "
                       "and channel; it ends after the scenario's duration or --duration. It "
                       "asks for SCHED_FIFO priority 40 (below the controller's 50) when "
                       "allowed and prints its own stalls (gaps > 5 ms between steps).")
    g.add_argument("scenario", nargs="?", default="nominal", metavar="SCENARIO",
                   help="bundled scenario name or a scenario TOML (default: nominal)")
    _bus_args(g)
    g.add_argument("--duration", type=float, default=None, dest="duration_s", metavar="S",
                   help="seconds to run (default: the scenario's duration)")
    g.add_argument("--seed", type=int, default=None,
                   help="random seed of the scenario (default: the scenario's own)")
    g.add_argument("--stalls-out", default=None, metavar="FILE",
                   help="write the emulator's own stalls (gaps > 5 ms between steps, with "
                   "their monotonic times) to FILE as JSON (default: not written)")
    _firmware_timeout_arg(g)
    g.set_defaults(func=run_leg)


def _default_cadence_hz() -> float:
    from sim_bench.walker import WalkerParams

    return WalkerParams().cadence_hz


def _on_bus(command: str, args: argparse.Namespace, what: str) -> None:
    """The one line saying the emulator is on the bus (a rehearsal waits for it)."""
    print(f"{command} on {args.interface} {args.channel}: running {what}", file=sys.stderr,
          flush=True)


def _firmware_timeout_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--firmware-timeout", type=float, default=None, metavar="S",
                   dest="firmware_timeout_s",
                   help="the emulated unit's command watchdog (CAN timeout) in seconds; 0 = "
                   "off, as on a unit fresh from the factory (default: the profile's "
                   "timing.command_timeout_s, or the scenario's [firmware] setting)")


def _check_firmware_timeout(value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value >= 0):
        raise InputError(f"must be >= 0 (0 = off), got {value!r}", key="--firmware-timeout")


def _bus_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--interface", required=True, choices=("virtual", "udp_multicast",
                                                          "socketcan"),
                   help="python-can interface: virtual (python-can's bus inside one process), "
                   "udp_multicast (only where the network namespace has no interface but "
                   "loopback) or socketcan (a Linux CAN or vcan interface)")
    p.add_argument("--channel", required=True,
                   help="virtual channel name, multicast group address or socketcan "
                   "interface (vcan0)")


def _timeout_text(timeout_s: float) -> str:
    return f"{timeout_s * 1e3:g} ms" if timeout_s > 0 else "off"


def _check_duration(value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise InputError(f"must be > 0, got {value!r}", key="--duration")


@contextlib.contextmanager
def _device_priority() -> Iterator[dict[str, Any]]:
    """SCHED_FIFO at :data:`_SIM_RT_PRIORITY` and a frozen garbage collector for an emulator
    run as a command (the main thread); yields the real-time report. In another thread (a
    test serving from a thread) nothing is changed: both are process-wide or thread-local
    settings a thread should not take over."""
    from exo_codmp.runtime.loop import gc_frozen, realtime_priority

    if threading.current_thread() is not threading.main_thread():
        yield {"sched_fifo": False, "notes": ["not the main thread: priority unchanged"]}
        return
    with realtime_priority(_SIM_RT_PRIORITY, lock_memory=False) as rt, gc_frozen():
        yield rt


class _Stop:
    """SIGTERM/SIGINT set a flag; the loop exits cleanly."""

    def __init__(self) -> None:
        self.stop = False
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Stop:
        for sig in (signal.SIGTERM, signal.SIGINT):
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread
                pass
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.stop = True
        if self.signum is None:
            self.signum = signum

    def finish(self, command: str, detail: str) -> int:
        """The last line and the exit status: 0, or the signal's when one stopped us."""
        if self.signum is None:
            return finish(command, ExitCode.OK, detail, stopped=True)
        return finish(command, signal_exit_code(self.signum), detail, stopped=True)

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def run_actuator(args: argparse.Namespace) -> int:
    from exo_codmp.hw.profiles import load_actuator_profile
    from exo_codmp.runtime.clock import MonotonicClock
    from sim_bench.firmware import ActuatorEmulator, FirmwareParams
    from sim_bench.transports import open_bench_bus

    _check_duration(args.duration_s)
    _check_firmware_timeout(args.firmware_timeout_s)
    profile = load_actuator_profile(args.profile)
    params = FirmwareParams()
    load_inertia = 0.0
    if args.load == "pendulum":
        load_inertia = _PENDULUM_MASS_KG * _PENDULUM_LENGTH_M ** 2
    params = FirmwareParams(output_inertia_kgm2=params.output_inertia_kgm2
                            * (profile.gear_ratio / 9.0) ** 2 + load_inertia,
                            command_timeout_s=args.firmware_timeout_s)
    emu = ActuatorEmulator(profile, args.motor_id, params)
    bus = open_bench_bus(args.interface, args.channel, lockstep=False)
    clock = MonotonicClock()
    tick, sub = 1e-3, 10
    own: dict[tuple[int, bytes], int] = {}
    try:
        with _Stop() as stop, _device_priority() as rt:
            _on_bus("sim actuator", args, f"{profile.name} id {emu.motor_id} (firmware timeout "
                    f"{_timeout_text(emu.command_timeout_s)}), Ctrl-C to stop")
            t0 = clock.now()
            next_tick = t0 + tick
            while not stop.stop:
                now = clock.now()
                if args.duration_s is not None and now - t0 >= args.duration_s:
                    break
                msg = bus.recv(timeout=max(0.0, next_tick - now))
                if msg is not None:
                    key = (msg.arbitration_id, bytes(msg.data))
                    if own.get(key, 0) > 0:  # our own echo (udp_multicast)
                        own[key] -= 1
                    else:
                        for reply in emu.on_frame(msg, clock.now() - t0):
                            bus.send(reply)
                            if args.interface == "udp_multicast":
                                k = (reply.arbitration_id, bytes(reply.data))
                                own[k] = own.get(k, 0) + 1
                while clock.now() >= next_tick:
                    for _ in range(sub):
                        load = 0.0
                        if args.load == "pendulum":
                            load = _pendulum_torque(emu.theta_rad, emu.omega_rad_s)
                        emu.step(tick / sub, load)
                    next_tick += tick
    finally:
        bus.shutdown()
    c = emu.counters
    print(f"sim actuator {profile.name} id {emu.motor_id}: {c.frames_rx} frames received, "
          f"{c.replies} replies, {c.timeouts} watchdog timeouts (firmware timeout "
          f"{_timeout_text(emu.command_timeout_s)})", file=sys.stderr)
    return stop.finish("sim actuator", f"{clock.now() - t0:.1f} s{_rt_note(rt)}")


def _pendulum_torque(theta_rad: float, omega_rad_s: float) -> float:
    """The pendulum load's torque on the output (N m): gravity, and the end stop's."""
    tau = -_PENDULUM_MASS_KG * 9.81 * _PENDULUM_LENGTH_M * math.sin(theta_rad)
    if theta_rad < _END_STOP_RAD:
        tau -= _END_STOP_NM_RAD * (theta_rad - _END_STOP_RAD) + _END_STOP_NMS_RAD * min(
            omega_rad_s, 0.0)
    return tau


def run_sensors(args: argparse.Namespace) -> int:
    from exo_codmp.runtime.clock import MonotonicClock
    from sim_bench.bench import SENSOR_NOISE
    from sim_bench.sensors import SIGNAL_SOURCES, SensorEmulator, emulator_for
    from sim_bench.transports import open_bench_bus
    from sim_bench.walker import Walker, WalkerParams

    _check_duration(args.duration_s)
    tau = args.interaction_nm
    if not math.isfinite(tau):
        raise InputError(f"must be a finite number of N m, got {tau!r}",
                         key="--interaction-torque")
    cadence = _default_cadence_hz() if args.cadence_hz is None else args.cadence_hz
    if not (math.isfinite(cadence) and 0.2 <= cadence <= 3.0):
        raise InputError(f"must be in [0.2, 3] Hz, got {cadence!r}", key="--cadence")
    # the walker alone: no exoskeleton pushes on it, so it does not adapt
    walker = Walker(WalkerParams(cadence_hz=cadence, adapt=False))
    sensors: list[tuple[SensorEmulator, list[tuple[str, str]]]] = []
    for k, (role, name) in enumerate((("interaction", args.interaction), ("foot", args.foot),
                                      ("imu", args.imu))):
        emu = emulator_for(name, role, noise_std=SENSOR_NOISE if args.noise else None,
                           seed=args.seed, stream=100 + k, key=f"--{role}")
        sensors.append((emu, [(n, SIGNAL_SOURCES[n]) for n in emu.signal_names]))
    bus = open_bench_bus(args.interface, args.channel, lockstep=False)
    clock = MonotonicClock()
    dt = 1e-3
    k = 0
    frames = 0
    try:
        with _Stop() as stop, _device_priority() as rt:
            _on_bus("sim sensors", args, f"{', '.join(e.profile.name for e, _ in sensors)} "
                    f"at {cadence:g} strides/s, cuff torque {tau:g} N m, Ctrl-C to stop")
            t0 = clock.now()
            while not stop.stop:
                t = k * dt
                if args.duration_s is not None and t >= args.duration_s:
                    break
                clock.sleep_until(t0 + t)
                truth = _walker_truth(walker, tau)
                for emu, sources in sensors:
                    if emu.due(t):
                        flags = [f for f in ("heel_contact", "toe_contact")
                                 if truth[f] > 0.5] if emu.role == "foot" else []
                        bus.send(emu.frame({n: truth[key] for n, key in sources}, t,
                                           flags=flags))
                        frames += 1
                walker.advance(dt, t + dt, tau)
                k += 1
    finally:
        bus.shutdown()
    print(f"sim sensors: {frames} frames in {k * dt:.3f} s, {walker.state.cycles} gait cycles",
          file=sys.stderr)
    return stop.finish("sim sensors", f"{k * dt:.1f} s{_rt_note(rt)}")


def _walker_truth(walker: Any, interaction_nm: float) -> dict[str, float]:
    """What the sensors encode (``sim_bench.sensors.SIGNAL_SOURCES`` keys) for a walker with
    no exoskeleton: its hip, its foot load split into heel and toe as the bench splits it."""
    hip_rad, hip_rate_rad_s, _ = walker.hip()
    heel, toe, stance, load = walker.foot_truth()
    heel_share = 0.5 if heel and toe else 1.0 if heel else 0.0
    return {"interaction_nm": interaction_nm, "hip_rad": hip_rad,
            "hip_rate_rad_s": hip_rate_rad_s, "heel_force_n": load * heel_share,
            "toe_force_n": load * (1.0 - heel_share) if stance else 0.0,
            "heel_contact": float(heel), "toe_contact": float(toe)}


def run_rig(args: argparse.Namespace) -> int:
    from exo_codmp.dataset import load_dataset
    from exo_codmp.runtime.clock import MonotonicClock
    from sim_bench.rig import RigStreamer
    from sim_bench.transports import open_bench_bus

    ds = load_dataset(args.dataset)
    raw = ds.read_trial(args.pair, args.trial)
    streamer = RigStreamer(raw.t_s, raw.columns, yaw0_deg=raw.yaw0_deg)
    bus = open_bench_bus(args.interface, args.channel, lockstep=not args.realtime)
    try:
        sent = streamer.stream(bus, clock=MonotonicClock() if args.realtime else None,
                               realtime_stamps=args.realtime)
    finally:
        bus.shutdown()
    print(f"sim rig: pair {args.pair} trial {args.trial}: {sent} frames in "
          f"{streamer.duration_s:.2f} s of trial", file=sys.stderr)
    return finish("sim rig", ExitCode.OK, "end of the trial", stopped=True)


def run_leg(args: argparse.Namespace) -> int:
    from exo_codmp.runtime.clock import MonotonicClock
    from sim_bench.bench import Bench
    from sim_bench.scenario import load_scenario

    _check_duration(args.duration_s)
    _check_firmware_timeout(args.firmware_timeout_s)
    sc = load_scenario(args.scenario)
    if args.seed is not None:
        sc = sc.with_changes(seed=args.seed)
    if args.firmware_timeout_s is not None:
        sc = sc.with_changes(firmware=dataclasses.replace(
            sc.firmware, command_timeout_s=args.firmware_timeout_s))
    with Bench(sc, channel=args.channel, interface=args.interface, lockstep=False) as bench, \
            _Stop() as stop, _device_priority() as rt:
        clock = MonotonicClock()
        n = round((args.duration_s or sc.duration_s) / bench.dt_s)
        _on_bus("sim leg", args, f"{sc.name} for {n * bench.dt_s:g} s, Ctrl-C to stop")
        t0 = clock.now()
        # the emulator's own stalls: a gap between two steps longer than STALL_S is a time
        # its devices sent nothing (what a controller must see as stale)
        stalls: list[tuple[float, float]] = []
        prev = t0
        for k in range(n):
            if stop.stop:
                break
            clock.sleep_until(t0 + k * bench.dt_s)
            now = clock.now()
            if now - prev > STALL_S:
                stalls.append((prev, now - prev))
            prev = now
            bench.step()
        print(f"sim leg {sc.name}: {bench.t_s:.3f} s, {bench.frames_received} frames received, "
              f"{bench.frames_sent} sent (firmware timeout "
              f"{_timeout_text(bench.actuator.command_timeout_s)}); "
              f"{len(stalls)} stalls > {STALL_S * 1e3:g} ms"
              + (f" (longest {max(g for _, g in stalls) * 1e3:.1f} ms)" if stalls else ""),
              file=sys.stderr)
    if args.stalls_out:
        from pathlib import Path

        Path(args.stalls_out).write_text(json.dumps(
            {"clock": "time.perf_counter (CLOCK_MONOTONIC)", "stall_s": STALL_S,
             "stalls": [{"t_s": t, "gap_s": g} for t, g in stalls]}) + "\n")
    return stop.finish("sim leg", f"{bench.t_s:.3f} s of {sc.name}; {len(stalls)} stalls"
                       f"{_rt_note(rt)}")


def _rt_note(rt: dict[str, Any]) -> str:
    return "; SCHED_FIFO" if rt.get("sched_fifo") else "; normal priority"
