"""Gait phase from what an exoskeleton measures: heel strikes and the thigh angle.

Streaming estimators, one sample at a time, plain floats, no allocation per sample; no clock,
no I/O, no CAN. :class:`GaitClock` gives the phase from heel strikes (0 at a strike, the stride
estimated from the last strides; :class:`StrideMeanClock` averages the last few), and
:class:`ThighPhaseEstimator` the phase within the stride from the thigh angle (a phase
portrait whose map to the gait phase is learned at every heel strike).
:class:`GaitPhaseEstimator` fuses them: a Kalman filter over phase and phase rate, anchored
at heel strikes and corrected by the thigh, with defined behaviour standing, starting,
stopping and with a lost sensor (``docs/phase.md``: the measurements on real and bench data).
The Co-DMP reference (``exo_codmp.runtime.codmp_reference``) still combines the clock and the
thigh portrait its own way (``docs/runtime.md``, "Phase estimation and cadence changes").
"""

from __future__ import annotations

import math
from typing import Any

from exo_codmp.signals.heelstrike import HeelStrikeDetector
from exo_codmp.userfiles import finite_float, finite_int

__all__ = [
    "SOURCE_HEEL",
    "SOURCE_NONE",
    "SOURCE_STOPPED",
    "SOURCE_THIGH",
    "TWO_PI",
    "GaitClock",
    "GaitPhaseEstimator",
    "StrideMeanClock",
    "ThighPhaseEstimator",
    "phase_difference",
    "wrap_pi",
]

TWO_PI = 2.0 * math.pi


def wrap_pi(x: float) -> float:
    """``x`` (rad, any finite value) wrapped to [-pi, pi)."""
    return (x + math.pi) % TWO_PI - math.pi


def phase_difference(d: float) -> float:
    """A difference of two phases in [0, 2 pi) (so ``|d| < 2 pi``) brought into [-pi, pi].

    One conditional step of 2 pi: exact (``d`` itself when it is already in range), which
    :func:`wrap_pi`'s ``(d + pi) % 2 pi - pi`` is not; the per-tick phase comparisons use it.
    """
    if d > math.pi:
        return d - TWO_PI
    if d < -math.pi:
        return d + TWO_PI
    return d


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
        self.period0_s = finite_float(period_s, "period_s", lo=0.0, lo_open=True)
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


