"""Actuator and sensor profiles: strict TOML loading, lookup by name, listing.

A profile holds every fact that differs between actuator models, firmware versions and
sensors (ids, field layout, ranges, float/uint convention, reply length, meaning of bytes 6
and 7, axis direction, gear ratio, torque constant, timing). Code never special-cases a model.
The field table is in ``docs/can-profiles.md``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import exo_codmp
from exo_codmp.errors import InputError
from exo_codmp.userfiles import check_keys, finite_float, finite_int, load_toml

__all__ = [
    "ACTUATOR_SCHEMA",
    "COMMAND_LAYOUTS",
    "FLOAT_CONVENTIONS",
    "REPLY_LAYOUTS",
    "SENSOR_SCHEMA",
    "ActuatorProfile",
    "ProfileError",
    "ProfileInfo",
    "SensorProfile",
    "SignalSpec",
    "list_profiles",
    "load_actuator_profile",
    "load_profile",
    "load_sensor_profile",
    "profile_search_path",
]

ACTUATOR_SCHEMA = "exo_codmp.actuator/1"
SENSOR_SCHEMA = "exo_codmp.sensor/1"
#: Command field orders the codec knows (widths in bits, MSB first over the 8 bytes).
COMMAND_LAYOUTS: dict[str, tuple[tuple[str, int], ...]] = {
    # MIT mode firmware V1.x/V2.x (Cheetah lineage): [p 16][v 12][kp 12][kd 12][t 12]
    "mit_p_first": (("p", 16), ("v", 12), ("kp", 12), ("kd", 12), ("t", 12)),
    # MIT mode firmware V3.x (reported by third-party drivers): [kp 12][kd 12][p 16][v 12][t 12]
    "mit_kp_first": (("kp", 12), ("kd", 12), ("p", 16), ("v", 12), ("t", 12)),
}
#: Reply layouts: byte 0 motor id, then [p 16][v 12][t 12], then optional bytes 6 and 7.
REPLY_LAYOUTS: dict[str, tuple[tuple[str, int], ...]] = {
    "mit_reply": (("id", 8), ("p", 16), ("v", 12), ("t", 12)),
}
FLOAT_CONVENTIONS = ("cheetah", "tmotor", "dbc")
_BYTE6 = ("none", "temperature", "bus_voltage")
_TEMPERATURE = ("none", "raw", "offset40")
_BYTE7 = ("none", "error_code")
_TORQUE_FIELD = ("torque", "current")
_REPLY_ID_MODES = ("fixed", "base_plus_motor")
_OUT_OF_RANGE = ("clamp", "refuse")
_BYTE_ORDERS = ("little_endian", "big_endian")
_ENV_PATH = "EXO_CODMP_PROFILE_PATH"
_PACKAGE = "exo_codmp_profiles"


class ProfileError(InputError):
    """A profile file is missing, unreadable, or has a missing/unknown/ill-typed key."""


@dataclass(frozen=True)
class ProfileInfo:
    """One profile found on the search path."""

    name: str
    kind: str  # "actuator" | "sensor"
    path: Path


@dataclass(frozen=True)
class ActuatorProfile:
    """An actuator model + firmware in MIT mode. Ranges are firmware (wire) ranges."""

    name: str
    model: str
    firmware: str
    mode: str
    description: str
    sources: tuple[str, ...]
    bitrate: int
    default_motor_id: int
    command_extended: bool
    command_id_base: int
    reply_id_mode: str
    reply_id_base: int
    reply_extended: bool
    command_layout: str
    float_convention: str
    out_of_range: str
    p_range_rad: tuple[float, float]
    v_range_rad_s: tuple[float, float]
    kp_range: tuple[float, float]
    kd_range: tuple[float, float]
    t_range_nm: tuple[float, float]
    reply_layout: str
    reply_dlc: int
    reply_accept_dlc: tuple[int, ...]
    torque_field: str
    current_range_a: tuple[float, float] | None
    byte6: str
    temperature: str
    bus_voltage_range_v: tuple[float, float] | None
    byte7: str
    over_temperature_c: float
    error_codes: Mapping[int, str] = field(hash=False)
    axis_direction: int
    gear_ratio: float
    torque_constant_nm_per_a: float
    zero_blackout_s: float
    command_timeout_s: float
    notes: str = ""
    path: Path | None = None
    kind: str = field(default="actuator", init=False)

    def __post_init__(self) -> None:
        src = self.path
        _check(self.command_layout in COMMAND_LAYOUTS, src, "command.layout",
               f"unknown layout {self.command_layout!r} (known: {', '.join(COMMAND_LAYOUTS)})")
        _check(self.reply_layout in REPLY_LAYOUTS, src, "reply.layout",
               f"unknown layout {self.reply_layout!r} (known: {', '.join(REPLY_LAYOUTS)})")
        _check(self.float_convention in FLOAT_CONVENTIONS, src, "command.float_convention",
               f"must be one of {FLOAT_CONVENTIONS}, got {self.float_convention!r}")
        _check(self.out_of_range in _OUT_OF_RANGE, src, "command.out_of_range",
               f"must be one of {_OUT_OF_RANGE}, got {self.out_of_range!r}")
        _check(self.reply_id_mode in _REPLY_ID_MODES, src, "ids.reply_id_mode",
               f"must be one of {_REPLY_ID_MODES}, got {self.reply_id_mode!r}")
        id_max = (1 << 29) - 1 if self.command_extended else 0x7FF
        _check(0 <= self.default_motor_id <= 0xFF, src, "ids.default_motor_id",
               "must be in 0..255 (it is echoed in reply byte 0)")
        _check(0 <= self.command_id_base + self.default_motor_id <= id_max, src,
               "ids.command_id_base", "command id out of the id space")
        rid_max = (1 << 29) - 1 if self.reply_extended else 0x7FF
        _check(0 <= self.reply_id_base <= rid_max, src, "ids.reply_id_base",
               "reply id out of the id space")
        _check(self.bitrate > 0, src, "bus.bitrate", "must be > 0")
        for key, rng in (("command.p_range_rad", self.p_range_rad),
                         ("command.v_range_rad_s", self.v_range_rad_s),
                         ("command.kp_range", self.kp_range),
                         ("command.kd_range", self.kd_range),
                         ("command.t_range_nm", self.t_range_nm),
                         ("reply.current_range_a", self.current_range_a),
                         ("reply.bus_voltage_range_v", self.bus_voltage_range_v)):
            if rng is not None:
                _check_range(rng, src, key)
        _check(self.kp_range[0] >= 0 and self.kd_range[0] >= 0, src, "command.kp_range",
               "gains cannot be negative")
        _check(self.reply_dlc in (6, 7, 8), src, "reply.dlc", "must be 6, 7 or 8")
        _check(len(self.reply_accept_dlc) > 0
               and all(d in (6, 7, 8) for d in self.reply_accept_dlc)
               and self.reply_dlc in self.reply_accept_dlc, src, "reply.accept_dlc",
               "must be a non-empty list of 6/7/8 that includes reply.dlc")
        _check(self.torque_field in _TORQUE_FIELD, src, "reply.torque_field",
               f"must be one of {_TORQUE_FIELD}, got {self.torque_field!r}")
        _check((self.torque_field == "current") == (self.current_range_a is not None), src,
               "reply.current_range_a", "required exactly when torque_field = 'current'")
        _check(self.byte6 in _BYTE6, src, "reply.byte6", f"must be one of {_BYTE6}")
        _check(self.temperature in _TEMPERATURE, src, "reply.temperature",
               f"must be one of {_TEMPERATURE}")
        _check((self.byte6 == "temperature") == (self.temperature != "none"), src,
               "reply.temperature", "must be 'raw' or 'offset40' exactly when byte6 = "
               "'temperature', else 'none'")
        _check((self.byte6 == "bus_voltage") == (self.bus_voltage_range_v is not None), src,
               "reply.bus_voltage_range_v", "required exactly when byte6 = 'bus_voltage'")
        _check(self.byte7 in _BYTE7, src, "reply.byte7", f"must be one of {_BYTE7}")
        _check(self.byte7 == "none" or self.byte6 != "none", src, "reply.byte7",
               "an error byte 7 needs a byte 6")
        if self.byte6 != "none":
            _check(self.reply_dlc >= 7, src, "reply.dlc", "byte6 is set: dlc must be >= 7")
        if self.byte7 != "none":
            _check(self.reply_dlc == 8, src, "reply.dlc", "byte7 is set: dlc must be 8")
        _check(math.isfinite(self.over_temperature_c), src, "reply.over_temperature_c",
               "must be finite")
        _check(0 in self.error_codes, src, "reply.error_codes", "must name code 0 (no error)")
        _check(self.axis_direction in (1, -1), src, "mechanics.axis_direction",
               "must be 1 or -1")
        _check(self.gear_ratio > 0, src, "mechanics.gear_ratio", "must be > 0")
        _check(self.torque_constant_nm_per_a > 0, src, "mechanics.torque_constant_nm_per_a",
               "must be > 0")
        _check(self.zero_blackout_s >= 0, src, "timing.zero_blackout_s", "must be >= 0")
        _check(self.command_timeout_s > 0, src, "timing.command_timeout_s", "must be > 0")

    def field_range(self, name: str) -> tuple[float, float]:
        """Wire range of a command/reply field: ``"p"``, ``"v"``, ``"kp"``, ``"kd"``, ``"t"``."""
        return {"p": self.p_range_rad, "v": self.v_range_rad_s, "kp": self.kp_range,
                "kd": self.kd_range, "t": self.t_range_nm}[name]


@dataclass(frozen=True)
class SignalSpec:
    """One byte-aligned signal of a sensor frame: ``si = raw * scale + offset``."""

    name: str
    start_byte: int
    bits: int
    signed: bool
    scale: float
    offset: float
    unit: str
    min: float
    max: float
    flags: Mapping[int, str] = field(default_factory=dict, hash=False)
    description: str = ""

    @property
    def raw_range(self) -> tuple[int, int]:
        if self.signed:
            return -(1 << (self.bits - 1)), (1 << (self.bits - 1)) - 1
        return 0, (1 << self.bits) - 1


@dataclass(frozen=True)
class SensorProfile:
    """A sensor that broadcasts one classic CAN frame of byte-aligned signals."""

    name: str
    description: str
    sources: tuple[str, ...]
    bitrate: int
    arbitration_id: int
    extended: bool
    dlc: int
    byte_order: str
    rate_hz: float
    counter_signal: str | None
    status_signal: str | None
    signals: tuple[SignalSpec, ...]
    notes: str = ""
    path: Path | None = None
    kind: str = field(default="sensor", init=False)

    def __post_init__(self) -> None:
        src = self.path
        id_max = (1 << 29) - 1 if self.extended else 0x7FF
        _check(0 <= self.arbitration_id <= id_max, src, "frame.arbitration_id",
               "out of the id space")
        _check(1 <= self.dlc <= 8, src, "frame.dlc", "must be 1..8 (classic CAN)")
        _check(self.byte_order in _BYTE_ORDERS, src, "frame.byte_order",
               f"must be one of {_BYTE_ORDERS}")
        _check(math.isfinite(self.rate_hz) and self.rate_hz > 0, src, "frame.rate_hz",
               "must be > 0")
        _check(self.bitrate > 0, src, "bus.bitrate", "must be > 0")
        _check(len(self.signals) > 0, src, "signals", "at least one signal")
        used = [False] * 8
        names: set[str] = set()
        for i, s in enumerate(self.signals):
            key = f"signals[{i}]"
            _check(s.name not in names, src, f"{key}.name", f"duplicate signal {s.name!r}")
            names.add(s.name)
            _check(s.bits in (8, 16, 32), src, f"{key}.bits", "must be 8, 16 or 32")
            _check(s.start_byte >= 0 and s.start_byte + s.bits // 8 <= self.dlc, src,
                   f"{key}.start_byte", f"signal does not fit in dlc {self.dlc}")
            for b in range(s.start_byte, min(8, s.start_byte + s.bits // 8)):
                _check(not used[b], src, f"{key}.start_byte", f"byte {b} used twice")
                used[b] = True
            _check(math.isfinite(s.scale) and s.scale != 0, src, f"{key}.scale",
                   "must be finite and non-zero")
            _check(math.isfinite(s.offset), src, f"{key}.offset", "must be finite")
            _check_range((s.min, s.max), src, f"{key}.min")
            lo, hi = s.raw_range
            phys = sorted((lo * s.scale + s.offset, hi * s.scale + s.offset))
            _check(phys[0] <= s.min + 1e-9 * abs(s.min) and s.max <= phys[1] + 1e-9 * abs(s.max),
                   src, f"{key}.max", f"[min, max] exceeds what {s.bits} bits can carry "
                   f"({phys[0]:g}..{phys[1]:g})")
        for key, name in (("frame.counter_signal", self.counter_signal),
                          ("frame.status_signal", self.status_signal)):
            if name is not None:
                _check(name in names, src, key, f"no signal named {name!r}")
        if self.counter_signal is not None:
            sig = self.signal(self.counter_signal)
            _check(not sig.signed and sig.scale == 1 and sig.offset == 0, src,
                   "frame.counter_signal", "a counter must be unsigned, scale 1, offset 0")

    def signal(self, name: str) -> SignalSpec:
        for s in self.signals:
            if s.name == name:
                return s
        raise KeyError(name)

    @property
    def value_names(self) -> tuple[str, ...]:
        """Signals carrying values (not the counter)."""
        return tuple(s.name for s in self.signals if s.name != self.counter_signal)


# --------------------------------------------------------------------------------------
# strict TOML reading


def _check(ok: bool, source: Path | None, key: str, message: str) -> None:
    if not ok:
        raise ProfileError(message, source=source, key=key)


def _check_range(rng: tuple[float, float], source: Path | None, key: str) -> None:
    lo, hi = rng
    _check(math.isfinite(lo) and math.isfinite(hi), source, key, "range must be finite")
    _check(lo < hi, source, key, f"inverted or empty range [{lo}, {hi}]")


class _Table:
    """A TOML table read key by key; ``done()`` rejects keys nobody asked for."""

    def __init__(self, data: Any, source: Path, prefix: str) -> None:
        if not isinstance(data, dict):
            raise ProfileError("must be a table", source=source, key=prefix or None)
        self.data = data
        self.source = source
        self.prefix = prefix
        self.seen: set[str] = set()

    def _key(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def _get(self, key: str, required: bool) -> Any:
        self.seen.add(key)
        if key not in self.data:
            if required:
                raise ProfileError("missing key", source=self.source, key=self._key(key))
            return None
        return self.data[key]

    def text(self, key: str, required: bool = True, default: str = "") -> str:
        v = self._get(key, required)
        if v is None:
            return default
        if not isinstance(v, str):
            raise ProfileError(f"must be a string, got {type(v).__name__}",
                               source=self.source, key=self._key(key))
        return v

    def flag(self, key: str) -> bool:
        v = self._get(key, True)
        if not isinstance(v, bool):
            raise ProfileError(f"must be true or false, got {type(v).__name__}",
                               source=self.source, key=self._key(key))
        return v

    def integer(self, key: str) -> int:
        return finite_int(self._get(key, True), self._key(key), source=self.source,
                          error=ProfileError)

    def number(self, key: str) -> float:
        return finite_float(self._get(key, True), self._key(key), source=self.source,
                            error=ProfileError)

    def pair(self, key: str, required: bool = True) -> tuple[float, float] | None:
        v = self._get(key, required)
        if v is None:
            return None
        if not isinstance(v, list) or len(v) != 2:
            raise ProfileError("must be a list of two numbers [min, max]",
                               source=self.source, key=self._key(key))
        rng = (finite_float(v[0], self._key(key), source=self.source, error=ProfileError),
               finite_float(v[1], self._key(key), source=self.source, error=ProfileError))
        _check_range(rng, self.source, self._key(key))
        return rng

    def ints(self, key: str) -> tuple[int, ...]:
        v = self._get(key, True)
        if not isinstance(v, list) or any(isinstance(x, bool) or not isinstance(x, int)
                                           for x in v):
            raise ProfileError("must be a list of integers", source=self.source,
                               key=self._key(key))
        return tuple(v)

    def texts(self, key: str) -> tuple[str, ...]:
        v = self._get(key, True)
        if not isinstance(v, list) or any(not isinstance(x, str) for x in v):
            raise ProfileError("must be a list of strings", source=self.source,
                               key=self._key(key))
        return tuple(v)

    def codes(self, key: str, required: bool = True) -> dict[int, str]:
        v = self._get(key, required)
        if v is None:
            return {}
        if not isinstance(v, dict):
            raise ProfileError("must be a table of \"code\" = \"name\"", source=self.source,
                               key=self._key(key))
        out: dict[int, str] = {}
        for k, name in v.items():
            try:
                code = int(k, 0)
            except ValueError:
                raise ProfileError(f"code {k!r} is not an integer", source=self.source,
                                   key=f"{self._key(key)}.{k}") from None
            if not isinstance(name, str) or not name:
                raise ProfileError("must be a non-empty string", source=self.source,
                                   key=f"{self._key(key)}.{k}")
            out[code] = name
        return out

    def table(self, key: str) -> _Table:
        return _Table(self._get(key, True), self.source, self._key(key))

    def tables(self, key: str) -> list[_Table]:
        v = self._get(key, True)
        if not isinstance(v, list) or not v:
            raise ProfileError("must be a non-empty array of tables [[...]]",
                               source=self.source, key=self._key(key))
        return [_Table(x, self.source, f"{self._key(key)}[{i}]") for i, x in enumerate(v)]

    def done(self) -> None:
        check_keys(self.data, self.seen, source=self.source, prefix=self.prefix,
                   error=ProfileError)


def _read_toml(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise ProfileError("no such profile file", source=path)
    return load_toml(path, error=ProfileError)


def _actuator_from_dict(data: dict[str, Any], path: Path) -> ActuatorProfile:
    top = _Table(data, path, "")
    top.text("schema")
    top.text("kind")
    name = top.text("name")
    model = top.text("model")
    firmware = top.text("firmware")
    mode = top.text("mode")
    if mode != "MIT":
        raise ProfileError(f"only MIT mode is supported, got {mode!r}", source=path, key="mode")
    description = top.text("description")
    sources = top.texts("sources")
    notes = top.text("notes", required=False)
    bus = top.table("bus")
    bitrate = bus.integer("bitrate")
    bus.done()
    ids = top.table("ids")
    default_motor_id = ids.integer("default_motor_id")
    command_extended = ids.flag("command_extended")
    command_id_base = ids.integer("command_id_base")
    reply_id_mode = ids.text("reply_id_mode")
    reply_id_base = ids.integer("reply_id_base")
    reply_extended = ids.flag("reply_extended")
    ids.done()
    cmd = top.table("command")
    command_layout = cmd.text("layout")
    float_convention = cmd.text("float_convention")
    out_of_range = cmd.text("out_of_range")
    ranges = {k: cmd.pair(k) for k in ("p_range_rad", "v_range_rad_s", "kp_range", "kd_range",
                                        "t_range_nm")}
    cmd.done()
    rep = top.table("reply")
    reply_layout = rep.text("layout")
    reply_dlc = rep.integer("dlc")
    accept = rep.ints("accept_dlc")
    torque_field = rep.text("torque_field")
    current_range = rep.pair("current_range_a", required=False)
    byte6 = rep.text("byte6")
    temperature = rep.text("temperature")
    vrange = rep.pair("bus_voltage_range_v", required=False)
    byte7 = rep.text("byte7")
    over_t = rep.number("over_temperature_c")
    codes = rep.codes("error_codes")
    rep.done()
    mech = top.table("mechanics")
    axis = mech.integer("axis_direction")
    gear = mech.number("gear_ratio")
    kt = mech.number("torque_constant_nm_per_a")
    mech.done()
    tim = top.table("timing")
    blackout = tim.number("zero_blackout_s")
    timeout = tim.number("command_timeout_s")
    tim.done()
    top.done()
    r: dict[str, tuple[float, float]] = {k: v for k, v in ranges.items() if v is not None}
    return ActuatorProfile(
        name=name, model=model, firmware=firmware, mode=mode, description=description,
        sources=sources, bitrate=bitrate, default_motor_id=default_motor_id,
        command_extended=command_extended, command_id_base=command_id_base,
        reply_id_mode=reply_id_mode, reply_id_base=reply_id_base,
        reply_extended=reply_extended, command_layout=command_layout,
        float_convention=float_convention, out_of_range=out_of_range,
        p_range_rad=r["p_range_rad"], v_range_rad_s=r["v_range_rad_s"],
        kp_range=r["kp_range"], kd_range=r["kd_range"], t_range_nm=r["t_range_nm"],
        reply_layout=reply_layout, reply_dlc=reply_dlc, reply_accept_dlc=accept,
        torque_field=torque_field, current_range_a=current_range, byte6=byte6,
        temperature=temperature, bus_voltage_range_v=vrange, byte7=byte7,
        over_temperature_c=over_t, error_codes=codes, axis_direction=axis, gear_ratio=gear,
        torque_constant_nm_per_a=kt, zero_blackout_s=blackout, command_timeout_s=timeout,
        notes=notes, path=path,
    )


def _sensor_from_dict(data: dict[str, Any], path: Path) -> SensorProfile:
    top = _Table(data, path, "")
    top.text("schema")
    top.text("kind")
    name = top.text("name")
    description = top.text("description")
    sources = top.texts("sources")
    notes = top.text("notes", required=False)
    bus = top.table("bus")
    bitrate = bus.integer("bitrate")
    bus.done()
    fr = top.table("frame")
    arbitration_id = fr.integer("arbitration_id")
    extended = fr.flag("extended")
    dlc = fr.integer("dlc")
    byte_order = fr.text("byte_order")
    rate_hz = fr.number("rate_hz")
    counter = fr.text("counter_signal") or None
    status = fr.text("status_signal") or None
    fr.done()
    signals = []
    for t in top.tables("signals"):
        spec = SignalSpec(
            name=t.text("name"), start_byte=t.integer("start_byte"), bits=t.integer("bits"),
            signed=t.flag("signed"), scale=t.number("scale"), offset=t.number("offset"),
            unit=t.text("unit"), min=t.number("min"), max=t.number("max"),
            flags=t.codes("flags", required=False),
            description=t.text("description", required=False),
        )
        t.done()
        signals.append(spec)
    top.done()
    return SensorProfile(
        name=name, description=description, sources=sources, bitrate=bitrate,
        arbitration_id=arbitration_id, extended=extended, dlc=dlc, byte_order=byte_order,
        rate_hz=rate_hz, counter_signal=counter, status_signal=status,
        signals=tuple(signals), notes=notes, path=path,
    )


def _profile_from_file(path: Path) -> ActuatorProfile | SensorProfile:
    data = _read_toml(path)
    schema = data.get("schema")
    kind = data.get("kind")
    if schema == ACTUATOR_SCHEMA and kind == "actuator":
        return _actuator_from_dict(data, path)
    if schema == SENSOR_SCHEMA and kind == "sensor":
        return _sensor_from_dict(data, path)
    if "schema" not in data:
        raise ProfileError("missing key", source=path, key="schema")
    if schema not in (ACTUATOR_SCHEMA, SENSOR_SCHEMA):
        raise ProfileError(f"unknown schema {schema!r} (known: {ACTUATOR_SCHEMA}, "
                           f"{SENSOR_SCHEMA})", source=path, key="schema")
    raise ProfileError(f"kind {kind!r} does not match schema {schema!r}", source=path,
                       key="kind")


# --------------------------------------------------------------------------------------
# lookup


def profile_search_path() -> list[Path]:
    """Folders searched for a profile name, in order.

    (1) ``EXO_CODMP_PROFILE_PATH`` folders, (2) the checkout's ``hw/can_profiles/`` (beside the
    ``exo_codmp`` package), (3) the folders of the installed data package
    ``exo_codmp_profiles`` (setup.py installs ``hw/can_profiles/`` under that name; it is a
    namespace package, located with ``importlib.util.find_spec``).
    """
    dirs: list[Path] = []
    env = os.environ.get(_ENV_PATH, "")
    dirs += [Path(p) for p in env.split(os.pathsep) if p]
    repo = Path(exo_codmp.__file__).resolve().parents[1] / "hw" / "can_profiles"
    if repo.is_dir():
        dirs.append(repo)
    # the installed data package (a namespace package: hw/can_profiles has no __init__.py)
    try:
        import importlib.util

        spec = importlib.util.find_spec(_PACKAGE)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.submodule_search_locations is not None:
        for loc in spec.submodule_search_locations:
            cand = Path(loc)
            if cand.is_dir() and all(cand.resolve() != d.resolve() for d in dirs):
                dirs.append(cand)
    return dirs


def _resolve(name_or_path: str | os.PathLike[str]) -> Path:
    text = os.fspath(name_or_path)
    if text.endswith(".toml") or os.sep in text or (os.altsep and os.altsep in text):
        return Path(text)
    if not text:
        raise ProfileError("empty profile name")
    for d in profile_search_path():
        cand = d / f"{text}.toml"
        if cand.is_file():
            return cand
    known = ", ".join(p.name for p in list_profiles()) or "none"
    raise ProfileError(f"no profile named {text!r} (known: {known})", key="profile")


def load_profile(name_or_path: str | os.PathLike[str]) -> ActuatorProfile | SensorProfile:
    """Load an actuator or sensor profile by name (file stem on the search path) or path."""
    return _profile_from_file(_resolve(name_or_path))


def load_actuator_profile(name_or_path: str | os.PathLike[str]) -> ActuatorProfile:
    """Load an actuator profile; a sensor profile is rejected with :class:`ProfileError`."""
    path = _resolve(name_or_path)
    prof = _profile_from_file(path)
    if not isinstance(prof, ActuatorProfile):
        raise ProfileError("is a sensor profile, an actuator profile is needed", source=path,
                           key="kind")
    return prof


def load_sensor_profile(name_or_path: str | os.PathLike[str]) -> SensorProfile:
    """Load a sensor profile; an actuator profile is rejected with :class:`ProfileError`."""
    path = _resolve(name_or_path)
    prof = _profile_from_file(path)
    if not isinstance(prof, SensorProfile):
        raise ProfileError("is an actuator profile, a sensor profile is needed", source=path,
                           key="kind")
    return prof


def list_profiles() -> list[ProfileInfo]:
    """Every profile on the search path (first occurrence of a name wins), sorted by name."""
    found: dict[str, ProfileInfo] = {}
    for d in profile_search_path():
        for path in sorted(d.glob("*.toml")):
            if path.stem in found:
                continue
            try:
                kind = _read_toml(path).get("kind")
            except ProfileError:
                continue
            if kind in ("actuator", "sensor"):
                found[path.stem] = ProfileInfo(path.stem, str(kind), path)
    return [found[k] for k in sorted(found)]
