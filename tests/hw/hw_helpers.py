"""Helpers for the hw tests: a tiny device-side responder built on the device codec, and the
transport suite that runs unchanged over virtual, udp_multicast (in a private netns, across
processes) and socketcan.

Also runnable as a script (``python3 hw_helpers.py responder|suite ...``) for the
cross-process tests; it prints one JSON line.
"""

from __future__ import annotations

import argparse
import errno
import json
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from exo_codmp.hw import (
    ActuatorDriver,
    CanNode,
    EventKind,
    FrameError,
    MotorCommand,
    SensorDriver,
    SpecialCommand,
    SpecialKind,
    command_id,
    list_profiles,
    load_actuator_profile,
    load_sensor_profile,
    make_reply,
    make_sensor_frame,
    parse_command,
)
from exo_codmp.hw.profiles import ActuatorProfile, SensorProfile

# Command kp values that make the responder misbehave (a test-only protocol on top of MIT).
KP_WRONG_ID = 123.0  # reply carries motor id 9 in byte 0
KP_SHORT = 124.0  # reply of 5 bytes (malformed)
KP_SILENT = 125.0  # no reply (a dropped reply)
KP_FAULT = 126.0  # error code 1 and 90 degC
KP_GAP = 127.0  # sensor counter skips 2 frames

SUITE_PROFILE = "ak80-9_mit_v2"

#: Every bundled profile by name, and loaded: what the codec and DBC tests run over.
ACTUATORS = [i.name for i in list_profiles() if i.kind == "actuator"]
SENSORS = [i.name for i in list_profiles() if i.kind == "sensor"]
ACTUATOR_PROFILES = {n: load_actuator_profile(n) for n in ACTUATORS}
SENSOR_PROFILES = {n: load_sensor_profile(n) for n in SENSORS}


class FlakyBus(can.BusABC):
    """A real python-can bus implementation that wraps another and fails on demand."""

    def __init__(self, inner: can.BusABC, *, fail_send: int = 0,
                 send_exc: Exception | None = None, fail_recv: int = 0) -> None:
        self.inner = inner
        self.fail_send = fail_send
        self.send_exc = send_exc or can.CanOperationError(
            "[Errno 105] No buffer space available", error_code=errno.ENOBUFS)
        self.fail_recv = fail_recv
        super().__init__(channel=inner.channel_info)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.fail_send:
            self.fail_send -= 1
            raise self.send_exc
        self.inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self.fail_recv:
            self.fail_recv -= 1
            raise can.CanOperationError("receive failed (test)")
        return self.inner.recv(timeout), False

    def shutdown(self) -> None:
        self.inner.shutdown()
        super().shutdown()


def _is(kp: float, ref: float) -> bool:
    return abs(kp - ref) < 0.3  # kp travels with 500/4095 N.m/rad resolution
SUITE_SENSOR = "interaction_torque"


