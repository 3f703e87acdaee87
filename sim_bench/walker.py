"""The emulated walker: a phase oscillator that drives the hip and makes knee muscle torque.

Gait shapes (one cycle, phase ``phi`` in [0, 2 pi), heel strike of the instrumented leg at 0) are
6-harmonic Fourier series fitted once to typical sagittal hip and knee angles of level walking at
normal cadence (read off Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed.,
2009, in 5 % steps; see docs/bench.md). The knee reference is
``q_ref(phi) = knee_offset + A * s(phi)`` with ``s`` the knee shape normalised to [0, 1].

Adaptation to the interaction torque ``tau`` (+ = exo pushes the knee into flexion), like a dyad
partner who yields to the other: the walker descends the cuff's elastic energy
``E = tau^2 / (2 k)``, whose gradient with respect to phase and amplitude is ``-tau * dq_ref/dphi``
and ``-tau * s(phi)``::

    dphi/dt   = omega + k_phase * tau * dq_ref/dphi
    domega/dt = k_freq * tau * dq_ref/dphi + (omega_pref - omega) / T_freq
    dA/dt     = k_amp * tau * s(phi)      + (A_pref - A) / T_amp

with omega in [0.5, 2] omega_pref and A in [0.5, 1.5] A_pref, and no adaptation while standing
(the coupling is scaled by the walk blend). The relaxation terms make the walker
keep its own preferred gait when not pushed; so an exoskeleton that insists on another gait keeps
a residual interaction torque, and a controller that adapts to the walker lowers it cycle by cycle.

Muscle torque on the human knee (limited to +-``muscle_limit_nm``)::

    tau_m = K (q_ref - q_h) + D (qd_ref - qd_h) + rnea_knee(hip, q_ref, qd_ref, qdd_ref)

The last term is the gravity/inertia feed-forward of the human shank+foot under the hip motion.

Stride-to-stride variability (``stride_cv``, default 0: none): at every heel strike (and for the
first stride) the walker draws its next stride's rate factor ``1 + stride_cv * z``, ``z`` a
standard normal clipped to +-3, from its own generator ``numpy.random.default_rng([seed,
STRIDE_STREAM])`` (``seed``: the scenario's seed), and its phase rate is ``omega * (1 + stride_cv
z)`` for that stride. Independent strides: the stride time's coefficient of variation is
``stride_cv`` (to first order; healthy adults walk with about 1.5-3 %, e.g. Hausdorff, J
Neuroeng Rehabil 2:19, 2005). The adaptation and the preferred cadence are unchanged; only the
duration of each stride varies. With ``stride_cv = 0`` no generator exists and the walker is
the deterministic one it was.

Standing: the hip and knee references are blended (``s_walk`` from 1 to 0 over ``ramp_s``) to
``stand_hip_rad`` / ``stand_knee_rad``; both feet are then loaded.
Foot contact is decided by gait phase: heel switch on for phase fraction [0, heel_off), toe
switch on for [toe_on, toe_off), stance = [0, toe_off); vertical load follows a double-hump
profile scaled to body weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from mypy_extensions import mypyc_attr

from exo_codmp.errors import InputError

__all__ = ["STRIDE_STREAM", "FootContact", "GaitShape", "Walker", "WalkerParams",
           "WalkerState"]

#: The walker's stride-variability generator is ``default_rng([seed, STRIDE_STREAM])`` (the
#: sensors and faults use other streams of the scenario's seed).
STRIDE_STREAM = 0x57D1
#: A stride's rate deviation is clipped to this many standard deviations.
STRIDE_CLIP_SD = 3.0

_TWO_PI = 2.0 * math.pi
# Typical level walking (Winter 2009), degrees, 0 %, 5 %, ..., 95 % of the gait cycle.
_KNEE_DEG = (5, 12, 17, 19, 17, 14, 10, 7, 5, 6, 10, 19, 33, 48, 58, 60, 55, 43, 27, 12)
_HIP_DEG = (28, 27, 25, 21, 17, 13, 9, 5, 1, -3, -7, -9, -6, 2, 12, 20, 26, 29, 30, 29)
_N_HARMONICS = 6


class GaitShape:
    """A periodic curve as a truncated Fourier series with analytic phase derivatives.

    Parameters
    ----------
    samples:
        Values at equally spaced phases ``2 pi k / N``, shape (N,).
    n_harmonics:
        Harmonics kept.
    """

    def __init__(self, samples: np.ndarray | list[float] | tuple[float, ...],
                 n_harmonics: int = _N_HARMONICS) -> None:
        y = np.asarray(samples, dtype=float)
        n = y.size
        spec = np.fft.rfft(y) / n
        self.a0 = float(spec[0].real)
        self.a = [2.0 * float(spec[k].real) for k in range(1, n_harmonics + 1)]
        self.b = [-2.0 * float(spec[k].imag) for k in range(1, n_harmonics + 1)]

    def eval(self, phi: float) -> tuple[float, float, float]:
        """``(y, dy/dphi, d2y/dphi2)`` at phase ``phi`` (rad)."""
        c1, s1 = math.cos(phi), math.sin(phi)
        ck, sk = 1.0, 0.0
        y, dy, ddy = self.a0, 0.0, 0.0
        for k0, (ak, bk) in enumerate(zip(self.a, self.b, strict=True)):
            k = k0 + 1
            ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
            y += ak * ck + bk * sk
            dy += k * (bk * ck - ak * sk)
            ddy -= k * k * (ak * ck + bk * sk)
        return y, dy, ddy

    def extremes(self, n: int = 720) -> tuple[float, float]:
        vals = [self.eval(_TWO_PI * i / n)[0] for i in range(n)]
        return min(vals), max(vals)


_KNEE_SHAPE_RAW = GaitShape(np.radians(_KNEE_DEG))
_HIP_SHAPE = GaitShape(np.radians(_HIP_DEG))
_KLO, _KHI = _KNEE_SHAPE_RAW.extremes()


def knee_shape(phi: float) -> tuple[float, float, float]:
    """The knee shape normalised to [0, 1] and its phase derivatives."""
    y, dy, ddy = _KNEE_SHAPE_RAW.eval(phi)
    span = _KHI - _KLO
    return (y - _KLO) / span, dy / span, ddy / span


def hip_shape(phi: float) -> tuple[float, float, float]:
    """The hip flexion angle (rad) and its phase derivatives."""
    return _HIP_SHAPE.eval(phi)


_HA, _HB = _HIP_SHAPE.a, _HIP_SHAPE.b
_KSPAN = _KHI - _KLO
_KA = [a / _KSPAN for a in _KNEE_SHAPE_RAW.a]
_KB = [b / _KSPAN for b in _KNEE_SHAPE_RAW.b]
_KA0 = (_KNEE_SHAPE_RAW.a0 - _KLO) / _KSPAN
_HA0 = _HIP_SHAPE.a0


def _eval_series(phi: float) -> tuple[float, float, float, float, float, float]:
    c1, s1 = math.cos(phi), math.sin(phi)
    ck, sk = 1.0, 0.0
    hy, hdy, hddy = _HA0, 0.0, 0.0
    ky, kdy, kddy = _KA0, 0.0, 0.0
    for k in range(1, _N_HARMONICS + 1):
        ck, sk = ck * c1 - sk * s1, sk * c1 + ck * s1
        ha, hb, ka, kb = _HA[k - 1], _HB[k - 1], _KA[k - 1], _KB[k - 1]
        hc, kc = ha * ck + hb * sk, ka * ck + kb * sk
        hy += hc
        ky += kc
        hdy += k * (hb * ck - ha * sk)
        kdy += k * (kb * ck - ka * sk)
        hddy -= k * k * hc
        kddy -= k * k * kc
    return hy, hdy, hddy, ky, kdy, kddy


_TABLE_N = 4096
_TABLE_SCALE = _TABLE_N / _TWO_PI
_TABLE = [_eval_series(_TWO_PI * i / _TABLE_N) for i in range(_TABLE_N + 1)]


def _eval_both(phi: float) -> tuple[float, float, float, float, float, float]:
    """Hip angle and normalised knee shape, with first and second phase derivatives.

    Linear interpolation in a 4096-point table of the Fourier series (error < 1e-5 on values and
    derivatives): five times cheaper than summing the series at every internal step."""
    x = (phi % _TWO_PI) * _TABLE_SCALE
    i = int(x)
    if i >= _TABLE_N:
        i = _TABLE_N - 1
    f = x - i
    r0 = _TABLE[i]
    r1 = _TABLE[i + 1]
    g = 1.0 - f
    return (g * r0[0] + f * r1[0], g * r0[1] + f * r1[1], g * r0[2] + f * r1[2],
            g * r0[3] + f * r1[3], g * r0[4] + f * r1[4], g * r0[5] + f * r1[5])


#: Peak-to-peak of the typical knee curve (rad), the default amplitude.
KNEE_AMPLITUDE_RAD = _KHI - _KLO
#: Minimum of the typical knee curve (rad), the default offset.
KNEE_OFFSET_RAD = _KLO


@mypyc_attr(native_class=False)  # a config: its own checks name the key
@dataclass(frozen=True)
class WalkerParams:
    """The walker's preferred gait, its knee muscle model and how it adapts (SI units)."""

    cadence_hz: float = 0.9               # gait cycles per second (stride frequency)
    knee_amplitude_rad: float = KNEE_AMPLITUDE_RAD
    knee_offset_rad: float = KNEE_OFFSET_RAD
    hip_scale: float = 1.0                # multiplies the typical hip curve
    phase0_rad: float = 0.0
    muscle_stiffness_nm_rad: float = 60.0
    muscle_damping_nms_rad: float = 2.0
    muscle_limit_nm: float = 80.0
    feedforward: bool = True
    k_phase: float = 0.08                 # rad/s per (N m * rad/rad)
    k_freq: float = 0.02                  # rad/s^2 per (N m * rad/rad)
    k_amp: float = 0.03                   # rad/s per N m
    t_freq_s: float = 3.0
    t_amp_s: float = 3.0
    adapt: bool = True
    heel_off: float = 0.40                # phase fractions for the foot switches
    toe_on: float = 0.08
    toe_off: float = 0.60
    stand_hip_rad: float = 0.0
    stand_knee_rad: float = math.radians(5.0)
    stand_ramp_s: float = 1.0
    stride_cv: float = 0.0                # stride-time coefficient of variation, [0, 0.1]
    seed: int = 0                         # the stride generator's seed (a scenario's seed)

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if name in ("feedforward", "adapt"):
                if not isinstance(value, bool):
                    raise InputError("must be true or false", key=name)
                continue
            if name == "seed":
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise InputError(f"must be an integer >= 0, got {value!r}", key=name)
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InputError(f"must be a number, got {value!r}", key=name)
            if not math.isfinite(value):
                raise InputError("must be finite", key=name)
        positive = ("cadence_hz", "knee_amplitude_rad", "muscle_limit_nm", "t_freq_s",
                    "t_amp_s", "stand_ramp_s")
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise InputError("must be > 0", key=name)
        for name in ("muscle_stiffness_nm_rad", "muscle_damping_nms_rad", "k_phase", "k_freq",
                     "k_amp", "hip_scale"):
            if getattr(self, name) < 0.0:
                raise InputError("must be >= 0", key=name)
        if not 0.0 <= self.stride_cv <= 0.1:
            raise InputError(f"must be in [0, 0.1] (a fraction: 0.02 is 2 %), got "
                             f"{self.stride_cv!r}", key="stride_cv")
        if not 0.0 < self.heel_off <= self.toe_off < 1.0 or not 0.0 <= self.toe_on < self.toe_off:
            raise InputError("need 0 <= toe_on < toe_off, 0 < heel_off <= toe_off < 1",
                             key="heel_off")


