"""Simulation of one three-legged walking trial: two walkers, one cable, the sensors.

Model (all SI inside; degrees only in the knee and yaw outputs)
---------------------------------------------------------------
Walker ``i`` (1 = P1, 2 = P2) has an unwrapped gait phase ``phi_i`` (rad, a multiple of 2 pi at
each heel strike of the tied leg) and an adaptive cadence ``omega_i`` (rad/s). The tied ankles'
sagittal positions relative to the (common) pelvis line are ``x_i = A_i * a(phi_i / 2 pi)``
(:func:`~sim_bench.synth.gait.ankle_excursion`, ``A_i`` the half excursion in m); their sagittal
offset is ``d = x_1 - x_2``; the cable spans ``L = sqrt(w^2 + d^2)`` across the lateral gap ``w``.
The load cell reads the tension only (it can never push)::

    F = max(0, k (L - L0) + b dL/dt)   if L > L0, else 0          [N]
    F_N = F sin(alpha - alpha0) = F d / L                           (paper Eq. 1)

with the IMU yaw ``alpha = alpha0 + atan2(d, w)``. The cable pulls ankle 1 by ``-F_N`` and ankle 2
by ``+F_N``; by virtual work the generalised force on each phase is
``Gamma_1 = -F_N dx_1/dphi_1``, ``Gamma_2 = +F_N dx_2/dphi_2`` (N m / rad), and each walker adapts
phase and cadence to it (an adaptive-frequency phase oscillator, Kuramoto-like through the cable:
descending the cable's elastic energy synchronises the tied legs)::

    dphi_i/dt   = omega_i + kappa_i Gamma_i
    domega_i/dt = eta_i Gamma_i - (omega_i - Omega_i) / tau_omega + OU noise

where ``Omega_i`` is the walker's preferred cadence in this trial. Across trials the walkers learn:
trial ``k`` starts with preferred cadences pulled toward their mean by ``rho**(k-1)``, a smaller
initial phase offset and stronger coupling, so the interaction force falls from trial to trial
(the paper's Fig. 5). The knee of the tied leg is the walker's own curve plus a small deflection
by the sagittal force on its ankle (first-order lag), with a slowly varying amplitude::

    knee_i = offset_i + range_i (1 + m_i(t)) K(phi_i / 2 pi) + delta_i,
    tau_knee ddelta_i/dt = -delta_i -/+ gamma_i F_N                   [deg]

Events: ``cadence_change`` multiplies P1's preferred and current cadence by ``1 + step`` at
``cadence_change_s``; ``spike`` adds a fast jerk of the cable (Gaussian displacement, a stumble)
that appears in the measured force but not in the gait (as the paper observed in Fig. 4).

The dynamics are integrated with explicit Euler at ``internal_hz`` (1 kHz) and sampled at the
(jittered) sample times of the acquisition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from sim_bench.synth.gait import ankle_excursion_scalar, knee_shape, shoe_channels

__all__ = ["TrialEvents", "TrialSim", "WalkerParams", "simulate_trial"]

G = 9.81
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class WalkerParams:
    """One walker in one trial (already including what it learnt in earlier trials)."""

    mass_kg: float
    omega_rad_s: float        #: preferred cadence of the tied leg in this trial (2 pi / stride)
    half_excursion_m: float   #: A_i, half the ankle's sagittal travel relative to the pelvis
    knee_offset_deg: float
    knee_range_deg: float
    kappa: float              #: phase coupling gain, rad/s per N m/rad
    eta: float                #: cadence adaptation gain, rad/s^2 per N m/rad
    gamma_deg_per_n: float    #: knee deflection per N of sagittal force on the ankle
    phase0_rad: float         #: initial phase (0 = heel strike)

    def __post_init__(self) -> None:
        for name in ("mass_kg", "omega_rad_s", "half_excursion_m", "knee_range_deg"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0")
        for name in ("kappa", "eta", "gamma_deg_per_n"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name} must be >= 0")


@dataclass(frozen=True)
class TrialEvents:
    """Scripted events of one trial (``None``: absent)."""

    cadence_change_s: float | None = None
    cadence_step: float = 0.15
    spike_s: float | None = None
    spike_m: float = 0.25
    spike_width_s: float = 0.04


@dataclass
class TrialSim:
    """Sampled output of :func:`simulate_trial` (length ``n`` arrays unless stated)."""

    time_s: F64
    knee_deg: dict[str, F64]          #: measured (noisy, quantised), "P1"/"P2"
    knee_true_deg: dict[str, F64]     #: noiseless
    force_n: F64                      #: measured load-cell tension (>= 0)
    yaw_deg: F64                      #: measured IMU yaw
    force_true_n: F64                 #: true tension (>= 0)
    force_sagittal_true_n: F64        #: true F_N of Eq. 1
    shoe_n: dict[str, dict[str, F64]]  #: "P1"/"P2" -> heel/mtp1/mtp4/toe, measured, N
    phase_rad: dict[str, F64]         #: true phase, wrapped to [0, 2 pi)
    freq_hz: dict[str, F64]           #: true instantaneous stride frequency
    heel_strikes_s: dict[str, F64]    #: true heel-strike times of the tied legs
    extra: dict[str, float] = field(default_factory=dict)


def _crossings(t: F64, phi: F64) -> F64:
    """Times at which the unwrapped phase crosses multiples of 2 pi (linear interpolation)."""
    n = np.floor(phi / (2.0 * math.pi))
    idx = np.nonzero(np.diff(n) > 0)[0]
    target = (n[idx + 1]) * 2.0 * math.pi
    frac = (target - phi[idx]) / (phi[idx + 1] - phi[idx])
    return t[idx] + frac * (t[idx + 1] - t[idx])


def simulate_trial(
    walkers: tuple[WalkerParams, WalkerParams],
    *,
    duration_s: float,
    fs_hz: float,
    rng: np.random.Generator,
    events: TrialEvents | None = None,
    yaw0_deg: float = 0.0,
    gap_m: float = 0.25,
    rest_length_m: float = 0.25,
    stiffness_n_m: float = 1500.0,
    damping_n_s_m: float = 30.0,
    tau_omega_s: float = 6.0,
    cadence_noise: float = 0.015,
    cadence_drift: tuple[float, float] = (0.0, 0.0),
    internal_hz: float = 1000.0,
) -> TrialSim:
    """Simulate one trial and its sensors; deterministic for the state of ``rng``.

    Parameters
    ----------
    walkers:
        (P1, P2).
    duration_s, fs_hz:
        Recording length (s) and nominal acquisition rate (Hz); sample times jitter by up to
        +/- 5 % of a period (strictly increasing), as on the paper's Raspberry Pi.
    rng:
        The only source of randomness.
    cadence_drift:
        Per walker, the preferred cadence drifts linearly by this fraction per second.
    """
    if not (duration_s > 0.0 and fs_hz > 0.0 and internal_hz >= fs_hz):
        raise ValueError("need duration_s > 0 and 0 < fs_hz <= internal_hz")
    ev = events or TrialEvents()
    dt = 1.0 / internal_hz
    n_int = math.ceil(duration_s * internal_hz) + 2
    t_int: F64 = np.arange(n_int, dtype=np.float64) * dt
    w1, w2 = walkers

    # Slow random processes (OU), pre-drawn so the loop below is deterministic and cheap.
    def ou(sd: float, tau: float) -> F64:
        a = math.exp(-dt / tau)
        e = rng.standard_normal(n_int) * sd * math.sqrt(1.0 - a * a)
        out = np.empty(n_int)
        x = rng.standard_normal() * sd
        for j in range(n_int):
            x = a * x + e[j]
            out[j] = x
        return out

    om_noise = (ou(cadence_noise, 2.0), ou(cadence_noise, 2.0))
    amp_mod = (ou(0.03, 2.5), ou(0.03, 2.5))
    spike = np.zeros(n_int)
    if ev.spike_s is not None:
        spike = ev.spike_m * np.exp(-0.5 * ((t_int - ev.spike_s) / ev.spike_width_s) ** 2)

    phi = np.empty((2, n_int))
    om = np.empty((2, n_int))
    f_gait = np.empty(n_int)     # tension driving the gait (without the stumble jerk)
    f_meas = np.empty(n_int)     # tension the load cell sees
    fn_gait = np.empty(n_int)
    fn_meas = np.empty(n_int)
    d_meas = np.empty(n_int)
    delta = np.zeros((2, n_int))
    p = [w1.phase0_rad, w2.phase0_rad]
    o = [w1.omega_rad_s, w2.omega_rad_s]
    pref = [w1.omega_rad_s, w2.omega_rad_s]
    A = (w1.half_excursion_m, w2.half_excursion_m)
    kap = (w1.kappa, w2.kappa)
    eta = (w1.eta, w2.eta)
    gam = (w1.gamma_deg_per_n, w2.gamma_deg_per_n)
    tau_knee = 0.06
    prev_len = [math.hypot(gap_m, 0.0)] * 2
    dl = [0.0, 0.0]
    changed = False
    two_pi = 2.0 * math.pi
    for j in range(n_int):
        if ev.cadence_change_s is not None and not changed and t_int[j] >= ev.cadence_change_s:
            pref[0] *= 1.0 + ev.cadence_step
            o[0] *= 1.0 + ev.cadence_step
            changed = True
        x1, dx1 = ankle_excursion_scalar(p[0] / two_pi)
        x2, dx2 = ankle_excursion_scalar(p[1] / two_pi)
        d = A[0] * x1 - A[1] * x2
        fs = []
        for m, dd in enumerate((d, d + spike[j])):
            length = math.hypot(gap_m, dd)
            if j > 0:
                dl[m] = (length - prev_len[m]) / dt
            prev_len[m] = length
            stretch = length - rest_length_m
            ften = max(0.0, stiffness_n_m * stretch + damping_n_s_m * dl[m]) if stretch > 0 else 0.0
            fs.append((ften, ften * dd / length))
        f_gait[j], fn_gait[j] = fs[0]
        f_meas[j], fn_meas[j] = fs[1]
        d_meas[j] = d + spike[j]
        phi[0, j], phi[1, j] = p
        om[0, j], om[1, j] = o
        fn = fn_gait[j]
        # dx/dphi = A * (dx/du) / (2 pi)
        gam1 = -fn * A[0] * dx1 / two_pi
        gam2 = fn * A[1] * dx2 / two_pi
        for i, g in ((0, gam1), (1, gam2)):
            p[i] += dt * (o[i] * (1.0 + om_noise[i][j]) + kap[i] * g)
            o[i] += dt * (eta[i] * g - (o[i] - pref[i]) / tau_omega_s)
            if cadence_drift[i] != 0.0:
                o[i] += dt * pref[i] * cadence_drift[i]
                pref[i] *= 1.0 + dt * cadence_drift[i]
        if j + 1 < n_int:
            delta[0, j + 1] = delta[0, j] + dt / tau_knee * (-delta[0, j] - gam[0] * fn)
            delta[1, j + 1] = delta[1, j] + dt / tau_knee * (-delta[1, j] + gam[1] * fn)

    # Acquisition times: nominal grid with jitter, strictly increasing.
    n = math.floor(duration_s * fs_hz)
    ts = (np.arange(n) + rng.uniform(-0.05, 0.05, n)) / fs_hz
    ts[0] = 0.0
    ts = np.round(ts, 6)

    def at(x: F64) -> F64:
        return np.interp(ts, t_int, x)

    walkers_p = (w1, w2)
    knee_true: dict[str, F64] = {}
    knee_meas: dict[str, F64] = {}
    shoes: dict[str, dict[str, F64]] = {}
    phase_out: dict[str, F64] = {}
    freq_out: dict[str, F64] = {}
    hs_out: dict[str, F64] = {}
    q = 360.0 / 1600.0  # 400 CPR encoder in quadrature
    for i, role in enumerate(("P1", "P2")):
        wp = walkers_p[i]
        ph = at(phi[i])
        u = np.mod(ph / two_pi, 1.0)
        k = (wp.knee_offset_deg + wp.knee_range_deg * (1.0 + at(amp_mod[i])) * knee_shape(u)
             + at(delta[i]))
        knee_true[role] = k
        knee_meas[role] = np.round((k + rng.normal(0.0, 0.08, n)) / q) * q
        bw = wp.mass_kg * G
        ch = shoe_channels(u)
        shoes[role] = {
            name: np.maximum(0.0, bw * v * rng.uniform(0.97, 1.03) + rng.normal(0.0, 3.0, n))
            for name, v in ch.items()
        }
        phase_out[role] = np.mod(ph, two_pi)
        freq_out[role] = at(om[i]) / two_pi
        hs_out[role] = _crossings(t_int, phi[i])
        hs_out[role] = hs_out[role][hs_out[role] <= ts[-1]]

    f_true = at(f_meas)
    force_meas = np.maximum(0.0, f_true * (1.0 + rng.normal(0.0, 0.01, n)) + rng.normal(0, 0.4, n))
    yaw = yaw0_deg + np.degrees(np.arctan2(at(d_meas), gap_m)) + rng.normal(0.0, 0.4, n)
    return TrialSim(
        time_s=ts,
        knee_deg=knee_meas,
        knee_true_deg=knee_true,
        force_n=force_meas,
        yaw_deg=yaw,
        force_true_n=f_true,
        force_sagittal_true_n=at(fn_meas),
        shoe_n=shoes,
        phase_rad=phase_out,
        freq_hz=freq_out,
        heel_strikes_s=hs_out,
    )
