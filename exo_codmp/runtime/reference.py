"""The plug-in API: a knee reference generator a host controller can run on its own.

A reference generator turns the measurements of one controller tick into the joint reference
the tracking controller follows. The runtime calls it once per tick; a host controller that
only wants the Co-DMP reference (its own loop, its own torque law) can do the same::

    from exo_codmp.runtime.reference import Measurements, load_reference_generator

    gen = load_reference_generator("codmp", model="model.json")   # or "fourier", or "pkg.mod:Cls"
    m = Measurements()
    gen.reset(t_s=0.0, measurements=m)
    while running:
        m.knee_rad, m.interaction_torque_nm, m.heel_force_n = ...   # from your sensors
        ref = gen.update(t_s, dt_s, m)   # ref.q_rad, ref.qd_rad_s, ref.qdd_rad_s2, ref.phase_rad

Generators are found by name in the entry-point group ``exo_codmp.reference_generators``
(each entry point names a factory ``factory(**options) -> ReferenceGenerator``); the
built-in ones are also found without installation metadata. ``docs/runtime.md`` describes the
contract; ``docs/examples/reference_plugin.py`` is a runnable example.

Contract
--------
- Units are SI: rad, rad/s, rad/s^2, N·m, N; ``phase_rad`` in [0, 2 pi), 0 at heel strike.
- ``update`` is called with strictly increasing ``t_s`` and ``dt_s > 0`` (s); it reads the
  :class:`Measurements` it is given and must not keep a reference to it (the runtime reuses one
  object every tick). It must return a finite reference, or one with ``valid=False`` when it
  has none (the runtime then commands zero torque); it must not raise for ordinary sensor
  trouble (NaN inputs mean "not available this tick").
- A generator reads no clock and does no I/O in ``update``.

Building blocks for generators: :class:`GaitClock` (phase from heel strikes) and
:class:`ThighPhaseEstimator` (phase within the stride from the thigh IMU, learned online).
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, Protocol, runtime_checkable

import numpy as np

from exo_codmp.errors import InputError
from exo_codmp.signals import HeelStrikeDetector

__all__ = [
    "ENTRY_POINT_GROUP",
    "FourierReference",
    "GeneratorSource",
    "Measurements",
    "Reference",
    "ReferenceGenerator",
    "ThighPhaseEstimator",
    "available_reference_generators",
    "build_reference_generator",
    "find_reference_generator",
    "fourier_factory",
    "load_reference_generator",
]

ENTRY_POINT_GROUP = "exo_codmp.reference_generators"

TWO_PI = 2.0 * math.pi


@dataclass(slots=True)
class Measurements:
    """What the sensors said this tick (SI units; NaN = not available or stale this tick).

    Attributes
    ----------
    knee_rad, knee_rad_s:
        Measured knee flexion angle (rad, positive in flexion) and rate (rad/s).
    hip_rad, hip_rad_s:
        Thigh (hip) angle and rate from the thigh IMU.
    interaction_torque_nm:
        Human-exoskeleton interaction torque from the cuff sensor (N·m), positive when the
        human pushes the exoskeleton towards flexion.
    heel_force_n, toe_force_n:
        Foot sensor forces (N) of the instrumented leg.
    """

    knee_rad: float = math.nan
    knee_rad_s: float = math.nan
    hip_rad: float = math.nan
    hip_rad_s: float = math.nan
    interaction_torque_nm: float = math.nan
    heel_force_n: float = math.nan
    toe_force_n: float = math.nan


@dataclass(frozen=True, slots=True)
class Reference:
    """One tick's joint reference (SI).

    Attributes
    ----------
    q_rad, qd_rad_s, qdd_rad_s2:
        Reference knee angle, rate and acceleration.
    phase_rad:
        Gait phase in [0, 2 pi), 0 at heel strike.
    valid:
        False when the generator has no reference (the runtime commands zero torque).
    heel_strike:
        True on the tick a heel strike was confirmed (a gait cycle ended).
    """

    q_rad: float
    qd_rad_s: float
    qdd_rad_s2: float
    phase_rad: float
    valid: bool = True
    heel_strike: bool = False

    @property
    def finite(self) -> bool:
        return math.isfinite(self.q_rad + self.qd_rad_s + self.qdd_rad_s2 + self.phase_rad)


INVALID_REFERENCE = Reference(0.0, 0.0, 0.0, 0.0, valid=False)


def _reference_maker() -> Callable[[float, float, float, float, bool, bool], Reference]:
    """``Reference(q, qd, qdd, phase, valid, heel_strike)`` for a generator's hot path: the
    same object (equal, frozen afterwards), its slots filled through their descriptors
    instead of the frozen dataclass's ``object.__setattr__`` per field (half the cost)."""
    new = object.__new__
    cls = Reference
    s_q, s_qd, s_qdd, s_ph, s_ok, s_hs = (
        getattr(cls, f.name).__set__ for f in dataclasses.fields(cls))

    def make(q_rad: float, qd_rad_s: float, qdd_rad_s2: float, phase_rad: float,
             valid: bool, heel_strike: bool) -> Reference:
        r = new(cls)
        s_q(r, q_rad)
        s_qd(r, qd_rad_s)
        s_qdd(r, qdd_rad_s2)
        s_ph(r, phase_rad)
        s_ok(r, valid)
        s_hs(r, heel_strike)
        return r

    return make


