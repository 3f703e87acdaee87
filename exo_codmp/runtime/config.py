"""``RuntimeConfig``: everything ``exo-codmp run`` needs, frozen and validated, from one TOML.

Built on the control engineer's :mod:`exo_codmp.config` types and loader (errors name the file
and the dotted key). Layout (every section optional except ``[reference]``'s ``model`` for the
Co-DMP generator; see ``docs/deploying.md`` for a complete example)::

    rate_hz = 1000.0               # control loop rate
    realtime = true                # try SCHED_FIFO + mlockall (recorded, never required)

    [bus]                          # python-can arguments; unset ones come from python-can's
    interface = "socketcan"        # own configuration (can.rc, CAN_INTERFACE, ~/.canrc)
    channel = "can0"
    bitrate = 1000000

    [actuator]
    profile = "ak80-9_mit_v2"      # a name in hw/can_profiles/ or a path to a profile TOML
    motor_id = 1
    firmware_timeout_s = 0.025     # THIS unit's firmware CAN timeout (0 = off); run needs it

    [sensors]                      # profile names or paths; "" = not fitted
    interaction = "interaction_torque"
    foot = "foot_insole"
    imu = "thigh_imu"

    [reference]
    generator = "codmp"            # entry point of group exo_codmp.reference_generators
    # allow_import_path = true     # opt-in: also accept generator = "package.module:factory"
    model = "fit-out/model.json"   # relative paths are relative to this file
    pair = 1
    participant = "P1"
    lever_arm_m = 0.15             # knee axis -> cuff (torque -> force mapping)
    interaction_sign = 1           # +1: sensor positive when the exo flexes the knee
    [reference.options]            # extra keyword options for the generator

    [enable]
    reply_timeout_s = 0.2          # re-send "enter motor mode" after this long without a reply
    attempts = 3                   # ... at most this many times
    timeout_s = 0.5                # every device must be ready (answered, fresh) by then

    [guard]                        # the bus guardian (exo_codmp.runtime.guard)
    enabled = true                 # run starts it beside itself
    missed_periods = 3.0           # it stops the actuator after this many silent periods

    [model]       # exo_codmp.config.LegModelConfig
    [controller]  # exo_codmp.config.ControllerConfig
    [safety]      # exo_codmp.config.SafetyConfig
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

from exo_codmp.config import (
    ControllerConfig,
    LegModelConfig,
    SafetyConfig,
    check_controller_within_safety,
    config_from_dict,
)
from exo_codmp.errors import InputError
from exo_codmp.runtime.codmp_options import FROM_MODEL_FILE_KEYS, CoDMPOptions
from exo_codmp.userfiles import finite_float, finite_int, is_finite_number, load_toml

__all__ = [
    "ActuatorConfig",
    "BusConfig",
    "EnableConfig",
    "GuardConfig",
    "ReferenceConfig",
    "RuntimeConfig",
    "SensorsConfig",
    "load_runtime_config",
    "naming_config_key",
]


@dataclass(frozen=True)
class BusConfig:
    """python-can bus arguments; ``None`` leaves the value to python-can's configuration."""

    interface: str | None = None
    channel: str | None = None
    bitrate: int | None = None
    receive_own_messages: bool = False

    def __post_init__(self) -> None:
        if self.bitrate is not None:
            finite_int(self.bitrate, "bitrate", lo=10_000, hi=8_000_000)

    def kwargs(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k in ("interface", "channel", "bitrate"):
            v = getattr(self, k)
            if v is not None:
                out[k] = v
        if self.receive_own_messages:
            out["receive_own_messages"] = True
        return out


#: Above this a firmware CAN timeout is too long to count as a watchdog (``run`` warns).
FIRMWARE_TIMEOUT_WARN_S = 0.1


@dataclass(frozen=True)
class ActuatorConfig:
    profile: str = "ak80-9_mit_v2"
    motor_id: int | None = None
    reply_timeout_s: float | None = None
    #: The unit's firmware command watchdog ("CAN timeout"), as the unit was configured (a
    #: per-unit setting, not the model's): 0 = off. ``run`` refuses a config without it.
    firmware_timeout_s: float | None = None

    def __post_init__(self) -> None:
        if not self.profile:
            raise InputError("must name an actuator profile", key="profile")
        if self.motor_id is not None:
            finite_int(self.motor_id, "motor_id", lo=0, hi=0x7FF)
        if self.reply_timeout_s is not None:
            finite_float(self.reply_timeout_s, "reply_timeout_s", lo=0.0, lo_open=True, hi=1.0)
        if self.firmware_timeout_s is not None:
            finite_float(self.firmware_timeout_s, "firmware_timeout_s", lo=0.0, hi=60.0)


@dataclass(frozen=True)
class SensorsConfig:
    """Sensor profile names or paths; an empty string means the sensor is not fitted."""

    interaction: str = "interaction_torque"
    foot: str = "foot_insole"
    imu: str = "thigh_imu"

    def __post_init__(self) -> None:
        if not self.interaction:
            raise InputError("the interaction-torque sensor is required", key="interaction")


@dataclass(frozen=True)
class ReferenceConfig:
    generator: str = "codmp"
    model: str | None = None
    pair: int | None = None
    participant: str = "P1"
    lever_arm_m: float = 0.15
    interaction_sign: int = 1
    online_regression: bool = False
    allow_import_path: bool = False
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.generator, str) or not self.generator:
            raise InputError("must name a generator", key="generator")
        if ":" in self.generator and self.allow_import_path is not True:
            raise InputError(
                f"{self.generator!r} is a code path, not a registered generator name; a config "
                "names installed plug-ins only (entry points of exo_codmp.reference_generators)"
                "; set allow_import_path = true in [reference] to load code by path",
                key="generator")
        finite_float(self.lever_arm_m, "lever_arm_m", lo=0.01, hi=1.0)
        if self.interaction_sign not in (1, -1):
            raise InputError("must be 1 or -1", key="interaction_sign")
        if not isinstance(self.options, dict):
            raise InputError("must be a table", key="options")
        if self.generator == "codmp":
            if not self.model:
                raise InputError("the codmp generator needs a model file (exo-codmp fit)",
                                 key="model")
            # every option checked at load time, naming reference.options.KEY
            CoDMPOptions.from_mapping(
                {k: v for k, v in self.options.items() if k not in FROM_MODEL_FILE_KEYS},
                prefix="options")

    def generator_options(self) -> dict[str, Any]:
        """Keyword options for the generator factory."""
        if self.generator != "codmp":
            return dict(self.options)
        opts: dict[str, Any] = {"model": self.model, "participant": self.participant,
                                "lever_arm_m": self.lever_arm_m,
                                "interaction_sign": self.interaction_sign,
                                "online_regression": self.online_regression}
        if self.pair is not None:
            opts["pair"] = self.pair
        opts.update(self.options)
        return opts


