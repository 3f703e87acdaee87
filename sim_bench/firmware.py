"""Emulated MIT-mode actuator firmware (Cheetah lineage, bgkatz/motorcontrol), driven by a profile.

The emulator speaks through the same codec object as the host drivers
(``exo_codmp.hw.codec.ActuatorCodec``: ``command_fields`` for what it receives, ``reply_data``
for what it sends), so the profile's
ids, field layout, float/uint convention, reply length, byte 6/7 meaning and axis direction are
honoured byte for byte. Values inside the emulator are SI in the exoskeleton's joint convention
(the codec applies ``wire = axis_direction * si``), so the host sees the profile's sign.

Behaviour (``docs/bench.md`` has the sources):

- It answers EVERY frame addressed to it (command id of its motor id) with one state reply of
  ``reply.dlc`` bytes: command frames, the three special frames, and frames of a wrong length
  (counted in ``counters.malformed``, setpoints untouched). Frames for other ids are ignored.
- Enter motor mode (``..FC``) arms the controller; exit (``..FD``) disarms it and zeroes the
  setpoints. Command frames outside motor mode are answered but not applied.
- Set zero (``..FE``): the current output position becomes 0; the reply to that frame already
  carries the new zero, then the firmware is SILENT (frames ignored, no replies, no torque) for
  ``timing.zero_blackout_s`` (writing the offset to flash).
- Firmware loop: 40 kHz (25 us, ``FIRMWARE_DT_S``). Per loop cycle the feed-forward torque is
  filtered ``t_ff_f = 0.9 t_ff_f + 0.1 t_ff`` (exact: over a step of n cycles with a constant
  command, ``t_ff_f <- 0.9^n t_ff_f + (1 - 0.9^n) t_ff``); the impedance law
  ``tau = kp (p_des - p) + kd (v_des - v) + t_ff_f`` is evaluated once per step with the state
  at the start of the step (zero-order hold over the plant's internal step), then saturated to
  the profile's torque range (wire frame) and, when the reply carries current, to
  ``current_range_a * torque_constant * gear_ratio``.
- Command watchdog ("CAN timeout"): after ``FirmwareParams.command_timeout_s`` without a
  command frame, setpoints and gains are zeroed (the filtered feed-forward then decays to 0).
  It is a per-unit setting: ``None`` (default) takes the profile's ``timing.command_timeout_s``
  (25 ms, the Cheetah-lineage source default); ``0`` turns it OFF, as on a CubeMars unit
  reported to ship with its CAN timeout at 0: the last command's torque then stays applied
  for as long as no frame comes (``exo-codmp sim actuator|leg --firmware-timeout 0``).
- Temperature: first-order thermal model of the winding,
  ``C dT/dt = I^2 R - (T - T_amb) / R_th`` with ``I = |tau_wire| / (k_t * gear_ratio)``. Above
  ``reply.over_temperature_c`` the firmware reports error code 1 (over-temperature) and applies
  no torque until it has cooled 10 K below the threshold.
- Reboot (fault ``actuator_reboot``): :meth:`power_off` makes it silent with no torque;
  :meth:`power_on` boots a fresh firmware (motor mode off, setpoints, filter and error zero).
  The zero offset survives (it is in flash); the temperature survives (it is physical).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import can
from mypy_extensions import mypyc_attr

from exo_codmp.errors import InputError
from exo_codmp.hw.codec import ActuatorCodec, SpecialKind
from exo_codmp.hw.profiles import ActuatorProfile
from sim_bench.transports import message

__all__ = ["FIRMWARE_DT_S", "ActuatorEmulator", "FirmwareCounters", "FirmwareParams"]

#: One firmware control-loop cycle (s): 40 kHz, as in bgkatz/motorcontrol.
FIRMWARE_DT_S = 25e-6
_FILTER_KEEP = 0.9
ERROR_OVER_TEMPERATURE = 1


@mypyc_attr(native_class=False)  # a config: its own checks name the key
@dataclass(frozen=True)
class FirmwareParams:
    """Physical parameters the profile does not carry (assumed values; docs/bench.md)."""

    ambient_c: float = 25.0
    winding_resistance_ohm: float = 0.17
    thermal_resistance_k_w: float = 2.0
    thermal_capacity_j_k: float = 150.0
    bus_voltage_v: float = 24.0
    output_inertia_kgm2: float = 6.0e-5 * 81.0   # rotor inertia * gear_ratio^2 (standalone)
    friction_viscous_nms_rad: float = 0.05
    friction_coulomb_nm: float = 0.15
    firmware_dt_s: float = FIRMWARE_DT_S
    #: The unit's command watchdog (s): None = the profile's ``timing.command_timeout_s``,
    #: 0 = off (a unit fresh from the factory, reportedly)
    command_timeout_s: float | None = None

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if name == "command_timeout_s" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                    math.isfinite(value)):
                raise InputError(f"must be a finite number, got {value!r}", key=name)
            if name != "ambient_c" and value < 0:
                raise InputError("must be >= 0", key=name)
        for name in ("thermal_resistance_k_w", "thermal_capacity_j_k", "output_inertia_kgm2",
                     "firmware_dt_s"):
            if getattr(self, name) <= 0:
                raise InputError("must be > 0", key=name)


@dataclass
class FirmwareCounters:
    frames_rx: int = 0
    replies: int = 0
    commands: int = 0
    commands_ignored: int = 0
    special: int = 0
    malformed: int = 0
    ignored_silent: int = 0
    timeouts: int = 0


class ActuatorEmulator:
    """One emulated actuator.

    Parameters
    ----------
    profile:
        An ``ActuatorProfile`` (``exo_codmp.hw.load_actuator_profile``).
    motor_id:
        The CAN motor id (default: the profile's).
    params:
        :class:`FirmwareParams`.

    The two entry points: :meth:`on_frame` (a frame from the bus -> the replies to send) and
    :meth:`step` / :meth:`output_torque` (advance the firmware and the output by ``dt_s``).
    """

    def __init__(self, profile: ActuatorProfile, motor_id: int | None = None,
                 params: FirmwareParams | None = None) -> None:
        self.profile = profile
        self.motor_id = profile.default_motor_id if motor_id is None else int(motor_id)
        if not 0 <= self.motor_id <= 0xFF:
            raise InputError(f"motor id must be 0..255, got {self.motor_id}", key="motor_id")
        self.params = params or FirmwareParams()
        #: the profile's codec (the device side of both directions), built once
        self.codec = codec = ActuatorCodec(profile)
        self.command_id = codec.command_id(self.motor_id)
        lo, hi = profile.t_range_nm
        if profile.current_range_a is not None:
            k = profile.torque_constant_nm_per_a * profile.gear_ratio
            lo = max(lo, profile.current_range_a[0] * k)
            hi = min(hi, profile.current_range_a[1] * k)
        self.torque_range_wire_nm = (lo, hi)
        self.counters = FirmwareCounters()
        # per-profile constants of the hot path (the profile and params are frozen)
        self._reply_id = codec.reply_id(self.motor_id)
        self._reply_ext = profile.reply_extended
        self._command_ext = profile.command_extended
        tmo = self.params.command_timeout_s
        #: the firmware watchdog in force (s); 0: off
        self.command_timeout_s = profile.command_timeout_s if tmo is None else float(tmo)
        self._command_timeout_s = self.command_timeout_s if self.command_timeout_s > 0 \
            else math.inf
        self._direction = profile.axis_direction
        self._amps_div = profile.torque_constant_nm_per_a * profile.gear_ratio
        self._over_c = profile.over_temperature_c
        self._bus_voltage_v = self.params.bus_voltage_v
        self._keep_dt = math.nan
        self._keep = 1.0
        self.t_s = 0.0
        self.theta_rad = 0.0        # output angle, joint frame, absolute (encoder)
        self.omega_rad_s = 0.0
        self.zero_offset_rad = 0.0
        self.temperature_c = self.params.ambient_c
        self.powered = True
        self.injected_error = 0
        self._boot()

    # -- state -------------------------------------------------------------------------------
    def _boot(self) -> None:
        self.motor_mode = False
        self.p_des = self.v_des = self.kp = self.kd = self.t_ff = 0.0
        self.t_ff_filtered = 0.0
        self.tau_nm = 0.0
        self.last_command_s = -math.inf
        self.blackout_until_s = -math.inf
        self.over_temperature = False
        self.timed_out = False

    @property
    def position_rad(self) -> float:
        """Position the firmware reports (joint frame, relative to the last zero)."""
        return self.theta_rad - self.zero_offset_rad

    @property
    def error_code(self) -> int:
        if self.injected_error:
            return self.injected_error
        return ERROR_OVER_TEMPERATURE if self.over_temperature else 0

    def silent(self, now_s: float) -> bool:
        return (not self.powered) or now_s < self.blackout_until_s

    def power_off(self) -> None:
        """Lose power (reboot fault): silent, no torque."""
        self.powered = False
        self.tau_nm = 0.0

    def power_on(self) -> None:
        """Boot a fresh firmware: motor mode off, setpoints, filter and errors cleared."""
        self.powered = True
        self._boot()

    def set_kinematics(self, theta_rad: float, omega_rad_s: float) -> None:
        """Output angle/velocity from an external plant (joint frame, absolute)."""
        self.theta_rad = float(theta_rad)
        self.omega_rad_s = float(omega_rad_s)

    # -- CAN ---------------------------------------------------------------------------------
    def reply(self, now_s: float) -> can.Message:
        """The state reply as the profile encodes it."""
        self.counters.replies += 1
        data = self.codec.reply_data(
            self.motor_id, self.theta_rad - self.zero_offset_rad, self.omega_rad_s,
            self.tau_nm, self.temperature_c,
            self.injected_error or (ERROR_OVER_TEMPERATURE if self.over_temperature else 0),
            self._bus_voltage_v)  # the position: self.position_rad; the code: self.error_code
        return message(now_s, self._reply_id, self._reply_ext, False, False, None,
                       len(data), data)

    def addressed(self, msg: can.Message) -> bool:
        return (not msg.is_error_frame and not msg.is_remote_frame
                and msg.arbitration_id == self.command_id
                and bool(msg.is_extended_id) == self.profile.command_extended)

    def on_frame(self, msg: can.Message, now_s: float) -> list[can.Message]:
        """Handle one received frame at ``now_s``; return the frames to send (0 or 1 reply)."""
        reply = self.reply_to(msg, now_s)
        return [] if reply is None else [reply]

    def reply_to(self, msg: can.Message, now_s: float) -> can.Message | None:
        """:meth:`on_frame` with the reply itself (None: no reply)."""
        if (msg.arbitration_id != self.command_id or msg.is_error_frame
                or msg.is_remote_frame or bool(msg.is_extended_id) != self._command_ext):
            return None  # not addressed to it
        self.counters.frames_rx += 1
        if not self.powered or now_s < self.blackout_until_s:  # self.silent(now_s)
            self.counters.ignored_silent += 1
            return None
        data = bytes(msg.data)
        if len(data) != 8:
            self.counters.malformed += 1
            return self.reply(now_s)
        cmd = self.codec.command_fields(data)
        if not isinstance(cmd, SpecialKind):
            if not self.motor_mode:
                self.counters.commands_ignored += 1
            else:
                self.counters.commands += 1
                self.p_des, self.v_des, self.kp, self.kd, self.t_ff = cmd
                self.last_command_s = now_s
                self.timed_out = False
            return self.reply(now_s)
        self.counters.special += 1
        if cmd is SpecialKind.ENTER:
            if not self.motor_mode:
                self.last_command_s = now_s  # the watchdog counts from entering
            self.motor_mode = True
        elif cmd is SpecialKind.EXIT:
            self.motor_mode = False
            self.p_des = self.v_des = self.kp = self.kd = self.t_ff = 0.0
            self.tau_nm = 0.0
        else:  # ZERO
            self.zero_offset_rad = self.theta_rad
            out = self.reply(now_s)
            self.blackout_until_s = now_s + self.profile.zero_blackout_s
            self.tau_nm = 0.0
            return out
        return self.reply(now_s)

    # -- firmware loop -----------------------------------------------------------------------
    def output_torque(self, dt_s: float) -> float:
        """Advance the firmware by ``dt_s`` from ``self.t_s`` and return the output torque
        (N m, joint frame) it applies over that step (state from :meth:`set_kinematics`)."""
        t_end = self.t_s + dt_s
        tau = 0.0
        if self.powered and self.t_s >= self.blackout_until_s and self.motor_mode:
            if (not self.timed_out and self.t_s - self.last_command_s
                    > self._command_timeout_s):
                self.p_des = self.v_des = self.kp = self.kd = self.t_ff = 0.0
                self.timed_out = True
                self.counters.timeouts += 1
            if dt_s != self._keep_dt:  # the filter factor 0.9^cycles, per step length
                self._keep_dt = dt_s
                self._keep = _FILTER_KEEP ** (dt_s / self.params.firmware_dt_s)
            keep = self._keep
            # Zero-order hold: the torque at the start of the step, then the filter advances.
            tau = (self.kp * (self.p_des - (self.theta_rad - self.zero_offset_rad))
                   + self.kd * (self.v_des - self.omega_rad_s) + self.t_ff_filtered)
            self.t_ff_filtered = keep * self.t_ff_filtered + (1.0 - keep) * self.t_ff
            d = self._direction
            lo, hi = self.torque_range_wire_nm
            x = d * tau
            x = x if x > lo else lo  # max(lo, x)
            tau = d * (x if x < hi else hi)  # d * min(hi, max(lo, d * tau))
            if self.over_temperature or self.injected_error:
                tau = 0.0
        elif not self.motor_mode:
            self.t_ff_filtered = 0.0
        self.tau_nm = tau
        # the winding temperature: C dT/dt = I^2 R - (T - T_amb) / R_th
        prm = self.params
        amps = abs(tau) / self._amps_div
        heat = amps * amps * prm.winding_resistance_ohm
        temp = self.temperature_c
        cool = (temp - prm.ambient_c) / prm.thermal_resistance_k_w
        self.temperature_c = temp = temp + dt_s * (heat - cool) / prm.thermal_capacity_j_k
        if temp > self._over_c:
            self.over_temperature = True
        elif temp < self._over_c - 10.0:
            self.over_temperature = False
        self.t_s = t_end
        return tau

    def step(self, dt_s: float, load_torque: float = 0.0) -> float:
        """Standalone output: rotor + gearbox inertia, friction and an external load torque
        (N m, joint frame). Semi-implicit Euler. Returns the motor torque applied."""
        prm = self.params
        tau = self.output_torque(dt_s)
        w = self.omega_rad_s
        friction = -prm.friction_viscous_nms_rad * w - prm.friction_coulomb_nm * math.tanh(w / 0.05)
        acc = (tau + load_torque + friction) / prm.output_inertia_kgm2
        self.omega_rad_s = w + dt_s * acc
        self.theta_rad += dt_s * self.omega_rad_s
        return tau