#: ``make_reference(q, qd, qdd, phase, valid, heel_strike)``: a :class:`Reference`, faster
make_reference = _reference_maker()


@runtime_checkable
class ReferenceGenerator(Protocol):
    """What the runtime needs from a knee reference generator (see the module contract)."""

    name: str

    def reset(self, t_s: float, measurements: Measurements) -> None:
        """Start a session at time ``t_s`` (s) from the current measurements."""
        ...

    def update(self, t_s: float, dt_s: float, measurements: Measurements) -> Reference:
        """Advance by ``dt_s`` (s) to ``t_s`` and return the reference for this tick."""
        ...

    def summary(self) -> dict[str, Any]:
        """JSON-able figures for the session record (cycles seen, period estimate, ...)."""
        ...


class GaitClock:
    """Gait phase from heel strikes: 0 at a strike, advancing at 2 pi / (estimated stride).

    Uses the signals layer's streaming :class:`~exo_codmp.signals.HeelStrikeDetector` on the
    heel force. The stride estimate is an exponential average of the last strides (weight
    ``alpha``), each clipped to [``min_stride_s``, ``max_stride_s``]; between strikes the phase
    saturates just below 2 pi if the next strike is late (the gait stopped).

    Parameters
    ----------
    period_s:
        The stride period assumed before two strikes have been seen (s).
    """

    def __init__(
        self,
        period_s: float,
        *,
        alpha: float = 0.5,
        min_stride_s: float = 0.4,
        max_stride_s: float = 3.0,
        detector: Any = None,
    ) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise InputError(f"period_s must be > 0, got {period_s!r}", key="period_s")
        self.period0_s = float(period_s)
        self.alpha = float(alpha)
        self.min_stride_s = float(min_stride_s)
        self.max_stride_s = float(max_stride_s)
        self.detector = HeelStrikeDetector() if detector is None else detector
        self.reset(0.0)

    def reset(self, t_s: float) -> None:
        self.detector.reset()
        self.period_s = self.period0_s
        self.last_strike_s = math.nan
        self.strikes = 0
        self._t0 = float(t_s)

    def update(self, t_s: float, heel_force_n: float) -> tuple[float, bool]:
        """Feed one heel-force sample; return ``(phase_rad, heel_strike_confirmed)``."""
        strike = False
        hs = self.detector.update(t_s, heel_force_n) if math.isfinite(heel_force_n) else None
        if hs is not None:
            if math.isfinite(self.last_strike_s):
                stride = min(max(hs - self.last_strike_s, self.min_stride_s), self.max_stride_s)
                self._on_stride(stride)
            self.last_strike_s = float(hs)
            self.strikes += 1
            strike = True
        ref_t = self.last_strike_s if math.isfinite(self.last_strike_s) else self._t0
        phase = TWO_PI * (t_s - ref_t) / self.period_s
        if phase >= TWO_PI:
            phase = math.nextafter(TWO_PI, 0.0)
        return max(0.0, phase), strike

    def _on_stride(self, stride_s: float) -> None:
        """Update the stride estimate with one measured (clipped) stride (s)."""
        self.period_s += self.alpha * (stride_s - self.period_s)


def _wrap(x: float) -> float:
    """``x`` wrapped to [-pi, pi) (plain floats)."""
    return (x + math.pi) % TWO_PI - math.pi


