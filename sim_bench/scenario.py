"""Bench scenarios: TOML files in ``sim_bench/scenarios/``, loaded strictly.

A scenario file (every field documented in ``docs/bench.md``)::

    [scenario]
    name = "nominal"              # required, a word
    description = "..."           # optional
    duration_s = 60.0             # required, > 0
    seed = 1                      # required, integer >= 0
    dt_s = 0.001                  # bench tick (the controller period), default 0.001
    physics_dt_s = 0.001          # internal plant/firmware step, divides dt_s, default 0.001

    [devices]                     # optional; profile names or paths
    actuator = "ak80-9_mit_v2"
    motor_id = 1
    interaction = "interaction_torque"   # sensor profiles; "" disables that sensor
    foot = "foot_insole"
    imu = "thigh_imu"
    sensor_noise = true           # seeded Gaussian noise on the sensors

    [walker]                      # optional: any field of sim_bench.walker.WalkerParams
                                  # but seed (the scenario's); stride_cv = 0.02: 2 % stride CV
    [plant]                       # optional: any field of sim_bench.plant.PlantParams
    [firmware]                    # optional: any field of sim_bench.firmware.FirmwareParams

    [[events]]                    # optional: what the walker does
    kind = "cadence"              # cadence | stumble | stand
    start_s = 20.0
    end_s = 60.0                  # optional (default: the end of the run)
    params = { scale = 1.2 }      # cadence: scale; stumble: torque_nm; stand: none

    [[faults]]                    # optional: see sim_bench.faults.FAULT_KINDS
    kind = "frame_loss"
    start_s = 10.0
    end_s = 20.0
    params = { percent = 10.0 }

    [expectations]                # optional: numbers/booleans/strings the acceptance checks

Every unknown table or key, wrong type or out-of-range value raises :class:`ScenarioError`
(an ``InputError``) naming the file and the dotted key, e.g.
``bad.toml: key 'faults[1].params.percent': must be in [0, 100]``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from exo_codmp.errors import InputError
from exo_codmp.userfiles import check_keys, finite_float, is_finite_number, load_toml
from sim_bench.faults import FaultSpec
from sim_bench.firmware import FirmwareParams
from sim_bench.plant import PlantParams
from sim_bench.walker import WalkerParams

__all__ = [
    "EVENT_KINDS",
    "DeviceConfig",
    "EventSpec",
    "Scenario",
    "ScenarioError",
    "list_scenarios",
    "load_scenario",
    "parse_scenario",
    "scenario_dir",
]

EVENT_KINDS: dict[str, dict[str, type | tuple[type, ...]]] = {
    "cadence": {"scale": (int, float)},
    "stumble": {"torque_nm": (int, float)},
    "stand": {},
}
_EVENT_REQUIRED = {"cadence": ("scale",), "stumble": ("torque_nm",), "stand": ()}
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


class ScenarioError(InputError):
    """A scenario file is missing, not TOML, or has a missing/unknown/ill-typed key."""


@dataclass(frozen=True)
class EventSpec:
    """A walker event on ``[start_s, end_s)``."""

    kind: str
    start_s: float
    end_s: float
    params: Mapping[str, float] = field(default_factory=dict)

    def active(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True)
class DeviceConfig:
    """Which profiles the bench emulates."""

    actuator: str = "ak80-9_mit_v2"
    motor_id: int | None = None
    interaction: str = "interaction_torque"
    foot: str = "foot_insole"
    imu: str = "thigh_imu"
    sensor_noise: bool = True


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring for the file format)."""

    name: str
    duration_s: float
    seed: int
    description: str = ""
    dt_s: float = 0.001
    physics_dt_s: float = 0.001
    devices: DeviceConfig = field(default_factory=DeviceConfig)
    walker: WalkerParams = field(default_factory=WalkerParams)
    plant: PlantParams = field(default_factory=PlantParams)
    firmware: FirmwareParams = field(default_factory=FirmwareParams)
    events: tuple[EventSpec, ...] = ()
    faults: tuple[FaultSpec, ...] = ()
    expectations: Mapping[str, Any] = field(default_factory=dict)
    source: str | None = None

    def __post_init__(self) -> None:
        src = self.source
        if not _NAME_RE.match(self.name):
            raise ScenarioError(f"not a valid name: {self.name!r}", source=src,
                                key="scenario.name")
        for key, value in (("duration_s", self.duration_s), ("dt_s", self.dt_s),
                           ("physics_dt_s", self.physics_dt_s)):
            finite_float(value, f"scenario.{key}", source=src, error=ScenarioError, lo=0.0,
                         lo_open=True)
        if not 1e-5 <= self.physics_dt_s <= 2e-3:
            raise ScenarioError("must be in [1e-5, 2e-3] s", source=src,
                                key="scenario.physics_dt_s")
        ratio = self.dt_s / self.physics_dt_s
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ScenarioError("dt_s must be an integer multiple of physics_dt_s", source=src,
                                key="scenario.dt_s")
        if self.seed < 0:
            raise ScenarioError("must be >= 0", source=src, key="scenario.seed")
        if self.walker.seed != self.seed:  # the walker's stride generator: the scenario's seed
            object.__setattr__(self, "walker", replace(self.walker, seed=self.seed))

    @property
    def substeps(self) -> int:
        return round(self.dt_s / self.physics_dt_s)

    def with_changes(self, **changes: Any) -> Scenario:
        """A copy with some fields replaced (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return Scenario(**values)

    def fault_kinds(self) -> list[str]:
        return [f.kind for f in self.faults]


# ------------------------------------------------------------------------------------------


def scenario_dir() -> Path:
    """The folder of the bundled scenarios."""
    return Path(str(resources.files("sim_bench") / "scenarios"))


def list_scenarios() -> list[str]:
    """Names of the bundled scenarios, sorted."""
    return sorted(p.stem for p in scenario_dir().glob("*.toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a bundled scenario by name (``"nominal"``) or a scenario file by path."""
    text_name = str(name_or_path)
    if text_name.endswith(".toml") or "/" in text_name or "\\" in text_name:
        path = Path(text_name)
    else:
        path = scenario_dir() / f"{text_name}.toml"
        if not path.exists():
            raise ScenarioError(f"unknown scenario {text_name!r} (bundled: "
                                f"{', '.join(list_scenarios())})", key="scenario")
    data = load_toml(path, error=ScenarioError)
    return parse_scenario(data, source=str(path))