@dataclass(frozen=True)
class EnableConfig:
    """The enable sequence: motor mode, wait until every device is ready, then the safety soft
    start; ``timeout_s``: enable failed if not every device is ready by then (s)."""

    reply_timeout_s: float = 0.2
    attempts: int = 3
    timeout_s: float = 0.5

    def __post_init__(self) -> None:
        finite_float(self.reply_timeout_s, "reply_timeout_s", lo=0.001, hi=10.0)
        finite_float(self.timeout_s, "timeout_s", lo=0.01, hi=60.0)
        finite_int(self.attempts, "attempts", lo=1, hi=20)


@dataclass(frozen=True)
class GuardConfig:
    """The bus guardian (``exo-codmp guard``, docs/deploying.md): ``run`` starts it beside
    itself unless ``enabled = false``; it stops the actuator when the controller's command
    frames stop for ``missed_periods`` control periods (unset: see
    :meth:`RuntimeConfig.guard_missed_periods`)."""

    enabled: bool = True
    missed_periods: float | None = None

    def __post_init__(self) -> None:
        if self.missed_periods is not None:
            finite_float(self.missed_periods, "missed_periods", lo=2.0, hi=1000.0)


#: The guardian's deadline in control periods when ``[guard] missed_periods`` is not set: 3 for
#: a controller that runs SCHED_FIFO (``realtime = true``), 20 for one that does not, whose
#: worst ticks were measured at 4-5 ms on an idle 2-core machine (a 3-period guardian stopped
#: such a live controller in 3 of 3 runs of tests/runtime/test_runtime_stream_kill.py).
GUARD_MISSED_PERIODS_REALTIME = 3.0
GUARD_MISSED_PERIODS_NOT_REALTIME = 20.0