class StrideMeanClock(GaitClock):
    """A :class:`GaitClock` whose stride period is the mean of the last ``window`` strides.

    Same detector, clipping and phase; an equal-weight mean of the last ``window`` strides (s),
    fewer until that many have been seen. A mean of n strides lags a steady cadence ramp by
    (n - 1) / 2 strides; n = 2 also cancels a stride-to-stride alternation exactly.
    """

    def __init__(self, period_s: float, *, window: int = 2, **kwargs: Any) -> None:
        self.window = int(window)
        self._strides: list[float] = []
        super().__init__(period_s, **kwargs)

    @property
    def strides(self) -> list[float]:
        """The last ``window`` (clipped) strides (s), oldest first (do not modify)."""
        return self._strides

    def reset(self, t_s: float) -> None:
        super().reset(t_s)
        self._strides = []

    def _on_stride(self, stride_s: float) -> None:
        st = self._strides
        st.append(stride_s)
        if len(st) > self.window:
            del st[0]
        self.period_s = sum(st) / len(st)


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
    own increments, bounded to [0.6, 1.6] x the heel-strike rate; below ``slow_ratio`` (0.75)
    x that rate the estimate is withheld too (the thigh is slowing to a stop).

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
    slow_ratio:
        The estimate is withheld while its rate is below this fraction of the heel-strike
        rate (the thigh slowing to a stop; 0.6 or less never withholds: the rate's bound).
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
        slow_ratio: float = 0.75,
    ) -> None:
        finite_int(n_bins, "n_bins", lo=8, hi=1024)
        finite_int(min_strides, "min_strides", lo=1)
        for key, v, hi in (("learn_rate", learn_rate, 1.0),
                           ("rate_time_constant_s", rate_time_constant_s, 10.0),
                           ("leak_rad_s", leak_rad_s, 10.0),
                           ("min_amplitude_rad", min_amplitude_rad, 1.0),
                           ("max_stride_change", max_stride_change, 1.0),
                           ("slow_ratio", slow_ratio, 1.0)):
            finite_float(v, key, lo=0.0, lo_open=True, hi=hi)
        self.n_bins = n_bins
        self.learn_rate = float(learn_rate)
        self.min_strides = min_strides
        self.rate_time_constant_s = float(rate_time_constant_s)
        self.leak_rad_s = float(leak_rad_s)
        self.min_amplitude_rad = float(min_amplitude_rad)
        self.max_stride_change = float(max_stride_change)
        self.slow_ratio = float(slow_ratio)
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
        self._w_lo, self._w_hi, self._w_slow = 0.6 * w, 1.6 * w, self.slow_ratio * w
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
            self._w_lo, self._w_hi, self._w_slow = 0.6 * w, 1.6 * w, self.slow_ratio * w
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
                off = wrap_pi((w0 * self._t_lo[b] + ha * self._t2_lo[b] - self._th_lo[b]) / nl)
                if nh:
                    off_hi = wrap_pi((w0 * self._t_hi[b] + ha * self._t2_hi[b]
                                    - self._th_hi[b]) / nh)
                    off += wrap_pi(off_hi - off) * nh / (nl + nh)
            else:
                off = wrap_pi((w0 * self._t_hi[b] + ha * self._t2_hi[b] - self._th_hi[b]) / nh)
            if learned[b]:
                table[b] = wrap_pi(table[b] + w_new * wrap_pi(off - table[b]))
            else:
                table[b] = wrap_pi(off)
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
            d = wrap_pi(table[b1] - table[b0])
            for s in range(1, gap):
                table[(b0 + s) % nb] = wrap_pi(table[b0] + d * s / gap)

    def update(self, t_s: float, dt_s: float, hip_rad: float, coast: bool = False) -> float:
        """One sample of the thigh angle (rad) at ``t_s`` (s), ``dt_s`` (s) after the last;
        the phase (rad, in [0, 2 pi)) when :attr:`ready`, else NaN (also for a non-finite
        input, which also keeps the running stride out of the map).

        ``coast`` (the heel sensor is lost): no heel strikes are expected, so the estimate is
        not withheld for a late strike; the samples are not learned from (no strike will label
        them) and the map and thigh statistics stay as last learned."""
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
        if coast:
            self._clean = False
        elif d > self._overdue:  # no heel strike for 1.5 strides: the gait stopped
            self._clean = False
            self.phase = math.nan
            return math.nan
        elif d < self._half_stride:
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
        dv = phase_difference(table[j0 + 1 if j0 + 1 < nb else 0] - v0)
        ph = (th + v0 + a * dv) % TWO_PI
        prev = self.phase
        if prev == prev:  # the phase rate from the estimate's own increments
            dph = phase_difference(ph - prev)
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


#: Where :attr:`GaitPhaseEstimator.source` says the phase came from.
SOURCE_NONE = 0     # no heel strike seen yet: the phase runs from :meth:`reset` (a guess)
SOURCE_HEEL = 1     # anchored at heel strikes, the rate from strikes only (no thigh phase)
SOURCE_THIGH = 2    # anchored at heel strikes and corrected by the thigh phase portrait
SOURCE_STOPPED = 3  # no strike for too long: held just below 2 pi (standing, stopping)


#: The thigh portrait's options in :class:`GaitPhaseEstimator` (chosen with the filter's
#: on the tuning data, docs/phase.md); ``thigh_options`` overrides them one by one.
THIGH_DEFAULTS: dict[str, Any] = {"n_bins": 32, "learn_rate": 0.2, "slow_ratio": 0.55}