def _err(msg: str, src: str | None, key: str) -> ScenarioError:
    return ScenarioError(msg, source=src, key=key)


def _table(data: Any, src: str | None, key: str) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise _err("must be a table", src, key)
    return data


def _number(value: Any, src: str | None, key: str) -> float:
    return finite_float(value, key, source=src, error=ScenarioError)


def _unknown(table: Mapping[str, Any], allowed: set[str] | tuple[str, ...], src: str | None,
             prefix: str) -> None:
    check_keys(table, allowed, source=src, prefix=prefix, error=ScenarioError)


def _dataclass_from(cls: type, table: Any, src: str | None, prefix: str) -> Any:
    table = _table(table, src, prefix)
    names = {f.name: f for f in fields(cls)}
    _unknown(table, set(names), src, prefix)
    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        default = names[key].default
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise _err("must be true or false", src, f"{prefix}.{key}")
            kwargs[key] = value
        else:
            kwargs[key] = _number(value, src, f"{prefix}.{key}")
    try:
        return cls(**kwargs)
    except InputError as err:
        raise _err(err.message, src, f"{prefix}.{err.key}" if err.key else prefix) from err


def _devices(table: Any, src: str | None) -> DeviceConfig:
    table = _table(table, src, "devices")
    names = {f.name for f in fields(DeviceConfig)}
    _unknown(table, names, src, "devices")
    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        k = f"devices.{key}"
        if key == "motor_id":
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
                raise _err("must be an integer 0..255", src, k)
        elif key == "sensor_noise":
            if not isinstance(value, bool):
                raise _err("must be true or false", src, k)
        elif not isinstance(value, str):
            raise _err("must be a string (a profile name or path)", src, k)
        kwargs[key] = value
    if kwargs.get("actuator", "x") == "":
        raise _err("an actuator profile is required", src, "devices.actuator")
    return DeviceConfig(**kwargs)


def _window(item: dict[str, Any], src: str | None, key: str, duration_s: float
            ) -> tuple[float, float]:
    if "start_s" not in item:
        raise _err("missing key", src, f"{key}.start_s")
    start = _number(item["start_s"], src, f"{key}.start_s")
    end = _number(item["end_s"], src, f"{key}.end_s") if "end_s" in item else math.inf
    if start < 0:
        raise _err("must be >= 0", src, f"{key}.start_s")
    if not end > start:
        raise _err("must be > start_s", src, f"{key}.end_s")
    if start >= duration_s:
        raise _err(f"starts after the end of the run ({duration_s:g} s)", src, f"{key}.start_s")
    return start, end


