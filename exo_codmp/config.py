"""Frozen, validated configuration dataclasses and the TOML loader.

Every configuration object here is a frozen dataclass that validates itself in
``__post_init__`` and raises :class:`exo_codmp.errors.InputError` naming the key. They are
composable: a section may hold other sections (e.g. ``ControllerConfig.osqp``), and other
areas build their own top-level configuration from these (``RuntimeConfig`` with fields of
type :class:`LegModelConfig`, :class:`ControllerConfig`, :class:`SafetyConfig`) and load it
with the same generic :func:`config_from_dict`.

Public API
----------
``load_toml(path) -> dict``
    Parse a TOML file; a syntax error raises ``InputError(source=path, line=...)``.
``config_from_dict(cls, data, *, source=None, prefix="") -> cls``
    Build any config dataclass (nested sections included) from a mapping. Unknown keys,
    wrong types and failed validation raise ``InputError(source=source, key="a.b.c")``.
    Fields of type ``tuple[float, ...]`` accept a scalar or a list; fields of nested
    dataclass type accept a table; missing keys take the field default.
``load_config(cls, path, *, section=None) -> cls``
    ``config_from_dict(cls, load_toml(path)[section], source=path, prefix=section)``.
``ExoLinkConfig(mass_kg=0.0, com_from_proximal_m=0.0, inertia_kgm2=0.0)``
    One exoskeleton link rigidly strapped to a leg segment; COM measured along the segment
    from its proximal joint (m), inertia about the COM and the joint axis (kg·m²).
``ExoConfig(thigh=ExoLinkConfig(...), shank=ExoLinkConfig(...))``
    The exoskeleton's own links (default: a 1.2 kg thigh frame, 0.8 kg shank link).
``LegModelConfig(height_m=1.60, mass_kg=56.0, ankle_angle_rad=0.0, gravity_m_s2=9.81,
actuated=("knee",), exo=ExoConfig(), urdf=None, urdf_joints=("hip", "knee"))``
    What :meth:`exo_codmp.model.LegModel.from_config` builds.
``OsqpConfig(eps_abs, eps_rel, max_iter, time_limit_s, adaptive_rho_interval, rho, polishing,
check_termination, scaling)``
    OSQP settings of the tracking QP (see ``docs/controller.md`` for how they were chosen).
``ControllerConfig(dt_s, kp, kd, tau_max_nm, tau_rate_max_nm_s, accel_max_rad_s2, q_min_rad,
q_max_rad, qd_max_rad_s, limit_horizon_s, w_tracking, w_torque, w_slack, solver, osqp)``
    The tracking QP. Per-joint fields are tuples with one entry per actuated joint; a
    1-tuple applies to every actuated joint (:meth:`ControllerConfig.per_joint`).
``SafetyConfig(dt_s, tau_max_nm, tau_rate_max_nm_s, q_min_rad, q_max_rad, qd_max_rad_s,
interaction_max_nm, temperature_max_c, enable_ramp_s, fade_out_s, damping_nm_s_per_rad,
damping_tau_max_nm, actuator_timeout_s, interaction_timeout_s, imu_timeout_s,
foot_timeout_s, max_deadline_misses, max_solver_failures, interaction_stuck_s,
stuck_joint_speed_rad_s)``
    The safety monitor's limits and timeouts (``None`` timeout for the interaction sensor,
    IMU or foot sensor: that input is not fitted and not checked).
``check_controller_within_safety(controller, safety, n_joints)``
    Raise ``InputError`` unless the controller's soft limits lie inside the safety limits.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from os import PathLike
from typing import Any, TypeVar, Union

from exo_codmp.errors import InputError
from exo_codmp.userfiles import finite_float
from exo_codmp.userfiles import load_toml as _load_toml_file

__all__ = [
    "ControllerConfig",
    "ExoConfig",
    "ExoLinkConfig",
    "LegModelConfig",
    "OsqpConfig",
    "SafetyConfig",
    "check_controller_within_safety",
    "config_from_dict",
    "load_config",
    "load_toml",
]

T = TypeVar("T")


# ----------------------------------------------------------------------------- helpers
def _finite(name: str, value: float, *, lo: float | None = None, hi: float | None = None,
            lo_open: bool = False) -> None:
    finite_float(value, name, lo=lo, hi=hi, lo_open=lo_open)


def _positive(name: str, value: float) -> None:
    _finite(name, value, lo=0.0, lo_open=True)


def _tuple_of_floats(obj: Any, name: str) -> tuple[float, ...]:
    """Normalise a scalar or sequence field of a frozen dataclass into a tuple of floats."""
    value = getattr(obj, name)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = (value,)
    if not isinstance(value, (tuple, list)) or len(value) == 0:
        raise InputError(f"must be a number or a non-empty list of numbers, got {value!r}",
                         key=name)
    out = []
    for i, v in enumerate(value):
        _finite(f"{name}[{i}]", v)
        out.append(float(v))
    result = tuple(out)
    object.__setattr__(obj, name, result)
    return result


def _broadcast(values: tuple[float, ...], n: int, name: str) -> tuple[float, ...]:
    if len(values) == n:
        return values
    if len(values) == 1:
        return values * n
    raise InputError(f"has {len(values)} entries for {n} actuated joints", key=name)


# ----------------------------------------------------------------------------- model
@dataclass(frozen=True)
class ExoLinkConfig:
    """One exoskeleton link rigidly attached to a leg segment.

    Parameters
    ----------
    mass_kg:
        Link mass (kg), >= 0.
    com_from_proximal_m:
        Centre of mass along the segment, measured from the segment's proximal joint
        towards its distal end (m).
    inertia_kgm2:
        Moment of inertia about the link's COM, about the joint (sagittal) axis (kg·m²).
    """

    mass_kg: float = 0.0
    com_from_proximal_m: float = 0.0
    inertia_kgm2: float = 0.0

    def __post_init__(self) -> None:
        _finite("mass_kg", self.mass_kg, lo=0.0, hi=50.0)
        _finite("com_from_proximal_m", self.com_from_proximal_m, lo=-1.0, hi=1.0)
        _finite("inertia_kgm2", self.inertia_kgm2, lo=0.0, hi=10.0)
        for name in ("mass_kg", "com_from_proximal_m", "inertia_kgm2"):
            object.__setattr__(self, name, float(getattr(self, name)))


@dataclass(frozen=True)
class ExoConfig:
    """The exoskeleton's own links: the thigh cuff/frame and the shank link."""

    thigh: ExoLinkConfig = field(
        default_factory=lambda: ExoLinkConfig(1.2, 0.20, 0.012))
    shank: ExoLinkConfig = field(
        default_factory=lambda: ExoLinkConfig(0.8, 0.15, 0.006))

    def __post_init__(self) -> None:
        for name in ("thigh", "shank"):
            if not isinstance(getattr(self, name), ExoLinkConfig):
                raise InputError("must be an ExoLinkConfig table", key=name)