class GaitPhaseEstimator:
    """The gait phase an exoskeleton uses: a Kalman filter over phase and phase rate, anchored
    at heel strikes and corrected by the thigh IMU's phase portrait.

    The state is the phase since the last heel strike ``phi`` (rad, 2 pi at the next strike)
    and its rate ``omega`` (rad/s), with covariance ``P``. Per sample:

    - predict: ``phi += omega dt``, ``P = F P F' + diag(q_phase, q_rate) dt``;
    - the thigh (:class:`ThighPhaseEstimator`, when learned and within ``max_dev`` of a cycle
      of the filter's phase): a measurement of ``phi`` with variance
      ``thigh_sigma^2 * thigh_corr_s / dt`` (its errors are correlated over about
      ``thigh_corr_s``: the per-sample variance is scaled so that the information per second
      does not depend on the sample rate);
    - a confirmed heel strike (the detector reports its time ``t_hs``, a little in the past):
      a measurement ``phi(t_hs) = 0`` modulo 2 pi (the innovation wrapped to [-pi, pi): 2 pi
      for the stride ending) with standard deviation ``strike_sigma`` (rad); the phase is
      then restarted (``phi -= 2 pi`` when it is past pi). The rate learns from the phase
      error at the strike through ``P``'s cross term: a cadence step is mostly absorbed
      within one stride.

    The output is ``phi`` in [0, 2 pi), held just below 2 pi while a strike is late (so the
    next strike restarts at 0, like :class:`GaitClock`). The rate is bounded to [0.5, 2] x
    the heel clock's (:class:`StrideMeanClock`, mean of ``stride_window`` strides) rate.

    Behaviour (``docs/phase.md``):

    - starting: before the first heel strike the phase runs at the assumed period from
      :meth:`reset` (``source`` :data:`SOURCE_NONE`); the first strike sets ``phi`` to the
      time since it; the thigh joins from its ``min_strides``-th learned stride on;
    - standing / stopping: no heel strike (a loaded foot never arms the detector) and the
      thigh stills (its estimate is withheld below 0.75 x the stride rate or after 1.5
      strides without a strike); once ``stop_strides`` stride periods pass without a strike
      the phase holds just below 2 pi (:data:`SOURCE_STOPPED`) and the rate returns to the
      heel clock's; the next strike restarts the phase at 0;
    - thigh lost (NaN, or no IMU): heel strikes alone (:data:`SOURCE_HEEL`), the rate from
      the strikes; the stride in progress is not learned into the thigh's map;
    - heel sensor lost (non-finite heel force for longer than ``heel_lost_s``): the thigh
      coasts on its last map and statistics and the filter follows it alone, the phase
      wrapping at 2 pi by itself; without a learned thigh the phase holds.

    Plain floats, no allocation per sample; :meth:`update` costs a few microseconds.

    Parameters
    ----------
    period_s:
        Stride period assumed before two strikes (s).
    stride_window:
        Strides averaged by the heel clock (the rate bounds and the stop rule).
    thigh:
        Use the thigh (False: heel strikes only).
    thigh_options:
        Keyword options of :class:`ThighPhaseEstimator` (over :data:`THIGH_DEFAULTS`).
    thigh_sigma:
        Standard deviation of the thigh phase's error (rad).
    thigh_corr_s:
        Correlation time of the thigh phase's error (s).
    strike_sigma:
        Standard deviation of a heel strike's phase (rad).
    q_phase, q_rate:
        Process noise densities of the phase (rad^2/s) and of the rate (rad^2/s^3).
    max_dev:
        Largest distance (fraction of a cycle) of the thigh phase from the filter's for the
        thigh to be used.
    stop_strides:
        Stride periods without a strike after which the gait counts as stopped.
    heel_lost_s:
        Time of non-finite heel force after which the heel sensor counts as lost (s).
    """

    def __init__(self, period_s: float, *, stride_window: int = 2, thigh: bool = True,
                 thigh_options: dict[str, Any] | None = None, thigh_sigma: float = 0.4,
                 thigh_corr_s: float = 0.1, strike_sigma: float = 0.05,
                 q_phase: float = 0.01, q_rate: float = 3.0, max_dev: float = 0.25,
                 stop_strides: float = 1.5, heel_lost_s: float = 0.1) -> None:
        self.clock = StrideMeanClock(period_s, window=finite_int(
            stride_window, "stride_window", lo=1, hi=8))
        self.thigh: ThighPhaseEstimator | None = (
            ThighPhaseEstimator(**{**THIGH_DEFAULTS, **(thigh_options or {})}) if thigh
            else None)
        self.thigh_sigma = finite_float(thigh_sigma, "thigh_sigma", lo=0.0, lo_open=True)
        self.thigh_corr_s = finite_float(thigh_corr_s, "thigh_corr_s", lo=0.0, lo_open=True)
        self.strike_sigma = finite_float(strike_sigma, "strike_sigma", lo=0.0, lo_open=True)
        self.q_phase = finite_float(q_phase, "q_phase", lo=0.0)
        self.q_rate = finite_float(q_rate, "q_rate", lo=0.0)
        self.max_dev = finite_float(max_dev, "max_dev", lo=0.0, lo_open=True, hi=0.5)
        self.stop_strides = finite_float(stop_strides, "stop_strides", lo=1.0)
        self.heel_lost_s = finite_float(heel_lost_s, "heel_lost_s", lo=0.0)
        self._max_dev_rad = TWO_PI * self.max_dev
        self._r_thigh = self.thigh_sigma ** 2 * self.thigh_corr_s
        self._r_strike = self.strike_sigma ** 2
        self.reset(0.0)

    def reset(self, t_s: float) -> None:
        """Start again at ``t_s`` (s): no strikes, the thigh map forgotten."""
        clock = self.clock
        clock.reset(t_s)
        if self.thigh is not None:
            self.thigh.reset(clock.period_s)
        self.omega_rad_s = TWO_PI / clock.period_s
        self._phi = 0.0
        w = 0.25 * self.omega_rad_s
        self._p00, self._p01, self._p11 = 0.0, 0.0, w * w
        self._t_last_strike = float(t_s)
        self.phase_rad = 0.0
        self.thigh_phase_rad = math.nan
        self.strike = False
        self.source = SOURCE_NONE
        self.heel_lost = False
        self._heel_nan_since = math.nan

    @property
    def period_s(self) -> float:
        """The heel clock's stride estimate (s)."""
        return self.clock.period_s

    def _measure(self, innovation: float, r: float) -> None:
        """Kalman update with a measurement of the phase (H = [1, 0])."""
        p00, p01 = self._p00, self._p01
        s = p00 + r
        k0 = p00 / s
        k1 = p01 / s
        self._phi += k0 * innovation
        self.omega_rad_s += k1 * innovation
        self._p00 = p00 - k0 * p00
        self._p01 = p01 - k0 * p01
        self._p11 -= k1 * p01

    def update(self, t_s: float, dt_s: float, heel_force_n: float, thigh_rad: float) -> float:
        """One sample: heel (or insole) force (N) and thigh angle (rad, flexion positive) at
        ``t_s`` (s), ``dt_s`` (s) after the last; the phase (rad, in [0, 2 pi))."""
        if not dt_s > 0.0 or dt_s == math.inf:
            dt_s = 0.0
        clock = self.clock
        _, strike = clock.update(t_s, heel_force_n)
        self.strike = strike
        if heel_force_n - heel_force_n == 0.0:
            self._heel_nan_since = math.nan
            self.heel_lost = False
        elif self._heel_nan_since != self._heel_nan_since:
            self._heel_nan_since = t_s
        elif t_s - self._heel_nan_since > self.heel_lost_s:
            self.heel_lost = True
        # predict
        w = self.omega_rad_s
        self._phi += w * dt_s
        p01 = self._p01
        p11 = self._p11
        self._p00 += dt_s * (2.0 * p01 + dt_s * p11 + self.q_phase)
        self._p01 = p01 + dt_s * p11
        self._p11 = p11 + dt_s * self.q_rate
        src = SOURCE_HEEL
        w_clock = TWO_PI / clock.period_s
        if strike:
            hs = clock.last_strike_s
            if clock.strikes == 1:  # the first strike: the phase is the time since it
                self._phi = w * (t_s - hs)
                self._p00 = self._r_strike
                self._p01 = 0.0
            else:  # phi(t_hs) = 0 (mod 2 pi: 2 pi for the stride ending), then a new stride
                self._measure(wrap_pi(w * (t_s - hs) - self._phi), self._r_strike)
                if self._phi > math.pi:
                    self._phi -= TWO_PI
            self._t_last_strike = hs
        thigh = self.thigh
        if thigh is not None:
            if strike:
                thigh.heel_strike(clock.last_strike_s, clock.period_s)
            hph = thigh.update(t_s, dt_s, thigh_rad, coast=self.heel_lost)
            self.thigh_phase_rad = hph
            if hph == hph and dt_s > 0.0:
                d = phase_difference(hph - (self._phi % TWO_PI))
                if self.heel_lost or abs(d) <= self._max_dev_rad:
                    self._measure(d, self._r_thigh / dt_s)
                    src = SOURCE_THIGH
        if clock.strikes == 0 and not self.heel_lost:
            src = SOURCE_NONE
        # bounds of the rate and the phase
        w = self.omega_rad_s
        if w < 0.5 * w_clock:
            self.omega_rad_s = 0.5 * w_clock
        elif w > 2.0 * w_clock:
            self.omega_rad_s = 2.0 * w_clock
        phi = self._phi
        if self.heel_lost and src == SOURCE_THIGH:  # the thigh alone: the phase wraps
            if phi >= TWO_PI or phi < 0.0:
                phi %= TWO_PI
                self._phi = phi
        else:
            if phi < 0.0:
                phi = self._phi = 0.0
            if t_s - self._t_last_strike > self.stop_strides * clock.period_s:
                # stopped: the state waits at the end of the stride, at the clock's rate,
                # with the covariance of a fresh start (it does not grow while standing)
                src = SOURCE_STOPPED
                self.omega_rad_s = w_clock
                phi = self._phi = TWO_PI
                wq = 0.25 * w_clock
                self._p00, self._p01, self._p11 = self._r_strike, 0.0, wq * wq
            if phi >= TWO_PI:
                phi = math.nextafter(TWO_PI, 0.0)
        self.source = src
        self.phase_rad = phi
        return phi