def _events(items: Any, src: str | None, duration_s: float) -> tuple[EventSpec, ...]:
    if not isinstance(items, list):
        raise _err("must be an array of tables ([[events]])", src, "events")
    out = []
    for i, item in enumerate(items):
        key = f"events[{i}]"
        item = _table(item, src, key)
        _unknown(item, ("kind", "start_s", "end_s", "params"), src, key)
        kind = item.get("kind")
        if not isinstance(kind, str) or kind not in EVENT_KINDS:
            raise _err(f"unknown event kind {kind!r} (known: {', '.join(EVENT_KINDS)})", src,
                       f"{key}.kind")
        start, end = _window(item, src, key, duration_s)
        params = _table(item.get("params", {}), src, f"{key}.params")
        _unknown(params, set(EVENT_KINDS[kind]), src, f"{key}.params")
        values = {}
        for pname in _EVENT_REQUIRED[kind]:
            if pname not in params:
                raise _err(f"required for {kind}", src, f"{key}.params.{pname}")
        for pname, value in params.items():
            values[pname] = _number(value, src, f"{key}.params.{pname}")
        if kind == "cadence" and not 0.3 <= values["scale"] <= 3.0:
            raise _err("must be in [0.3, 3]", src, f"{key}.params.scale")
        if kind == "stumble" and abs(values["torque_nm"]) > 200.0:
            raise _err("must be within +-200 N m", src, f"{key}.params.torque_nm")
        out.append(EventSpec(kind, start, end, values))
    return tuple(out)


def _faults(items: Any, src: str | None, duration_s: float) -> tuple[FaultSpec, ...]:
    if not isinstance(items, list):
        raise _err("must be an array of tables ([[faults]])", src, "faults")
    out = []
    for i, item in enumerate(items):
        key = f"faults[{i}]"
        item = _table(item, src, key)
        _unknown(item, ("kind", "start_s", "end_s", "params"), src, key)
        if "kind" not in item:
            raise _err("missing key", src, f"{key}.kind")
        if not isinstance(item["kind"], str):
            raise _err("must be a string", src, f"{key}.kind")
        start, end = _window(item, src, key, duration_s)
        if "end_s" not in item:
            raise _err("missing key (a fault needs its window)", src, f"{key}.end_s")
        params = _table(item.get("params", {}), src, f"{key}.params")
        try:
            out.append(FaultSpec(item["kind"], start, end, dict(params)))
        except InputError as err:
            raise _err(err.message, src, f"{key}.{err.key}" if err.key else key) from err
    return tuple(out)


def _expectations(table: Any, src: str | None) -> dict[str, Any]:
    table = _table(table, src, "expectations")
    for key, value in table.items():
        ok = (isinstance(value, (bool, int, float, str))
              or (isinstance(value, list) and all(isinstance(v, str) for v in value)))
        if not ok:
            raise _err("must be a number, boolean, string or list of strings", src,
                       f"expectations.{key}")
        if isinstance(value, (int, float)) and not isinstance(value, bool) \
                and not is_finite_number(value):
            raise _err("must be finite", src, f"expectations.{key}")
    return dict(table)


def parse_scenario(data: Mapping[str, Any], *, source: str | None = None) -> Scenario:
    """Validate a decoded TOML document into a :class:`Scenario`."""
    src = source
    _unknown(data, ("scenario", "devices", "walker", "plant", "firmware", "events", "faults",
                    "expectations"), src, "")
    if "scenario" not in data:
        raise _err("missing table", src, "scenario")
    head = _table(data["scenario"], src, "scenario")
    _unknown(head, ("name", "description", "duration_s", "seed", "dt_s", "physics_dt_s"), src,
             "scenario")
    for req in ("name", "duration_s", "seed"):
        if req not in head:
            raise _err("missing key", src, f"scenario.{req}")
    name = head["name"]
    if not isinstance(name, str):
        raise _err("must be a string", src, "scenario.name")
    description = head.get("description", "")
    if not isinstance(description, str):
        raise _err("must be a string", src, "scenario.description")
    seed = head["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise _err("must be an integer", src, "scenario.seed")
    duration = _number(head["duration_s"], src, "scenario.duration_s")
    if duration <= 0:
        raise _err("must be > 0", src, "scenario.duration_s")
    kwargs: dict[str, Any] = {
        "name": name, "description": description, "duration_s": duration, "seed": seed,
        "source": src,
    }
    for key in ("dt_s", "physics_dt_s"):
        if key in head:
            kwargs[key] = _number(head[key], src, f"scenario.{key}")
    if "devices" in data:
        kwargs["devices"] = _devices(data["devices"], src)
    if "walker" in data:
        walker = _table(data["walker"], src, "walker")
        if "seed" in walker:
            raise _err("set by scenario.seed (the walker's stride generator uses the "
                       "scenario's seed)", src, "walker.seed")
        kwargs["walker"] = _dataclass_from(WalkerParams, walker, src, "walker")
    if "plant" in data:
        kwargs["plant"] = _dataclass_from(PlantParams, data["plant"], src, "plant")
    if "firmware" in data:
        kwargs["firmware"] = _dataclass_from(FirmwareParams, data["firmware"], src, "firmware")
    if "events" in data:
        kwargs["events"] = _events(data["events"], src, duration)
    if "faults" in data:
        kwargs["faults"] = _faults(data["faults"], src, duration)
    if "expectations" in data:
        kwargs["expectations"] = _expectations(data["expectations"], src)
    return Scenario(**kwargs)
