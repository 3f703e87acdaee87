"""Pure CAN codec: SI values <-> frame bytes, driven entirely by a profile. No I/O, no clock.

One codec object per profile, both directions (cantools style): :class:`ActuatorCodec`
(commands and replies) and :class:`SensorCodec` (a sensor's frame), built once from the
profile by whoever encodes or decodes repeatedly (the drivers, the bench's emulators); the
module functions ``make_*`` / ``parse_*`` use :func:`actuator_codec` / :func:`sensor_codec`
(the codec of a profile object, kept for the few profiles used last). A decoded reply is an
:class:`ActuatorState`, a decoded sensor frame a :class:`SensorSample`: the very objects
the drivers keep.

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
import functools
import math
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, NamedTuple, TypeVar

from exo_codmp.errors import ExoCodmpError, InputError
from exo_codmp.hw.profiles import (
    COMMAND_LAYOUTS,
    REPLY_LAYOUTS,
    ActuatorProfile,
    SensorProfile,
)

if TYPE_CHECKING:
    import can

__all__ = [
    "SPECIAL_PAYLOADS",
    "ActuatorCodec",
    "ActuatorState",
    "CommandField",
    "CommandRangeError",
    "Frame",
    "FrameError",
    "MotorCommand",
    "MotorReply",
    "SensorCodec",
    "SensorReading",
    "SensorSample",
    "SignalCodec",
    "SpecialCommand",
    "SpecialKind",
    "actuator_codec",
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
    "sensor_codec",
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


_NT = TypeVar("_NT", bound=tuple)  # type: ignore[type-arg]


def tuple_maker(cls: type[_NT]) -> Callable[[tuple[object, ...]], _NT]:
    """``make(values)`` == ``cls(*values)`` for a NamedTuple class ``cls``, without the
    class's generated Python ``__new__`` (``tuple.__new__`` directly: one C call; the
    per-frame decoders build their readings with it). ``values`` must hold exactly the
    class's fields, in order: nothing checks it."""
    return functools.partial(tuple.__new__, cls)  # type: ignore[return-value]


class ActuatorState(NamedTuple):
    """A decoded state reply of an actuator (SI, exoskeleton sign convention, output shaft).

    What :meth:`ActuatorCodec.decode_reply` returns and :class:`~exo_codmp.hw.drivers.
    ActuatorDriver` keeps as ``latest``: ``rx_time_s`` is when it was received (the caller's
    time base; 0.0 from :func:`parse_reply`, which has no clock), ``latency_s`` the time from
    the matching send (None: unsolicited, or not known). Read it by name.
    """

    motor_id: int
    p_rad: float
    v_rad_s: float
    tau_nm: float
    temperature_c: float | None
    bus_voltage_v: float | None
    error_code: int | None
    error_name: str | None
    rx_time_s: float = 0.0
    latency_s: float | None = None


#: The name :func:`parse_reply` has always returned: the same type as :class:`ActuatorState`.
MotorReply = ActuatorState


class SensorSample(NamedTuple):
    """A decoded sensor frame: SI ``values`` in the codec's ``value_names`` order (every
    signal but the counter), set status ``flags``, rolling ``counter`` (None: the profile has
    none), receive time (0.0 when decoded without a clock). What :meth:`SensorCodec.decode`
    returns and :class:`~exo_codmp.hw.drivers.SensorDriver` keeps as ``latest``."""

    values: tuple[float, ...]
    flags: frozenset[str]
    counter: int | None
    rx_time_s: float = 0.0


@dataclass(frozen=True)
class SensorReading:
    """A :class:`SensorSample` with its ``values`` in SI by signal name (what
    :func:`parse_sensor_frame` returns; a driver's ``state``, with its receive time)."""

    values: Mapping[str, float]
    flags: frozenset[str]
    counter: int | None
    rx_time_s: float = 0.0


# --------------------------------------------------------------------------------------
# float <-> uint


def uint_encoder(lo: float, hi: float, bits: int, convention: str) -> Callable[[float], int]:
    """The encoder of one ``bits``-bit field over ``[lo, hi]`` under ``convention`` (module
    docstring), its constants computed once: ``x`` (finite) -> the unsigned code."""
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
            x = lo if x < lo else (x_hi if x > x_hi else x)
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


def float_to_uint(x: float, lo: float, hi: float, bits: int, convention: str) -> int:
    """Encode ``x`` (finite) into an unsigned ``bits``-bit code (:func:`uint_encoder`)."""
    return uint_encoder(lo, hi, bits, convention)(x)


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


