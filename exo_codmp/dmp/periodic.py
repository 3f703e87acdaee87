"""The periodic DMP of the paper, Eqs. 2-7, with batch regression and exact discretisation.

Notation (paper Section III-A)::

    tau z' = alpha (beta (g - y) - z) + f(phi)          (2)   [+ c2 C_dot, Eq. 11]
    tau y' = z                                           (3)   [+ c1 C,     Eq. 12]
    f(phi) = r sum_i psi_i(phi) w_i / sum_i psi_i(phi)   (4)
    psi_i(phi) = exp(h_i (cos(phi - c_i) - 1))           (5)
    tau phi' = 1                                         (6)
    f_goal = tau^2 y'' - alpha (beta (g - y) - tau y')   (7)

``tau = T / (2 pi)`` for a period ``T`` (so that Eq. 6 advances the phase by 2 pi per
period); the phase is kept wrapped to [0, 2 pi).

Integration: the linear part is discretised exactly (zero-order hold of the inputs over a
step, closed-form 2x2 matrix exponential), and the forcing term is evaluated at the MIDPOINT
phase of the step, which makes the scheme second-order accurate in the forcing and
unconditionally stable for any step (the discrete poles are exp(eig(A) dt), inside the unit
circle for all alpha, beta, tau, dt > 0).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.linalg import LinAlgError
from numpy.typing import NDArray
from scipy.linalg import cho_factor, cho_solve
from scipy.signal import lfilter

from exo_codmp.dmp._validate import (
    DMPInputError,
    as_finite_1d,
    check_uniform,
    positive_float,
    positive_int,
)
from exo_codmp.errors import InputError, NotFittedError

__all__ = [
    "DMPState",
    "PeriodicDMP",
    "basis_matrix",
    "discretize",
    "estimate_period",
    "f_goal",
    "normalized_basis",
]

TWO_PI = 2.0 * math.pi
FORMAT = "exo-codmp/periodic-dmp"
VERSION = 1
FloatArray = NDArray[np.float64]

_METHODS = ("lwr", "global")
# the keys of PeriodicDMP.to_dict(); from_dict refuses any other ("method" may be absent)
_DICT_KEYS = ("format", "version", "n_basis", "alpha", "beta", "r", "h", "centers", "weights",
              "goal", "period_s", "y0", "z0", "fitted", "method", "state")


@dataclass(frozen=True)
class DMPState:
    """The integrator state of one DMP: position ``y``, scaled velocity ``z``, ``phase`` [rad]."""

    y: float
    z: float
    phase: float


def basis_matrix(phase: Any, centers: FloatArray, h: FloatArray) -> FloatArray:
    """Raw von Mises basis values, Eq. 5.

    Parameters
    ----------
    phase : float or array (N,)
        Phase [rad] (any real value; the basis is 2 pi periodic).
    centers, h : arrays (m,)
        Centres c_i [rad] and widths h_i.

    Returns
    -------
    array (N, m)
        ``psi[n, i] = exp(h_i (cos(phase_n - c_i) - 1))``, in (0, 1].
    """
    ph = np.atleast_1d(np.asarray(phase, dtype=np.float64))
    # h (cos(phi - c) - 1) = [cos phi, sin phi, 1] @ [h cos c; h sin c; -h]: N sin/cos instead
    # of N m, and one small matrix product (the identity :meth:`PeriodicDMP.step` also uses)
    x = np.empty((ph.size, 3))
    np.cos(ph, out=x[:, 0])
    np.sin(ph, out=x[:, 1])
    x[:, 2] = 1.0
    m = np.stack([h * np.cos(centers), h * np.sin(centers), -h])
    a = x @ m
    np.exp(a, out=a)
    return a


def normalized_basis(phase: Any, centers: FloatArray, h: FloatArray) -> FloatArray:
    """Normalised basis ``psi_i / sum_j psi_j`` (the regressor of Eq. 4 without r), (N, m)."""
    psi = basis_matrix(phase, centers, h)
    return np.asarray(psi / psi.sum(axis=1, keepdims=True))


def f_goal(
    y: Any, dt: float, tau: float, alpha: float, beta: float, goal: float
) -> FloatArray:
    """Target forcing term of Eq. 7 over whole periodic cycles.

    Derivatives are circular central differences (sample N wraps to sample 0), which is
    exact to O(dt^2) for a demonstration made of whole cycles.

    Parameters
    ----------
    y : array (N,)
        Demonstration, whole cycles, uniform step ``dt`` [s].
    dt, tau : float
        Sample step [s]; time constant tau = T / (2 pi) [s].
    alpha, beta, goal : float
        Gains of Eq. 2 and the anchor g (mean of y).

    Returns
    -------
    array (N,)
    """
    yy = np.asarray(y, dtype=np.float64)
    yp = np.roll(yy, -1)
    ym = np.roll(yy, 1)
    yd = (yp - ym) / (2.0 * dt)
    ydd = (yp - 2.0 * yy + ym) / (dt * dt)
    return np.asarray(tau * tau * ydd - alpha * (beta * (goal - yy) - tau * yd))


def estimate_period(t_s: Any, y: Any) -> float:
    """Estimate the period [s] of a demonstration made of whole cycles.

    The circular autocorrelation (FFT) of the mean-removed signal peaks at lags N/k for a
    signal of k whole cycles. The smallest lag after the first zero crossing whose
    autocorrelation is at least 90 % of the highest peak in (zero crossing, N/2] and at
    least 0.5 gives k = round(N / lag); without such a peak the signal is one cycle.
    The period returned is ``N dt / k`` (so the k cycles tile the demonstration exactly).

    Raises
    ------
    DMPInputError
        If the signal does not oscillate or the time vector is not uniform.
    """
    t = as_finite_1d(t_s, "t_s", min_len=4)
    yy = as_finite_1d(y, "y", min_len=4)
    if t.size != yy.size:
        raise DMPInputError(f"length {yy.size} differs from t_s ({t.size})", key="y")
    dt = check_uniform(t)
    k = _count_cycles(yy)
    return float(yy.size * dt / k)


def _count_cycles(y: FloatArray) -> int:
    n = y.size
    x = y - y.mean()
    if not np.any(np.abs(x) > 1e-12 * max(1.0, float(np.max(np.abs(y))))):
        raise DMPInputError("cannot estimate the period: the signal does not oscillate", key="y")
    spec = np.fft.rfft(x)
    ac = np.fft.irfft(spec * np.conj(spec), n)
    ac = ac / ac[0]
    half = n // 2
    neg = np.flatnonzero(ac[1 : half + 1] < 0.0)
    if neg.size == 0:
        return 1
    start = int(neg[0]) + 1
    # include one lag past N/2 so that a peak at exactly N/2 (two cycles) is a local maximum
    seg = ac[start : min(half + 2, n)]
    if seg.size < 3:
        return 1
    peaks = np.flatnonzero((seg[1:-1] >= seg[:-2]) & (seg[1:-1] >= seg[2:])) + 1
    if peaks.size == 0:
        return 1
    best = float(seg[peaks].max())
    if best < 0.5:
        return 1
    lag = start + int(peaks[np.flatnonzero(seg[peaks] >= 0.9 * best)[0]])
    # sub-sample refinement by a parabola through the peak
    if 1 <= lag < n - 1:
        a, b, c = ac[lag - 1], ac[lag], ac[lag + 1]
        den = a - 2.0 * b + c
        lagf = lag + (0.5 * (a - c) / den if den < 0.0 else 0.0)
    else:
        lagf = float(lag)
    return max(1, round(n / lagf))


def discretize(
    alpha: float, beta: float, tau: float, dt: float
) -> tuple[float, float, float, float, float, float, float, float]:
    """Exact zero-order-hold discretisation of the linear part of Eqs. 2-3.

    With ``x = (y - g, z)`` and ``x' = A x + b``, ``A = [[0, 1], [-alpha beta, -alpha]] / tau``
    and the inputs ``b = (c1 C / tau, (f + c2 C_dot) / tau)`` held over the step,
    ``x[n+1] = Phi x[n] + Gamma b``. Closed-form 2x2 matrix exponential.

    Returns
    -------
    tuple of 8 floats
        ``(p11, p12, p21, p22, g11, g12, g21, g22)``: ``Phi`` and ``Gamma`` row by row.
    """
    m11, m12 = 0.0, dt / tau
    m21, m22 = -alpha * beta * dt / tau, -alpha * dt / tau
    s = 0.5 * (m11 + m22)
    det_m = m11 * m22 - m12 * m21
    disc = s * s - det_m
    if abs(disc) < 1e-10:
        ch = 1.0 + 0.5 * disc
        sh = 1.0 + disc / 6.0
    elif disc > 0.0:
        q = math.sqrt(disc)
        ch, sh = math.cosh(q), math.sinh(q) / q
    else:
        q = math.sqrt(-disc)
        ch, sh = math.cos(q), math.sin(q) / q
    es = math.exp(s)
    p11 = es * (ch + sh * (m11 - s))
    p12 = es * sh * m12
    p21 = es * sh * m21
    p22 = es * (ch + sh * (m22 - s))
    # Gamma = A^-1 (Phi - I) = dt * M^-1 (Phi - I)
    det_a = det_m / (dt * dt)
    a11, a12, a21, a22 = m11 / dt, m12 / dt, m21 / dt, m22 / dt
    i11, i12, i21, i22 = a22 / det_a, -a12 / det_a, -a21 / det_a, a11 / det_a
    e11, e12, e21, e22 = p11 - 1.0, p12, p21, p22 - 1.0
    g11 = i11 * e11 + i12 * e21
    g12 = i11 * e12 + i12 * e22
    g21 = i21 * e11 + i22 * e21
    g22 = i21 * e12 + i22 * e22
    return p11, p12, p21, p22, g11, g12, g21, g22


def _least_squares(phi: FloatArray, f: FloatArray, mult: float = 1.0) -> FloatArray:
    """min |phi w - f|: normal equations by Cholesky (the normalised basis is well conditioned,
    cond(phi) ~ 15 for m = h = 25), falling back to an SVD solve if it is not.

    ``mult``: the rows of ``phi`` stand for ``mult`` identical copies each and ``f`` holds the
    sums of their targets (whole cycles sharing their phases).
    """
    gram = mult * (phi.T @ phi)
    rhs = phi.T @ f
    try:
        cho = cho_factor(gram)
        w = cho_solve(cho, rhs)
        if np.isfinite(w).all() and np.linalg.cond(gram) < 1e10:
            return np.asarray(w)
    except LinAlgError:
        pass
    return np.asarray(np.linalg.lstsq(np.sqrt(mult) * phi, f / np.sqrt(mult), rcond=None)[0])


def _finite_float(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise DMPInputError(f"must be a number, got {type(value).__name__}", key=key)
    v = float(value)
    if not math.isfinite(v):
        raise DMPInputError(f"must be finite, got {v!r}", key=key)
    return v


class PeriodicDMP:
    """A periodic dynamic movement primitive (paper Eqs. 2-7).

    Parameters
    ----------
    n_basis : int
        Number m of von Mises kernels (paper: 25).
    alpha, beta : float
        Gains of Eq. 2 (paper: 8 and 2, critically damped since alpha = 4 beta).
    h : float or array (n_basis,), optional
        Kernel widths h_i of Eq. 5; default ``h_i = n_basis`` (paper).
    centers : array (n_basis,), optional
        Kernel centres c_i [rad] in [0, 2 pi); default ``2 pi i / n_basis``.
    r : float
        Amplitude gain of Eq. 4 (default 1). It scales the forcing term, i.e. the shape
        around the goal g.
    """

    def __init__(
        self,
        n_basis: int = 25,
        alpha: float = 8.0,
        beta: float = 2.0,
        *,
        h: Any = None,
        centers: Any = None,
        r: float = 1.0,
    ) -> None:
        self.n_basis = positive_int(n_basis, "n_basis", minimum=1)
        self.alpha = positive_float(alpha, "alpha")
        self.beta = positive_float(beta, "beta")
        self.r = _finite_float(r, "r")
        if self.r == 0.0:
            raise DMPInputError("must be non-zero", key="r")
        m = self.n_basis
        if h is None:
            hv = np.full(m, float(m))
        elif np.ndim(h) == 0:
            hv = np.full(m, positive_float(h, "h"))
        else:
            hv = as_finite_1d(h, "h")
            if hv.size != m or not (hv > 0).all():
                raise DMPInputError(f"must be {m} positive widths", key="h")
        if centers is None:
            cv = TWO_PI * np.arange(m, dtype=np.float64) / m
        else:
            cv = as_finite_1d(centers, "centers")
            if cv.size != m:
                raise DMPInputError(f"must have {m} entries, got {cv.size}", key="centers")
            if not ((cv >= 0.0) & (cv < TWO_PI)).all():
                raise DMPInputError("must lie in [0, 2 pi)", key="centers")
        self.h: FloatArray = hv.copy()
        self.centers: FloatArray = cv.copy()
        self._weights: FloatArray = np.zeros(m)
        self.goal = 0.0
        self._period_s = 1.0
        self.y0 = 0.0
        self.z0 = 0.0
        self.fitted = False
        self.method: str | None = None
        self.y = 0.0
        self.z = 0.0
        self.phase = 0.0
        self._ftab_n = 0
        self._refresh()

    # ------------------------------------------------------------------ internals
    @property
    def tau(self) -> float:
        """Time constant tau = period_s / (2 pi) [s] (Eq. 6 with one cycle per period)."""
        return self._period_s / TWO_PI

    @property
    def period_s(self) -> float:
        """Period T [s]; assigning it refreshes the step caches."""
        return self._period_s

    @period_s.setter
    def period_s(self, value: float) -> None:
        self._period_s = positive_float(value, "period_s")
        if hasattr(self, "_w"):
            # only tau changes: the basis and weight caches stay; :meth:`step` re-derives its
            # discretisation when tau differs from the one it was computed for
            self._tau_f = float(self.tau)

    @property
    def weights(self) -> FloatArray:
        """Forcing weights w_i (n_basis,). Assign a new array (or use :meth:`set_weights`):
        assigning refreshes the step caches, editing in place does not."""
        return self._weights

    @weights.setter
    def weights(self, value: Any) -> None:
        w = np.array(value, dtype=np.float64)
        if w.shape != (self.n_basis,):
            raise DMPInputError(f"must have shape ({self.n_basis},), got {w.shape}", key="weights")
        self._weights = w
        if hasattr(self, "_w"):
            self._refresh()

    def _refresh(self) -> None:
        """Rebuild the plain-float caches used by :meth:`step` (call after editing weights)."""
        self._hc = tuple(float(v) for v in self.h * np.cos(self.centers))
        self._hs = tuple(float(v) for v in self.h * np.sin(self.centers))
        self._hh = tuple(float(v) for v in self.h)
        self._w = tuple(float(v) for v in self._weights)
        self._tau_f = float(self.tau)
        self._cache_key: tuple[float, float] = (math.nan, math.nan)
        self._disc = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
        n_tab = self._ftab_n
        if n_tab:
            ph = TWO_PI * np.arange(n_tab + 1, dtype=np.float64) / n_tab
            self._ftab: list[float] | None = [float(v) for v in self.forcing(ph)]
            self._ftab[n_tab] = self._ftab[0]
        else:
            self._ftab = None

    def use_forcing_table(self, n_points: int | None = 4096) -> None:
        """Make :meth:`step` read f (Eq. 4) from a table instead of summing the basis.

        The table holds f at ``n_points`` phases evenly on [0, 2 pi) and is read by linear
        interpolation; it is rebuilt whenever the weights change (``n_points`` x ``n_basis``
        kernel evaluations, vectorised). The interpolation error is at most
        ``(2 pi / n_points)^2 / 8 max|f''|``: with 4096 points and the paper's 25 kernels
        (h = 25) about 1e-6 of the range of f. ``None`` or 0 restores the exact sum.
        :meth:`rollout` and :meth:`forcing` always use the exact sum.

        Parameters
        ----------
        n_points : int or None
            Table size (64..65536), or None/0 for the exact per-step sum.
        """
        if n_points:
            n = positive_int(n_points, "n_points", minimum=64)
            if n > 65536:
                raise DMPInputError(f"must be <= 65536, got {n}", key="n_points")
            self._ftab_n = n
        else:
            self._ftab_n = 0
        self._refresh()

    def set_weights(self, weights: Any) -> None:
        """Replace the weights (array (n_basis,)) and refresh the step caches."""
        w = as_finite_1d(weights, "weights")
        if w.size != self.n_basis:
            raise DMPInputError(f"must have {self.n_basis} entries", key="weights")
        self.weights = w.copy()  # the setter refreshes the step caches

    def _require_fitted(self) -> None:
        if not self.fitted:
            raise NotFittedError("PeriodicDMP used before fit() or load()")

    # ------------------------------------------------------------------ basis / forcing
    def basis(self, phase: Any) -> FloatArray:
        """Raw basis psi_i(phase), Eq. 5; array (N, n_basis)."""
        return basis_matrix(phase, self.centers, self.h)

    def forcing(self, phase: Any) -> Any:
        """Forcing term f(phase) of Eq. 4 (float for a scalar phase, else array (N,))."""
        psi = basis_matrix(phase, self.centers, self.h)
        nd = psi @ np.stack([self.weights, np.ones(self.n_basis)], axis=1)  # (N, 2)
        f = nd[:, 0] * self.r / nd[:, 1]
        return float(f[0]) if np.ndim(phase) == 0 else f

    # ------------------------------------------------------------------ fitting
    def fit(
        self, t_s: Any, y: Any, period_s: float | None = None, method: str = "lwr",
        *, check_whole: bool = True,
    ) -> PeriodicDMP:
        """Batch regression of the weights on a demonstration of whole cycles.

        Parameters
        ----------
        t_s : array (N,)
            Uniform, strictly increasing time [s].
        y : array (N,)
            Demonstration (any unit), whole cycles: sample N would equal sample 0.
        period_s : float, optional
            Period T [s]; estimated from the autocorrelation if None. The number of cycles
            is ``k = round(N dt / T)`` and the period used is ``N dt / k``.
        method : {"lwr", "global"}
            ``"lwr"``: the paper's per-basis locally weighted regression,
            ``w_i = sum_n psi_i f_goal / (r sum_n psi_i)``; ``"global"``: all weights
            jointly by least squares on the normalised basis (Eq. 4).
        check_whole : bool
            Refuse a demonstration whose end does not meet its start (default). False: fit
            any signal over the span (used to pass a force feature through the learner).

        Returns
        -------
        self
        """
        if method not in _METHODS:
            raise DMPInputError(f"unknown method {method!r} (use 'lwr' or 'global')", key="method")
        min_len = max(16, self.n_basis if method == "global" else 1)
        t = as_finite_1d(t_s, "t_s", min_len=min_len)
        yy = as_finite_1d(y, "y", min_len=min_len)
        if t.size != yy.size:
            raise DMPInputError(f"length {yy.size} differs from t_s ({t.size})", key="y")
        dt = check_uniform(t)
        n = yy.size
        duration = n * dt
        if period_s is None:
            k = _count_cycles(yy)
        else:
            per = positive_float(period_s, "period_s")
            cycles = duration / per
            if cycles < 0.95:
                raise DMPInputError(
                    f"fewer than one cycle: {duration:.6g} s of data for a period of"
                    f" {per:.6g} s",
                    key="y",
                )
            k = max(1, round(cycles))
            if abs(cycles - k) > 0.05:
                raise DMPInputError(
                    f"not whole cycles: {duration:.6g} s is {cycles:.3f} periods of {per:.6g} s",
                    key="y",
                )
        span = float(yy.max() - yy.min())
        jump = abs(float(yy[-1] - yy[0]))
        step_max = float(np.max(np.abs(np.diff(yy))))
        if span <= 0.0:
            raise DMPInputError("the demonstration is constant: nothing to fit", key="y")
        if check_whole and jump > max(0.25 * span, 3.0 * step_max):
            raise DMPInputError(
                f"not whole cycles: the end differs from the start by {jump:.4g}"
                f" ({100.0 * jump / span:.0f} % of the range); pass whole cycles",
                key="y",
            )
        period = duration / k
        tau = period / TWO_PI
        goal = float(yy.mean())
        fg = f_goal(yy, dt, tau, self.alpha, self.beta, goal)
        if n % k == 0:
            # the k cycles share their sample phases: one cycle of basis values, f_goal summed
            # over the cycles (the same sums as over all samples, k times less work)
            m_per = n // k
            phase = TWO_PI * np.arange(m_per, dtype=np.float64) / m_per
            fsum = fg.reshape(k, m_per).sum(axis=0)
            mult = float(k)
        else:
            phase = np.mod(TWO_PI * np.arange(n, dtype=np.float64) / (n / k), TWO_PI)
            fsum = fg
            mult = 1.0
        psi = basis_matrix(phase, self.centers, self.h)
        if method == "lwr":
            w = (fsum @ psi) / (self.r * mult * (np.ones(phase.size) @ psi))
        else:
            phi = psi * (self.r / (psi @ np.ones(self.n_basis)))[:, None]
            w = _least_squares(phi, fsum, mult)
        yd0 = (yy[1] - yy[-1]) / (2.0 * dt)
        self.weights = np.asarray(w, dtype=np.float64)
        self.goal = goal
        self.period_s = float(period)
        self.y0 = float(yy[0])
        self.z0 = float(tau * yd0)
        self.fitted = True
        self.method = method
        self._refresh()
        self.reset()
        return self

    # ------------------------------------------------------------------ integration
    def reset(self, y0: float | None = None, z0: float | None = None, phase: float = 0.0) -> None:
        """Set the online state; ``None`` means the demonstration's initial y / z."""
        self.y = self.y0 if y0 is None else _finite_float(y0, "y0")
        self.z = self.z0 if z0 is None else _finite_float(z0, "z0")
        self.phase = math.fmod(_finite_float(phase, "phase"), TWO_PI)
        if self.phase < 0.0:
            self.phase += TWO_PI
        if self.phase >= TWO_PI:
            self.phase = 0.0

    def get_state(self) -> DMPState:
        """The exact online state (y, z, phase)."""
        return DMPState(self.y, self.z, self.phase)

    def set_state(self, state: DMPState) -> None:
        """Restore a state returned by :meth:`get_state` (exact)."""
        ph = _finite_float(state.phase, "state.phase")
        if not 0.0 <= ph < TWO_PI:
            raise DMPInputError("must lie in [0, 2 pi)", key="state.phase")
        self.y = _finite_float(state.y, "state.y")
        self.z = _finite_float(state.z, "state.z")
        self.phase = ph

    def _forcing_float(self, phase: float) -> float:
        tab = self._ftab
        if tab is not None:
            n = self._ftab_n
            x = (phase % TWO_PI) * (n / TWO_PI)
            i = int(x)
            if i >= n:
                i = n - 1
            f0 = tab[i]
            return f0 + (x - i) * (tab[i + 1] - f0)
        cp = math.cos(phase)
        sp = math.sin(phase)
        num = 0.0
        den = 0.0
        ex = math.exp
        for hc, hs, hh, w in zip(self._hc, self._hs, self._hh, self._w, strict=True):
            p = ex(hc * cp + hs * sp - hh)
            num += p * w
            den += p
        return self.r * num / den

    def step(
        self, dt: float, C: float = 0.0, C_dot: float = 0.0, c1: float = 1.0, c2: float = 1.0
    ) -> float:
        """Advance the DMP by ``dt`` seconds and return the new y (Eqs. 2-3 / 11-12).

        ``tau y' = z + c1 C`` and ``tau z' = alpha (beta (g - y) - z) + f(phi) + c2 C_dot``;
        C and C_dot are held over the step, f is taken at the step's midpoint phase.

        Parameters
        ----------
        dt : float
            Step [s], > 0.
        C, C_dot : float
            Coupling term and its time derivative (Eqs. 11-14); 0 for a solo DMP.
        c1, c2 : float
            Gains multiplying C and C_dot (the :class:`CoDMP` passes its own).
        """
        if not dt > 0.0 or dt == math.inf:
            raise DMPInputError(f"must be a finite step > 0, got {dt!r}", key="dt")
        if not (math.isfinite(C) and math.isfinite(C_dot)):
            raise DMPInputError("coupling terms must be finite", key="C")
        tau = self._tau_f
        if (dt, tau) != self._cache_key:
            self._disc = discretize(self.alpha, self.beta, tau, dt)
            self._cache_key = (dt, tau)
        p11, p12, p21, p22, g11, g12, g21, g22 = self._disc
        dphi = dt / tau
        ph = self.phase
        mid = ph + 0.5 * dphi
        f = self._forcing_float(mid)
        u1 = c1 * C / tau
        u2 = (f + c2 * C_dot) / tau
        e = self.y - self.goal
        z = self.z
        self.y = self.goal + p11 * e + p12 * z + g11 * u1 + g12 * u2
        self.z = p21 * e + p22 * z + g21 * u1 + g22 * u2
        ph += dphi
        if ph >= TWO_PI:
            ph -= TWO_PI
            if ph >= TWO_PI:
                ph = math.fmod(ph, TWO_PI)
        self.phase = ph
        return self.y

    def rollout(
        self,
        t_s: Any,
        *,
        y0: float | None = None,
        z0: float | None = None,
        phase0: float | None = None,
    ) -> FloatArray:
        """Integrate the uncoupled DMP over a uniform time vector (vectorised).

        Uses the same discretisation as :meth:`step` (results agree to rounding) and does
        not change the online state.

        Parameters
        ----------
        t_s : array (N,)
            Uniform, strictly increasing time [s]; ``t_s[0]`` is the initial time.
        y0, z0, phase0 : float, optional
            Initial state; defaults are the demonstration's initial state
            (``y0 = y[0]``, ``z0 = tau y'[0]``, phase 0).

        Returns
        -------
        array (N,)
            y at each time of ``t_s`` (``y[0] = y0``).
        """
        self._require_fitted()
        t = as_finite_1d(t_s, "t_s", min_len=1)
        ya = self.y0 if y0 is None else _finite_float(y0, "y0")
        za = self.z0 if z0 is None else _finite_float(z0, "z0")
        pa = 0.0 if phase0 is None else _finite_float(phase0, "phase0")
        n = t.size
        if n == 1:
            return np.array([ya])
        dt = check_uniform(t, rtol=1e-6)
        tau = self.tau
        p11, p12, p21, p22, _g11, g12, _g21, g22 = discretize(self.alpha, self.beta, tau, dt)
        steps = n - 1
        per = round(self.period_s / dt)
        if 1 <= per < steps and abs(per * dt - self.period_s) <= 1e-12 * self.period_s:
            # whole samples per period: the midpoint phases repeat, evaluate one period
            mid = np.mod(pa + (np.arange(per, dtype=np.float64) + 0.5) * (dt / tau), TWO_PI)
            u = np.resize(self.forcing(mid) / tau, steps)
        else:
            mid = np.mod(pa + (np.arange(steps, dtype=np.float64) + 0.5) * (dt / tau), TWO_PI)
            u = self.forcing(mid) / tau
        trace = p11 + p22
        det = p11 * p22 - p12 * p21
        a = np.array([1.0, -trace, det])
        b = np.array([0.0, g12, p12 * g22 - p22 * g12])
        forced = lfilter(b, a, np.concatenate([u, [0.0]]))
        e0 = ya - self.goal
        h0 = e0
        h1 = p11 * e0 + p12 * za
        imp = np.zeros(n)
        imp[0] = 1.0
        hom = lfilter(np.array([h0, h1 - trace * h0]), a, imp)
        return np.asarray(self.goal + hom + forced)

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict, keys ``_DICT_KEYS`` (floats survive ``json`` bit-exactly)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "n_basis": self.n_basis,
            "alpha": self.alpha,
            "beta": self.beta,
            "r": self.r,
            "h": [float(v) for v in self.h],
            "centers": [float(v) for v in self.centers],
            "weights": [float(v) for v in self.weights],
            "goal": self.goal,
            "period_s": self.period_s,
            "y0": self.y0,
            "z0": self.z0,
            "fitted": self.fitted,
            "method": self.method,
            "state": {"y": self.y, "z": self.z, "phase": self.phase},
        }

    @classmethod
    def from_dict(cls, d: Any, *, source: str | None = None) -> PeriodicDMP:
        """Rebuild a DMP from :meth:`to_dict` output, validating every field."""
        from exo_codmp.dmp.serialization import (
            check_format,
            get_bool,
            get_float,
            get_float_list,
            get_int,
            get_mapping,
        )
        from exo_codmp.userfiles import check_keys

        check_format(d, FORMAT, VERSION, source=source)
        check_keys(d, _DICT_KEYS, source=source, error=DMPInputError)
        n = get_int(d, "n_basis", source=source, minimum=1)
        try:
            dmp = cls(
                n,
                get_float(d, "alpha", source=source),
                get_float(d, "beta", source=source),
                h=get_float_list(d, "h", n, source=source),
                centers=get_float_list(d, "centers", n, source=source),
                r=get_float(d, "r", source=source),
            )
        except InputError as err:
            raise DMPInputError(err.message, source=source, key=err.key) from err
        dmp.weights = np.array(get_float_list(d, "weights", n, source=source))
        dmp.goal = get_float(d, "goal", source=source)
        per = get_float(d, "period_s", source=source)
        if per <= 0.0:
            raise DMPInputError("must be > 0", source=source, key="period_s")
        dmp.period_s = per
        dmp.y0 = get_float(d, "y0", source=source)
        dmp.z0 = get_float(d, "z0", source=source)
        dmp.fitted = get_bool(d, "fitted", source=source)
        method = d.get("method")
        if method is not None and (not isinstance(method, str) or method not in _METHODS):
            raise DMPInputError(f"unknown method {method!r}", source=source, key="method")
        dmp.method = method
        st = get_mapping(d, "state", source=source)
        check_keys(st, ("y", "z", "phase"), source=source, prefix="state", error=DMPInputError)
        ph = get_float(st, "phase", source=source, prefix="state.")
        if not 0.0 <= ph < TWO_PI:
            raise DMPInputError("must lie in [0, 2 pi)", source=source, key="state.phase")
        dmp._refresh()
        dmp.y = get_float(st, "y", source=source, prefix="state.")
        dmp.z = get_float(st, "z", source=source, prefix="state.")
        dmp.phase = ph
        return dmp

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`to_dict` as JSON, atomically."""
        from exo_codmp.dmp.serialization import save_json

        save_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PeriodicDMP:
        """Read a DMP written by :meth:`save` (validated; never executes code)."""
        from exo_codmp.dmp.serialization import load_json

        return cls.from_dict(load_json(path), source=str(path))

    def __repr__(self) -> str:
        return (
            f"PeriodicDMP(n_basis={self.n_basis}, alpha={self.alpha}, beta={self.beta},"
            f" r={self.r}, period_s={self.period_s:.6g}, fitted={self.fitted})"
        )