class ThighPhaseEstimator:
    """Gait phase WITHIN the stride from the thigh IMU: a phase portrait with a learned map.

    Heel strikes give the phase once per stride; after a cadence change a phase extrapolated
    from past strides drifts until the stride estimate catches up (one stride or more). The
    thigh angle traces one loop per stride against its own integral, so the portrait angle ::

        x = h - c,   I' = x - leak I,   theta = atan2(omega (I - I_c), x)   in [0, 2 pi)

    advances with the gait phase at every instant (``h`` the thigh angle, ``c`` the mean of
    ``h`` over the last strides, ``I_c`` the integral's offset: its mean over the last stride,
    decaying like the integrator, ``omega`` the phase rate, which brings
    the integral to the angle's scale: for ``h = c + A cos(phi)``, ``theta = phi``). The
    integral rather than the measured rate because it damps the thigh curve's higher
    harmonics: on the typical thigh curve (Winter) ``theta`` grows monotonically with the
    phase (slope 0.7-1.5), while the angle/rate portrait turns backwards around heel strike.
    ``theta`` is not the gait phase itself; the map ``phase = theta + D(theta)`` is learned:
    ``D`` holds ``n_bins`` offsets on ``theta`` (circular linear interpolation between bin
    centres). At every heel strike the stride just completed labels its own samples with the
    phase of a rate changing linearly over the stride, ``w0 t + a t^2 / 2`` with ``phi(T_k) =
    2 pi`` and ``a`` from the last two stride durations (exact at a constant cadence, and on a
    steady cadence ramp), and each visited bin moves towards the mean offset of its samples
    (weight ``learn_rate``; 1 the first time).
    A stride is not learned from when an input was non-finite during it, or when it differs
    from the previous one by more than ``max_stride_change`` (a missed strike). The estimate
    is withheld (:attr:`ready` False, NaN) until ``min_strides`` strides have been learned,
    while the thigh's half-range is below ``min_amplitude_rad``, and once 1.5 strides have
    passed without a heel strike (the gait stopped). The phase rate
    ``omega`` (rad/s) is the first-order low-pass (``rate_time_constant_s``) of the estimate's
    own increments, bounded to [0.6, 1.6] x the heel-strike rate; below 0.75 x that rate the
    estimate is withheld too (the thigh is slowing to a stop).

    Plain floats and preallocated lists: :meth:`update` is an ``atan2``, one table read and a
    few accumulations; the per-stride learning (:meth:`heel_strike`) loops over the bins.

    Parameters
    ----------
    n_bins:
        Bins of the learned map on ``theta`` (8..1024).
    learn_rate:
        Weight of a new stride in the map (0 < w <= 1).
    min_strides:
        Strides learned before the estimate is used (>= 1).
    rate_time_constant_s:
        Time constant of the phase-rate low-pass (s).
    leak_rad_s:
        Leak of the integrator (1/s); small against the stride rate.
    min_amplitude_rad:
        Smallest thigh half-range (rad) for which the portrait is trusted.
    max_stride_change:
        Relative stride-to-stride change above which a stride is not learned from.
    """

    def __init__(
        self,
        *,
        n_bins: int = 64,
        learn_rate: float = 0.5,
        min_strides: int = 2,
        rate_time_constant_s: float = 0.3,
        leak_rad_s: float = 0.5,
        min_amplitude_rad: float = math.radians(4.0),
        max_stride_change: float = 0.3,
    ) -> None:
        if isinstance(n_bins, bool) or not isinstance(n_bins, int) or not 8 <= n_bins <= 1024:
            raise InputError(f"must be an integer in 8..1024, got {n_bins!r}",
                             key="thigh_phase.n_bins")
        if isinstance(min_strides, bool) or not isinstance(min_strides, int) or min_strides < 1:
            raise InputError(f"must be an integer >= 1, got {min_strides!r}",
                             key="thigh_phase.min_strides")
        for key, v, hi in (("learn_rate", learn_rate, 1.0),
                           ("rate_time_constant_s", rate_time_constant_s, 10.0),
                           ("leak_rad_s", leak_rad_s, 10.0),
                           ("min_amplitude_rad", min_amplitude_rad, 1.0),
                           ("max_stride_change", max_stride_change, 1.0)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and 0.0 < v <= hi):
                raise InputError(f"must be a number in (0, {hi:g}], got {v!r}",
                                 key=f"thigh_phase.{key}")
        self.n_bins = n_bins
        self.learn_rate = float(learn_rate)
        self.min_strides = min_strides
        self.rate_time_constant_s = float(rate_time_constant_s)
        self.leak_rad_s = float(leak_rad_s)
        self.min_amplitude_rad = float(min_amplitude_rad)
        self.max_stride_change = float(max_stride_change)
        self._bins_per_rad = n_bins / TWO_PI
        self._k_dt = math.nan
        self._k = 0.0
        self.reset(1.0)

    def reset(self, period_s: float) -> None:
        """Forget the map and the thigh statistics; ``period_s`` (s) seeds the phase rate."""
        nb = self.n_bins
        self.table = [0.0] * nb
        self._learned = [False] * nb
        self.strides_learned = 0
        self.ready = False
        w = TWO_PI / period_s
        self.omega_rad_s = w
        self._w_lo, self._w_hi, self._w_slow = 0.6 * w, 1.6 * w, 0.75 * w
        self.phase = math.nan
        self.theta = math.nan
        self.half_range_rad = 0.0
        self._center = math.nan     # mean thigh angle (rad)
        self._icenter = math.nan    # mean of the integral (rad s)
        self._integral = 0.0
        self._t0 = math.nan
        self._half_stride = 0.5 * period_s
        self._overdue = 1.5 * period_s
        self._last_stride = math.nan
        self._clear_stride()

    def _clear_stride(self) -> None:
        nb = self.n_bins
        self._n_lo = [0] * nb
        self._t_lo = [0.0] * nb
        self._t2_lo = [0.0] * nb
        self._th_lo = [0.0] * nb
        self._n_hi = [0] * nb
        self._t_hi = [0.0] * nb
        self._t2_hi = [0.0] * nb
        self._th_hi = [0.0] * nb
        self._hmin = math.inf
        self._hmax = -math.inf
        self._hsum = 0.0
        self._isum = 0.0
        self._n = 0
        self._clean = True

    def heel_strike(self, t_s: float, period_s: float) -> None:
        """A heel strike at ``t_s`` (s): learn from the stride it completes, start the next.

        ``period_s`` is the heel-strike stride estimate (s): the phase rate's seed until the
        estimate is ready, and the centre of its bounds.
        """
        t0 = self._t0
        if self._clean and math.isfinite(t0) and self._n > 0:
            stride = t_s - t0
            prev = self._last_stride
            ok = 0.2 < stride < 5.0 and (not math.isfinite(prev) or abs(stride / prev - 1.0)
                                          <= self.max_stride_change)
            self._last_stride = stride
            if ok and self.half_range_rad >= self.min_amplitude_rad and math.isfinite(
                    self._icenter):
                self._learn(stride, prev if ok and math.isfinite(prev) else stride)
            self.half_range_rad = 0.5 * (self._hmax - self._hmin)
            mean_h = self._hsum / self._n
            mean_i = self._isum / self._n
            if math.isfinite(self._center):
                self._center += 0.5 * (mean_h - self._center)
                # the integral's offset decays like the integrator (e^(-leak t)); its stride
                # mean is its value half a stride ago
                self._icenter = mean_i * math.exp(-0.5 * self.leak_rad_s * stride)
            else:
                self._center = mean_h
                self._integral = 0.0
            self._half_stride = 0.5 * stride
            self._overdue = 3.0 * self._half_stride
        else:
            self._last_stride = math.nan
        self._t0 = t_s
        self._clear_stride()
        self.ready = (self.strides_learned >= self.min_strides
                      and self.half_range_rad >= self.min_amplitude_rad)
        if math.isfinite(period_s) and period_s > 0.0:
            w = TWO_PI / period_s
            self._w_lo, self._w_hi, self._w_slow = 0.6 * w, 1.6 * w, 0.75 * w
            if not self.ready:
                self.omega_rad_s = w
        if not self.ready:
            self.phase = math.nan

    def _learn(self, stride_s: float, prev_s: float) -> None:
        """One stride's labels into the map (see the class docstring).

        The label of a sample ``t`` s after the strike is ``w0 t + acc t^2 / 2``: the phase
        of a rate that changes linearly over the stride, at the change seen between the
        previous stride (``prev_s``) and this one (``stride_s``), with ``phi(T) = 2 pi``.
        """
        w_new = self.learn_rate
        table, learned = self.table, self._learned
        w_mean = TWO_PI / stride_s
        acc = (w_mean - TWO_PI / prev_s) / (0.5 * (stride_s + prev_s))
        w0 = w_mean - 0.5 * acc * stride_s
        ha = 0.5 * acc
        for b in range(self.n_bins):
            nl, nh = self._n_lo[b], self._n_hi[b]
            if nl + nh == 0:
                continue
            if nl:
                off = _wrap((w0 * self._t_lo[b] + ha * self._t2_lo[b] - self._th_lo[b]) / nl)
                if nh:
                    off_hi = _wrap((w0 * self._t_hi[b] + ha * self._t2_hi[b]
                                    - self._th_hi[b]) / nh)
                    off += _wrap(off_hi - off) * nh / (nl + nh)
            else:
                off = _wrap((w0 * self._t_hi[b] + ha * self._t2_hi[b] - self._th_hi[b]) / nh)
            if learned[b]:
                table[b] = _wrap(table[b] + w_new * _wrap(off - table[b]))
            else:
                table[b] = _wrap(off)
                learned[b] = True
        if not all(learned):
            self._fill()
        self.strides_learned += 1

    def _fill(self) -> None:
        """Bins never visited: circular linear interpolation between learned neighbours."""
        nb = self.n_bins
        idx = [b for b in range(nb) if self._learned[b]]
        if not idx or len(idx) == nb:
            return
        table = self.table
        for j, b0 in enumerate(idx):
            b1 = idx[(j + 1) % len(idx)]
            gap = (b1 - b0) % nb or nb
            d = _wrap(table[b1] - table[b0])
            for s in range(1, gap):
                table[(b0 + s) % nb] = _wrap(table[b0] + d * s / gap)

    def update(self, t_s: float, dt_s: float, hip_rad: float) -> float:
        """One sample of the thigh angle (rad) at ``t_s`` (s), ``dt_s`` (s) after the last;
        the phase (rad, in [0, 2 pi)) when :attr:`ready`, else NaN (also for a non-finite
        input, which also keeps the running stride out of the map)."""
        if not hip_rad - hip_rad == 0.0:  # NaN or infinite
            self._clean = False
            self.phase = math.nan
            return math.nan
        if hip_rad < self._hmin:
            self._hmin = hip_rad
        if hip_rad > self._hmax:
            self._hmax = hip_rad
        self._hsum += hip_rad
        self._n += 1
        c = self._center
        if c != c:  # the first stride: its mean is not known yet
            return math.nan
        x = hip_rad - c
        ig = self._integral + dt_s * (x - self.leak_rad_s * self._integral)
        self._integral = ig
        self._isum += ig
        ic = self._icenter
        if ic != ic:
            return math.nan
        ic -= dt_s * self.leak_rad_s * ic
        self._icenter = ic
        th = math.atan2(self.omega_rad_s * (ig - ic), x)
        if th < 0.0:
            th += TWO_PI
        self.theta = th
        nb = self.n_bins
        b = int(th * self._bins_per_rad)
        if b >= nb:
            b = nb - 1
        d = t_s - self._t0
        if d > self._overdue:  # no heel strike for 1.5 strides: the gait stopped
            self._clean = False
            self.phase = math.nan
            return math.nan
        if d < self._half_stride:
            self._n_lo[b] += 1
            self._t_lo[b] += d
            self._t2_lo[b] += d * d
            self._th_lo[b] += th
        else:
            self._n_hi[b] += 1
            self._t_hi[b] += d
            self._t2_hi[b] += d * d
            self._th_hi[b] += th
        if not self.ready:
            return math.nan
        # the learned map, read between bin centres
        xb = th * self._bins_per_rad - 0.5
        j0 = math.floor(xb)
        a = xb - j0
        j0 %= nb
        table = self.table
        v0 = table[j0]
        dv = table[j0 + 1 if j0 + 1 < nb else 0] - v0
        if dv > math.pi:
            dv -= TWO_PI
        elif dv < -math.pi:
            dv += TWO_PI
        ph = (th + v0 + a * dv) % TWO_PI
        prev = self.phase
        if prev == prev:  # the phase rate from the estimate's own increments
            dph = ph - prev
            if dph < -math.pi:
                dph += TWO_PI
            elif dph > math.pi:
                dph -= TWO_PI
            if dt_s != self._k_dt:
                self._k_dt = dt_s
                self._k = dt_s / (self.rate_time_constant_s + dt_s)
            w = self.omega_rad_s + self._k * (dph / dt_s - self.omega_rad_s)
            self.omega_rad_s = self._w_lo if w < self._w_lo else (
                self._w_hi if w > self._w_hi else w)
        self.phase = ph
        if self.omega_rad_s < self._w_slow:  # the thigh is slowing to a stop
            self._clean = False
            return math.nan
        return ph