_JOINTS = ("hip", "knee")


@dataclass(frozen=True)
class LegModelConfig:
    """What :meth:`exo_codmp.model.LegModel.from_config` builds.

    Parameters
    ----------
    height_m, mass_kg:
        The wearer's body height (m) and mass (kg) for Winter's table.
    ankle_angle_rad:
        Fixed ankle angle at which the foot is welded to the shank (0: foot perpendicular to
        the shank, pointing forward; positive: plantarflexion, toes down).
    gravity_m_s2:
        Magnitude of gravity; it acts along -z of the world frame.
    actuated:
        Names of the actuated joints, a subset of ``("hip", "knee")`` (or of
        ``urdf_joints``); the other joints are measured inputs.
    exo:
        The exoskeleton's links.
    urdf:
        Optional path to a URDF to load instead of the anthropometric model.
    urdf_joints:
        Joint names in the URDF, proximal first (their order defines q).
    """

    height_m: float = 1.60
    mass_kg: float = 56.0
    ankle_angle_rad: float = 0.0
    gravity_m_s2: float = 9.81
    actuated: tuple[str, ...] = ("knee",)
    exo: ExoConfig = field(default_factory=ExoConfig)
    urdf: str | None = None
    urdf_joints: tuple[str, ...] = _JOINTS

    def __post_init__(self) -> None:
        _finite("height_m", self.height_m, lo=0.5, hi=2.5)
        _finite("mass_kg", self.mass_kg, lo=10.0, hi=300.0)
        _finite("ankle_angle_rad", self.ankle_angle_rad, lo=-1.0, hi=1.0)
        _finite("gravity_m_s2", self.gravity_m_s2, lo=0.0, hi=20.0)
        for name in ("actuated", "urdf_joints"):
            value = getattr(self, name)
            if isinstance(value, str):
                value = (value,)
            if not isinstance(value, (tuple, list)) or not value or not all(
                    isinstance(v, str) and v for v in value):
                raise InputError("must be a non-empty list of joint names", key=name)
            if len(set(value)) != len(value):
                raise InputError(f"has duplicate names: {list(value)}", key=name)
            object.__setattr__(self, name, tuple(value))
        joints = self.urdf_joints if self.urdf is not None else _JOINTS
        unknown = [a for a in self.actuated if a not in joints]
        if unknown:
            raise InputError(f"unknown joint(s) {unknown}; joints are {list(joints)}",
                             key="actuated")
        if self.urdf is not None and not isinstance(self.urdf, str):
            raise InputError("must be a path string", key="urdf")
        if not isinstance(self.exo, ExoConfig):
            raise InputError("must be an ExoConfig table", key="exo")


