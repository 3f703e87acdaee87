"""The bench: plant + walker + emulated actuator and sensors + fault link + a bus.

See the package docstring (``sim_bench``) for how a controller interleaves with it.
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from pathlib import Path
from typing import Any, NamedTuple

import can

from exo_codmp.errors import InputError
from exo_codmp.hw.codec import tuple_maker
from exo_codmp.hw.profiles import ActuatorProfile, load_actuator_profile
from exo_codmp.runtime.clock import Clock
from sim_bench.faults import FaultLink, FaultSpec
from sim_bench.firmware import ActuatorEmulator
from sim_bench.plant import G, LegPlant, cuff_torque_nm
from sim_bench.scenario import Scenario, load_scenario
from sim_bench.sensors import SIGNAL_SOURCES, SensorEmulator, emulator_for
from sim_bench.transports import LockstepBus, open_bench_bus
from sim_bench.walker import Walker

__all__ = ["Bench", "BenchTruth"]

#: Sensor noise (1 standard deviation, SI) when ``devices.sensor_noise`` is on.
SENSOR_NOISE = {"torque_nm": 0.05, "heel_force_n": 2.0, "toe_force_n": 2.0,
                "hip_angle_rad": 2e-4, "hip_rate_rad_s": 2e-3}


class BenchTruth(NamedTuple):
    """Ground truth at ``t_s`` (SI; knee flexion +, interaction + = exo flexes the knee).

    The one truth of the bench: what a run logs per tick and what the emulated sensors encode
    (the field names :data:`sim_bench.sensors.SIGNAL_SOURCES` maps each signal to). A named
    tuple (cheap to build every tick); ``to_dict()`` for JSON."""

    t_s: float
    hip_rad: float
    knee_human_rad: float
    knee_exo_rad: float
    knee_human_rad_s: float
    knee_exo_rad_s: float
    interaction_nm: float
    actuator_torque_nm: float
    muscle_torque_nm: float
    walker_knee_ref_rad: float
    walker_phase_rad: float
    walker_cadence_hz: float
    walker_amplitude_rad: float
    gait_cycles: int
    stance: bool
    motor_mode: bool
    actuator_temperature_c: float
    hip_rate_rad_s: float
    heel_force_n: float
    toe_force_n: float
    heel_contact: bool
    toe_contact: bool

    def to_dict(self) -> dict[str, Any]:
        return dict(self._asdict())


_make_truth = tuple_maker(BenchTruth)


class Bench:
    """Everything on the device side of the bus, advanced one tick at a time.

    Parameters
    ----------
    scenario:
        A :class:`Scenario` or a bundled scenario name / scenario file path.
    channel:
        Bus channel (virtual channel name, multicast group, or vcan interface).
    interface:
        ``virtual`` (default), ``udp_multicast`` (private netns only) or ``socketcan``.
    bus:
        Use this bus instead of opening one (the bench does not shut it down).
    lockstep:
        Stamp frames with simulated time (virtual bus). False for real time.
    """

    def __init__(self, scenario: Scenario | str | Path, *, channel: str = "exo_codmp_bench",
                 interface: str = "virtual", bus: can.BusABC | None = None,
                 lockstep: bool = True, actuator_profile: ActuatorProfile | None = None) -> None:
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        sc = self.scenario
        dev = sc.devices
        self.actuator_profile = actuator_profile or load_actuator_profile(dev.actuator)
        self.actuator = ActuatorEmulator(self.actuator_profile, dev.motor_id, sc.firmware)
        self.sensors: list[SensorEmulator] = []
        for k, (role, name) in enumerate((("interaction", dev.interaction), ("foot", dev.foot),
                                          ("imu", dev.imu))):
            if not name:
                continue
            self.sensors.append(emulator_for(
                name, role, noise_std=SENSOR_NOISE if dev.sensor_noise else None,
                seed=sc.seed, stream=100 + k, key=f"devices.{role}", source=sc.source))
        self._check_fault_targets()
        plant_params = sc.plant
        if plant_params.gear_ratio != self.actuator_profile.gear_ratio:
            plant_params = _replace(plant_params, gear_ratio=self.actuator_profile.gear_ratio)
        self.plant = LegPlant(plant_params)
        self.walker = Walker(sc.walker, body_weight_n=plant_params.body_mass_kg * G)
        self.link = FaultLink(sc.faults, sc.seed)
        self.h_s = sc.physics_dt_s
        self.dt_s = sc.dt_s
        self._substeps = sc.substeps
        self.t_s = 0.0
        self._k = 0  # internal steps taken
        hip = self.walker.hip()
        knee = self.walker.knee_reference()
        self.plant.reset(hip_rad=hip[0], knee_rad=knee[0], hip_v_rad_s=hip[1],
                         knee_v_rad_s=knee[1])
        self.actuator.set_kinematics(self.plant.last_q[2], self.plant.last_v[2])
        self._tau_muscle = 0.0
        self._tau_act = 0.0
        self._reboot_state: dict[int, bool] = {}
        self._cadence_scale = 1.0
        self._has_windows = bool(sc.events) or any(
            f.kind in ("actuator_reboot", "actuator_error") for f in sc.faults)
        self.interface = interface
        self.channel = channel
        self._owns_bus = bus is None
        self.bus = bus if bus is not None else open_bench_bus(interface, channel,
                                                              lockstep=lockstep)
        self.lockstep = lockstep
        self._echo: Counter[tuple[int, bytes]] = Counter()
        self._filter_echo = interface == "udp_multicast"
        self.frames_sent = 0
        self.frames_received = 0
        self.send_errors = 0
        self._closed = False
        self._has_spontaneous = any(f.kind in ("bus_off", "error_frames", "unknown_id")
                                    for f in sc.faults)
        fields = BenchTruth._fields
        #: Per sensor, built once: what :meth:`_sensor_frames` reads of the truth.
        self._sensor_plan = [_SensorPlan(
            emu, tuple(fields.index(SIGNAL_SOURCES[name]) for name in emu.signal_names),
            emu.flag_mask("heel_contact") if emu.role == "foot" else 0,
            emu.flag_mask("toe_contact") if emu.role == "foot" else 0,
            tuple(f for f in sc.faults if f.kind.startswith("sensor_")
                  and f.params["sensor"] == emu.role)) for emu in self.sensors]
        self._truth: BenchTruth | None = None  # truth() at t_s, until the state changes
        self._cuff_k = plant_params.cuff_stiffness_nm_rad
        self._cuff_d = plant_params.cuff_damping_nms_rad
        # _apply_windows: the windows' edges; nothing changes between two of them
        edges = {t for f in sc.faults if f.kind in ("actuator_reboot", "actuator_error")
                 for t in (f.start_s, f.end_s)}
        edges.update(t for ev in sc.events for t in (ev.start_s, ev.end_s))
        self._window_edges = sorted(edges)
        self._windows_from = math.inf  # [from, until): the span the last evaluation holds for
        self._windows_until = -math.inf
        self._lockstep_bus = self.bus if isinstance(self.bus, LockstepBus) else None
        #: Hand frames straight through the link while no fault acts on them (the same
        #: frames, order, stamps and counters as through its queue; tested). False: always
        #: through the queue.
        self.direct_path = True
        # step(None): (dt_s, h_s, substeps, substep length) as step computes them, used while
        # dt_s and h_s keep these values
        self._default_split: tuple[float, float, int, float] = (math.nan, math.nan, 1, math.nan)
        if math.isfinite(self.dt_s) and self.dt_s > 0:
            n = max(1, round(self.dt_s / self.h_s))
            self._default_split = (self.dt_s, self.h_s, n, self.dt_s / n)

    def _check_fault_targets(self) -> None:
        roles = {emu.role: emu for emu in self.sensors}
        for i, f in enumerate(self.scenario.faults):
            key = f"faults[{i}].params"
            if "sensor" in f.params:
                emu = roles.get(f.params["sensor"])
                if emu is None:
                    raise InputError(f"no sensor {f.params['sensor']!r} on this bench (have: "
                                     f"{', '.join(sorted(roles)) or 'none'})",
                                     source=self.scenario.source, key=f"{key}.sensor")
                sig = f.params.get("signal", "")
                if sig and sig not in emu.signal_names:
                    raise InputError(f"sensor {emu.role!r} has no signal {sig!r} (has: "
                                     f"{', '.join(emu.signal_names)})",
                                     source=self.scenario.source, key=f"{key}.signal")
            target = f.params.get("target")
            if (f.kind in ("wrong_dlc", "device_silent") and target != "actuator"
                    and target not in roles):
                raise InputError(f"unknown target {target!r}",
                                 source=self.scenario.source, key=f"{key}.target")

    # -- lifecycle ---------------------------------------------------------------------------
    def close(self) -> None:
        """Shut the bus down (if the bench opened it). Safe to call twice."""
        if not self._closed:
            self._closed = True
            if self._owns_bus:
                self.bus.shutdown()

    def __enter__(self) -> Bench:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- observation -------------------------------------------------------------------------
    @property
    def bus_state(self) -> can.BusState:
        """``ERROR`` while a ``bus_off`` fault is active, else ``ACTIVE``."""
        return can.BusState.ERROR if self.link.bus_off(self.t_s) else can.BusState.ACTIVE

    def truth(self) -> BenchTruth:
        """Ground truth now (cheap enough to sample every tick: built once per bench time,
        the sensors and a per-tick log share it)."""
        cached = self._truth
        if cached is not None and cached.t_s == self.t_s:
            return cached
        plant, walker = self.plant, self.walker
        q0, q1, q2 = plant.last_q
        v0, v1, v2 = plant.last_v
        ws = walker.state
        frac = (ws.phase_rad % (2 * math.pi)) / (2 * math.pi)
        heel, toe, foot_stance, load = walker.foot_truth()
        heel_share = 0.5 if heel and toe else 1.0 if heel else 0.0  # the load split
        act = self.actuator
        # positional, in field order, without the generated __new__ (tuple_maker)
        truth = _make_truth((
            self.t_s, q0, q1, q2, v1, v2,  # t_s, hip, knee_human, knee_exo and their rates
            cuff_torque_nm(self._cuff_k, self._cuff_d, plant.last_q, plant.last_v),
            self._tau_act, self._tau_muscle,  # actuator_torque_nm, muscle_torque_nm
            walker.knee_reference()[0], ws.phase_rad,  # walker_knee_ref_rad, walker_phase_rad
            ws.omega_rad_s / (2 * math.pi), ws.amplitude_rad,  # cadence_hz, amplitude_rad
            ws.cycles, ws.standing or frac < walker.params.toe_off,  # gait_cycles, stance
            act.motor_mode, act.temperature_c,
            v0, load * heel_share,  # hip_rate_rad_s, heel_force_n
            load * (1.0 - heel_share) if foot_stance else 0.0,  # toe_force_n
            heel, toe))  # heel_contact, toe_contact
        self._truth = truth
        return truth

    def faults_injected(self) -> list[dict[str, Any]]:
        """The faults whose window has started by now (``FaultSpec.to_dict()``)."""
        return [f.to_dict() for f in self.link.faults if f.start_s <= self.t_s]

    # -- bus I/O -----------------------------------------------------------------------------
    def _send(self, msg: can.Message, t_s: float) -> None:
        """Put ``msg`` (built for this one send, never touched again) on the bus at ``t_s``."""
        self._emit([msg], t_s)

    def _emit(self, msgs: list[can.Message], t_s: float) -> None:
        """Put ``msgs`` (built for this one send, never touched again) on the bus at ``t_s``,
        in order."""
        if self._lockstep_bus is not None:
            for msg in msgs:
                msg.timestamp = t_s
            try:
                self._lockstep_bus.send_owned(msgs)
            except can.CanError:
                self.send_errors += len(msgs)
                return
            self.frames_sent += len(msgs)
            return
        for msg in msgs:
            msg.timestamp = t_s
            key = (msg.arbitration_id, bytes(msg.data)) if self._filter_echo else None
            try:
                self.bus.send(msg)
            except can.CanError:
                self.send_errors += 1
                continue
            self.frames_sent += 1
            if key is not None:
                self._echo[key] += 1

    def _drain(self) -> list[can.Message]:
        """The frames the controller sent since the last call (our own echoes removed)."""
        out: list[can.Message] = []
        recv = self.bus.recv
        while True:
            msg = recv(timeout=0.0)
            if msg is None:
                return out
            if self._filter_echo:
                key = (msg.arbitration_id, bytes(msg.data))
                if self._echo.get(key, 0) > 0:
                    self._echo[key] -= 1
                    continue
            self.frames_received += 1
            out.append(msg)

    def _receive(self, t_s: float) -> None:
        for msg in self._drain():
            self.link.to_device(msg, t_s)

    def _deliver_direct(self, msgs: list[can.Message], t_s: float) -> None:
        """What the link does with ``msgs`` entering at ``t_s`` while
        :meth:`FaultLink.passthrough` holds: each reaches the actuator at once and its reply
        goes onto the bus at once (the order, stamps and counts the queue would give)."""
        link, act = self.link, self.actuator
        for msg in msgs:
            now = link.direct_to_device(t_s)
            reply = act.reply_to(msg, now)
            if reply is not None:
                self._emit([reply], link.direct_to_host(now))

    def _deliver(self, until_s: float) -> None:
        while self.link.next_due() <= until_s + 1e-12:
            for due, direction, msg in self.link.pop_due(until_s):
                if direction == "to_host":
                    self._send(msg, due)
                else:
                    for reply in self.actuator.on_frame(msg, due):
                        self.link.to_host(reply, due, "actuator")

    # -- scenario events and fault windows ---------------------------------------------------
    def _apply_windows(self, t_s: float) -> None:
        if not self._has_windows or self._windows_from <= t_s < self._windows_until:
            return  # no window opens or closes in between: the same calls as last time
        edges = self._window_edges
        k = bisect.bisect_right(edges, t_s)  # edges[k - 1] <= t_s < edges[k]
        self._windows_from = edges[k - 1] if k > 0 else -math.inf
        self._windows_until = edges[k] if k < len(edges) else math.inf
        link, act = self.link, self.actuator
        for i, f in enumerate(link.faults):
            if f.kind == "actuator_reboot":
                off = f.active(t_s)
                if off != self._reboot_state.get(i, False):
                    self._reboot_state[i] = off
                    if off:
                        act.power_off()
                    else:
                        act.power_on()
        errs = link.active("actuator_error", t_s)
        act.injected_error = int(errs[0].params["code"]) if errs else 0
        scale, disturbance, standing = 1.0, 0.0, False
        for ev in self.scenario.events:
            if not ev.active(t_s):
                continue
            if ev.kind == "cadence":
                scale = ev.params["scale"]
            elif ev.kind == "stumble":
                disturbance += ev.params["torque_nm"]
            else:
                standing = True
        if scale != self._cadence_scale:
            self._cadence_scale = scale
            self.walker.set_cadence_scale(scale)
        self.walker.set_disturbance(disturbance)
        if standing != self.walker.state.standing:
            self.walker.set_standing(standing)

    def _sensor_frames(self, t_s: float, direct: bool) -> None:
        """Frames of the sensors due at ``t_s`` (the state: :meth:`truth`), into the link, or
        (``direct``: :meth:`FaultLink.passthrough` holds) onto the bus at once, in order."""
        truth: BenchTruth | None = None
        out: list[can.Message] = []
        for plan in self._sensor_plan:
            emu, fields, heel_mask, toe_mask, faults = plan
            if not t_s + 1e-12 >= emu.next_due_s:  # emu.due(t_s)
                continue
            if truth is None:
                truth = self.truth()
            values = [truth[i] for i in fields]
            status = ((heel_mask if truth.heel_contact else 0)
                      | (toe_mask if truth.toe_contact else 0))
            if faults and any(f.start_s <= t_s < f.end_s for f in faults):
                msg = self._faulty_frame(plan, values, status, t_s)
            else:
                msg = emu.frame_values(values, t_s, status)
            if direct:
                out.append(msg)
            else:
                self.link.to_host(msg, t_s, emu.role)
        if out:  # direct: all at t_s, in order
            self._emit(out, self.link.direct_to_host(t_s, len(out)))

    def _faulty_frame(self, plan: _SensorPlan, values: list[float], status: int,
                      t_s: float) -> can.Message:
        """The frame of a sensor while one of its faults is active (stuck, NaN, spike)."""
        emu = plan.emulator
        active = [f for f in plan.faults if f.active(t_s)]
        stuck = [f for f in active if f.kind == "sensor_stuck"]
        nan: list[str] = []
        for f in active:
            if f.kind == "sensor_nan":
                sig = f.params["signal"]
                nan.extend([sig] if sig else emu.signal_names)
        spikes = {f.params["signal"]: f.params["magnitude"] for f in active
                  if f.kind == "sensor_spike"}
        flags = [name for name, mask in (("heel_contact", plan.heel_mask),
                                         ("toe_contact", plan.toe_mask)) if status & mask]
        return emu.frame(dict(zip(emu.signal_names, values, strict=True)), t_s, flags=flags,
                         stuck=bool(stuck), nan_signals=nan, spikes=spikes,
                         stuck_counter_runs=any(f.params["counter"] == "running"
                                                for f in stuck))

    # -- time --------------------------------------------------------------------------------
    def step(self, dt_s: float | None = None) -> None:
        """Advance everything by ``dt_s`` (default: the scenario's ``dt_s``).

        1. frames the controller sent since the last call are taken off the bus, stamped with
           the current bench time ``t``, and enter the fault link;
        2. for each internal step ``h`` (``physics_dt_s``): frames falling due are delivered
           (to the actuator, whose replies re-enter the link, or onto the bus), link-made
           frames (error frames, unknown ids) are sent, the firmware computes its torque from
           the state, the walker its muscle torque, the plant advances, and sensors whose
           period has come sample the new state;
        3. at the end every frame due by ``t + dt_s`` is on the bus.

        While no fault acts on frames in the link during the step and its queue is empty
        (:meth:`FaultLink.passthrough`; unless :attr:`direct_path` is False), every frame is
        handed straight through instead of queued: the same frames, order, stamps and
        counters (tested against the queue for every fault kind).
        """
        if self._closed:
            raise InputError("the bench is closed", key="bench")
        split = self._default_split
        if dt_s is None and split[0] == self.dt_s and split[1] == self.h_s:
            dt, n, h = self.dt_s, split[2], split[3]  # the scenario's dt_s: computed once
        else:
            dt = self.dt_s if dt_s is None else float(dt_s)
            if not (math.isfinite(dt) and dt > 0):
                raise InputError(f"dt_s must be > 0, got {dt_s!r}", key="dt_s")
            n = max(1, round(dt / self.h_s))
            h = dt / n
        t_start = self.t_s
        link = self.link
        # nothing in the link's way from t_start to the end of the step: frames go straight
        # through (the same frames, order, stamps and counts as through the queue)
        direct = self.direct_path and link.passthrough(t_start, t_start + dt)
        if direct:
            msgs = self._drain()
            self._apply_windows(t_start)
            self._deliver_direct(msgs, t_start)
        else:
            self._receive(t_start)
        plant, walker, act = self.plant, self.walker, self.actuator
        feedforward = walker.params.feedforward
        for i in range(n):
            ts = t_start + i * h
            if not direct:
                self._apply_windows(ts)
                self._deliver(ts)
            elif i:
                self._apply_windows(ts)
            if self._has_spontaneous:  # error frames, unknown ids, bus-off marks
                for t_sp, msg in link.spontaneous(ts, ts + h):
                    self._send(msg, t_sp)
            q, v = plant.last_q, plant.last_v  # the state as Python floats
            act.theta_rad, act.omega_rad_s = q[2], v[2]  # act.set_kinematics(q2, v2)
            tau_act = act.output_torque(h)
            kin = walker.kinematics()
            hip, knee = kin[0], kin[1]
            ff = plant.knee_feedforward(hip, knee) if feedforward else 0.0
            tau_m = walker.muscle_torque(q[1], v[1], ff, knee)
            t_end = ts + h
            tau_int = plant.step(h, hip, tau_m, tau_act)
            walker.advance(h, t_end, tau_int, kin)
            self._tau_act, self._tau_muscle = tau_act, tau_m
            self.t_s = t_end
            self._truth = None  # the state moved
            self._sensor_frames(t_end, direct)
        self._k += n
        self.t_s = t_start + dt
        if not direct:
            self._deliver(self.t_s)
            self._truth = None  # the firmware may have changed mode

    def run(self, duration_s: float | None = None, *, clock: Clock | None = None) -> None:
        """Run alone for ``duration_s`` (default: the scenario's): lockstep as fast as possible
        (``clock`` None or simulated) or paced by ``clock.sleep_until`` (real time)."""
        duration = self.scenario.duration_s if duration_s is None else float(duration_s)
        n = round(duration / self.dt_s)
        t0 = clock.now() if clock is not None else 0.0
        for k in range(n):
            if clock is not None:
                clock.sleep_until(t0 + k * self.dt_s)
            self.step()


def _replace(obj: Any, **changes: Any) -> Any:
    import dataclasses

    return dataclasses.replace(obj, **changes)


class _SensorPlan(NamedTuple):
    """What the bench reads of the truth for one sensor, built once."""

    emulator: SensorEmulator
    truth_fields: tuple[int, ...]  # BenchTruth positions of its value signals, in order
    heel_mask: int  # status bits set on heel / toe contact (the foot sensor; else 0)
    toe_mask: int
    faults: tuple[FaultSpec, ...]  # the sensor faults aimed at it