class Responder:
    """Answers every frame to its motor id like the firmware: a state reply that echoes the
    commanded position/velocity/torque, and one interaction-torque sensor frame per command."""

    def __init__(self, bus: can.BusABC, profile: ActuatorProfile, sensor: SensorProfile | None,
                 motor_id: int = 1) -> None:
        self.bus = bus
        self.profile = profile
        self.sensor = sensor
        self.motor_id = motor_id
        self.cmd_id = command_id(profile, motor_id)
        self.p = 0.0
        self.v = 0.0
        self.t = 0.0
        self.counter = 0
        self.handled = 0
        self.enabled = False

    def handle(self, msg: can.Message) -> None:
        if msg.arbitration_id != self.cmd_id or msg.is_extended_id != self.profile.command_extended:
            return  # also drops our own replies heard back on udp_multicast
        try:
            cmd = parse_command(self.profile, msg.arbitration_id, bytes(msg.data))
        except FrameError:
            return
        self.handled += 1
        err, temp, mid = 0, 30.0, self.motor_id
        if isinstance(cmd, SpecialCommand):
            self.enabled = cmd.kind is SpecialKind.ENTER or (
                self.enabled and cmd.kind is not SpecialKind.EXIT)
        elif isinstance(cmd, MotorCommand):
            if _is(cmd.kp, KP_SILENT):
                return
            self.p, self.v, self.t = cmd.p_rad, cmd.v_rad_s, cmd.tau_ff_nm
            if _is(cmd.kp, KP_WRONG_ID):
                mid = 9
            if _is(cmd.kp, KP_FAULT):
                err, temp = 1, 90.0
            if self.sensor is not None:
                if _is(cmd.kp, KP_GAP):
                    self.counter += 2
                self.bus.send(make_sensor_frame(self.sensor, torque_nm=self.t, status=0,
                                                counter=self.counter).to_message())
                self.counter += 1
        frame = make_reply(self.profile, motor_id=mid, p_rad=self.p, v_rad_s=self.v,
                           tau_nm=self.t, temperature_c=temp, error_code=err)
        data = frame.data[:5] if isinstance(cmd, MotorCommand) and _is(cmd.kp, KP_SHORT) \
            else frame.data
        self.bus.send(can.Message(arbitration_id=frame.arbitration_id, data=data,
                                  is_extended_id=frame.is_extended_id))

    def poll(self) -> int:
        n = 0
        while (msg := self.bus.recv(timeout=0)) is not None:
            self.handle(msg)
            n += 1
        return n

    def serve(self, stop: threading.Event, recv_timeout_s: float = 0.05) -> None:
        while not stop.is_set():
            msg = self.bus.recv(timeout=recv_timeout_s)
            if msg is not None:
                self.handle(msg)


def recv_until(node: CanNode, pred: Callable[[], bool], clock: Callable[[], float],
               timeout_s: float = 2.0) -> bool:
    """Blocking receive on the node's bus, dispatching each frame, until ``pred()``."""
    deadline = clock() + timeout_s
    while not pred():
        remaining = deadline - clock()
        if remaining <= 0:
            return False
        msg = node.bus.recv(timeout=remaining)
        if msg is not None:
            node.dispatch(msg, clock())
    return True


