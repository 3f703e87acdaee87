"""The human-exoskeleton leg: a Pinocchio model stepped with forward dynamics (``pinocchio.aba``).

Bodies and joints (sagittal plane; world x forward, z up, y to the left)::

    world --hip (prescribed, + = flexion, axis -y)--> thigh (human thigh + exo thigh cuff)
        thigh --knee_h (+ = flexion, axis +y)--> human shank + foot (ankle held at neutral)
        thigh --knee_x (+ = flexion, axis +y)--> exoskeleton shank link (+ reflected rotor)

Both knee joints sit on the same axis at the knee. The exoskeleton shank and the human shank are
joined by the compliant CUFF, a torsional spring-damper::

    tau_int = k_cuff * (q_x - q_h) + d_cuff * (v_x - v_h)

applied as ``+tau_int`` to the human knee and ``-tau_int`` to the exoskeleton joint.

SIGN CONVENTION (tested): ``tau_int`` is the torque the exoskeleton exerts on the human knee;
POSITIVE = the exoskeleton pushes the human knee into FLEXION. It is the quantity the emulated
interaction-torque sensor reports.

The hip is a kinematic input (the walker's hip trajectory). Its acceleration is imposed exactly
with two ``aba`` calls per step: forward dynamics is affine in the torque, so with
``a0 = aba(q, v, [0, tau_h, tau_x])`` and ``a1 = aba(q, v, [1, tau_h, tau_x])`` the hip torque that
produces the prescribed hip acceleration is ``(a_hip - a0[0]) / (a1[0] - a0[0])``.

Integration: semi-implicit (symplectic) Euler, ``v += h * a(q, v)`` then ``q += h * v``, which
keeps the energy of the passive leg bounded (no secular drift) at 1 kHz and at 10 kHz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from mypy_extensions import mypyc_attr

from exo_codmp.errors import InputError

__all__ = ["G", "LegPlant", "PlantParams", "PlantState", "Segment", "cuff_torque_nm",
           "segments_from_winter"]

#: Standard gravity (m/s^2).
G = 9.81


def cuff_torque_nm(stiffness_nm_rad: float, damping_nms_rad: float,
                   q: tuple[float, float, float] | list[float],
                   v: tuple[float, float, float] | list[float]) -> float:
    """The cuff's torque on the human knee (N m) at ``q = (hip, knee_h, knee_x)`` (rad) and
    ``v`` (rad/s): ``k (q_x - q_h) + d (v_x - v_h)``; + = the exoskeleton flexes the knee."""
    return stiffness_nm_rad * (q[2] - q[1]) + damping_nms_rad * (v[2] - v[1])


@mypyc_attr(native_class=False)  # a config: its own checks name the key
@dataclass(frozen=True)
class Segment:
    """One rigid segment: mass (kg), length (m), COM distance from the proximal joint (m) and
    moment of inertia about its COM (kg m^2, sagittal axis)."""

    mass_kg: float
    length_m: float
    com_from_proximal_m: float
    inertia_kgm2: float

    def __post_init__(self) -> None:
        for name in ("mass_kg", "length_m", "com_from_proximal_m", "inertia_kgm2"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise InputError(f"must be a finite number >= 0, got {value!r}", key=name)
        if self.mass_kg <= 0.0 or self.length_m <= 0.0:
            raise InputError("mass and length must be > 0", key="mass_kg")


def _seg_attr(seg: object, *names: str) -> float:
    for name in names:
        if isinstance(seg, dict) and name in seg:
            return float(seg[name])
        if hasattr(seg, name):
            return float(getattr(seg, name))
    raise InputError(f"segment has none of {names}", key=names[0])


def segments_from_winter(height_m: float, mass_kg: float) -> tuple[Segment, Segment, Segment]:
    """(thigh, shank, foot) from ``exo_codmp.model.winter_segments`` (Winter's table)."""
    from exo_codmp.model import winter_segments

    table = winter_segments(height_m, mass_kg)
    out = []
    for name in ("thigh", "shank", "foot"):
        seg = table[name] if isinstance(table, dict) else getattr(table, name)
        mass = _seg_attr(seg, "mass_kg")
        length = _seg_attr(seg, "length_m")
        com = _seg_attr(seg, "com_from_proximal_m")
        try:
            inertia = _seg_attr(seg, "inertia_kgm2")
        except InputError:
            rog = _seg_attr(seg, "radius_of_gyration_m")
            inertia = mass * rog * rog
        out.append(Segment(mass, length, com, inertia))
    return out[0], out[1], out[2]


@mypyc_attr(native_class=False)  # a config: its own checks name the key
@dataclass(frozen=True)
class PlantParams:
    """Parameters of the leg, the exoskeleton link, the cuff and the actuator output.

    Defaults: a 1.75 m, 75 kg adult (Winter's segment table); an exoskeleton shank link of
    1.2 kg with its COM 0.15 m below the knee; a cuff of 150 N m/rad and 1.5 N m s/rad; the
    actuator's rotor inertia reflected through the gearbox (``rotor_inertia * gear_ratio^2``) as
    joint armature; viscous and Coulomb friction at the actuator output. Sources in docs/bench.md.
    """

    height_m: float = 1.75
    body_mass_kg: float = 75.0
    exo_link_mass_kg: float = 1.2
    exo_link_com_m: float = 0.15
    exo_link_inertia_kgm2: float = 0.012
    cuff_stiffness_nm_rad: float = 150.0
    cuff_damping_nms_rad: float = 1.5
    rotor_inertia_kgm2: float = 6.0e-5
    gear_ratio: float = 9.0
    friction_viscous_nms_rad: float = 0.05
    friction_coulomb_nm: float = 0.15
    knee_min_rad: float = math.radians(-5.0)
    knee_max_rad: float = math.radians(125.0)
    knee_limit_stiffness_nm_rad: float = 300.0
    knee_limit_damping_nms_rad: float = 3.0
    gravity: bool = True

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if name == "gravity":
                if not isinstance(value, bool):
                    raise InputError("must be true or false", key=name)
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InputError(f"must be a number, got {value!r}", key=name)
            if not math.isfinite(value):
                raise InputError("must be finite", key=name)
            if name not in ("knee_min_rad", "knee_max_rad") and value < 0.0:
                raise InputError("must be >= 0", key=name)
        if self.height_m <= 0 or self.body_mass_kg <= 0 or self.gear_ratio <= 0:
            raise InputError("height, mass and gear ratio must be > 0", key="height_m")
        if not self.knee_min_rad < self.knee_max_rad:
            raise InputError("knee_min_rad must be < knee_max_rad", key="knee_min_rad")


@dataclass
class PlantState:
    """Generalised state ``q = [hip, knee_h, knee_x]`` (rad) and its velocity (rad/s)."""

    q: np.ndarray
    v: np.ndarray


class _StepConstants:
    """The parameters :meth:`LegPlant.advance` reads, as plain attributes (params are frozen)."""

    def __init__(self, p: PlantParams) -> None:
        self.k_cuff = p.cuff_stiffness_nm_rad
        self.d_cuff = p.cuff_damping_nms_rad
        self.k_lim = p.knee_limit_stiffness_nm_rad
        self.d_lim = p.knee_limit_damping_nms_rad
        self.q_lo = p.knee_min_rad
        self.q_hi = p.knee_max_rad
        self.f_visc = p.friction_viscous_nms_rad
        self.f_coul = p.friction_coulomb_nm


def _limit_nm(c: _StepConstants, q: float, v: float) -> float:
    """The knee's joint-limit torque (N m) at ``q`` (rad), ``v`` (rad/s): a spring-damper
    beyond ``[knee_min_rad, knee_max_rad]``, 0 inside."""
    if q > c.q_hi:
        return -c.k_lim * (q - c.q_hi) - (c.d_lim * v)
    if q < c.q_lo:
        return -c.k_lim * (q - c.q_lo) - (c.d_lim * v)
    return 0.0


def _friction_nm(viscous_nms_rad: float, coulomb_nm: float, v: float) -> float:
    """Actuator output friction (N m) at joint velocity ``v``: viscous + smoothed Coulomb."""
    return -viscous_nms_rad * v - coulomb_nm * math.tanh(v / 0.05)


def _add_segment(model: pin.Model, joint_id: int, seg: Segment, offset_z: float = 0.0) -> None:
    """Attach ``seg`` to ``joint_id`` hanging down (-z) from the joint, starting at ``offset_z``."""
    lever = np.array([0.0, 0.0, offset_z - seg.com_from_proximal_m])
    inertia = np.diag([seg.inertia_kgm2, seg.inertia_kgm2, 1e-6 * seg.mass_kg])
    model.appendBodyToJoint(joint_id, pin.Inertia(seg.mass_kg, lever, inertia), pin.SE3.Identity())


class LegPlant:
    """Forward dynamics of thigh (prescribed), human shank+foot and exoskeleton shank.

    Parameters
    ----------
    params:
        :class:`PlantParams`.
    segments:
        ``(thigh, shank, foot)``; default :func:`segments_from_winter` for the params' height and
        mass.

    Notes
    -----
    ``step(h, ...)`` is pure with respect to its inputs: same state and inputs give the same
    result, so lockstep runs are deterministic.
    """

    def __init__(
        self, params: PlantParams | None = None,
        segments: tuple[Segment, Segment, Segment] | None = None,
    ) -> None:
        self.params = params or PlantParams()
        p = self.params
        if segments is None:
            segments = segments_from_winter(p.height_m, p.body_mass_kg)
        self.thigh, self.shank, self.foot = segments
        self.model = self._build(include_exo=True)
        self.data = self.model.createData()
        self._data1 = self.model.createData()
        #: Human-only model (thigh + shank/foot), used by the walker's feed-forward (rnea).
        self.human_model = self._build(include_exo=False)
        self.human_data = self.human_model.createData()
        self._hq = np.zeros(2)
        self._hv = np.zeros(2)
        self._ha = np.zeros(2)
        self.state = PlantState(q=np.zeros(3), v=np.zeros(3))
        self._tau0 = np.zeros(3)
        self._tau1 = np.array([1.0, 0.0, 0.0])
        self._consts = _StepConstants(p)
        #: The state after the last :meth:`reset` or :meth:`step` as Python floats
        #: ``(hip, knee_h, knee_x)`` (``state.q`` / ``state.v`` are the reference: a caller
        #: may change them; :meth:`step` reads them).
        self.last_q: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.last_v: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.last_interaction_nm = 0.0
        self.last_hip_torque_nm = 0.0

    # -- model ------------------------------------------------------------------------------
    def _build(self, *, include_exo: bool) -> pin.Model:
        p = self.params
        model = pin.Model()
        model.name = "human_exo_leg" if include_exo else "human_leg"
        if not p.gravity:
            model.gravity.linear = np.zeros(3)
        hip = model.addJoint(0, pin.JointModelRevoluteUnaligned(np.array([0.0, -1.0, 0.0])),
                             pin.SE3.Identity(), "hip")
        _add_segment(model, hip, self.thigh)
        knee_at = pin.SE3(np.eye(3), np.array([0.0, 0.0, -self.thigh.length_m]))
        knee_h = model.addJoint(hip, pin.JointModelRY(), knee_at, "knee_h")
        _add_segment(model, knee_h, self.shank)
        # Foot: ankle at neutral; its COM sits forward of and below the ankle.
        foot_lever = np.array([0.5 * self.foot.length_m - 0.25 * self.foot.length_m, 0.0,
                               -self.shank.length_m - 0.04])
        foot_inertia = np.diag([self.foot.inertia_kgm2, self.foot.inertia_kgm2, 1e-6])
        model.appendBodyToJoint(knee_h, pin.Inertia(self.foot.mass_kg, foot_lever, foot_inertia),
                                pin.SE3.Identity())
        if include_exo:
            knee_x = model.addJoint(hip, pin.JointModelRY(), knee_at, "knee_x")
            exo = Segment(p.exo_link_mass_kg, 2.0 * p.exo_link_com_m, p.exo_link_com_m,
                          p.exo_link_inertia_kgm2)
            _add_segment(model, knee_x, exo)
            model.armature[2] = p.rotor_inertia_kgm2 * p.gear_ratio ** 2
        return model

    # -- state ------------------------------------------------------------------------------
    def reset(self, *, hip_rad: float = 0.0, knee_rad: float = 0.0, hip_v_rad_s: float = 0.0,
              knee_v_rad_s: float = 0.0) -> None:
        """Human and exoskeleton knee both at ``knee_rad`` (cuff relaxed)."""
        self.state = PlantState(q=np.array([hip_rad, knee_rad, knee_rad]),
                                v=np.array([hip_v_rad_s, knee_v_rad_s, knee_v_rad_s]))
        self.last_q = (float(hip_rad), float(knee_rad), float(knee_rad))
        self.last_v = (float(hip_v_rad_s), float(knee_v_rad_s), float(knee_v_rad_s))

    def interaction_torque(self, q: tuple[float, float, float] | list[float] | None = None,
                           v: tuple[float, float, float] | list[float] | None = None) -> float:
        """Cuff torque on the human knee (N m) at ``q``, ``v`` (default: :attr:`state`);
        + = exoskeleton pushes the knee into flexion (:func:`cuff_torque_nm`)."""
        p = self.params
        return cuff_torque_nm(p.cuff_stiffness_nm_rad, p.cuff_damping_nms_rad,
                              self.state.q.tolist() if q is None else q,
                              self.state.v.tolist() if v is None else v)

    def friction_torque(self, v_x: float) -> float:
        """Actuator output friction (N m), opposing the exoskeleton joint's velocity."""
        p = self.params
        return _friction_nm(p.friction_viscous_nms_rad, p.friction_coulomb_nm, v_x)

    def step(
        self,
        h_s: float,
        hip: tuple[float, float, float] | None,
        tau_muscle_nm: float,
        tau_actuator_nm: float,
    ) -> float:
        """Advance by ``h_s`` seconds (semi-implicit Euler). Returns the cuff torque (N m).

        Parameters
        ----------
        h_s:
            Integration step (s); 1e-3 and 1e-4 are both stable.
        hip:
            Prescribed ``(angle_rad, velocity_rad_s, acceleration_rad_s2)`` for the hip at the
            start of the step, or None to hold the hip fixed where it is (velocity zero).
        tau_muscle_nm:
            The walker's knee muscle torque on the human knee (+ = flexion).
        tau_actuator_nm:
            Actuator output torque on the exoskeleton joint (+ = flexion, joint frame).
        """
        c = self._consts
        q, v = self.state.q, self.state.v
        q_now = q.tolist()
        v_now = v.tolist()
        q0, q1, q2 = q_now
        v0, v1, v2 = v_now
        if hip is None:
            v0 = 0.0
            a_hip = 0.0
        else:
            q0, v0, a_hip = hip
        tau_int = cuff_torque_nm(c.k_cuff, c.d_cuff, q_now, v_now)
        tau_h = tau_muscle_nm + tau_int + _limit_nm(c, q1, v1)
        tau_x = (tau_actuator_nm - tau_int + _friction_nm(c.f_visc, c.f_coul, v2)
                 + _limit_nm(c, q2, v2))
        q[0] = q0  # the prescribed hip; q[1], q[2], v[1], v[2] hold q1, q2, v1, v2
        v[0] = v0
        t0 = self._tau0
        t0[1], t0[2] = tau_h, tau_x  # t0[0] stays 0
        a00, a01, a02 = pin.aba(self.model, self.data, q, v, t0).tolist()
        t1 = self._tau1
        t1[1], t1[2] = tau_h, tau_x  # t1[0] stays 1
        a10, a11, a12 = pin.aba(self.model, self._data1, q, v, t1).tolist()
        tau_hip = (a_hip - a00) / (a10 - a00)  # a10 - a00 = (M^-1)_00 > 0
        v1 += h_s * (a01 + tau_hip * (a11 - a01))
        v2 += h_s * (a02 + tau_hip * (a12 - a02))
        q1 += h_s * v1
        q2 += h_s * v2
        if hip is not None:  # the hip follows its trajectory; same scheme
            v0 += h_s * a_hip
            q0 += h_s * v0
        q[0], q[1], q[2] = q0, q1, q2
        v[0], v[1], v[2] = v0, v1, v2
        self.last_q = (q0, q1, q2)
        self.last_v = (v0, v1, v2)
        self.last_hip_torque_nm = tau_hip
        self.last_interaction_nm = tau_int
        return tau_int

    # -- energy -----------------------------------------------------------------------------
    def energy(self) -> float:
        """Total mechanical energy (J): kinetic (incl. rotor) + gravity + cuff spring."""
        q, v = self.state.q, self.state.v
        m = pin.crba(self.model, self.data, q)
        m = np.triu(m) + np.triu(m, 1).T
        kinetic = 0.5 * float(v @ m @ v)
        potential = float(pin.computePotentialEnergy(self.model, self.data, q))
        spring = 0.5 * self.params.cuff_stiffness_nm_rad * float(q[2] - q[1]) ** 2
        return kinetic + potential + spring

    def knee_feedforward(self, hip: tuple[float, float, float], knee: tuple[float, float, float]
                         ) -> float:
        """Human knee torque (N m) that realises ``knee = (q, qd, qdd)`` on the human-only leg
        under the hip motion ``hip`` (inverse dynamics, ``pinocchio.rnea``): gravity + inertia."""
        q, v, a = self._hq, self._hv, self._ha
        q[0], q[1] = hip[0], knee[0]
        v[0], v[1] = hip[1], knee[1]
        a[0], a[1] = hip[2], knee[2]
        return pin.rnea(self.human_model, self.human_data, q, v, a).item(1)  # type: ignore[no-any-return]