@dataclass(frozen=True)
class FootContact:
    """Foot sensor truth: switches, vertical load (N), stance flag."""

    heel: bool
    toe: bool
    stance: bool
    load_n: float


@dataclass
class WalkerState:
    phase_rad: float = 0.0            # unwrapped
    omega_rad_s: float = 0.0
    omega_pref_rad_s: float = 0.0
    amplitude_rad: float = 0.0
    walk_scale: float = 1.0           # 1 walking, 0 standing
    standing: bool = False
    disturbance_nm: float = 0.0
    cycles: int = 0
    heel_strikes_s: list[float] = field(default_factory=list)
    stride_factor: float = 1.0        # this stride's rate factor (stride variability)


class Walker:
    """The walker: hip trajectory, knee reference, muscle torque and adaptation.

    Parameters
    ----------
    params:
        :class:`WalkerParams`.
    body_weight_n:
        For the foot load profile.
    """

    def __init__(self, params: WalkerParams | None = None, body_weight_n: float = 75.0 * 9.81
                 ) -> None:
        self.params = params or WalkerParams()
        self.body_weight_n = float(body_weight_n)
        p = self.params
        self.state = WalkerState(phase_rad=p.phase0_rad, omega_rad_s=_TWO_PI * p.cadence_hz,
                                 omega_pref_rad_s=_TWO_PI * p.cadence_hz,
                                 amplitude_rad=p.knee_amplitude_rad)
        self.last_phase_rate = self.state.omega_rad_s
        self._stand_target = 1.0
        self._stride_rng: np.random.Generator | None = None
        if p.stride_cv > 0.0:
            self._stride_rng = np.random.default_rng([p.seed, STRIDE_STREAM])
            self.state.stride_factor = self._draw_stride_factor()
        self._cache_key: tuple[float, float, float, float] | None = None
        self._cache: tuple[tuple[float, float, float], tuple[float, float, float], float,
                           float] | None = None

    def _draw_stride_factor(self) -> float:
        """The next stride's phase-rate factor ``1 + stride_cv * z`` (module docstring)."""
        assert self._stride_rng is not None
        z = float(self._stride_rng.standard_normal())
        z = min(STRIDE_CLIP_SD, max(-STRIDE_CLIP_SD, z))
        return 1.0 + self.params.stride_cv * z

    # -- commands from the scenario -----------------------------------------------------------
    def set_cadence_scale(self, scale: float) -> None:
        """Change the preferred cadence to ``scale`` times the configured one."""
        self.state.omega_pref_rad_s = _TWO_PI * self.params.cadence_hz * float(scale)

    def set_standing(self, standing: bool) -> None:
        self.state.standing = bool(standing)
        self._stand_target = 0.0 if standing else 1.0

    def set_disturbance(self, torque_nm: float) -> None:
        self.state.disturbance_nm = float(torque_nm)

    # -- kinematics ---------------------------------------------------------------------------
    def phase_fraction(self) -> float:
        return (self.state.phase_rad % _TWO_PI) / _TWO_PI

    def kinematics(self) -> tuple[tuple[float, float, float], tuple[float, float, float],
                                  float, float]:
        """``(hip (q, v, a), knee reference (q, v, a), s, ds/dphi)`` at the current state:
        what :meth:`hip`, :meth:`knee_reference`, :meth:`muscle_torque` and :meth:`advance`
        use; cached per phase/amplitude/blend/rate so one internal step evaluates the gait
        shapes once."""
        p, s = self.params, self.state
        key = (s.phase_rad, s.amplitude_rad, s.walk_scale, self.last_phase_rate)
        if key == self._cache_key and self._cache is not None:
            return self._cache
        hy, hdy, hddy, ky, kdy, kddy = _eval_both(s.phase_rad)
        w = s.walk_scale
        rate = self.last_phase_rate if w > 0.0 else 0.0
        hs = w * p.hip_scale
        hip = (hs * hy + (1.0 - w) * p.stand_hip_rad, hs * hdy * rate, hs * hddy * rate * rate)
        wa = w * s.amplitude_rad
        knee = (w * (p.knee_offset_rad + s.amplitude_rad * ky) + (1.0 - w) * p.stand_knee_rad,
                wa * kdy * rate, wa * kddy * rate * rate)
        self._cache_key = key
        self._cache = (hip, knee, ky, kdy)
        return self._cache


    def hip(self) -> tuple[float, float, float]:
        """Prescribed hip ``(angle, velocity, acceleration)`` (rad, rad/s, rad/s^2)."""
        return self.kinematics()[0]

    def knee_reference(self) -> tuple[float, float, float]:
        """The walker's own knee reference ``(q, qd, qdd)`` (rad, rad/s, rad/s^2)."""
        return self.kinematics()[1]

    def foot_contact(self) -> FootContact:
        return FootContact(*self.foot_truth())

    def foot_truth(self) -> tuple[bool, bool, bool, float]:
        """:meth:`foot_contact` as a plain tuple ``(heel, toe, stance, load_n)``."""
        p, s = self.params, self.state
        if s.walk_scale < 1.0 and s.standing:
            return True, True, True, 0.5 * self.body_weight_n
        f = (s.phase_rad % _TWO_PI) / _TWO_PI  # self.phase_fraction()
        heel = f < p.heel_off
        toe = p.toe_on <= f < p.toe_off
        stance = f < p.toe_off
        load = 0.0
        if stance:
            x = f / p.toe_off  # 0..1 over stance: double hump, peaks ~1.1 BW
            load = self.body_weight_n * (1.1 * math.sin(math.pi * x) ** 0.6
                                         - 0.25 * math.sin(2.0 * math.pi * x) ** 2)
            load = load if load > 0.0 else 0.0  # max(0.0, load)
        return heel, toe, stance, load

    # -- dynamics -----------------------------------------------------------------------------
    def muscle_torque(self, q_h: float, v_h: float, feedforward_nm: float,
                      knee: tuple[float, float, float] | None = None) -> float:
        """Knee muscle torque (N m) on the human knee at ``q_h``, ``v_h``; ``knee`` is
        :meth:`knee_reference` (computed when None)."""
        p = self.params
        q_ref, v_ref, _ = self.kinematics()[1] if knee is None else knee
        tau = (p.muscle_stiffness_nm_rad * (q_ref - q_h) + p.muscle_damping_nms_rad * (v_ref - v_h)
               + (feedforward_nm if p.feedforward else 0.0))
        lim = p.muscle_limit_nm
        tau = tau if tau > -lim else -lim  # max(-lim, tau)
        tau = tau if tau < lim else lim  # min(lim, ...)
        return tau + self.state.disturbance_nm

    def advance(self, h_s: float, t_end_s: float, interaction_nm: float,
                kinematics: tuple[tuple[float, float, float], tuple[float, float, float],
                                  float, float] | None = None) -> None:
        """Advance phase, frequency, amplitude and the stand blend by ``h_s`` (explicit Euler).
        ``kinematics`` is :meth:`kinematics` at the current state (computed when None)."""
        p, s = self.params, self.state
        tau = interaction_nm if (p.adapt and math.isfinite(interaction_nm)) else 0.0
        tau *= s.walk_scale  # no gait to adapt while standing
        _, _, y, dy = self.kinematics() if kinematics is None else kinematics
        grad = s.amplitude_rad * dy
        rate = s.omega_rad_s * s.stride_factor + p.k_phase * tau * grad
        floor_rate = 0.3 * s.omega_pref_rad_s
        rate = rate if rate > floor_rate else floor_rate  # the walker never walks backwards
        pref = s.omega_pref_rad_s
        omega = s.omega_rad_s + h_s * (p.k_freq * tau * grad + (pref - s.omega_rad_s)
                                       / p.t_freq_s)
        lo = 0.5 * pref
        omega = omega if omega > lo else lo  # min(2 pref, max(0.5 pref, omega))
        hi = 2.0 * pref
        s.omega_rad_s = omega if omega < hi else hi
        a_pref = p.knee_amplitude_rad
        amp = s.amplitude_rad + h_s * (p.k_amp * tau * y + (a_pref - s.amplitude_rad) / p.t_amp_s)
        lo = 0.5 * a_pref
        amp = amp if amp > lo else lo  # min(1.5 A_pref, max(0.5 A_pref, amp))
        hi = 1.5 * a_pref
        s.amplitude_rad = amp if amp < hi else hi
        if s.walk_scale > 0.0 or not s.standing:
            old = s.phase_rad
            s.phase_rad += h_s * rate
            if math.floor(s.phase_rad / _TWO_PI) > math.floor(old / _TWO_PI):
                s.cycles += 1
                s.heel_strikes_s.append(t_end_s)
                if self._stride_rng is not None:
                    s.stride_factor = self._draw_stride_factor()
        self.last_phase_rate = rate
        target = self._stand_target
        if s.walk_scale != target:
            step = h_s / p.stand_ramp_s
            s.walk_scale = (min(target, s.walk_scale + step) if target > s.walk_scale
                            else max(target, s.walk_scale - step))