# --------------------------------------------------------------------------------------
# actuators

_WIDTHS = {name: dict(layout) for name, layout in COMMAND_LAYOUTS.items()}
_FIELD_KEYS = {"p": "p_rad", "v": "v_rad_s", "kp": "kp", "kd": "kd", "t": "tau_ff_nm"}
_SPECIAL_SET = frozenset(SPECIAL_PAYLOADS.values())
_SPECIAL_KINDS = {payload: kind for kind, payload in SPECIAL_PAYLOADS.items()}
_FIELD_ORDER = ("p", "v", "kp", "kd", "t")


class CommandField(NamedTuple):
    """One field of the command frame as a codec uses it."""

    key: str  # the setpoint's keyword (p_rad, v_rad_s, kp, kd, tau_ff_nm)
    lo: float  # wire range
    hi: float
    sign: float  # wire = sign * setpoint (the axis direction; 1 for the gains)
    shift: int  # bit position of the field's LSB in the 64-bit frame
    top: int  # largest code, 2**bits - 1
    encode: Callable[[float], int]  # wire value (finite) -> code (uint_encoder)


_ReplyDecoder = Callable[..., ActuatorState]


class ActuatorCodec:
    """Both directions of an actuator profile's frames, built once from the profile.

    Host side: :meth:`encode_command` (and :meth:`torque_only_data`, the runtime's pure
    torque mode), :meth:`decode_reply`. Device side (the firmware emulator):
    :meth:`command_fields` / :meth:`parse_command`, :meth:`reply_data` /
    :meth:`encode_reply`. The module functions ``make_command``, ``parse_reply``, ... use
    :func:`actuator_codec`; a driver or emulator builds one and keeps it. Every value is
    checked on every call.
    """

    def __init__(self, profile: ActuatorProfile) -> None:
        self.profile = profile
        self.name = profile.name
        d = profile.axis_direction
        self.axis_direction = d
        conv = profile.float_convention
        self.refuse = profile.out_of_range == "refuse"
        self.command_extended = profile.command_extended
        self.command_id_base = profile.command_id_base
        widths = _WIDTHS[profile.command_layout]
        shifts = {}
        pos = 64
        for name, width in COMMAND_LAYOUTS[profile.command_layout]:
            pos -= width
            shifts[name] = pos
        #: the five command fields in the order p, v, kp, kd, t (the order errors name them)
        self.fields = tuple(
            CommandField(_FIELD_KEYS[name], *profile.field_range(name),
                         float(d) if name in ("p", "v", "t") else 1.0, shifts[name],
                         (1 << widths[name]) - 1,
                         uint_encoder(*profile.field_range(name), widths[name], conv))
            for name in _FIELD_ORDER)
        self.kd_shift = shifts["kd"]
        # torque-only commands (p = v = kp = kd = 0): the four fixed fields encoded once
        # (None if 0 is outside one of their ranges)
        zero = 0
        for f in self.fields[:4]:
            if not f.lo <= 0.0 <= f.hi:
                zero = -1
                break
            zero |= f.encode(0.0) << f.shift
        self.zero_bits: int | None = zero if zero >= 0 else None
        # the reply
        self.reply_extended = profile.reply_extended
        self.reply_dlc = profile.reply_dlc
        self.reply_fixed_id = profile.reply_id_mode == "fixed"
        self.reply_id_base = profile.reply_id_base
        self._enc_p = uint_encoder(*profile.p_range_rad, 16, conv)
        self._enc_v = uint_encoder(*profile.v_range_rad_s, 12, conv)
        self.current = profile.current_range_a is not None
        #: N·m per A at the output shaft (torque constant times gear ratio)
        self.nm_per_a = profile.torque_constant_nm_per_a * profile.gear_ratio
        t_range = (profile.current_range_a if profile.current_range_a is not None
                   else profile.t_range_nm)
        self._enc_t = uint_encoder(*t_range, 12, conv)
        self.byte6_temperature = profile.byte6 == "temperature"
        self.temperature_offset_c = 40.0 if profile.temperature == "offset40" else 0.0
        v_range = profile.bus_voltage_range_v
        self._enc_volt = (uint_encoder(*v_range, 8, conv)
                          if profile.byte6 == "bus_voltage" and v_range is not None else None)
        self.byte7_error = profile.byte7 == "error_code"
        #: ``decode_reply(data, arbitration_id, rx_time_s=0.0, latency_s=None)``: a 6/7/8-byte
        #: state reply (any length in ``reply.accept_dlc``) -> :class:`ActuatorState`.
        #: Byte 6 is decoded only when the frame has it and the profile says what it is;
        #: likewise byte 7. :class:`FrameError` for a length or arbitration id the profile
        #: does not allow. Byte 0 (motor id) is returned, not checked: the driver checks it.
        self.decode_reply: _ReplyDecoder = _reply_decoder(self, profile, t_range)

    # -- ids -----------------------------------------------------------------------
    def command_id(self, motor_id: int) -> int:
        return self.command_id_base + motor_id

    def reply_id(self, motor_id: int) -> int:
        return self.reply_id_base if self.reply_fixed_id else self.reply_id_base + motor_id

    # -- host side -----------------------------------------------------------------
    def encode_command(self, *, p_rad: object, v_rad_s: object, kp: object, kd: object,
                       tau_ff_nm: object, motor_id: int | None = None) -> Frame:
        """The command frame (see :func:`make_command`)."""
        mid = _check_motor_id(self.profile, motor_id)
        clamped: list[str] | None = None
        acc = 0
        isf = math.isfinite
        # each value checked as given (before the axis direction is applied), p, v, kp, kd, t
        for f, x in zip(self.fields, (p_rad, v_rad_s, kp, kd, tau_ff_nm), strict=True):
            if type(x) is not float or not isf(x):
                x = _finite_float(x, f.key)
            x = f.sign * x
            lo, hi = f.lo, f.hi
            if not lo <= x <= hi:
                if self.refuse:
                    raise CommandRangeError(
                        f"{x:g} (wire) outside [{lo:g}, {hi:g}] of profile {self.name!r}",
                        key=f.key)
                if clamped is None:
                    clamped = []
                clamped.append(f.key)
                x = min(max(x, lo), hi)
            acc |= f.encode(float(x)) << f.shift
        data = acc.to_bytes(8, "big")
        if data in _SPECIAL_SET:
            # p, v, kp, kd all at their maximum code and t one to three codes below it would
            # read as enter/exit/zero on the motor: take one LSB off the damping instead.
            data = (acc - (1 << self.kd_shift)).to_bytes(8, "big")
            if clamped is None:
                clamped = []
            clamped.append("kd")
        return Frame(self.command_id_base + mid, data, self.command_extended,
                     tuple(clamped) if clamped is not None else ())

    def torque_only_data(self, tau_ff_nm: object) -> bytes | None:
        """The bytes :meth:`encode_command` gives for ``p = v = kp = kd = 0`` and this torque
        (N·m), or None when only :meth:`encode_command` can tell (a torque that is not a
        float, not finite or out of range; a frame that would alias a special payload)."""
        zero = self.zero_bits
        if zero is None or type(tau_ff_nm) is not float:
            return None
        t = self.fields[4]
        x = t.sign * tau_ff_nm
        if not t.lo <= x <= t.hi:  # also false for NaN
            return None
        data = (zero | t.encode(x) << t.shift).to_bytes(8, "big")
        return None if data in _SPECIAL_SET else data

    # -- device side ---------------------------------------------------------------
    def command_fields(self, data: bytes) -> tuple[float, float, float, float, float] | \
            SpecialKind:
        """An 8-byte command payload (``bytes``) -> the special frame's kind, or the
        setpoints ``(p_rad, v_rad_s, kp, kd, tau_ff_nm)`` (SI, exoskeleton convention)."""
        kind = _SPECIAL_KINDS.get(data)
        if kind is not None:
            return kind
        acc = int.from_bytes(data, "big")
        p, v, kp, kd, t = self.fields
        return (p.sign * (((acc >> p.shift) & p.top) * (p.hi - p.lo) / p.top + p.lo),
                v.sign * (((acc >> v.shift) & v.top) * (v.hi - v.lo) / v.top + v.lo),
                ((acc >> kp.shift) & kp.top) * (kp.hi - kp.lo) / kp.top + kp.lo,
                ((acc >> kd.shift) & kd.top) * (kd.hi - kd.lo) / kd.top + kd.lo,
                t.sign * (((acc >> t.shift) & t.top) * (t.hi - t.lo) / t.top + t.lo))

    def parse_command(self, arbitration_id: int, data: bytes) -> MotorCommand | SpecialCommand:
        """See :func:`parse_command`."""
        data = bytes(data)
        mid = arbitration_id - self.command_id_base
        if not 0 <= mid <= 0xFF:
            raise FrameError(f"id 0x{arbitration_id:X} is not a command id of {self.name!r}",
                             reason="id")
        if len(data) != 8:
            raise FrameError(f"command of {len(data)} bytes, 8 expected", reason="dlc")
        out = self.command_fields(data)
        if isinstance(out, SpecialKind):
            return SpecialCommand(mid, out)
        return MotorCommand(mid, *out)

    def reply_data(self, motor_id: int, p_rad: object, v_rad_s: object, tau_nm: object,
                   temperature_c: object, error_code: int, bus_voltage_v: object) -> bytes:
        """The payload of the state reply (``reply.dlc`` bytes; see :func:`make_reply`):
        values are clamped to the profile's ranges (a real firmware saturates too); NaN, or
        a missing temperature or bus voltage that byte 6 carries, is a
        :class:`CommandRangeError`."""
        if type(motor_id) is not int or not 0 <= motor_id <= 0xFF:
            motor_id = _check_motor_id(self.profile, motor_id)
        # finite <=> x - x == 0 (inf - inf and nan - nan are nan): one test for the three
        if not (type(p_rad) is float and type(v_rad_s) is float and type(tau_nm) is float
                and (p_rad - p_rad) + (v_rad_s - v_rad_s) + (tau_nm - tau_nm) == 0.0):
            p_rad = _finite_float(p_rad, "p_rad")
            v_rad_s = _finite_float(v_rad_s, "v_rad_s")
            tau_nm = _finite_float(tau_nm, "tau_nm")
        d = self.axis_direction
        pu = self._enc_p(d * p_rad)
        vu = self._enc_v(d * v_rad_s)
        if self.current:
            tu = self._enc_t(d * tau_nm / self.nm_per_a)
        else:
            tu = self._enc_t(d * tau_nm)
        acc = (motor_id << 40) | (pu << 24) | (vu << 12) | tu
        dlc = self.reply_dlc
        if dlc >= 7:
            b6 = 0
            if self.byte6_temperature:
                if temperature_c is None:
                    raise CommandRangeError("a finite temperature is needed for byte 6",
                                            key="temperature_c")
                if type(temperature_c) is not float:
                    temperature_c = _finite_float(temperature_c, "temperature_c")
                t = temperature_c + self.temperature_offset_c
                if not t - t == 0.0:
                    _finite_float(temperature_c, "temperature_c")
                b6 = round(t)
                b6 = 0 if b6 < 0 else (255 if b6 > 255 else b6)  # min(max(round(t), 0), 255)
            elif self._enc_volt is not None:
                if bus_voltage_v is None:
                    raise CommandRangeError("a finite bus voltage is needed for byte 6",
                                            key="bus_voltage_v")
                b6 = self._enc_volt(_finite_float(bus_voltage_v, "bus_voltage_v"))
            acc = (acc << 8) | b6
        if dlc == 8:
            if type(error_code) is not int or not 0 <= error_code <= 255:
                raise CommandRangeError(f"must be 0..255, got {error_code!r}",
                                        key="error_code")
            acc = (acc << 8) | (error_code if self.byte7_error else 0)
        return acc.to_bytes(dlc if dlc >= 7 else 6, "big")

    def encode_reply(self, *, motor_id: int, p_rad: object, v_rad_s: object, tau_nm: object,
                     temperature_c: object = None, error_code: int = 0,
                     bus_voltage_v: object = None) -> Frame:
        """The state reply frame (see :func:`make_reply`)."""
        mid = _check_motor_id(self.profile, motor_id)
        return Frame(self.reply_id(mid), self.reply_data(mid, p_rad, v_rad_s, tau_nm,
                                                         temperature_c, error_code,
                                                         bus_voltage_v),
                     self.reply_extended)


