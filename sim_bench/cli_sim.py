"""``exo-codmp sim actuator|rig|leg``: emulated devices on a CAN bus for any CAN client.

- ``sim actuator``: one emulated MIT-mode actuator (a profile name or file) driving an
  unloaded output (rotor + gearbox inertia, friction) or a pendulum, in real time.
- ``sim rig``: a recorded or synthetic three-legged trial streamed as the rig's sensors.
- ``sim leg``: the whole bench (plant, walker, actuator, sensors, faults) of a scenario in real
  time, for a controller in another process (``exo-codmp bench --bus udp_multicast``).

``--interface udp_multicast`` is refused unless the network namespace has no interface but
loopback (one line on stderr, exit status 2): run it under ``unshare -n`` with multicast routed
to ``lo`` (``sim_bench.netns``).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
from typing import Any

from exo_codmp.errors import InputError

__all__ = ["register", "run_actuator", "run_leg", "run_rig"]

_PENDULUM_MASS_KG = 2.0
_PENDULUM_LENGTH_M = 0.3


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "sim", help="emulated actuator, rig sensors or the whole bench on a CAN bus",
        description="Put emulated devices on a CAN bus (python-can interfaces virtual, "
        "udp_multicast inside a private network namespace only, socketcan).")
    sub = p.add_subparsers(dest="sim_command", metavar="DEVICE")
    sub.required = True

    a = sub.add_parser("actuator", help="one emulated MIT-mode actuator",
                       description="One emulated actuator answering every frame addressed "
                       "to it, with the firmware's impedance law, watchdog and blackout.")
    a.add_argument("--profile", required=True, help="actuator profile name or .toml path")
    _bus_args(a)
    a.add_argument("--motor-id", type=int, default=None, help="CAN motor id (profile default)")
    a.add_argument("--load", choices=("none", "pendulum"), default="none",
                   help="unloaded output (rotor+gearbox inertia, friction) or a "
                   f"{_PENDULUM_MASS_KG:g} kg, {_PENDULUM_LENGTH_M:g} m pendulum")
    a.add_argument("--duration", type=float, default=None, dest="duration_s",
                   help="seconds to run (default: until SIGINT/SIGTERM)")
    _firmware_timeout_arg(a)
    a.set_defaults(func=run_actuator)

    r = sub.add_parser("rig", help="stream a three-legged trial as the rig's sensors",
                       description="Stream a dataset trial (exo_codmp.dataset format) as the "
                       "rig's load cell, IMU yaw, knee encoders and smart shoes.")
    r.add_argument("--dataset", required=True, help="dataset folder (or its dataset.toml)")
    r.add_argument("--pair", type=int, required=True)
    r.add_argument("--trial", type=int, required=True)
    _bus_args(r)
    mode = r.add_mutually_exclusive_group()
    mode.add_argument("--realtime", dest="realtime", action="store_true", default=True,
                      help="pace frames at their real rates (default)")
    mode.add_argument("--lockstep", dest="realtime", action="store_false",
                      help="as fast as possible, frames stamped with trial time")
    r.set_defaults(func=run_rig)

    g = sub.add_parser("leg", help="the whole bench of a scenario, in real time",
                       description="Run a bench scenario (plant, walker, actuator, sensors, "
                       "faults) in real time for a controller in another process.")
    g.add_argument("scenario", nargs="?", default="nominal", help="scenario name or .toml")
    _bus_args(g)
    g.add_argument("--duration", type=float, default=None, dest="duration_s")
    g.add_argument("--seed", type=int, default=None)
    _firmware_timeout_arg(g)
    g.set_defaults(func=run_leg)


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
                                                          "socketcan"))
    p.add_argument("--channel", required=True, help="virtual channel, multicast group or vcan")


def _timeout_text(timeout_s: float) -> str:
    return f"{timeout_s * 1e3:g} ms" if timeout_s > 0 else "off"


def _check_duration(value: float | None) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise InputError(f"must be > 0, got {value!r}", key="--duration")


class _Stop:
    """SIGTERM/SIGINT set a flag; the loop exits cleanly."""

    def __init__(self) -> None:
        self.stop = False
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
        with _Stop() as stop:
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
                            load = -_PENDULUM_MASS_KG * 9.81 * _PENDULUM_LENGTH_M * math.sin(
                                emu.theta_rad)
                        emu.step(tick / sub, load)
                    next_tick += tick
    finally:
        bus.shutdown()
    c = emu.counters
    print(f"sim actuator {profile.name} id {emu.motor_id}: {c.frames_rx} frames received, "
          f"{c.replies} replies, {c.timeouts} watchdog timeouts (firmware timeout "
          f"{_timeout_text(emu.command_timeout_s)})", file=sys.stderr)
    return 0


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
    return 0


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
            _Stop() as stop:
        clock = MonotonicClock()
        t0 = clock.now()
        n = round((args.duration_s or sc.duration_s) / bench.dt_s)
        for k in range(n):
            if stop.stop:
                break
            clock.sleep_until(t0 + k * bench.dt_s)
            bench.step()
        print(f"sim leg {sc.name}: {bench.t_s:.3f} s, {bench.frames_received} frames received, "
              f"{bench.frames_sent} sent (firmware timeout "
              f"{_timeout_text(bench.actuator.command_timeout_s)})", file=sys.stderr)
    return 0