def run_transport_suite(bus: can.BusABC, clock: Callable[[], float]) -> dict[str, Any]:
    """The driver checks every transport must pass; the peer is a :class:`Responder`.

    Raises AssertionError on the first failed check; returns measured numbers.
    """
    prof = load_actuator_profile(SUITE_PROFILE)
    sens = load_sensor_profile(SUITE_SENSOR)
    node = CanNode(bus)
    act = ActuatorDriver(node, prof, reply_timeout_s=0.5)
    tq = SensorDriver(node, sens)
    c = act.counters

    def replies(n: int) -> Callable[[], bool]:
        return lambda: c.replies >= n

    assert act.enter_motor_mode(clock())
    assert recv_until(node, replies(1), clock), "no reply to enter motor mode"
    assert act.state is not None and act.state.latency_s is not None
    lsb_p = (prof.p_range_rad[1] - prof.p_range_rad[0]) / 65535
    for k in range(20):
        p = -1.0 + 0.1 * k
        assert act.command(clock(), p_rad=p, v_rad_s=0.5, kp=10.0, kd=0.5, tau_ff_nm=1.5)
        assert recv_until(node, replies(2 + k), clock), f"no reply to command {k}"
        assert recv_until(node, lambda k=k: tq.counters.frames >= k + 1, clock)
        assert abs(act.state.p_rad - p) <= 2 * lsb_p + 1e-12, (act.state.p_rad, p)
    assert tq.state is not None and abs(tq.state.values["torque_nm"] - 1.5) <= 0.01
    assert not act.is_stale(clock(), 0.5)
    # misbehaving device: wrong motor id, short frame, silence, fault, counter gap
    act.command(clock(), p_rad=0.0, v_rad_s=0.0, kp=KP_WRONG_ID, kd=0.0, tau_ff_nm=0.0)
    assert recv_until(node, lambda: c.wrong_motor_id >= 1, clock)
    act.command(clock(), p_rad=0.0, v_rad_s=0.0, kp=KP_SHORT, kd=0.0, tau_ff_nm=0.0)
    assert recv_until(node, lambda: c.malformed >= 1, clock)
    t_silent = clock()
    act.command(t_silent, p_rad=0.0, v_rad_s=0.0, kp=KP_SILENT, kd=0.0, tau_ff_nm=0.0)
    act.command(clock(), p_rad=0.0, v_rad_s=0.0, kp=KP_FAULT, kd=0.0, tau_ff_nm=0.0)
    n_before = c.replies
    assert recv_until(node, lambda: c.replies > n_before, clock)
    assert act.error_code == 1 and act.over_temperature
    act.command(clock(), p_rad=0.0, v_rad_s=0.0, kp=KP_GAP, kd=0.0, tau_ff_nm=0.0)
    assert recv_until(node, lambda: tq.counters.counter_gaps >= 1, clock)
    assert tq.counters.lost_frames == 2
    act.update(t_silent + 10.0)  # the unanswered frames are now overdue
    assert c.dropped_replies >= 1
    kinds = {e.kind for e in act.drain_events()}
    assert {EventKind.WRONG_MOTOR_ID, EventKind.MALFORMED_FRAME, EventKind.MOTOR_ERROR,
            EventKind.OVER_TEMPERATURE, EventKind.REPLY_DROPPED} <= kinds, kinds
    assert act.exit_motor_mode(clock())
    latency = c.latency_mean_s
    node.close()
    return {"ok": True, "replies": c.replies, "latency_mean_s": latency,
            "latency_max_s": c.latency_max_s, "wrong_motor_id": c.wrong_motor_id,
            "malformed": c.malformed, "dropped": c.dropped_replies,
            "unknown_id": node.counters.unknown_id, "echo_frames": node.counters.echo_frames}


def _main() -> int:
    from exo_codmp.hw import open_bus
    from exo_codmp.runtime.clock import MonotonicClock

    ap = argparse.ArgumentParser()
    ap.add_argument("role", choices=["responder", "suite"])
    ap.add_argument("--interface", default="udp_multicast")
    ap.add_argument("--channel", default=None)
    ap.add_argument("--seconds", type=float, default=30.0)
    args = ap.parse_args()
    kw: dict[str, Any] = {"interface": args.interface}
    if args.channel:
        kw["channel"] = args.channel
    elif args.interface == "udp_multicast":
        from can.interfaces.udp_multicast import UdpMulticastBus

        kw["channel"] = UdpMulticastBus.DEFAULT_GROUP_IPv4
    clock = MonotonicClock().now
    if args.role == "responder":
        bus = open_bus(**kw)
        try:
            resp = Responder(bus, load_actuator_profile(SUITE_PROFILE),
                             load_sensor_profile(SUITE_SENSOR))
            print("ready", flush=True)
            stop = threading.Event()
            timer = threading.Timer(args.seconds, stop.set)
            timer.start()
            # also stop when the parent closes our stdin
            threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
            resp.serve(stop)
            timer.cancel()
        finally:
            bus.shutdown()
        return 0
    # suite: start the responder as a second process in this same namespace, then run
    import subprocess

    child = subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "responder", "--interface",
         args.interface, *(["--channel", args.channel] if args.channel else []),
         "--seconds", str(args.seconds)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdin is not None
        line = child.stdout.readline().strip()
        if line != "ready":
            print(json.dumps({"ok": False, "error": f"responder said {line!r}"}))
            return 1
        bus = open_bus(**kw)
        try:
            result = run_transport_suite(bus, clock)
        except AssertionError as err:
            result = {"ok": False, "error": f"AssertionError: {err}"}
        finally:
            bus.shutdown()
        child.stdin.close()
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    print(json.dumps(result))
    return 0 if result.get("ok") else 1


if __name__ == "__main__":
    sys.exit(_main())