@dataclass(frozen=True)
class RuntimeConfig:
    """The deployment configuration of ``exo-codmp run`` (module docstring for the TOML)."""

    rate_hz: float = 1000.0
    realtime: bool = True
    bus: BusConfig = field(default_factory=BusConfig)
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    sensors: SensorsConfig = field(default_factory=SensorsConfig)
    reference: ReferenceConfig = field(default_factory=lambda: ReferenceConfig("fourier"))
    enable: EnableConfig = field(default_factory=EnableConfig)
    guard: GuardConfig = field(default_factory=GuardConfig)
    model: LegModelConfig = field(default_factory=LegModelConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    source: str | None = None

    def __post_init__(self) -> None:
        finite_float(self.rate_hz, "rate_hz", lo=10.0, hi=10_000.0)
        dt = 1.0 / self.rate_hz
        if not math.isclose(self.controller.dt_s, dt, rel_tol=1e-6):
            raise InputError(f"must equal 1/rate_hz = {dt:g} s", key="controller.dt_s")
        if not math.isclose(self.safety.dt_s, dt, rel_tol=1e-6):
            raise InputError(f"must equal 1/rate_hz = {dt:g} s", key="safety.dt_s")
        check_controller_within_safety(self.controller, self.safety, len(self.model.actuated))

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def guard_missed_periods(self) -> float:
        """The guardian's deadline in periods: ``[guard] missed_periods`` if set, else 3 with
        ``realtime = true`` and 20 without (a controller without SCHED_FIFO has ticks of
        several ms, which a 3-period guardian would take for a dead controller)."""
        if self.guard.missed_periods is not None:
            return self.guard.missed_periods
        return (GUARD_MISSED_PERIODS_REALTIME if self.realtime
                else GUARD_MISSED_PERIODS_NOT_REALTIME)


@contextlib.contextmanager
def naming_config_key(config: RuntimeConfig, key: str) -> Iterator[None]:
    """Turn an :class:`InputError` that names no file into one naming ``config``'s file and
    the config key the value came from (a profile name, a bus argument, a generator option).

    ``key`` is the section or key (``"bus"``, ``"actuator.profile"``, ``"reference"``); the
    error's own key is appended when it is a field of that section (``bus.interface``,
    ``reference.options.ilc_Q``) and kept when it already is a dotted config key.
    """
    try:
        yield
    except InputError as err:
        if err.source is not None or config.source is None:
            raise
        k = err.key
        if k is None or k == key.rsplit(".", 1)[-1]:
            full = key
        elif k.startswith(f"{key}."):
            full = k
        elif key == "reference":
            full = f"reference.options.{k}"
        elif "." in key:
            full = key
        else:
            full = f"{key}.{k}"
        raise InputError(err.message, source=config.source, key=full) from err


def load_runtime_config(path: str | PathLike[str]) -> RuntimeConfig:
    """Load and validate a runtime TOML; relative model paths resolve against its folder.

    Raises
    ------
    InputError
        Naming the file and the dotted key (unknown key, wrong type, failed validation).
    """
    p = Path(path)
    data = dict(load_toml(p))
    ref = data.get("reference")
    if isinstance(ref, dict) and isinstance(ref.get("model"), str):
        m = Path(ref["model"]).expanduser()
        if not m.is_absolute():
            ref = {**ref, "model": str((p.parent / m).resolve())}
            data["reference"] = ref
    if "source" in data:
        raise InputError("unknown key", source=p, key="source")
    rate = data.get("rate_hz", 1000.0)
    if is_finite_number(rate) and rate > 0:
        # controller.dt_s / safety.dt_s default to the loop period
        for sec in ("controller", "safety"):
            tab = data.get(sec)
            if tab is None:
                data[sec] = {"dt_s": 1.0 / rate}
            elif isinstance(tab, dict) and "dt_s" not in tab:
                data[sec] = {**tab, "dt_s": 1.0 / rate}
    cfg = config_from_dict(RuntimeConfig, data, source=p)
    object.__setattr__(cfg, "source", str(p))
    model = cfg.reference.model
    if model is not None and not Path(model).is_file():
        raise InputError(f"no such model file {model!r}", source=p, key="reference.model")
    return cfg