def _reply_decoder(codec: ActuatorCodec, profile: ActuatorProfile,
                   t_range: tuple[float, float]) -> _ReplyDecoder:
    """The reply decoder of a codec, its constants bound once (closure variables instead
    of attribute look-ups on the 1 kHz path)."""
    accept = frozenset(profile.reply_accept_dlc)
    accept_list = list(profile.reply_accept_dlc)
    pname = profile.name
    fixed, id_base = codec.reply_fixed_id, codec.reply_id_base
    (s0, m0), (s1, m1), (s2, m2), (s3, m3) = _reply_shifts(profile)
    d = profile.axis_direction
    p_lo, p_hi = profile.p_range_rad
    p_span, p_top = p_hi - p_lo, (1 << 16) - 1
    v_lo, v_hi = profile.v_range_rad_s
    v_span, v_top = v_hi - v_lo, (1 << 12) - 1
    t_lo, t_hi = t_range
    t_span, t_top = t_hi - t_lo, (1 << 12) - 1
    current, kt, gear = codec.current, profile.torque_constant_nm_per_a, profile.gear_ratio
    temperature = codec.byte6_temperature
    offset40 = profile.temperature == "offset40"
    v_range = profile.bus_voltage_range_v
    voltage = profile.byte6 == "bus_voltage" and v_range is not None
    error, codes = codec.byte7_error, profile.error_codes
    from_bytes = int.from_bytes
    make_state = tuple_maker(ActuatorState)

    def decode_reply(data: bytes | bytearray, arbitration_id: int, rx_time_s: float = 0.0,
                     latency_s: float | None = None) -> ActuatorState:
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
        return make_state(((acc >> s0) & m0, p, v, tau, temp, volt, code, name, rx_time_s,
                           latency_s))

    return decode_reply