class FourierReference:
    """A fixed periodic knee curve (Fourier series over the gait phase), synced to heel strikes.

    The simplest useful generator, and the reference implementation of the protocol: the
    curve ``q(phi) = a0 + sum_n a_n cos(n phi) + b_n sin(n phi)`` (rad) is played at the
    stride period estimated from heel strikes (:class:`GaitClock`); rate and acceleration are
    the analytic derivatives times the phase rate. No coupling, no learning (the Co-DMP
    generator adds both).

    Parameters
    ----------
    a, b:
        Cosine coefficients ``a[0..n]`` and sine coefficients ``b[1..n]`` (``b[0]`` ignored), rad.
    period_s:
        Stride period before two heel strikes have been seen (s).
    """

    name = "fourier"

    def __init__(self, a: Any, b: Any, period_s: float = 1.1) -> None:
        a_arr = np.asarray(a, dtype=float).ravel()
        b_arr = np.asarray(b, dtype=float).ravel()
        if a_arr.size < 1 or b_arr.size != a_arr.size or not np.all(np.isfinite(a_arr)) \
                or not np.all(np.isfinite(b_arr)):
            raise InputError("a and b must be finite and of the same length >= 1", key="a")
        self._a = [float(v) for v in a_arr]
        self._b = [float(v) for v in b_arr]
        self.gait = GaitClock(period_s)

    @classmethod
    def from_samples(cls, q_rad: Any, period_s: float, n_harmonics: int = 8) -> FourierReference:
        """Fit the series to one cycle of samples (uniform in phase, heel strike first)."""
        q = np.asarray(q_rad, dtype=float).ravel()
        if q.size < 2 * n_harmonics + 1 or not np.all(np.isfinite(q)):
            raise InputError(f"need >= {2 * n_harmonics + 1} finite samples", key="q_rad")
        c = np.fft.rfft(q) / q.size
        a = np.zeros(n_harmonics + 1)
        b = np.zeros(n_harmonics + 1)
        a[0] = c[0].real
        a[1:] = 2.0 * c[1 : n_harmonics + 1].real
        b[1:] = -2.0 * c[1 : n_harmonics + 1].imag
        return cls(a, b, period_s)

    def reset(self, t_s: float, measurements: Measurements) -> None:
        self.gait.reset(t_s)

    def evaluate(self, phase_rad: float) -> tuple[float, float, float]:
        """q, dq/dphi, d2q/dphi2 at a phase (rad, rad/rad, rad/rad^2)."""
        q = self._a[0]
        dq = 0.0
        ddq = 0.0
        for n in range(1, len(self._a)):
            cn = math.cos(n * phase_rad)
            sn = math.sin(n * phase_rad)
            an, bn = self._a[n], self._b[n]
            q += an * cn + bn * sn
            dq += n * (-an * sn + bn * cn)
            ddq -= n * n * (an * cn + bn * sn)
        return q, dq, ddq

    def update(self, t_s: float, dt_s: float, measurements: Measurements) -> Reference:
        phase, strike = self.gait.update(t_s, measurements.heel_force_n)
        w = TWO_PI / self.gait.period_s
        q, dq, ddq = self.evaluate(phase)
        return make_reference(q, dq * w, ddq * w * w, phase, True, strike)

    def summary(self) -> dict[str, Any]:
        return {"generator": self.name, "heel_strikes": self.gait.strikes,
                "period_s": self.gait.period_s}


