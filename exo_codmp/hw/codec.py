"""Pure CAN codec: SI values <-> frame bytes, driven entirely by a profile. No I/O, no clock.

Actuator frames follow the CubeMars/T-Motor MIT protocol (``docs/can-profiles.md``): special
frames ``FF FF FF FF FF FF FF FC/FD/FE`` (enter motor mode, exit, set zero), an 8-byte command
``[p 16][v 12][kp 12][kd 12][t 12]`` (or the V3 Kp-first order) big-endian MSB first, and a
6/7/8-byte reply ``[id 8][p 16][v 12][t 12]`` + optional byte 6 (temperature or bus voltage)
and byte 7 (error code).

Float/uint conventions (``command.float_convention``; they differ by at most 1 LSB), for a
field of ``n`` bits over ``[lo, hi]`` with ``span = hi - lo``:

- ``cheetah``: ``u = floor((x - lo) * (2**n - 1) / span)`` after clamping to ``[lo, hi]``;
  decode ``u * span / (2**n - 1) + lo`` (bgkatz/motorcontrol ``math_ops.c``);
- ``tmotor``: ``u = floor((x - lo) * 2**n / span)``, x clamped to ``[lo, hi - 2 * span / 2**n]``
  (largest code ``2**n - 2``); decode as cheetah (TMotorCANControl ``mit_can.py``);
- ``dbc``: ``u = round((x - lo) / (span / (2**n - 1)))``; decode as cheetah (what a DBC with
  ``factor = span / (2**n - 1)``, ``offset = lo`` gives in cantools).

Axis direction: ``wire = axis_direction * si`` for position, velocity and torque; gains are
unsigned. Ranges in a profile are wire ranges.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, TypeVar, cast

from exo_codmp.errors import ExoCodmpError, InputError
from exo_codmp.hw.profiles import (
    COMMAND_LAYOUTS,
    REPLY_LAYOUTS,
    ActuatorProfile,
    SensorProfile,
    SignalSpec,
)

if TYPE_CHECKING:
    import can

__all__ = [
    "SPECIAL_PAYLOADS",
    "CommandRangeError",
    "Frame",
    "FrameError",
    "MotorCommand",
    "MotorReply",
    "SensorReading",
    "SpecialCommand",
    "SpecialKind",
    "command_id",
    "float_to_uint",
    "make_command",
    "make_enter_motor_mode",
    "make_exit_motor_mode",
    "make_reply",
    "make_sensor_frame",
    "make_set_zero",
    "parse_command",
    "parse_reply",
    "parse_sensor_frame",
    "reply_id",
    "uint_encoder",
    "uint_to_float",
]


class FrameError(ExoCodmpError, ValueError):
    """A frame that does not fit its profile (wrong length, id, motor id, or bad payload).

    ``reason`` is one of ``"dlc"``, ``"id"``, ``"motor_id"``, ``"range"``.
    """

    def __init__(self, message: str, *, reason: str) -> None:
        super().__init__(message)
        self.reason = reason


class CommandRangeError(InputError):
    """A setpoint that is NaN/inf, or out of range under ``out_of_range = "refuse"``."""


class SpecialKind(enum.Enum):
    ENTER = 0xFC
    EXIT = 0xFD
    ZERO = 0xFE


SPECIAL_PAYLOADS: dict[SpecialKind, bytes] = {
    k: b"\xff" * 7 + bytes([k.value]) for k in SpecialKind
}


@dataclass(frozen=True)
class Frame:
    """A classic CAN frame as built by the codec; ``clamped`` names fields that were clamped."""

    arbitration_id: int
    data: bytes
    is_extended_id: bool
    clamped: tuple[str, ...] = ()

    def to_message(self, timestamp: float = 0.0) -> can.Message:
        import can

        return can.Message(timestamp=timestamp, arbitration_id=self.arbitration_id,
                           is_extended_id=self.is_extended_id, data=self.data,
                           dlc=len(self.data))


@dataclass(frozen=True)
class MotorCommand:
    """A decoded command frame (SI, exoskeleton sign convention)."""

    motor_id: int
    p_rad: float
    v_rad_s: float
    kp: float
    kd: float
    tau_ff_nm: float


@dataclass(frozen=True)
class SpecialCommand:
    motor_id: int
    kind: SpecialKind


@dataclass(frozen=True)
class MotorReply:
    """A decoded state reply (SI, exoskeleton sign convention; output shaft)."""

    motor_id: int
    p_rad: float
    v_rad_s: float
    tau_nm: float
    temperature_c: float | None
    bus_voltage_v: float | None
    error_code: int | None
    error_name: str | None
    dlc: int


@dataclass(frozen=True)
class SensorReading:
    """A decoded sensor frame: ``values`` in SI by signal name, set status flags by name."""

    values: Mapping[str, float]
    flags: frozenset[str]
    counter: int | None


# --------------------------------------------------------------------------------------
# float <-> uint


def float_to_uint(x: float, lo: float, hi: float, bits: int, convention: str) -> int:
    """Encode ``x`` (already range-checked, finite) into an unsigned ``bits``-bit code."""
    span = hi - lo
    top = (1 << bits) - 1
    if convention == "cheetah":
        x = min(max(x, lo), hi)
        u = math.floor((x - lo) * top / span)
    elif convention == "tmotor":
        ratio = (1 << bits) / span
        x = min(max(x, lo), hi - 2.0 / ratio)
        u = math.floor((x - lo) * ratio)
    elif convention == "dbc":
        x = min(max(x, lo), hi)
        u = round((x - lo) / (span / top))
    else:  # pragma: no cover - profiles validate the name
        raise ValueError(f"unknown float convention {convention!r}")
    return min(max(u, 0), top)


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    """Decode an unsigned code (every convention decodes the same way)."""
    return u * (hi - lo) / ((1 << bits) - 1) + lo


def lsb(lo: float, hi: float, bits: int) -> float:
    """One code step of a field, in its unit."""
    return (hi - lo) / ((1 << bits) - 1)


# --------------------------------------------------------------------------------------
# ids


def command_id(profile: ActuatorProfile, motor_id: int | None = None) -> int:
    """Arbitration id of command and special frames: ``command_id_base + motor_id``."""
    mid = profile.default_motor_id if motor_id is None else motor_id
    return profile.command_id_base + mid


def reply_id(profile: ActuatorProfile, motor_id: int | None = None) -> int:
    """Arbitration id the replies of ``motor_id`` arrive on (``reply_id_mode``)."""
    mid = profile.default_motor_id if motor_id is None else motor_id
    if profile.reply_id_mode == "fixed":
        return profile.reply_id_base
    return profile.reply_id_base + mid


def _finite_float(x: object, key: str) -> float:
    """``x`` as a finite float, or :class:`CommandRangeError` naming ``key``: the one rule of
    every encoder's numeric inputs. A float or int is accepted (an int too large for a float
    is refused, not an OverflowError); ``bool``, ``None``, strings, complex and anything
    else are refused (``True`` is not a setpoint)."""
    if type(x) is float:
        v = x
    elif isinstance(x, bool) or not isinstance(x, (int, float)):
        raise CommandRangeError(f"must be a finite number, got {_short_repr(x)}", key=key)
    else:
        try:
            v = float(x)
        except OverflowError:
            raise CommandRangeError(f"must be a finite number, got an integer of "
                                    f"{int(x).bit_length()} bits", key=key) from None
    if not math.isfinite(v):
        raise CommandRangeError(f"must be a finite number, got {v!r}", key=key)
    return v


def _short_repr(x: object) -> str:
    r = repr(x)
    return r if len(r) <= 40 else r[:37] + "..."


def _check_motor_id(profile: ActuatorProfile, motor_id: int | None) -> int:
    mid = profile.default_motor_id if motor_id is None else motor_id
    if isinstance(mid, bool) or not isinstance(mid, int) or not 0 <= mid <= 0xFF:
        raise CommandRangeError(f"motor id must be an integer 0..255, got {mid!r}",
                                key="motor_id")
    return mid


# --------------------------------------------------------------------------------------
# bit packing


def _pack(fields: list[tuple[int, int]], nbytes: int) -> bytes:
    acc = 0
    nbits = 0
    for value, width in fields:
        acc = (acc << width) | (value & ((1 << width) - 1))
        nbits += width
    acc <<= nbytes * 8 - nbits
    return acc.to_bytes(nbytes, "big")


def _unpack(data: bytes, widths: list[int]) -> list[int]:
    acc = int.from_bytes(data, "big")
    total = len(data) * 8
    out = []
    pos = total
    for w in widths:
        pos -= w
        out.append((acc >> pos) & ((1 << w) - 1))
    return out


# --------------------------------------------------------------------------------------
# host side


def _special(profile: ActuatorProfile, kind: SpecialKind, motor_id: int | None) -> Frame:
    mid = _check_motor_id(profile, motor_id)
    return Frame(command_id(profile, mid), SPECIAL_PAYLOADS[kind], profile.command_extended)


def make_enter_motor_mode(profile: ActuatorProfile, motor_id: int | None = None) -> Frame:
    """``FF FF FF FF FF FF FF FC`` to the motor (it answers with a state reply)."""
    return _special(profile, SpecialKind.ENTER, motor_id)


def make_exit_motor_mode(profile: ActuatorProfile, motor_id: int | None = None) -> Frame:
    """``FF FF FF FF FF FF FF FD``."""
    return _special(profile, SpecialKind.EXIT, motor_id)


def make_set_zero(profile: ActuatorProfile, motor_id: int | None = None) -> Frame:
    """``FF FF FF FF FF FF FF FE``: current position becomes zero (then ``zero_blackout_s``)."""
    return _special(profile, SpecialKind.ZERO, motor_id)


_WIDTHS = {name: dict(layout) for name, layout in COMMAND_LAYOUTS.items()}
_FIELD_KEYS = {"p": "p_rad", "v": "v_rad_s", "kp": "kp", "kd": "kd", "t": "tau_ff_nm"}
_SPECIAL_SET = frozenset(SPECIAL_PAYLOADS.values())
_WIRE_ORDER = ("p", "v", "kp", "kd", "t")


def uint_encoder(lo: float, hi: float, bits: int, convention: str) -> Callable[[float], int]:
    """``float_to_uint(x, lo, hi, bits, convention)`` as a function of ``x`` alone, with the
    field's constants computed once: the same arithmetic in the same order, so the same code
    for every finite ``x`` (tested against ``float_to_uint``). ``x`` must be finite."""
    span = hi - lo
    top = (1 << bits) - 1
    floor = math.floor
    if convention == "cheetah":
        def enc(x: float) -> int:
            x = lo if x < lo else (hi if x > hi else x)
            u = floor((x - lo) * top / span)
            return 0 if u < 0 else (top if u > top else u)
    elif convention == "tmotor":
        ratio = (1 << bits) / span
        x_hi = hi - 2.0 / ratio

        def enc(x: float) -> int:
            x = lo if x < lo else (x_hi if x > x_hi else x)  # min(max(x, lo), x_hi)
            u = floor((x - lo) * ratio)
            return 0 if u < 0 else (top if u > top else u)
    elif convention == "dbc":
        step = span / top

        def enc(x: float) -> int:
            x = lo if x < lo else (hi if x > hi else x)
            u = round((x - lo) / step)
            return 0 if u < 0 else (top if u > top else u)
    else:  # pragma: no cover - profiles validate the name
        raise ValueError(f"unknown float convention {convention!r}")
    return enc


class _CommandPlan:
    """Per-profile constants of the command frame (built once per profile object)."""

    def __init__(self, profile: ActuatorProfile) -> None:
        widths = _WIDTHS[profile.command_layout]
        conv = profile.float_convention
        self.direction = profile.axis_direction
        #: the factor from the value given to the wire value, per field in the wire order
        #: (the axis direction for p, v and t; gains are unsigned)
        d = float(profile.axis_direction)
        self.signs = (d, d, 1.0, 1.0, d)
        self.refuse = profile.out_of_range == "refuse"
        self.name = profile.name
        self.extended = profile.command_extended
        self.id_base = profile.command_id_base
        # validation in the wire order p, v, kp, kd, t (which field an error names)
        self.fields = tuple(
            (name, _FIELD_KEYS[name], *profile.field_range(name),
             uint_encoder(*profile.field_range(name), widths[name], conv))
            for name in _WIRE_ORDER)
        shifts = {}
        pos = 64
        for name, width in COMMAND_LAYOUTS[profile.command_layout]:
            pos -= width
            shifts[name] = pos
        #: bit position of each field, in the wire order
        self.shifts = tuple(shifts[name] for name in _WIRE_ORDER)
        self.kd_shift = shifts["kd"]
        # torque-only commands (p = v = kp = kd = 0: the runtime's pure torque mode): the
        # four fixed fields encoded once (None if 0 is outside one of their ranges)
        zero = 0
        for (_n, _k, lo, hi, enc), shift in zip(self.fields[:4], self.shifts[:4],
                                               strict=True):
            if not lo <= 0.0 <= hi:
                zero = -1
                break
            zero |= enc(0.0) << shift
        self.zero_bits: int | None = zero if zero >= 0 else None
        _n, _k, self.t_lo, self.t_hi, self.t_enc = self.fields[4]
        self.t_shift = self.shifts[4]

    def torque_only_data(self, tau_ff_nm: object) -> bytes | None:
        """The bytes :func:`make_command` gives for ``p = v = kp = kd = 0`` and this torque
        (N·m), or None when only the general path can tell (a torque that is not a float,
        not finite or out of range; a frame that would alias a special payload)."""
        zero = self.zero_bits
        if zero is None or type(tau_ff_nm) is not float:
            return None
        x = self.direction * tau_ff_nm
        if not self.t_lo <= x <= self.t_hi:  # also false for NaN
            return None
        data = (zero | self.t_enc(x) << self.t_shift).to_bytes(8, "big")
        return None if data in _SPECIAL_SET else data


_P = TypeVar("_P")
_PLANS: dict[tuple[int, type], tuple[object, object]] = {}


def _plan(profile: object, kind: type[_P]) -> _P:
    """The ``kind`` plan of ``profile``, cached by object identity (profiles are frozen
    dataclasses: what a plan is computed from never changes)."""
    key = (id(profile), kind)
    hit = _PLANS.get(key)
    if hit is not None and hit[0] is profile:
        return cast(_P, hit[1])
    plan = kind(profile)  # type: ignore[call-arg]
    if len(_PLANS) > 512:  # many profiles made by tests: start over (plans are cheap)
        _PLANS.clear()
    _PLANS[key] = (profile, plan)
    return plan


def make_command(
    profile: ActuatorProfile,
    *,
    p_rad: object,
    v_rad_s: object,
    kp: object,
    kd: object,
    tau_ff_nm: object,
    motor_id: int | None = None,
) -> Frame:
    """Build an MIT command frame (8 bytes) from SI setpoints in the exoskeleton's convention.

    Parameters
    ----------
    p_rad, v_rad_s, tau_ff_nm:
        Output-shaft position (rad), velocity (rad/s) and feed-forward torque (N·m); the
        wire value is ``axis_direction`` times these.
    kp, kd:
        Stiffness (N·m/rad) and damping (N·m·s/rad), unsigned.

    Raises
    ------
    CommandRangeError
        A value is NaN/inf (always), or outside the profile's range when
        ``out_of_range = "refuse"``. With ``"clamp"`` it is clamped and listed in
        ``Frame.clamped``. A command whose bytes would equal a special frame (every field at
        its maximum, torque within 3 LSB of it) gets one LSB less damping (``"kd"`` in
        ``Frame.clamped``).

    Every value is checked on every call; the profile's ranges, bit positions and
    float/uint constants are computed once per profile object (``_CommandPlan``).
    """
    plan = _plan(profile, _CommandPlan)
    mid = _check_motor_id(profile, motor_id)
    clamped: list[str] | None = None
    acc = 0
    isf = math.isfinite
    # each value checked as given (before the axis direction is applied), in the wire order
    for (_name, key, lo, hi, enc), x, sign, shift in zip(
            plan.fields, (p_rad, v_rad_s, kp, kd, tau_ff_nm), plan.signs, plan.shifts,
            strict=True):
        if type(x) is not float or not isf(x):
            x = _finite_float(x, key)
        x = sign * x
        if not lo <= x <= hi:
            if plan.refuse:
                raise CommandRangeError(
                    f"{x:g} (wire) outside [{lo:g}, {hi:g}] of profile {plan.name!r}",
                    key=key)
            if clamped is None:
                clamped = []
            clamped.append(key)
            x = min(max(x, lo), hi)
        acc |= enc(float(x)) << shift
    data = acc.to_bytes(8, "big")
    if data in _SPECIAL_SET:
        # p, v, kp, kd all at their maximum code and t one to three codes below it would
        # read as enter/exit/zero on the motor: take one LSB off the damping instead.
        data = (acc - (1 << plan.kd_shift)).to_bytes(8, "big")
        if clamped is None:
            clamped = []
        clamped.append("kd")
    return Frame(plan.id_base + mid, data, plan.extended,
                 tuple(clamped) if clamped is not None else ())


def _decode_temperature(profile: ActuatorProfile, raw: int) -> float:
    if profile.temperature == "offset40":
        return float(raw) - 40.0
    return float(raw)


class _ReplyPlan:
    """Per-profile constants of the state reply (built once per profile object)."""

    def __init__(self, profile: ActuatorProfile) -> None:
        self.profile = profile
        self.accept = frozenset(profile.reply_accept_dlc)
        self.accept_list = list(profile.reply_accept_dlc)
        self.name = profile.name
        self.fixed = profile.reply_id_mode == "fixed"
        self.id_base = profile.reply_id_base
        shifts = []
        pos = 48
        for _, width in REPLY_LAYOUTS[profile.reply_layout]:
            pos -= width
            shifts.append((pos, (1 << width) - 1))
        self.shifts = tuple(shifts)
        self.d = profile.axis_direction
        # uint_to_float(u, lo, hi, bits) = u * (hi - lo) / ((1 << bits) - 1) + lo
        lo, hi = profile.p_range_rad
        self.p = (hi - lo, (1 << 16) - 1, lo)
        lo, hi = profile.v_range_rad_s
        self.v = (hi - lo, (1 << 12) - 1, lo)
        self.current = profile.current_range_a is not None
        lo, hi = profile.current_range_a if profile.current_range_a is not None \
            else profile.t_range_nm
        self.t = (hi - lo, (1 << 12) - 1, lo)
        self.kt = profile.torque_constant_nm_per_a
        self.gear = profile.gear_ratio
        self.temperature = n6 = profile.byte6 == "temperature"
        self.offset40 = profile.temperature == "offset40"
        self.voltage = (not n6 and profile.byte6 == "bus_voltage"
                        and profile.bus_voltage_range_v is not None)
        self.error = profile.byte7 == "error_code"
        self.error_codes = profile.error_codes
        #: ``decode(data, arbitration_id)`` -> the fields of :class:`MotorReply` but ``dlc``
        self.decode = _reply_decoder(self)


def _reply_decoder(plan: _ReplyPlan) -> Callable[[bytes | bytearray, int], tuple[
        int, float, float, float, float | None, float | None, int | None, str | None]]:
    """The reply decoder of a plan: its constants bound once (closure variables instead of
    attribute look-ups); the checks and the arithmetic of the generic decoder
    (``tests/hw/hw_codec_reference.py``), in the same order: the same values and errors
    (tested)."""
    accept, accept_list, pname = plan.accept, plan.accept_list, plan.name
    fixed, id_base = plan.fixed, plan.id_base
    (s0, m0), (s1, m1), (s2, m2), (s3, m3) = plan.shifts
    d = plan.d
    p_span, p_top, p_lo = plan.p
    v_span, v_top, v_lo = plan.v
    t_span, t_top, t_lo = plan.t
    current, kt, gear = plan.current, plan.kt, plan.gear
    temperature, offset40, voltage = plan.temperature, plan.offset40, plan.voltage
    v_range = plan.profile.bus_voltage_range_v
    error, codes = plan.error, plan.error_codes
    from_bytes = int.from_bytes

    def decode(data: bytes | bytearray, arbitration_id: int) -> tuple[
            int, float, float, float, float | None, float | None, int | None, str | None]:
        n = len(data)
        if n not in accept:
            raise FrameError(f"reply of {n} bytes; profile {pname!r} accepts "
                             f"{accept_list}", reason="dlc")
        if fixed:
            if arbitration_id != id_base:
                raise FrameError(f"reply id 0x{arbitration_id:X} != 0x{id_base:X}",
                                 reason="id")
        elif arbitration_id != id_base + data[0]:
            raise FrameError(f"reply id 0x{arbitration_id:X} does not match motor id "
                             f"{data[0]}", reason="id")
        acc = from_bytes(data[:6], "big")
        p = d * (((acc >> s1) & m1) * p_span / p_top + p_lo)
        v = d * (((acc >> s2) & m2) * v_span / v_top + v_lo)
        tu = (acc >> s3) & m3
        if current:
            i = tu * t_span / t_top + t_lo
            tau = d * i * kt * gear
        else:
            tau = d * (tu * t_span / t_top + t_lo)
        temp = volt = None
        code = name = None
        if n >= 7:
            if temperature:
                temp = float(data[6]) - 40.0 if offset40 else float(data[6])
            elif voltage and v_range is not None:
                volt = uint_to_float(data[6], *v_range, 8)
            if n >= 8 and error:
                code = data[7]
                name = codes.get(code)
                if name is None:
                    name = f"unknown_{code}"
        return (acc >> s0) & m0, p, v, tau, temp, volt, code, name

    return decode


def _decode_reply(plan: _ReplyPlan, data: bytes, arbitration_id: int) -> tuple[
        int, float, float, float, float | None, float | None, int | None, str | None, int]:
    """The fields of :class:`MotorReply`, in order (see :func:`parse_reply`)."""
    return (*plan.decode(data, arbitration_id), len(data))


def parse_reply(profile: ActuatorProfile, data: bytes, arbitration_id: int) -> MotorReply:
    """Decode a 6/7/8-byte state reply (any length in ``reply.accept_dlc``).

    Byte 6 is decoded only when the frame has it and the profile says what it is; likewise
    byte 7 (error code). Raises :class:`FrameError` for a length or arbitration id the
    profile does not allow. Byte 0 (motor id) is returned, not checked: the driver checks it.
    """
    return MotorReply(*_decode_reply(_plan(profile, _ReplyPlan), bytes(data), arbitration_id))


# --------------------------------------------------------------------------------------
# device side


def parse_command(profile: ActuatorProfile, arbitration_id: int,
                  data: bytes) -> MotorCommand | SpecialCommand:
    """Decode a frame the host sent to a motor (the firmware emulator's input).

    Recognises the three special frames first; otherwise decodes the command fields into SI
    values in the exoskeleton's convention. Raises :class:`FrameError` for a DLC other than
    8 or an id below ``command_id_base`` / beyond 255 motors.
    """
    data = bytes(data)
    mid = arbitration_id - profile.command_id_base
    if not 0 <= mid <= 0xFF:
        raise FrameError(f"id 0x{arbitration_id:X} is not a command id of {profile.name!r}",
                         reason="id")
    if len(data) != 8:
        raise FrameError(f"command of {len(data)} bytes, 8 expected", reason="dlc")
    for kind, payload in SPECIAL_PAYLOADS.items():
        if data == payload:
            return SpecialCommand(mid, kind)
    layout = COMMAND_LAYOUTS[profile.command_layout]
    codes = dict(zip([n for n, _ in layout], _unpack(data, [w for _, w in layout]),
                     strict=True))
    widths = dict(layout)
    val = {n: uint_to_float(codes[n], *profile.field_range(n), widths[n]) for n in codes}
    d = profile.axis_direction
    return MotorCommand(mid, d * val["p"], d * val["v"], val["kp"], val["kd"], d * val["t"])


def make_reply(
    profile: ActuatorProfile,
    *,
    motor_id: int,
    p_rad: object,
    v_rad_s: object,
    tau_nm: object,
    temperature_c: object = None,
    error_code: int = 0,
    bus_voltage_v: object = None,
) -> Frame:
    """Build the state reply a motor with this profile sends (``reply.dlc`` bytes).

    Values are clamped to the profile's ranges (a real firmware saturates too); NaN is a
    :class:`CommandRangeError`. ``temperature_c`` is required when byte 6 is a temperature,
    ``bus_voltage_v`` when it is the bus voltage.
    """
    mid = _check_motor_id(profile, motor_id)
    d = profile.axis_direction
    conv = profile.float_convention
    p_rad = _finite_float(p_rad, "p_rad")
    v_rad_s = _finite_float(v_rad_s, "v_rad_s")
    tau_nm = _finite_float(tau_nm, "tau_nm")
    pu = float_to_uint(d * p_rad, *profile.p_range_rad, 16, conv)
    vu = float_to_uint(d * v_rad_s, *profile.v_range_rad_s, 12, conv)
    if profile.current_range_a is not None:
        amps = d * tau_nm / (profile.torque_constant_nm_per_a * profile.gear_ratio)
        tu = float_to_uint(amps, *profile.current_range_a, 12, conv)
    else:
        tu = float_to_uint(d * tau_nm, *profile.t_range_nm, 12, conv)
    out = bytearray(_pack([(mid, 8), (pu, 16), (vu, 12), (tu, 12)], 6))
    if profile.reply_dlc >= 7:
        b6 = 0
        if profile.byte6 == "temperature":
            if temperature_c is None:
                raise CommandRangeError("a finite temperature is needed for byte 6",
                                        key="temperature_c")
            t = _finite_float(temperature_c, "temperature_c") + (
                40.0 if profile.temperature == "offset40" else 0.0)
            b6 = min(max(round(t), 0), 255)
        elif profile.byte6 == "bus_voltage" and profile.bus_voltage_range_v is not None:
            if bus_voltage_v is None:
                raise CommandRangeError("a finite bus voltage is needed for byte 6",
                                        key="bus_voltage_v")
            b6 = float_to_uint(_finite_float(bus_voltage_v, "bus_voltage_v"),
                               *profile.bus_voltage_range_v, 8, conv)
        out.append(b6)
    if profile.reply_dlc == 8:
        if isinstance(error_code, bool) or not isinstance(error_code, int) \
                or not 0 <= error_code <= 255:
            raise CommandRangeError(f"must be 0..255, got {error_code!r}", key="error_code")
        out.append(error_code if profile.byte7 == "error_code" else 0)
    return Frame(reply_id(profile, mid), bytes(out), profile.reply_extended)


# --------------------------------------------------------------------------------------
# sensors


def _sig_bytes(profile: SensorProfile, s: SignalSpec) -> tuple[int, int]:
    return s.start_byte, s.start_byte + s.bits // 8


def make_sensor_frame(profile: SensorProfile, **values: object) -> Frame:
    """Encode SI values by signal name (every signal required; the counter and status are
    integers). Out-of-range or non-finite values raise :class:`CommandRangeError`; physical
    values are rounded to the nearest code."""
    names = {s.name for s in profile.signals}
    extra = sorted(set(values) - names)
    if extra:
        raise CommandRangeError(f"unknown signal for {profile.name!r}", key=extra[0])
    out = bytearray(profile.dlc)
    order: Literal["little", "big"] = (
        "little" if profile.byte_order == "little_endian" else "big")
    for s in profile.signals:
        if s.name not in values:
            raise CommandRangeError(f"missing value for {profile.name!r}", key=s.name)
        given = values[s.name]
        x = _finite_float(given, s.name)
        if s.name == profile.counter_signal:  # an int counter wraps exactly
            x = float((given if isinstance(given, int) else int(x)) % (1 << s.bits))
        elif not s.min <= x <= s.max:
            raise CommandRangeError(f"{x:g} outside [{s.min:g}, {s.max:g}] {s.unit}",
                                    key=s.name)
        raw = round((x - s.offset) / s.scale)
        lo, hi = s.raw_range
        raw = min(max(raw, lo), hi)
        a, b = _sig_bytes(profile, s)
        out[a:b] = int(raw).to_bytes(b - a, order, signed=s.signed)
    return Frame(profile.arbitration_id, bytes(out), profile.extended)


class _SensorPlan:
    """Per-profile constants of a sensor frame (built once per profile object)."""

    def __init__(self, profile: SensorProfile) -> None:
        self.name = profile.name
        self.arbitration_id = profile.arbitration_id
        self.dlc = profile.dlc
        order: Literal["little", "big"] = (
            "little" if profile.byte_order == "little_endian" else "big")
        self.order = order
        # kind: 0 value, 1 status, 2 counter (the counter test first, as in the generic loop)
        sigs = []
        for sg in profile.signals:
            a, b = _sig_bytes(profile, sg)
            kind = 2 if sg.name == profile.counter_signal else (
                1 if sg.name == profile.status_signal else 0)
            sigs.append((sg.name, a, b, sg.signed, kind, sg.scale, sg.offset,
                         sg.min - abs(sg.scale), sg.max + abs(sg.scale), sg.min, sg.max,
                         tuple(sg.flags.items())))
        self.signals = tuple(sigs)
        # every signal 1/2/4/8 bytes and inside the frame: one struct.unpack for the raws
        codes = {(1, False): "B", (1, True): "b", (2, False): "H", (2, True): "h",
                 (4, False): "I", (4, True): "i", (8, False): "Q", (8, True): "q"}
        fmt = "<" if order == "little" else ">"
        pos = 0
        self.struct: struct.Struct | None = None
        ok = True
        for _, a, b, signed, *_rest in sorted(sigs, key=lambda x: x[1]):
            if a < pos or (b - a, signed) not in codes or b > profile.dlc:
                ok = False
                break
            fmt += "x" * (a - pos) + codes[(b - a, signed)]
            pos = b
        if ok and sorted(sigs, key=lambda x: x[1]) == sigs:
            self.struct = struct.Struct(fmt + "x" * (profile.dlc - pos))
        #: names of :attr:`SensorReading.values`, in order (every signal but the counter)
        self.value_names = tuple(sg[0] for sg in sigs if sg[4] != 2)
        #: ``decode(data, arbitration_id)`` -> (values in ``value_names`` order, flags,
        #: counter)
        self.decode = _sensor_decoder(self)


def _sensor_decoder(plan: _SensorPlan) -> Callable[[bytes | bytearray, int], tuple[
        tuple[float, ...], frozenset[str], int | None]]:
    """The loop of :func:`parse_sensor_frame` with the plan's constants bound once: the
    same checks in the same order (the first value out of range is named), the same
    arithmetic, no dict built."""
    pname, aid, dlc = plan.name, plan.arbitration_id, plan.dlc
    st = plan.struct
    unpack = st.unpack if st is not None else None
    order = plan.order
    cuts = tuple((sg[1], sg[2], sg[3]) for sg in plan.signals)
    from_bytes = int.from_bytes
    # (raw index, scale, offset, lo, hi, name, vmin, vmax, flag items or None for a value)
    specs = tuple((i, sg[5], sg[6], sg[7], sg[8], sg[0], sg[9], sg[10],
                   sg[11] if sg[4] == 1 else None)
                  for i, sg in enumerate(plan.signals) if sg[4] != 2)
    counter_i = next((i for i, sg in enumerate(plan.signals) if sg[4] == 2), None)
    kinds = [sg[4] for sg in plan.signals]
    n_val = len(kinds) - 2
    if unpack is not None and n_val in (1, 2) and kinds == [0] * n_val + [1, 2]:
        return _sensor_decoder_vsc(plan, specs, unpack)

    def decode(data: bytes | bytearray, arbitration_id: int) -> tuple[
            tuple[float, ...], frozenset[str], int | None]:
        if arbitration_id != aid:
            raise FrameError(f"id 0x{arbitration_id:X} is not {pname!r} (0x{aid:X})",
                             reason="id")
        if len(data) != dlc:
            raise FrameError(f"{len(data)} bytes, {dlc} expected", reason="dlc")
        if unpack is not None:
            raws: tuple[int, ...] | list[int] = unpack(data)
        else:
            raws = [from_bytes(data[a:b], order, signed=sg) for a, b, sg in cuts]
        vals = []
        flags: set[str] | None = None
        for i, scale, offset, lo, hi, name, vmin, vmax, flag_items in specs:
            raw = raws[i]
            x = raw * scale + offset
            if flag_items is not None:
                if raw:
                    for bit, flag in flag_items:
                        if raw >> bit & 1:
                            if flags is None:
                                flags = set()
                            flags.add(flag)
            elif not lo <= x <= hi:
                raise FrameError(f"{name} = {x:g} outside [{vmin:g}, {vmax:g}]",
                                 reason="range")
            vals.append(x)
        return (tuple(vals), frozenset(flags) if flags else _NO_FLAGS,
                None if counter_i is None else raws[counter_i])

    return decode


def _sensor_decoder_vsc(plan: _SensorPlan, specs: tuple[tuple[object, ...], ...],
                        unpack: Callable[[bytes | bytearray], tuple[int, ...]]) -> Callable[
        [bytes | bytearray, int], tuple[tuple[float, ...], frozenset[str], int | None]]:
    """The common layout, one or two value signals then a status and a counter (every
    exoskeleton sensor profile), in straight-line code: the generic loop's checks and
    arithmetic in the same order; the flags of each status code computed once."""
    pname, aid, dlc = plan.name, plan.arbitration_id, plan.dlc
    values = [cast("tuple[int, float, float, float, float, str, float, float, object]", sp)
              for sp in specs]
    _, s_scale, s_offset, *_r, s_items = values[-1]
    flag_items = cast("tuple[tuple[int, str], ...]", s_items)
    flag_cache: dict[int, frozenset[str]] = {}

    def flags_of(raw: int) -> frozenset[str]:
        got = flag_cache.get(raw)
        if got is None:
            got = frozenset(flag for bit, flag in flag_items if raw >> bit & 1) or _NO_FLAGS
            if len(flag_cache) < 4096:
                flag_cache[raw] = got
        return got

    def check(aid_: int, data: bytes | bytearray) -> None:
        if aid_ != aid:
            raise FrameError(f"id 0x{aid_:X} is not {pname!r} (0x{aid:X})", reason="id")
        raise FrameError(f"{len(data)} bytes, {dlc} expected", reason="dlc")

    def out_of_range(name: str, x: float, vmin: float, vmax: float) -> FrameError:
        return FrameError(f"{name} = {x:g} outside [{vmin:g}, {vmax:g}]", reason="range")

    _, sc0, of0, lo0, hi0, n0, vmin0, vmax0, _f = values[0]
    if len(values) == 2:
        def decode1(data: bytes | bytearray, arbitration_id: int) -> tuple[
                tuple[float, ...], frozenset[str], int | None]:
            if arbitration_id != aid or len(data) != dlc:
                check(arbitration_id, data)
            r0, rs, rc = unpack(data)
            x0 = r0 * sc0 + of0
            if not lo0 <= x0 <= hi0:
                raise out_of_range(n0, x0, vmin0, vmax0)
            return (x0, rs * s_scale + s_offset), flags_of(rs) if rs else _NO_FLAGS, rc

        return decode1
    _, sc1, of1, lo1, hi1, n1, vmin1, vmax1, _f = values[1]

    def decode2(data: bytes | bytearray, arbitration_id: int) -> tuple[
            tuple[float, ...], frozenset[str], int | None]:
        if arbitration_id != aid or len(data) != dlc:
            check(arbitration_id, data)
        r0, r1, rs, rc = unpack(data)
        x0 = r0 * sc0 + of0
        if not lo0 <= x0 <= hi0:
            raise out_of_range(n0, x0, vmin0, vmax0)
        x1 = r1 * sc1 + of1
        if not lo1 <= x1 <= hi1:
            raise out_of_range(n1, x1, vmin1, vmax1)
        return (x0, x1, rs * s_scale + s_offset), flags_of(rs) if rs else _NO_FLAGS, rc

    return decode2


def parse_sensor_frame(profile: SensorProfile, arbitration_id: int,
                       data: bytes) -> SensorReading:
    """Decode a sensor frame into SI values; :class:`FrameError` for a wrong id or length,
    or a value outside the signal's ``[min, max]`` (``reason="range"``).

    Every value is range-checked on every call; the layout is computed once per profile
    object (``_SensorPlan``)."""
    plan = _plan(profile, _SensorPlan)
    values, flags, counter = plan.decode(bytes(data), arbitration_id)
    return SensorReading(dict(zip(plan.value_names, values, strict=True)), flags, counter)


_NO_FLAGS: frozenset[str] = frozenset()