def _reply_shifts(profile: ActuatorProfile) -> list[tuple[int, int]]:
    """(bit position, mask) of each field of the reply's first six bytes, in layout order."""
    out = []
    pos = 48
    for _, width in REPLY_LAYOUTS[profile.reply_layout]:
        pos -= width
        out.append((pos, (1 << width) - 1))
    return out


_RECENT = 8
_recent_actuators: list[tuple[ActuatorProfile, ActuatorCodec]] = []
_recent_sensors: list[tuple[SensorProfile, SensorCodec]] = []


def actuator_codec(profile: ActuatorProfile) -> ActuatorCodec:
    """The codec of ``profile``: built once per profile object and kept for the last few
    profiles used (looked up by identity, holding the profile, so an id is never reused
    for another), so that the module functions cost what the codec's methods cost. Code
    that keeps a profile may as well keep its codec."""
    return _kept(_recent_actuators, profile, ActuatorCodec)


_P = TypeVar("_P")
_C = TypeVar("_C")


def _kept(recent: list[tuple[_P, _C]], profile: _P, build: Callable[[_P], _C]) -> _C:
    for prof, codec in recent:
        if prof is profile:
            return codec
    codec = build(profile)
    if len(recent) >= _RECENT:
        del recent[0]
    recent.append((profile, codec))
    return codec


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

    ``actuator_codec(profile).encode_command(...)``.
    """
    return actuator_codec(profile).encode_command(p_rad=p_rad, v_rad_s=v_rad_s, kp=kp, kd=kd,
                                                 tau_ff_nm=tau_ff_nm, motor_id=motor_id)


def parse_reply(profile: ActuatorProfile, data: bytes, arbitration_id: int) -> ActuatorState:
    """Decode a 6/7/8-byte state reply (any length in ``reply.accept_dlc``); see
    :attr:`ActuatorCodec.decode_reply` (``rx_time_s`` 0.0, ``latency_s`` None)."""
    return actuator_codec(profile).decode_reply(bytes(data), arbitration_id)


def parse_command(profile: ActuatorProfile, arbitration_id: int,
                  data: bytes) -> MotorCommand | SpecialCommand:
    """Decode a frame the host sent to a motor (the firmware emulator's input).

    Recognises the three special frames first; otherwise decodes the command fields into SI
    values in the exoskeleton's convention. Raises :class:`FrameError` for a DLC other than
    8 or an id below ``command_id_base`` / beyond 255 motors.
    """
    return actuator_codec(profile).parse_command(arbitration_id, data)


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
    return actuator_codec(profile).encode_reply(
        motor_id=motor_id, p_rad=p_rad, v_rad_s=v_rad_s, tau_nm=tau_nm,
        temperature_c=temperature_c, error_code=error_code, bus_voltage_v=bus_voltage_v)


# --------------------------------------------------------------------------------------
# sensors

#: :attr:`SignalCodec.kind` of a physical value, the status bit field, the rolling counter
VALUE, STATUS, COUNTER = 0, 1, 2
_STRUCT_CODES = {(1, False): "B", (1, True): "b", (2, False): "H", (2, True): "h",
                 (4, False): "I", (4, True): "i", (8, False): "Q", (8, True): "q"}
_NO_FLAGS: frozenset[str] = frozenset()


class SignalCodec(NamedTuple):
    """One signal of a sensor frame as a codec uses it: ``si = raw * scale + offset``."""

    name: str
    start: int  # first byte
    end: int  # one past the last byte
    signed: bool
    kind: int  # VALUE, STATUS or COUNTER
    scale: float
    offset: float
    min: float  # the profile's [min, max] (SI)
    max: float
    accept_lo: float  # what a decoder accepts: [min, max] widened by one code
    accept_hi: float
    raw_lo: int  # the raw codes the bits can carry
    raw_hi: int
    flags: tuple[tuple[int, str], ...]  # status bit -> flag name (a status signal)


class SensorCodec:
    """Both directions of a sensor profile's frame, built once from the profile.

    :meth:`decode` (the driver's receive path) -> :class:`SensorSample`; :meth:`encode` (SI
    values by name, validated: :func:`make_sensor_frame`); :meth:`raw_code` and
    :meth:`pack` (the sensor emulator, which saturates instead of refusing).
    """

    def __init__(self, profile: SensorProfile) -> None:
        self.profile = profile
        self.name = profile.name
        self.arbitration_id = profile.arbitration_id
        self.extended = profile.extended
        self.dlc = profile.dlc
        order: Literal["little", "big"] = (
            "little" if profile.byte_order == "little_endian" else "big")
        self.order = order
        sigs = []
        for sg in profile.signals:
            kind = COUNTER if sg.name == profile.counter_signal else (
                STATUS if sg.name == profile.status_signal else VALUE)
            lo, hi = sg.raw_range
            sigs.append(SignalCodec(sg.name, sg.start_byte, sg.start_byte + sg.bits // 8,
                                    sg.signed, kind, sg.scale, sg.offset, sg.min, sg.max,
                                    sg.min - abs(sg.scale), sg.max + abs(sg.scale),
                                    int(lo), int(hi), tuple(sg.flags.items())))
        #: the signals in the profile's order
        self.signals: tuple[SignalCodec, ...] = tuple(sigs)
        #: names of :attr:`SensorSample.values`, in order (every signal but the counter)
        self.value_names = tuple(s.name for s in sigs if s.kind != COUNTER)
        # every signal 1/2/4/8 bytes, in byte order, inside the frame: one struct for all
        fmt = "<" if order == "little" else ">"
        pos = 0
        self.struct: struct.Struct | None = None
        for s in sigs:
            code = _STRUCT_CODES.get((s.end - s.start, s.signed))
            if s.start < pos or code is None or s.end > profile.dlc:
                break
            fmt += "x" * (s.start - pos) + code
            pos = s.end
        else:
            self.struct = struct.Struct(fmt + "x" * (profile.dlc - pos))
        #: ``decode(data, arbitration_id, rx_time_s=0.0)`` -> :class:`SensorSample`: the
        #: frame's values in SI, each range-checked (:class:`FrameError`, ``reason="range"``,
        #: naming the first outside its ``[min, max]`` by more than one code), or
        #: :class:`FrameError` for a wrong id (``"id"``) or length (``"dlc"``)
        self.decode: Callable[..., SensorSample] = _sensor_decoder(self)

    def raw_code(self, signal: SignalCodec, x: float) -> int:
        """The raw code of SI value ``x`` (finite): rounded to the nearest code, clamped to
        what the signal's bits carry."""
        raw = round((x - signal.offset) / signal.scale)
        return signal.raw_lo if raw < signal.raw_lo else (
            signal.raw_hi if raw > signal.raw_hi else raw)

    def pack(self, raws: Sequence[int]) -> bytes:
        """The frame's bytes from every signal's raw code (profile order, each inside its
        signal's raw range)."""
        st = self.struct
        if st is not None:
            return st.pack(*raws)
        buf = bytearray(self.dlc)
        order = self.order
        for s, raw in zip(self.signals, raws, strict=True):
            buf[s.start:s.end] = raw.to_bytes(s.end - s.start, order, signed=s.signed)
        return bytes(buf)

    def encode(self, values: Mapping[str, object]) -> Frame:
        """See :func:`make_sensor_frame`."""
        extra = sorted(set(values) - {s.name for s in self.signals})
        if extra:
            raise CommandRangeError(f"unknown signal for {self.name!r}", key=extra[0])
        raws = []
        for s in self.signals:
            if s.name not in values:
                raise CommandRangeError(f"missing value for {self.name!r}", key=s.name)
            given = values[s.name]
            x = _finite_float(given, s.name)
            if s.kind == COUNTER:  # an int counter wraps exactly
                bits = 8 * (s.end - s.start)
                x = float((given if isinstance(given, int) else int(x)) % (1 << bits))
            elif not s.min <= x <= s.max:
                raise CommandRangeError(f"{x:g} outside [{s.min:g}, {s.max:g}] "
                                        f"{self.profile.signal(s.name).unit}", key=s.name)
            raws.append(self.raw_code(s, x))
        return Frame(self.arbitration_id, self.pack(raws), self.extended)

    def parse(self, arbitration_id: int, data: bytes) -> SensorReading:
        """See :func:`parse_sensor_frame`."""
        sample = self.decode(bytes(data), arbitration_id)
        return SensorReading(dict(zip(self.value_names, sample.values, strict=True)),
                             sample.flags, sample.counter, sample.rx_time_s)


def _sensor_decoder(codec: SensorCodec) -> Callable[..., SensorSample]:
    """The decoder of a sensor codec, its constants bound once (closure variables): the raw
    codes in one ``struct.unpack`` (every bundled profile) or per signal, each value
    range-checked in frame order, the flags of each status code computed once."""
    pname, aid, dlc = codec.name, codec.arbitration_id, codec.dlc
    st = codec.struct
    unpack = st.unpack if st is not None else None
    order = codec.order
    sigs = codec.signals
    cuts = tuple((s.start, s.end, s.signed) for s in sigs)
    from_bytes = int.from_bytes
    counter_i = next((i for i, s in enumerate(sigs) if s.kind == COUNTER), -1)
    status_i = next((i for i, s in enumerate(sigs) if s.kind == STATUS), -1)
    # (raw index, scale, offset, accepted low, high, the signal: None for the status)
    specs = tuple((i, s.scale, s.offset, s.accept_lo, s.accept_hi,
                   s if s.kind == VALUE else None)
                  for i, s in enumerate(sigs) if s.kind != COUNTER)
    flag_items = sigs[status_i].flags if status_i >= 0 else ()
    flag_cache: dict[int, frozenset[str]] = {}
    make_sample = tuple_maker(SensorSample)

    def flags_of(raw: int) -> frozenset[str]:
        got = flag_cache.get(raw)
        if got is None:
            got = frozenset(flag for bit, flag in flag_items if raw >> bit & 1) or _NO_FLAGS
            if len(flag_cache) < 4096:
                flag_cache[raw] = got
        return got

    def decode(data: bytes | bytearray, arbitration_id: int,
               rx_time_s: float = 0.0) -> SensorSample:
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
        for i, scale, offset, lo, hi, sig in specs:
            x = raws[i] * scale + offset
            if sig is not None and not lo <= x <= hi:
                raise FrameError(f"{sig.name} = {x:g} outside [{sig.min:g}, {sig.max:g}]",
                                 reason="range")
            vals.append(x)
        rs = raws[status_i] if status_i >= 0 else 0
        return make_sample((tuple(vals), flags_of(rs) if rs else _NO_FLAGS,
                            raws[counter_i] if counter_i >= 0 else None, rx_time_s))

    return decode


def sensor_codec(profile: SensorProfile) -> SensorCodec:
    """The codec of ``profile`` (as :func:`actuator_codec`)."""
    return _kept(_recent_sensors, profile, SensorCodec)


def make_sensor_frame(profile: SensorProfile, **values: object) -> Frame:
    """Encode SI values by signal name (every signal required; the counter and status are
    integers). Out-of-range or non-finite values raise :class:`CommandRangeError`; physical
    values are rounded to the nearest code (``sensor_codec(profile).encode(values)``)."""
    return sensor_codec(profile).encode(values)


def parse_sensor_frame(profile: SensorProfile, arbitration_id: int,
                       data: bytes) -> SensorReading:
    """Decode a sensor frame into SI values; :class:`FrameError` for a wrong id or length,
    or a value outside the signal's ``[min, max]`` (``reason="range"``):
    ``sensor_codec(profile).parse(arbitration_id, data)``."""
    return sensor_codec(profile).parse(arbitration_id, data)
