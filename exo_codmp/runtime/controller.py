"""The exoskeleton controller tick, its enable sequence and its stop sequence.

One tick (:meth:`ExoController.tick`, called by the :class:`~exo_codmp.runtime.loop.FixedRateLoop`
at 1 kHz):

1. ``node.poll(now_s)``: drain the bus without blocking; the drivers stamp every frame with
   ``now_s`` (a receive failure or bus-off becomes the safety's ``bus_error``);
2. fill the measurements: actuator reply (knee angle and rate, temperature, error byte), the
   interaction-torque sensor, the thigh IMU (hip), the foot sensor (heel force); a value from a
   sensor whose status flags report a fault is replaced by NaN (the safety layer faults on it);
   each input keeps its receive time, so staleness is judged by the safety monitor;
3. the reference generator (the Co-DMP by default) gives ``q_ref, qd_ref, qdd_ref``; an
   invalid reference is passed on as NaN, which the safety layer turns into a fault;
4. :class:`~exo_codmp.control.SafeController`: the tracking QP inside the torque limit the
   safety state allows now (soft-start ramp, fade-out, zero in FAULT), then the safety
   monitor's final command (finite, within torque and rate limits, always);
5. the MIT command frame. We use PURE TORQUE MODE: ``kp = kd = 0``, ``p = v = 0``,
   ``tau_ff`` = the final command, clipped to ``limit - 1 LSB`` of the profile's 12-bit torque
   field so that the value the firmware decodes never exceeds the limit. With kp = kd = 0 the
   firmware's torque between two of our frames is its (filtered) feed-forward torque: a convex
   combination of commands that were each inside the limit, so it stays inside the limit; and
   when our frames stop (bus silence, a crashed process) the firmware's own command timeout
   (``command_timeout_s`` in the profile, 25 ms on the AK series) zeroes it. No firmware-side
   impedance can produce a torque we did not bound;
6. one recorder row.

The enable sequence runs in the same tick function (so it works identically in lockstep and
in real time): "enter motor mode" is sent (re-sent every ``enable.reply_timeout_s``, at most
``enable.attempts`` times, while the actuator has not replied), and the tick waits until every
configured device is READY: the actuator has replied since the first "enter motor mode" and
its last reply is within ``safety.actuator_timeout_s``, and each configured sensor has sent a
first frame and (when it has a safety timeout) its last frame is within it. A device not ready
yet gets no torque and latches no fault: the safety monitor stays DISABLED, which never
latches. Once all are ready the reference generator is reset on the measured knee and the
safety monitor asked to enable (refused while any condition holds: retried next tick; its soft
start ramps the torque limit over ``safety.enable_ramp_s``). If that has not happened within
``enable.timeout_s`` of the first enable tick, the sequence fails (:attr:`enable_failed`
names every device that never answered, or the safety's reasons). Only data that was fresh
once (every device was ready at the enable) can latch a ``STALE_*`` fault.

The stop sequence (:meth:`ExoController.stop_sequence`, the loop's ``on_stop``, so it also
runs on SIGINT/SIGTERM and after an exception): the safety monitor fades the torque limit to
zero over ``safety.fade_out_s`` while ticking on, then
"exit motor mode" is sent (the motor goes limp), repeated until the reply comes or
``enable.reply_timeout_s`` passes. A second signal during the fade skips it: zero torque and
exit at once.

Recovery: a latched fault stays latched (zero torque or damping per the fault table) until
reset. With ``recovery.auto_reenable`` an actuator that drops out ALONE (a reboot or
brown-out: only ``stale_actuator``/``actuator_error`` latched, every sensor still fresh) is
re-enabled once its replies have been fresh for ``recovery.settle_s``: fault reset, motor mode
re-entered, soft start (at most ``recovery.max_reenables`` times). A silent bus (the sensors
go stale too), a sensor fault or a limit stays latched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mypy_extensions import mypyc_attr

from exo_codmp.errors import HardwareError, InputError
from exo_codmp.runtime.config import naming_config_key
from exo_codmp.runtime.recorder import SessionRecorder
from exo_codmp.runtime.reference import Measurements, Reference, ReferenceGenerator
from exo_codmp.safety import FaultReason
from exo_codmp.units import DEG_PER_RAD

__all__ = ["SESSION_COLUMNS", "ExoController", "FaultRecord", "RecoveryConfig", "StartupReport"]

#: Columns of a session recording (dataset format v1 names first; the rest are kept as extras).
SESSION_COLUMNS = (
    "time_s", "knee_p1_deg", "knee_p2_deg", "force_sagittal_n", "heel_strike_p1",
    "heel_strike_p2", "knee_ref_deg", "knee_ref_deg_s", "knee_deg_s", "hip_deg",
    "interaction_torque_nm", "tau_cmd_nm", "tau_measured_nm", "tau_limit_nm", "heel_force_n",
    "phase_rad", "safety_state", "actuator_age_ms",
)
_FAULT_ORDER = list(FaultReason)
_REENABLE_FAULTS = frozenset({"stale_actuator", "actuator_error"})
_SAFETY_CODE = {"disabled": 0, "enabling": 1, "active": 2, "safe_stop": 3, "fault": 4}


@mypyc_attr(native_class=False)  # a config: its own checks name the key
@dataclass(frozen=True)
class RecoveryConfig:
    """What happens after a latched fault (default: nothing automatic)."""

    auto_reenable: bool = False
    settle_s: float = 0.2
    max_reenables: int = 3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.settle_s) and 0.0 < self.settle_s <= 10.0):
            raise InputError(f"must be in (0, 10], got {self.settle_s!r}", key="settle_s")
        if isinstance(self.max_reenables, bool) or not 0 <= self.max_reenables <= 100:
            raise InputError("must be an integer in [0, 100]", key="max_reenables")


@dataclass(frozen=True)
class FaultRecord:
    reason: str
    t_s: float

    def to_dict(self) -> dict[str, Any]:
        return {"reason": self.reason, "t_s": self.t_s}


@dataclass
class _Phase:
    name: str = "off"  # off -> entering -> running -> stopping -> exiting -> done (or failed)
    t_sent: float = -math.inf
    t_first_sent: float = math.inf
    t_begin: float = math.nan  # the first tick of this enable sequence
    attempts: int = 0
    detail: str = ""
    waiting: tuple[str, ...] = ()  # devices not ready at the last enable tick


@dataclass
class StartupReport:
    """What the last enable sequence saw (times on the loop's clock, s)."""

    begin_t_s: float | None = None
    ready_t_s: float | None = None
    not_ready: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        after = (self.ready_t_s - self.begin_t_s if self.ready_t_s is not None
                 and self.begin_t_s is not None else None)
        return {"begin_t_s": self.begin_t_s, "ready_t_s": self.ready_t_s,
                "ready_after_s": after, "not_ready": list(self.not_ready)}


@dataclass
class ControllerCounters:
    ticks: int = 0
    commands_sent: int = 0
    commands_failed: int = 0
    rx_errors: int = 0
    enable_attempts: int = 0
    reenables: int = 0
    torque_limit_violations: int = 0
    max_abs_torque_nm: float = 0.0
    reference_invalid: int = 0
    events: dict[str, int] = field(default_factory=dict)


class ExoController:
    """The deployed controller: drivers, reference, QP, safety, MIT frames (module docstring).

    Parameters
    ----------
    node:
        An :class:`exo_codmp.hw.CanNode` on the exoskeleton's bus (non-threaded ``poll``).
    actuator:
        The knee :class:`exo_codmp.hw.ActuatorDriver`.
    interaction, foot, imu:
        :class:`exo_codmp.hw.SensorDriver` s (``foot``/``imu`` may be None: not fitted).
    safe:
        The :class:`exo_codmp.control.SafeController` (QP + safety monitor).
    generator:
        The reference generator.
    reply_timeout_s, attempts:
        Enable/exit sequence: wait per attempt, number of attempts.
    enable_timeout_s:
        Every configured device must be ready within this long of the first enable tick.
    recovery:
        :class:`RecoveryConfig`.
    recorder:
        A :class:`SessionRecorder` with :data:`SESSION_COLUMNS`, or None.
    lever_arm_m, interaction_sign:
        For the recorded ``force_sagittal_n`` column (the Co-DMP's force, N).
    """

    def __init__(
        self,
        *,
        node: Any,
        actuator: Any,
        interaction: Any,
        safe: Any,
        generator: ReferenceGenerator,
        foot: Any = None,
        imu: Any = None,
        reply_timeout_s: float = 0.2,
        attempts: int = 3,
        enable_timeout_s: float = 0.5,
        recovery: RecoveryConfig | None = None,
        recorder: SessionRecorder | None = None,
        lever_arm_m: float = 0.15,
        interaction_sign: float = 1.0,
        qp_interaction_sign: float | None = None,
    ) -> None:
        self.node = node
        self.actuator = actuator
        self.interaction = interaction
        self.foot = foot
        self.imu = imu
        self.safe = safe
        self.monitor = safe.monitor
        self.generator = generator
        self.reply_timeout_s = float(reply_timeout_s)
        self.attempts = int(attempts)
        self.enable_timeout_s = float(enable_timeout_s)
        if not (math.isfinite(self.enable_timeout_s) and self.enable_timeout_s > 0.0):
            raise InputError(f"must be > 0, got {enable_timeout_s!r}", key="enable_timeout_s")
        self.recovery = recovery or RecoveryConfig()
        self.recorder = recorder
        self.lever_arm_m = float(lever_arm_m)
        self.interaction_sign = float(interaction_sign)
        # The QP wants the torque the wearer exerts ON the exoskeleton joint: the reaction of
        # the torque the exoskeleton exerts on the knee (what the sensor reports, times sign).
        self._qp_sign = -self.interaction_sign if qp_interaction_sign is None else float(
            qp_interaction_sign)
        model = safe.model
        if model.n_act != 1:
            raise InputError("the runtime drives one actuated joint (the knee)", key="model")
        self._knee_idx = int(model.actuated_idx[0])
        self._hip_idx = int(model.measured_idx[0]) if model.measured_idx.size else -1
        # this tick's inputs of SafeController.step, filled in place by _read and _reference:
        # joint positions and velocities (model order), measured accelerations (none: zero),
        # the knee reference (q, qd, qdd), the interaction torque the QP sees, receive times,
        # temperature and flags
        self.inputs = safe.inputs()
        self.m = Measurements()
        self.phase = _Phase()
        self.startup = StartupReport()
        self.counters = ControllerCounters()
        self.faults: list[FaultRecord] = []
        self._latched: set[str] = set()
        if recorder is not None and len(recorder.columns) != len(SESSION_COLUMNS):
            raise InputError(f"the recorder needs the {len(SESSION_COLUMNS)} session columns",
                             key="recorder")
        # positions of the signals the tick reads in each sensor's values (-1: not sent)
        self._torque_signal_pos = self._signal_index(interaction, "torque_nm")
        self._hip_signal_pos = (self._signal_index(imu, "hip_angle_rad"),
                       self._signal_index(imu, "hip_rate_rad_s"))
        self._foot_signal_pos = (self._signal_index(foot, "heel_force_n"),
                        self._signal_index(foot, "toe_force_n"))
        self._tau_max = float(min(safe.monitor.config.tau_max_nm))
        prof = actuator.profile
        lo, hi = prof.t_range_nm
        self._lsb = (hi - lo) / 4095.0
        self._cmd_limit = max(0.0, min(self._tau_max, hi, -lo) - self._lsb)
        self.last_tau_nm = 0.0
        self.last_ref: Reference | None = None
        self._prev_state = "disabled"
        self._fresh_since = math.nan
        self._bus_error = False
        self._tx_fail_streak = 0
        self._last_strike = False
        self._int_malformed = 0
        self._imu_malformed = 0
        self.threaded = False
        self.stop_reason: str | None = None
        self.first_fault_t_s: float | None = None
        self.first_zero_after_fault_t_s: float | None = None
        self.enabled_t_s: float | None = None

    @staticmethod
    def _signal_index(driver: Any, name: str) -> int:
        names = getattr(driver, "value_names", ()) if driver is not None else ()
        return names.index(name) if name in names else -1

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(
        cls,
        config: Any,
        *,
        bus: Any = None,
        generator: ReferenceGenerator | None = None,
        recovery: RecoveryConfig | None = None,
        record: bool = True,
        listeners: tuple[Any, ...] = (),
    ) -> ExoController:
        """Build everything a :class:`~exo_codmp.runtime.config.RuntimeConfig` names.

        ``bus``: an open python-can bus (default: opened from ``config.bus``; then owned).
        """
        from exo_codmp.control import SafeController
        from exo_codmp.hw import (
            ActuatorDriver,
            CanNode,
            SensorDriver,
            load_actuator_profile,
            load_sensor_profile,
            open_bus,
        )
        from exo_codmp.model import LegModel
        from exo_codmp.runtime.reference import (
            build_reference_generator,
            find_reference_generator,
        )

        owns = bus is None
        with naming_config_key(config, "actuator.profile"):
            aprof = load_actuator_profile(config.actuator.profile)
        sprofs: dict[str, Any] = {}
        for k in ("interaction", "foot", "imu"):
            with naming_config_key(config, f"sensors.{k}"):
                sprofs[k] = load_sensor_profile(getattr(config.sensors, k)) if getattr(
                    config.sensors, k) else None
        with naming_config_key(config, "model"):
            model = LegModel.from_config(config.model)
        safe = SafeController(model, config.controller, config.safety)
        if generator is None:
            with naming_config_key(config, "reference"):
                generator = build_reference_generator(
                    find_reference_generator(
                        config.reference.generator,
                        allow_import_path=config.reference.allow_import_path),
                    config.reference.generator_options())
        if bus is None:
            with naming_config_key(config, "bus"):
                bus = open_bus(**config.bus.kwargs())
        node = CanNode(bus, owns_bus=owns, send_errors="count", listeners=listeners)
        actuator = ActuatorDriver(node, aprof, motor_id=config.actuator.motor_id,
                                  reply_timeout_s=config.actuator.reply_timeout_s)
        drivers = {k: SensorDriver(node, p) if p is not None else None
                   for k, p in sprofs.items()}
        rec = SessionRecorder(SESSION_COLUMNS) if record else None
        return cls(node=node, actuator=actuator, interaction=drivers["interaction"],
                   foot=drivers["foot"], imu=drivers["imu"], safe=safe, generator=generator,
                   reply_timeout_s=config.enable.reply_timeout_s,
                   attempts=config.enable.attempts,
                   enable_timeout_s=config.enable.timeout_s, recovery=recovery, recorder=rec,
                   lever_arm_m=config.reference.lever_arm_m,
                   interaction_sign=config.reference.interaction_sign)

    # ------------------------------------------------------------------ state
    @property
    def state(self) -> str:
        """The safety state's value (``disabled``, ``enabling``, ``active``, ...)."""
        return str(self.monitor.state.value)

    def _note_fault(self, reason: str, t_s: float) -> None:
        self.faults.append(FaultRecord(reason, t_s))
        if self.first_fault_t_s is None:
            self.first_fault_t_s = t_s

    # ------------------------------------------------------------------ reading
    def _read(self, now_s: float) -> None:
        inp = self.inputs
        m = self.m
        node = self.node
        try:
            if self.threaded:
                node.check()  # the reader thread has dispatched the frames already
            else:
                node.poll(now_s)
        except HardwareError:
            self.counters.rx_errors += 1
            self._bus_error = True
        if node.bus_off:
            self._bus_error = True
        q, qd = inp.q, inp.qd
        k = self._knee_idx
        act = self.actuator
        a = act.latest  # an ActuatorState
        if a is not None:
            p = q[k] = a.p_rad
            v = qd[k] = a.v_rad_s
            inp.actuator_t_s = a.rx_time_s
            temp = a.temperature_c
            inp.actuator_temperature_c = temp if temp is not None else 25.0
            inp.actuator_error = bool(a.error_code) or bool(act.over_temperature)
            m.knee_rad = p
            m.knee_rad_s = v
        else:
            q[k] = math.nan
            qd[k] = math.nan
            inp.actuator_t_s = -math.inf
            m.knee_rad = m.knee_rad_s = math.nan
        drv = self.interaction
        s = drv.latest  # a SensorSample
        # a frame the driver rejected this tick (wrong length, the "not available" code,
        # out of range) means the sensor is sending invalid data NOW: NaN, not the last value
        mal = drv.counters.malformed
        rejected = mal != self._int_malformed
        self._int_malformed = mal
        if s is not None:
            flags = s.flags
            bad = rejected or (bool(flags) and ("amplifier_fault" in flags
                                                or "overload" in flags))
            i = self._torque_signal_pos
            tau_i = math.nan if bad or i < 0 else s.values[i]
            inp.interaction_nm[0] = self._qp_sign * tau_i
            inp.interaction_t_s = s.rx_time_s
            m.interaction_torque_nm = tau_i
        else:
            inp.interaction_nm[0] = math.nan
            inp.interaction_t_s = -math.inf
            m.interaction_torque_nm = math.nan
        h = self._hip_idx
        if self.imu is not None and h >= 0:
            drv = self.imu
            s = drv.latest
            mal = drv.counters.malformed
            rejected = mal != self._imu_malformed
            self._imu_malformed = mal
            if s is not None and "sensor_fault" not in s.flags and not rejected:
                vals = s.values
                i, j = self._hip_signal_pos
                q[h] = vals[i] if i >= 0 else math.nan
                qd[h] = vals[j] if j >= 0 else math.nan
                inp.imu_t_s = s.rx_time_s
            else:
                q[h] = math.nan if s is not None else 0.0
                qd[h] = math.nan if s is not None else 0.0
                inp.imu_t_s = s.rx_time_s if s is not None else -math.inf
            m.hip_rad = q[h]
            m.hip_rad_s = qd[h]
        if self.foot is not None:
            s = self.foot.latest
            if s is not None and "sensor_fault" not in s.flags:
                vals = s.values
                i, j = self._foot_signal_pos
                m.heel_force_n = vals[i] if i >= 0 else math.nan
                m.toe_force_n = vals[j] if j >= 0 else math.nan
                inp.foot_t_s = s.rx_time_s
            else:
                m.heel_force_n = m.toe_force_n = math.nan
                inp.foot_t_s = s.rx_time_s if s is not None else -math.inf
        inp.bus_error = self._bus_error

    # ------------------------------------------------------------------ the tick
    def tick(self, t_s: float, dt_s: float) -> None:
        """One control period at ``t_s`` (s); see the module docstring for the order."""
        self.counters.ticks += 1
        self._read(t_s)
        if self.phase.name == "entering":
            self._enter_step(t_s)
        ref = self._reference(t_s, dt_s)
        tau = self.safe.step(t_s, self.inputs)[0]
        self._after_safety(t_s, tau)
        self._send(t_s, tau)
        if self.recorder is not None:
            self._record(t_s, ref)

    def _reference(self, t_s: float, dt_s: float) -> Reference | None:
        inp = self.inputs  # the knee reference: q_ref, qd_ref, qdd_ref
        if self.phase.name not in ("running", "stopping"):
            # not enabled: hold the measured knee as the reference (no torque is allowed)
            q = inp.q[self._knee_idx]
            inp.q_ref[0] = q if math.isfinite(q) else 0.0
            inp.qd_ref[0] = 0.0
            inp.qdd_ref[0] = 0.0
            return None
        ref = self.generator.update(t_s, dt_s, self.m)
        self.last_ref = ref
        if ref.valid and ref.finite:
            inp.q_ref[0] = ref.q_rad
            inp.qd_ref[0] = ref.qd_rad_s
            inp.qdd_ref[0] = ref.qdd_rad_s2
        else:
            self.counters.reference_invalid += 1
            inp.q_ref[0] = math.nan  # the safety layer latches NON_FINITE_INPUT: zero torque
            inp.qd_ref[0] = math.nan
            inp.qdd_ref[0] = math.nan
        self._last_strike = ref.heel_strike
        return ref

    def _after_safety(self, t_s: float, tau: float) -> None:
        mon = self.monitor
        st = mon.state_name
        if st == "fault":
            for r in sorted(mon.faults, key=_FAULT_ORDER.index):
                name = r.value
                if name not in self._latched:
                    self._latched.add(name)
                    self._note_fault(name, t_s)
            if self.first_zero_after_fault_t_s is None and abs(tau) <= 1e-9:
                self.first_zero_after_fault_t_s = t_s
        elif self._latched:
            self._latched.clear()
        if st == "active" and self.enabled_t_s is None:
            self.enabled_t_s = t_s
        self._prev_state = st
        if st == "fault" and self.recovery.auto_reenable:
            self._maybe_reenable(t_s)

    def _maybe_reenable(self, t_s: float) -> None:
        if self.counters.reenables >= self.recovery.max_reenables:
            return
        # only an actuator-only dropout (a reboot, a brown-out) is recovered automatically;
        # anything else (a silent bus, a sensor, a limit) stays latched until reset
        if not self._latched <= _REENABLE_FAULTS:
            return
        fresh = self.actuator.latest is not None and not self.actuator.is_stale(
            t_s, self.monitor.config.actuator_timeout_s) and not self.inputs.actuator_error
        if not fresh:
            self._fresh_since = math.nan
            return
        if math.isnan(self._fresh_since):
            self._fresh_since = t_s
            return
        if t_s - self._fresh_since < self.recovery.settle_s:
            return
        if self.safe.reset(t_s):
            self.counters.reenables += 1
            self._fresh_since = math.nan
            self._begin_enable(t_s)

    def _send(self, t_s: float, tau: float) -> None:
        lim = self._cmd_limit
        if not math.isfinite(tau):  # cannot happen (the monitor's output is finite): belt
            tau = 0.0
        cmd = lim if tau > lim else (-lim if tau < -lim else tau)
        self.last_tau_nm = cmd
        a = abs(cmd)
        c = self.counters
        if a > c.max_abs_torque_nm:
            c.max_abs_torque_nm = a
        if a > self._tau_max + 1e-12:
            c.torque_limit_violations += 1
        if not self.actuator.motor_mode:
            return
        try:
            ok = self.actuator.command_torque(t_s, cmd)  # p = v = kp = kd = 0
        except HardwareError:
            ok = False
        if ok:
            c.commands_sent += 1
            self._tx_fail_streak = 0
        else:
            c.commands_failed += 1
            self._tx_fail_streak += 1
            if self._tx_fail_streak >= 3:
                self._bus_error = True

    def _record(self, t_s: float, ref: Reference | None) -> None:
        rec = self.recorder
        if rec is None:
            return
        k = self._knee_idx
        inp = self.inputs
        q = inp.q[k]
        q_ref = inp.q_ref[0]
        m = self.m
        ti = m.interaction_torque_nm
        mon = self.monitor
        strike = 1.0 if (ref is not None and ref.heel_strike) else 0.0
        a = self.actuator.latest
        h = self._hip_idx
        # one row of SESSION_COLUMNS, in order
        rec.append((
            t_s,
            q * DEG_PER_RAD,
            q_ref * DEG_PER_RAD,
            self.interaction_sign * ti / self.lever_arm_m,
            strike,
            strike,
            q_ref * DEG_PER_RAD,
            inp.qd_ref[0] * DEG_PER_RAD,
            inp.qd[k] * DEG_PER_RAD,
            inp.q[h] * DEG_PER_RAD if h >= 0 else math.nan,
            ti,
            self.last_tau_nm,
            a.tau_nm if a is not None else math.nan,
            mon.limits_nm(t_s)[0],
            m.heel_force_n,
            ref.phase_rad if ref is not None else math.nan,
            _SAFETY_CODE.get(mon.state_name, -1),
            (t_s - a.rx_time_s) * 1e3 if a is not None else math.nan,
        ))

    # ------------------------------------------------------------------ enable / stop
    def start(self, t_s: float) -> None:
        """Begin the enable sequence (the next ticks send motor mode and wait for the reply)."""
        self._begin_enable(t_s)

    def _begin_enable(self, t_s: float) -> None:
        ph = self.phase
        ph.name = "entering"
        ph.attempts = 0
        ph.t_sent = -math.inf
        ph.t_first_sent = math.inf
        ph.t_begin = math.nan  # set by the first enable tick (the loop's set-up may take ms)
        ph.waiting = ()
        ph.detail = ""
        self._bus_error = False
        self._tx_fail_streak = 0

    def _not_ready(self, t_s: float) -> tuple[str, ...]:
        """The configured devices that are not ready at ``t_s`` (module docstring)."""
        cfg = self.monitor.config
        out: list[str] = []
        act = self.actuator
        a = act.latest
        if (a is None or not a.rx_time_s > self.phase.t_first_sent
                or not abs(t_s - a.rx_time_s) <= cfg.actuator_timeout_s):
            out.append(f"actuator {act.profile.name} (id {act.motor_id})")
        for role, timeout in (("interaction", cfg.interaction_timeout_s),
                              ("imu", cfg.imu_timeout_s), ("foot", cfg.foot_timeout_s)):
            drv = getattr(self, role)
            if drv is None:
                continue
            st = drv.latest  # a SensorSample
            if st is None or (timeout is not None and not abs(t_s - st.rx_time_s) <= timeout):
                out.append(f"{role} sensor {drv.profile.name}")
        return tuple(out)

    def _enter_step(self, t_s: float) -> None:
        ph = self.phase
        if math.isnan(ph.t_begin):
            ph.t_begin = t_s
            self.startup = StartupReport(begin_t_s=t_s)
        a = self.actuator.latest
        answered = a is not None and a.rx_time_s > ph.t_first_sent
        if not answered and ph.attempts < self.attempts and (
                ph.attempts == 0 or t_s - ph.t_sent > self.reply_timeout_s):
            ph.attempts += 1
            self.counters.enable_attempts += 1
            if self.actuator.enter_motor_mode(t_s):
                ph.t_sent = t_s
                if ph.t_first_sent == math.inf:
                    ph.t_first_sent = t_s
        waiting = ph.waiting = self._not_ready(t_s)
        if not waiting:
            # every device answered and is fresh: start the reference on the measured knee,
            # then enable (refused while a condition of the last step holds: next tick)
            self.generator.reset(t_s, self.m)
            if self.monitor.enable(t_s):
                self.safe.controller.reset()
                ph.name = "running"
                self.startup.ready_t_s = t_s
                return
        if t_s - ph.t_begin > self.enable_timeout_s:
            ph.name = "failed"
            self.startup.not_ready = waiting
            if waiting:
                ph.detail = (f"not ready within enable.timeout_s = {self.enable_timeout_s:g} s"
                             f" (enter motor mode sent {ph.attempts}x): no answer from "
                             + ", ".join(waiting))
            else:
                reasons = ", ".join(sorted(r.value for r in self.monitor.refused_reasons))
                ph.detail = (f"safety refused to enable within enable.timeout_s = "
                             f"{self.enable_timeout_s:g} s: {reasons or 'unknown'}")

    @property
    def enable_failed(self) -> str | None:
        """Why the last enable sequence gave up (None while it has not; kept through the stop
        sequence, cleared by a new enable sequence)."""
        return self.phase.detail or None

    def stop_sequence(self, clock: Any, period_s: float, *, abort: Any = None) -> dict[str, Any]:
        """Fade out, then exit motor mode (waiting for the reply). Runs ticks on ``clock``.

        Parameters
        ----------
        clock:
            The loop's clock (the same one: in lockstep it drives the bench on).
        period_s:
            Tick period (s).
        abort:
            Callable returning True to skip the fade (a second signal).
        """
        t = clock.now()
        out: dict[str, Any] = {"faded": False, "exit_sent": False, "exit_acknowledged": False}
        mon = self.monitor
        self.phase.name = "stopping"
        mon.stop(t)
        fade = float(mon.config.fade_out_s)
        t_end = t + fade + 5 * period_s
        k = 1
        t0 = t
        while mon.state.value == "safe_stop" and t < t_end:
            if abort is not None and abort():
                break
            clock.sleep_until(t0 + k * period_s)
            t = clock.now()
            self.tick(t, period_s)
            k += 1
        out["faded"] = mon.state.value != "safe_stop"
        # zero torque, then exit motor mode until acknowledged (or time out)
        t = clock.now()
        if self.actuator.motor_mode:
            try:
                self.actuator.command(t, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0, tau_ff_nm=0.0)
            except HardwareError:
                pass
        self.last_tau_nm = 0.0
        self.phase.name = "exiting"
        deadline = t + self.reply_timeout_s
        sent_at = -math.inf
        k = 1
        t0 = t
        while t <= deadline:
            if sent_at == -math.inf or t - sent_at > 0.02:
                try:
                    if self.actuator.exit_motor_mode(t):
                        out["exit_sent"] = True
                        sent_at = t
                except HardwareError:
                    pass
            clock.sleep_until(t0 + k * period_s)
            k += 1
            t = clock.now()
            try:
                if self.threaded:
                    self.node.check()
                else:
                    self.node.poll(t)
            except HardwareError:
                pass
            a = self.actuator.state
            if sent_at > -math.inf and a is not None and a.rx_time_s > sent_at:
                out["exit_acknowledged"] = True
                break
        self.phase.name = "done"
        return out

    # ------------------------------------------------------------------ reporting
    def summary(self) -> dict[str, Any]:
        c = self.counters
        a = self.actuator.counters
        n = self.node.counters
        return {
            "final_state": self.state,
            "faults_detected": [f.to_dict() for f in self.faults],
            "ticks": c.ticks,
            "commands_sent": c.commands_sent,
            "commands_failed": c.commands_failed,
            "enable_attempts": c.enable_attempts,
            "reenables": c.reenables,
            "torque_limit_nm": self._tau_max,
            "command_limit_nm": self._cmd_limit,
            "max_abs_torque_nm": c.max_abs_torque_nm,
            "torque_limit_violations": c.torque_limit_violations,
            "reference_invalid_ticks": c.reference_invalid,
            "frames_sent": n.tx_frames,
            "frames_received": n.rx_frames,
            "replies": a.replies,
            "dropped_replies": a.dropped_replies,
            "interaction_frames_lost": self.interaction.counters.lost_frames,
            "controller": {
                "solved": self.safe.controller.stats.solved,
                "fallbacks": self.safe.controller.stats.fallbacks,
            },
            "reference": self.generator.summary(),
            "startup": self.startup.to_dict(),
        }

    def use_reader_thread(self, clock: Any) -> None:
        """Real time: receive in the node's reader thread (frames stamped with ``clock()``)
        instead of polling at the start of every tick, so decoding the replies and sensor
        frames happens while the loop waits, not inside the tick's deadline.

        Measured over udp_multicast (10 s): WORSE than polling (stale inputs, 20 % misses):
        the loop's spin-wait holds the GIL and, under SCHED_FIFO, the core. Not the default.
        """
        self.node.start(clock)
        self.threaded = True

    def close(self) -> None:
        if self.threaded:
            self.node.stop()
            self.threaded = False
        self.node.close()


def session_arrays(recorder: SessionRecorder) -> dict[str, np.ndarray]:
    """The recorder's columns (the session's trial CSV, :mod:`exo_codmp.runtime.stream`)."""
    return recorder.column_dict()