def fourier_factory(**options: Any) -> FourierReference:
    """Entry-point factory: ``a``, ``b``, ``period_s`` as for :class:`FourierReference`."""
    try:
        return FourierReference(**options)
    except TypeError as err:
        raise InputError(f"bad options for the 'fourier' generator: {err}") from err


# Built-ins, found even when the package metadata (entry points) is not installed.
_BUILTIN: dict[str, str] = {
    "fourier": "exo_codmp.runtime.reference:fourier_factory",
    "codmp": "exo_codmp.runtime.codmp_reference:codmp_factory",
}


def _resolve(target: str, key: str) -> Callable[..., Any]:
    mod_name, _, attr = target.partition(":")
    if not mod_name or not attr:
        raise InputError(f"expected 'module:attribute', got {target!r}", key=key)
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as err:
        raise InputError(f"cannot import {mod_name!r}: {err}", key=key) from err
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError as err:
            raise InputError(f"{mod_name!r} has no attribute {attr!r}", key=key) from err
    if not callable(obj):
        raise InputError(f"{target!r} is not callable", key=key)
    return obj  # type: ignore[no-any-return]


def available_reference_generators() -> dict[str, str]:
    """Names -> ``module:attr`` of every generator: entry points first, then built-ins."""
    found = {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}
    for name, target in _BUILTIN.items():
        found.setdefault(name, target)
    return dict(sorted(found.items()))