# ----------------------------------------------------------------------------- controller
@dataclass(frozen=True)
class OsqpConfig:
    """OSQP settings for the tracking QP.

    The defaults were chosen by measurement on this project's QP (``docs/controller.md``):
    tight tolerances (the 1-DoF solution agrees with the closed form to < 1e-3 N·m), a
    bounded iteration count and wall-time limit for a bounded tail, and a fixed
    ``adaptive_rho_interval`` so the iteration count is deterministic.
    """

    eps_abs: float = 1e-6
    eps_rel: float = 1e-6
    max_iter: int = 400
    time_limit_s: float = 4e-4
    adaptive_rho_interval: int = 25
    rho: float = 0.1
    polishing: bool = False
    check_termination: int = 5
    scaling: int = 10

    def __post_init__(self) -> None:
        _finite("eps_abs", self.eps_abs, lo=0.0, lo_open=True, hi=1.0)
        _finite("eps_rel", self.eps_rel, lo=0.0, hi=1.0)
        _finite("time_limit_s", self.time_limit_s, lo=0.0, lo_open=True, hi=10.0)
        _finite("rho", self.rho, lo=0.0, lo_open=True, hi=1e6)
        for name, lo in (("max_iter", 1), ("adaptive_rho_interval", 1),
                         ("check_termination", 1), ("scaling", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise InputError(f"must be an integer >= {lo}, got {v!r}", key=name)
        if not isinstance(self.polishing, bool):
            raise InputError("must be true or false", key="polishing")


_SOLVERS = ("osqp", "closed_form")


@dataclass(frozen=True)
class ControllerConfig:
    """The tracking QP (``docs/controller.md``).

    Per-joint fields hold one value per actuated joint (a single value applies to all).

    Parameters
    ----------
    dt_s:
        Control period (s); the torque-rate box and the limit look-ahead use it.
    kp, kd:
        PD gains of the acceleration reference ``qdd_des = qdd_ref + kp (q_ref - q) +
        kd (qd_ref - qd)`` (1/s², 1/s).
    tau_max_nm:
        Hard torque bound |tau| <= tau_max (N·m), the actuator's and safety's minimum.
    tau_rate_max_nm_s:
        Hard torque-rate bound |tau - tau_prev| <= rate * dt (N·m/s).
    accel_max_rad_s2:
        Clip of the joint-limit acceleration bounds and of ``qdd_des`` (rad/s²).
    q_min_rad, q_max_rad, qd_max_rad_s:
        Soft joint limits (slacked in the QP), inside the safety limits.
    limit_horizon_s:
        Look-ahead for the position limit (None: one control period, ``dt_s``).
    w_tracking, w_torque, w_slack:
        Cost weights of acceleration tracking, torque regularisation, limit slack.
    solver:
        ``"osqp"`` or ``"closed_form"`` (exact, 1 actuated joint only).
    osqp:
        OSQP settings.
    """

    dt_s: float = 0.001
    kp: tuple[float, ...] = (100.0,)
    kd: tuple[float, ...] = (20.0,)
    tau_max_nm: tuple[float, ...] = (18.0,)
    tau_rate_max_nm_s: tuple[float, ...] = (500.0,)
    accel_max_rad_s2: tuple[float, ...] = (300.0,)
    q_min_rad: tuple[float, ...] = (-0.05,)
    q_max_rad: tuple[float, ...] = (2.0,)
    qd_max_rad_s: tuple[float, ...] = (8.0,)
    limit_horizon_s: float | None = None
    w_tracking: float = 1.0
    w_torque: float = 1e-4
    w_slack: float = 1e2
    solver: str = "osqp"
    osqp: OsqpConfig = field(default_factory=OsqpConfig)

    def __post_init__(self) -> None:
        _finite("dt_s", self.dt_s, lo=1e-5, hi=0.1)
        for name in ("kp", "kd", "tau_max_nm", "tau_rate_max_nm_s", "accel_max_rad_s2",
                     "q_min_rad", "q_max_rad", "qd_max_rad_s"):
            values = _tuple_of_floats(self, name)
            if name in ("kp", "kd") and min(values) < 0.0:
                raise InputError("must be >= 0", key=name)
            if name in ("tau_max_nm", "tau_rate_max_nm_s", "accel_max_rad_s2",
                        "qd_max_rad_s") and min(values) <= 0.0:
                raise InputError("must be > 0", key=name)
        n = max(len(self.q_min_rad), len(self.q_max_rad))
        lo, hi = (_broadcast(self.q_min_rad, n, "q_min_rad"),
                  _broadcast(self.q_max_rad, n, "q_max_rad"))
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise InputError("q_min_rad must be below q_max_rad", key="q_max_rad")
        if self.limit_horizon_s is not None:
            _finite("limit_horizon_s", self.limit_horizon_s, lo=self.dt_s, hi=1.0)
        _finite("w_tracking", self.w_tracking, lo=0.0, lo_open=True)
        _finite("w_torque", self.w_torque, lo=0.0)
        _finite("w_slack", self.w_slack, lo=0.0, lo_open=True)
        if self.solver not in _SOLVERS:
            raise InputError(f"must be one of {list(_SOLVERS)}, got {self.solver!r}",
                             key="solver")
        if not isinstance(self.osqp, OsqpConfig):
            raise InputError("must be an OsqpConfig table", key="osqp")

    def per_joint(self, name: str, n: int) -> tuple[float, ...]:
        """The per-joint field ``name`` broadcast to ``n`` actuated joints."""
        return _broadcast(getattr(self, name), n, name)


# ----------------------------------------------------------------------------- safety
@dataclass(frozen=True)
class SafetyConfig:
    """Limits and timeouts of :class:`exo_codmp.safety.SafetyMonitor`.

    Per-joint fields hold one value per actuated joint (a single value applies to all).

    Parameters
    ----------
    dt_s:
        Nominal control period (s): the torque-rate limit allows ``rate * dt_s`` per tick.
    tau_max_nm, tau_rate_max_nm_s:
        Torque and torque-rate limits of the final command (N·m, N·m/s).
    q_min_rad, q_max_rad, qd_max_rad_s:
        Range of motion and velocity limits of the actuated joints (hard: a fault).
    interaction_max_nm:
        Largest allowed |interaction torque| at each actuated joint (N·m).
    temperature_max_c:
        Actuator over-temperature threshold (°C).
    enable_ramp_s:
        Soft start: the torque limit ramps from 0 to ``tau_max_nm`` over this time.
    fade_out_s:
        Safe stop: the torque limit fades to 0 over this time (must be at least
        ``tau_max / tau_rate_max`` so the fade never violates the rate limit).
    damping_nm_s_per_rad, damping_tau_max_nm:
        DAMPING reaction: ``tau = clip(-b qd, ±damping_tau_max)``.
    actuator_timeout_s, interaction_timeout_s, imu_timeout_s, foot_timeout_s:
        Staleness timeouts of each input (s); ``None`` for the interaction sensor, IMU or
        foot sensor: that input is not fitted and not checked (an absent interaction sensor
        must then be reported as 0 N·m).
    max_deadline_misses, max_solver_failures:
        Consecutive deadline misses / solver failures that latch a fault.
    interaction_stuck_s, stuck_joint_speed_rad_s:
        SENSOR_STUCK: the interaction torque reading of a joint stayed bit-identical while
        that joint moved faster than ``stuck_joint_speed_rad_s`` (rad/s) for a total of
        ``interaction_stuck_s`` (s; the moving time adds up over the freeze, so the brief
        slow phases of gait around a reversal do not restart it). A constant reading at rest
        or while the joint creeps never latches. ``None``: not checked (also when no
        interaction sensor is fitted, ``interaction_timeout_s = None``). A joint whose reading
        has only ever been exactly 0 (an absent sensor reported as 0 N·m) is not checked.
    """

    dt_s: float = 0.001
    tau_max_nm: tuple[float, ...] = (18.0,)
    tau_rate_max_nm_s: tuple[float, ...] = (500.0,)
    q_min_rad: tuple[float, ...] = (-0.15,)
    q_max_rad: tuple[float, ...] = (2.2,)
    qd_max_rad_s: tuple[float, ...] = (10.0,)
    interaction_max_nm: tuple[float, ...] = (40.0,)
    temperature_max_c: float = 80.0
    enable_ramp_s: float = 1.0
    fade_out_s: float = 0.5
    damping_nm_s_per_rad: tuple[float, ...] = (2.0,)
    damping_tau_max_nm: tuple[float, ...] = (5.0,)
    actuator_timeout_s: float = 0.01
    interaction_timeout_s: float | None = 0.01
    imu_timeout_s: float | None = 0.02
    foot_timeout_s: float | None = None
    max_deadline_misses: int = 3
    max_solver_failures: int = 10
    interaction_stuck_s: float | None = 0.2
    stuck_joint_speed_rad_s: float = 0.5

    def __post_init__(self) -> None:
        _finite("dt_s", self.dt_s, lo=1e-5, hi=0.1)
        if self.interaction_stuck_s is not None:
            _finite("interaction_stuck_s", self.interaction_stuck_s, lo=0.0, lo_open=True,
                    hi=60.0)
        _finite("stuck_joint_speed_rad_s", self.stuck_joint_speed_rad_s, lo=0.0, lo_open=True,
                hi=100.0)
        for name in ("tau_max_nm", "tau_rate_max_nm_s", "q_min_rad", "q_max_rad",
                     "qd_max_rad_s", "interaction_max_nm", "damping_nm_s_per_rad",
                     "damping_tau_max_nm"):
            values = _tuple_of_floats(self, name)
            if name in ("tau_max_nm", "tau_rate_max_nm_s", "qd_max_rad_s",
                        "interaction_max_nm") and min(values) <= 0.0:
                raise InputError("must be > 0", key=name)
            if name in ("damping_nm_s_per_rad", "damping_tau_max_nm") and min(values) < 0.0:
                raise InputError("must be >= 0", key=name)
        n = max(len(self.tau_max_nm), len(self.q_min_rad), len(self.q_max_rad),
                len(self.damping_tau_max_nm), len(self.tau_rate_max_nm_s))
        for name in ("tau_max_nm", "tau_rate_max_nm_s", "q_min_rad", "q_max_rad",
                     "qd_max_rad_s", "interaction_max_nm", "damping_nm_s_per_rad",
                     "damping_tau_max_nm"):
            if len(getattr(self, name)) not in (1, n):
                raise InputError(f"has {len(getattr(self, name))} entries, expected 1 or {n}",
                                 key=name)
        if any(a >= b for a, b in zip(self.per_joint("q_min_rad", n),
                                      self.per_joint("q_max_rad", n), strict=True)):
            raise InputError("q_min_rad must be below q_max_rad", key="q_max_rad")
        if any(d > t for d, t in zip(self.per_joint("damping_tau_max_nm", n),
                                     self.per_joint("tau_max_nm", n), strict=True)):
            raise InputError("must not exceed tau_max_nm", key="damping_tau_max_nm")
        _finite("temperature_max_c", self.temperature_max_c, lo=0.0, hi=200.0)
        _finite("enable_ramp_s", self.enable_ramp_s, lo=0.0, hi=60.0)
        _finite("fade_out_s", self.fade_out_s, lo=0.0, lo_open=True, hi=60.0)
        need = max(t / r for t, r in zip(self.per_joint("tau_max_nm", n),
                                         self.per_joint("tau_rate_max_nm_s", n), strict=True))
        if self.fade_out_s < need:
            raise InputError(f"must be >= tau_max/tau_rate_max = {need:.4g} s so the fade "
                             "respects the rate limit", key="fade_out_s")
        if self.enable_ramp_s < need:
            raise InputError(f"must be >= tau_max/tau_rate_max = {need:.4g} s",
                             key="enable_ramp_s")
        _positive("actuator_timeout_s", self.actuator_timeout_s)
        if self.interaction_timeout_s is not None:
            _positive("interaction_timeout_s", self.interaction_timeout_s)
        if self.imu_timeout_s is not None:
            _positive("imu_timeout_s", self.imu_timeout_s)
        if self.foot_timeout_s is not None:
            _positive("foot_timeout_s", self.foot_timeout_s)
        for name in ("max_deadline_misses", "max_solver_failures"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"must be an integer >= 1, got {v!r}", key=name)

    def per_joint(self, name: str, n: int) -> tuple[float, ...]:
        """The per-joint field ``name`` broadcast to ``n`` actuated joints."""
        return _broadcast(getattr(self, name), n, name)


def check_controller_within_safety(controller: ControllerConfig, safety: SafetyConfig,
                                   n_joints: int) -> None:
    """Raise :class:`InputError` unless the controller's limits lie within the safety limits.

    The controller's torque and rate limits must not exceed the safety's, its soft joint
    limits must lie inside the safety's range of motion and velocity limits, and the two
    control periods must agree.
    """
    n = n_joints
    if not math.isclose(controller.dt_s, safety.dt_s, rel_tol=1e-9):
        raise InputError("controller.dt_s differs from safety.dt_s", key="controller.dt_s")
    pairs = (("tau_max_nm", "tau_max_nm", 1), ("tau_rate_max_nm_s", "tau_rate_max_nm_s", 1),
             ("q_max_rad", "q_max_rad", 1), ("qd_max_rad_s", "qd_max_rad_s", 1),
             ("q_min_rad", "q_min_rad", -1))
    for cname, sname, sign in pairs:
        for i, (c, s) in enumerate(zip(controller.per_joint(cname, n),
                                       safety.per_joint(sname, n), strict=True)):
            if sign * c > sign * s:
                raise InputError(f"joint {i}: {c} lies outside the safety limit {s}",
                                 key=f"controller.{cname}")


# ----------------------------------------------------------------------------- loading
def load_toml(path: str | PathLike[str]) -> dict[str, Any]:
    """Parse a TOML file (:func:`exo_codmp.userfiles.load_toml`: bounded size and nesting).

    Raises
    ------
    InputError
        The file is missing, unreadable, too large, not UTF-8, nested too deeply or not valid
        TOML (``source`` names the file and, for syntax errors, ``line`` the line).
    """
    return _load_toml_file(path)


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _convert(tp: Any, value: Any, key: str, source: str | None) -> Any:
    origin = typing.get_origin(tp)
    if origin is Union or (sys.version_info >= (3, 10) and origin is types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        non_none = [a for a in args if a is not type(None)]
        if len(non_none) == 1:
            return _convert(non_none[0], value, key, source)
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise InputError(f"must be a table, got {type(value).__name__}", source=source,
                             key=key)
        return config_from_dict(tp, value, source=source, prefix=key)
    if origin is tuple:
        args = typing.get_args(tp)
        inner = args[0] if args else Any
        if isinstance(value, (list, tuple)):
            return tuple(_convert(inner, v, f"{key}[{i}]", source) for i, v in enumerate(value))
        return (_convert(inner, value, key, source),)
    if tp is float:
        return finite_float(value, key, source=source)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"must be an integer, got {value!r}", source=source, key=key)
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise InputError(f"must be true or false, got {value!r}", source=source, key=key)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise InputError(f"must be a string, got {value!r}", source=source, key=key)
        return value
    return value


def config_from_dict(cls: type[T], data: Mapping[str, Any], *,
                     source: str | PathLike[str] | None = None, prefix: str = "") -> T:
    """Build the config dataclass ``cls`` (nested sections included) from a mapping.

    Parameters
    ----------
    cls:
        A dataclass whose fields are numbers, strings, booleans, ``X | None``,
        ``tuple[X, ...]`` or nested dataclasses.
    data:
        The table (e.g. a section of :func:`load_toml`'s result).
    source:
        File name for error messages.
    prefix:
        Dotted key of ``data`` inside the file, for error messages.

    Raises
    ------
    InputError
        Unknown key, wrong type, or a value its ``__post_init__`` rejects; the message names
        ``source`` and the full dotted key.
    """
    src = None if source is None else str(source)
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    if not isinstance(data, Mapping):
        raise InputError("must be a table", source=src, key=prefix or None)
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - names)
    if unknown:
        raise InputError(f"unknown key (known: {', '.join(sorted(names))})", source=src,
                         key=_join(prefix, str(unknown[0])))
    kwargs = {k: _convert(hints[k], v, _join(prefix, k), src) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except InputError as err:
        if err.source is not None:
            raise
        raise InputError(err.message, source=src,
                         key=_join(prefix, err.key) if err.key else (prefix or None)) from err


def load_config(cls: type[T], path: str | PathLike[str], *, section: str | None = None) -> T:
    """Load the config dataclass ``cls`` from a TOML file (optionally one ``[section]``)."""
    data: Any = load_toml(path)
    if section is not None:
        for part in section.split("."):
            if not isinstance(data, Mapping) or part not in data:
                raise InputError("missing section", source=path, key=section)
            data = data[part]
    return config_from_dict(cls, data, source=path, prefix=section or "")