@dataclass(frozen=True)
class GeneratorSource:
    """Which code a generator name stands for (what ``run --check`` prints).

    Attributes
    ----------
    name:
        The name as given (``"codmp"``, or ``"package.module:factory"``).
    target:
        The ``module:object`` that will be called.
    kind:
        ``"entry point"`` (installed plug-in), ``"built-in"`` (this package, found without
        installation metadata) or ``"import path"`` (a ``module:factory`` path, opt-in).
    factory:
        The callable ``factory(**options) -> ReferenceGenerator``.
    """

    name: str
    target: str
    kind: str
    factory: Callable[..., Any]

    def describe(self) -> str:
        return f"{self.name} -> {self.target} ({self.kind})"


def find_reference_generator(name: str, *, allow_import_path: bool = False,
                             key: str = "reference.generator") -> GeneratorSource:
    """Resolve a generator name to its factory without building it.

    Parameters
    ----------
    name:
        An entry-point name of group ``exo_codmp.reference_generators`` (``"codmp"``,
        ``"fourier"``, or one another installed package registers) or, only with
        ``allow_import_path``, a ``"module:factory"`` path.
    allow_import_path:
        Accept a ``module:factory`` path (which imports and calls any importable object).
        Off by default: a configuration file names installed plug-ins only; a config opts
        in with ``[reference] allow_import_path = true`` (``docs/runtime.md``).

    Raises
    ------
    InputError
        A path without the opt-in, an unknown name, or a factory that cannot be imported
        (``key`` names the config key).
    """
    if not isinstance(name, str) or not name:
        raise InputError("must name a generator", key=key)
    if ":" in name:
        if not allow_import_path:
            raise InputError(f"{name!r} is a code path, not a registered generator name "
                             "(set allow_import_path = true to load code by path)", key=key)
        return GeneratorSource(name, name, "import path", _resolve(name, key))
    eps = {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}
    if name in eps:
        try:
            factory = eps[name].load()
        except (ImportError, AttributeError) as err:
            raise InputError(f"cannot load generator {name!r}: {err}", key=key) from err
        return GeneratorSource(name, eps[name].value, "entry point", factory)
    if name in _BUILTIN:
        return GeneratorSource(name, _BUILTIN[name], "built-in", _resolve(_BUILTIN[name], key))
    known = ", ".join(available_reference_generators())
    raise InputError(f"unknown reference generator {name!r} (known: {known})", key=key)


def build_reference_generator(source: GeneratorSource, options: Mapping[str, Any] | None = None
                              ) -> ReferenceGenerator:
    """Call the factory of ``source`` with ``options``; check it built a generator."""
    gen = source.factory(**dict(options or {}))
    if not isinstance(gen, ReferenceGenerator):
        raise InputError(f"{source.name!r} did not build a ReferenceGenerator "
                         "(reset/update/summary)", key="reference.generator")
    return gen


def load_reference_generator(
    name: str, options: Mapping[str, Any] | None = None, /, **kwargs: Any
) -> ReferenceGenerator:
    """Build the generator ``name`` with ``options`` (and keyword arguments).

    The Python API for a host controller: ``name`` is an entry-point name of group
    ``exo_codmp.reference_generators`` (``"codmp"``, ``"fourier"``, or one another package
    installs) or a ``"module:factory"`` path (code calling code). A runtime config accepts a
    path only with ``allow_import_path = true`` (:func:`find_reference_generator`).

    Raises
    ------
    InputError
        Unknown name, a factory that cannot be imported, or an object that does not implement
        :class:`ReferenceGenerator`.
    """
    source = find_reference_generator(name, allow_import_path=True)
    return build_reference_generator(source, {**(options or {}), **kwargs})
