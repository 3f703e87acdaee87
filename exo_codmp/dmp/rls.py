"""Incremental regression of the forcing weights: per-basis RLS (Eqs. 8-10) and full RLS.

Per-basis (the paper), for every kernel i and each sample (phase, f_goal)::

    e      = f_goal - w_i r                                        (10)  OLD weight
    P_i   <- (1/lambda) (P_i - P_i^2 r^2 / (lambda / psi_i + P_i r^2))   (9)
    w_i   <- w_i + psi_i P_i r e                                    (8)  NEW P_i

which is exactly the exponentially weighted per-basis (locally weighted) fit
``w_i = (lambda^n w_0 / P_0 + sum lambda^(n-j) psi_i r f_j) / (lambda^n / P_0 + sum
lambda^(n-j) psi_i r^2)``; it therefore inherits the accuracy ceiling of ``method="lwr"``.

Full covariance: the regressor is the whole normalised basis ``phi = r psi / sum(psi)``
(Eq. 4) and P is (m, m); it converges to ``method="global"``.

Forgetting is given as a memory, never as a raw per-sample lambda:

- ``memory_cycles`` M: ``lambda = exp(-|dphase| / (2 pi M))`` per update, i.e. the data of
  M cycles ago weigh 1/e, whatever the sample rate or cadence, and nothing is forgotten
  while the phase does not advance;
- ``memory_s`` S: ``lambda = exp(-dt / S)`` (:func:`forgetting_factor`);
- neither: lambda = 1 (no forgetting).

Wind-up protection: an update is skipped (frozen, P untouched) when the phase advanced
less than ``min_phase_step`` since the last accepted update (standing still); a kernel is
skipped when ``psi_i < psi_min`` (inactive); P is clipped to ``p_max`` (per-basis) or
rescaled so that its largest diagonal entry is ``p_max`` (full).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from exo_codmp.dmp._validate import DMPInputError, as_finite_1d, positive_float
from exo_codmp.dmp.periodic import TWO_PI

__all__ = ["FullRLS", "PerBasisRLS", "forgetting_factor"]

FloatArray = NDArray[np.float64]
_FMT_PB = "exo-codmp/per-basis-rls"
_FMT_FULL = "exo-codmp/full-rls"
_VERSION = 1


def forgetting_factor(dt_s: float, memory_s: float) -> float:
    """Per-sample forgetting factor for a memory of ``memory_s`` seconds at step ``dt_s``.

    ``lambda = exp(-dt_s / memory_s)``: a sample ``memory_s`` old weighs 1/e. For example
    a memory of 2 s gives 0.995 at 100 Hz and 0.9995 at 1 kHz.
    """
    dt = positive_float(dt_s, "dt_s")
    mem = positive_float(memory_s, "memory_s")
    return math.exp(-dt / mem)


def _wrap_pi(x: float) -> float:
    """Wrap an angle difference to (-pi, pi]."""
    y = math.fmod(x + math.pi, TWO_PI)
    if y <= 0.0:
        y += TWO_PI
    return y - math.pi


class _RLSBase:
    def __init__(
        self,
        centers: Any,
        h: Any,
        r: float,
        memory_s: float | None,
        memory_cycles: float | None,
        min_phase_step: float,
    ) -> None:
        self.centers = as_finite_1d(centers, "centers").copy()
        m = self.centers.size
        if np.ndim(h) == 0:
            self.h = np.full(m, positive_float(h, "h"))
        else:
            self.h = as_finite_1d(h, "h").copy()
            if self.h.size != m:
                raise DMPInputError(f"must have {m} entries", key="h")
        self.r = float(r)
        if not math.isfinite(self.r) or self.r == 0.0:
            raise DMPInputError("must be finite and non-zero", key="r")
        if memory_s is not None and memory_cycles is not None:
            raise DMPInputError("give memory_s or memory_cycles, not both", key="memory_s")
        self.memory_s = None if memory_s is None else positive_float(memory_s, "memory_s")
        self.memory_cycles = (
            None if memory_cycles is None else positive_float(memory_cycles, "memory_cycles")
        )
        self.min_phase_step = positive_float(min_phase_step, "min_phase_step", allow_zero=True)
        self.last_phase: float | None = None
        self.last_gain: FloatArray = np.zeros(self.centers.size)
        self.last_regressor: FloatArray = np.zeros(self.centers.size)
        self.n_updates = 0
        self.n_frozen = 0

    @property
    def n_basis(self) -> int:
        return int(self.centers.size)

    def _initial_weights(self, weights: Any) -> FloatArray:
        """(m,) initial weights: zeros (the paper's w_i,0) or a validated copy."""
        m = self.n_basis
        w = np.zeros(m) if weights is None else as_finite_1d(weights, "weights").copy()
        if w.size != m:
            raise DMPInputError(f"must have {m} entries", key="weights")
        return w

    def _restore_progress(self, d: Any, source: str | None) -> None:
        """The learning progress of :meth:`_base_dict` (last phase, counters), from ``d``."""
        from exo_codmp.dmp.serialization import get_int

        self.last_phase = _opt_float(d, "last_phase", source)
        self.n_updates = get_int(d, "n_updates", source=source)
        self.n_frozen = get_int(d, "n_frozen", source=source)

    def _lam(self, phase: float, dt: float) -> float | None:
        """lambda for this update, or None if the update is frozen (phase not advancing)."""
        if not (math.isfinite(phase) and dt >= 0.0 and math.isfinite(dt)):
            raise DMPInputError("phase and dt must be finite (dt >= 0)", key="phase")
        if self.last_phase is None:
            dphi = math.inf
        else:
            dphi = abs(_wrap_pi(phase - self.last_phase))
            if dphi < self.min_phase_step or dphi == 0.0:
                self.n_frozen += 1
                return None
        self.last_phase = phase
        if self.memory_cycles is not None:
            if dphi == math.inf:
                return 1.0
            return math.exp(-dphi / (TWO_PI * self.memory_cycles))
        if self.memory_s is not None:
            return math.exp(-dt / self.memory_s)
        return 1.0

    def _psi(self, phase: float) -> FloatArray:
        return np.asarray(np.exp(self.h * (np.cos(phase - self.centers) - 1.0)))

    def _base_dict(self) -> dict[str, Any]:
        return {
            "version": _VERSION,
            "centers": [float(v) for v in self.centers],
            "h": [float(v) for v in self.h],
            "r": self.r,
            "memory_s": self.memory_s,
            "memory_cycles": self.memory_cycles,
            "min_phase_step": self.min_phase_step,
            "last_phase": self.last_phase,
            "n_updates": self.n_updates,
            "n_frozen": self.n_frozen,
            "weights": [float(v) for v in self.weights],
        }

    weights: FloatArray


def _opt_float(d: Any, key: str, source: str | None) -> float | None:
    from exo_codmp.dmp.serialization import get_float

    return None if d.get(key) is None else get_float(d, key, source=source)


class PerBasisRLS(_RLSBase):
    """Per-basis recursive least squares, paper Eqs. 8-10.

    Parameters
    ----------
    centers, h : arrays (m,)
        Kernel centres [rad] and widths (as in :class:`PeriodicDMP`).
    r : float
        Amplitude gain of Eq. 4.
    weights : array (m,), optional
        Initial weights (default 0, the paper's w_i,0).
    p0 : float or array (m,)
        Initial P_i (paper: 1). After a batch fit, ``1 / (r^2 sum_n psi_i)`` continues the
        regression as if the batch data had been seen.
    memory_s, memory_cycles : float, optional
        Forgetting (see the module docstring); at most one.
    p_max : float
        Upper bound of every P_i.
    psi_min : float
        Kernels with psi_i below this are frozen for the sample.
    min_phase_step : float
        Updates whose phase advanced less than this [rad] are frozen.
    """

    def __init__(
        self,
        centers: Any,
        h: Any,
        r: float = 1.0,
        *,
        weights: Any = None,
        p0: Any = 1.0,
        memory_s: float | None = None,
        memory_cycles: float | None = None,
        p_max: float = 1e6,
        psi_min: float = 1e-6,
        min_phase_step: float = 1e-9,
    ) -> None:
        super().__init__(centers, h, r, memory_s, memory_cycles, min_phase_step)
        m = self.n_basis
        self.weights = self._initial_weights(weights)
        if np.ndim(p0) == 0:
            self.P = np.full(m, positive_float(p0, "p0"))
        else:
            self.P = as_finite_1d(p0, "p0").copy()
            if self.P.size != m or not (self.P > 0).all():
                raise DMPInputError(f"must be {m} positive values", key="p0")
        self.p_max = positive_float(p_max, "p_max")
        self.psi_min = positive_float(psi_min, "psi_min", allow_zero=True)
        np.minimum(self.P, self.p_max, out=self.P)

    def update(self, phase: float, f_target: float, dt: float = 0.0) -> bool:
        """One sample of Eqs. 8-10 for every active kernel.

        Parameters
        ----------
        phase : float
            Phase of the sample [rad].
        f_target : float
            f_goal of the sample (Eq. 7).
        dt : float
            Time since the previous sample [s] (used with ``memory_s``).

        Returns
        -------
        bool
            False if the update was frozen (phase not advancing).
        """
        if not math.isfinite(f_target):
            raise DMPInputError("must be finite", key="f_target")
        lam = self._lam(phase, dt)
        if lam is None:
            return False
        psi = self._psi(phase)
        act = psi >= self.psi_min
        r = self.r
        P = self.P
        w = self.weights
        e = f_target - w * r  # Eq. 10 with the OLD weight
        # Eq. 9, (1/lam)(P - P^2 r^2 / (lam/psi + P r^2)), in its algebraically identical,
        # cancellation-free form P / (lam + psi P r^2) (exact for large P, no 0/0 at psi = 0)
        p_new = P / (lam + psi * P * (r * r))
        p_new = np.minimum(p_new, self.p_max)
        w_new = w + psi * p_new * r * e  # Eq. 8 with the NEW P
        self.P = np.where(act, p_new, P)
        self.weights = np.where(act, w_new, w)
        self.last_gain = np.where(act, psi * p_new * r, 0.0)
        self.n_updates += 1
        return True

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready state (bit-exact through ``json``)."""
        d = {"format": _FMT_PB, **self._base_dict()}
        d.update(P=[float(v) for v in self.P], p_max=self.p_max, psi_min=self.psi_min)
        return d

    @classmethod
    def from_dict(cls, d: Any, *, source: str | None = None) -> PerBasisRLS:
        """Rebuild from :meth:`to_dict` output (validated)."""
        from exo_codmp.dmp.serialization import check_format, get_float, get_float_list

        check_format(d, _FMT_PB, _VERSION, source=source)
        c = get_float_list(d, "centers", None, source=source)
        m = len(c)
        obj = cls(
            c,
            get_float_list(d, "h", m, source=source),
            get_float(d, "r", source=source),
            weights=get_float_list(d, "weights", m, source=source),
            p0=get_float_list(d, "P", m, source=source),
            memory_s=_opt_float(d, "memory_s", source),
            memory_cycles=_opt_float(d, "memory_cycles", source),
            p_max=get_float(d, "p_max", source=source),
            psi_min=get_float(d, "psi_min", source=source),
            min_phase_step=get_float(d, "min_phase_step", source=source),
        )
        obj.P = np.array(get_float_list(d, "P", m, source=source))
        obj._restore_progress(d, source)
        return obj


class FullRLS(_RLSBase):
    """Full-covariance recursive least squares on the normalised basis (converges to global).

    Parameters
    ----------
    centers, h, r
        As :class:`PerBasisRLS`.
    weights : array (m,), optional
        Initial weights (default 0).
    P : array (m, m), optional
        Initial covariance; default ``p0 * I``. After a global batch fit,
        ``inv(Phi^T Phi)`` continues that regression.
    p0 : float
        Scale of the default initial covariance (a prior of weight 1/p0 on the weights).
    memory_s, memory_cycles, min_phase_step
        As :class:`PerBasisRLS`.
    p_max : float
        Bound of the largest diagonal entry of P (P is rescaled when exceeded).
    """

    def __init__(
        self,
        centers: Any,
        h: Any,
        r: float = 1.0,
        *,
        weights: Any = None,
        P: Any = None,
        p0: float = 1e3,
        memory_s: float | None = None,
        memory_cycles: float | None = None,
        p_max: float = 1e6,
        min_phase_step: float = 1e-9,
    ) -> None:
        super().__init__(centers, h, r, memory_s, memory_cycles, min_phase_step)
        m = self.n_basis
        self.weights = self._initial_weights(weights)
        if P is None:
            self.P = np.eye(m) * positive_float(p0, "p0")
        else:
            pm = np.asarray(P, dtype=np.float64)
            if pm.shape != (m, m) or not np.isfinite(pm).all():
                raise DMPInputError(f"must be a finite ({m}, {m}) matrix", key="P")
            self.P = 0.5 * (pm + pm.T)
        self.p_max = positive_float(p_max, "p_max")

    def update(self, phase: float, f_target: float, dt: float = 0.0) -> bool:
        """One RLS sample with the regressor ``r psi(phase) / sum psi(phase)``.

        Returns False if frozen (phase not advancing).
        """
        if not math.isfinite(f_target):
            raise DMPInputError("must be finite", key="f_target")
        lam = self._lam(phase, dt)
        if lam is None:
            return False
        psi = self._psi(phase)
        phi = self.r * psi / psi.sum()
        P = self.P
        pphi = P @ phi
        den = lam + float(phi @ pphi)
        k = pphi / den
        e = f_target - float(phi @ self.weights)  # a-priori error (OLD weights)
        self.weights = self.weights + k * e
        self.last_gain = k
        self.last_regressor = phi
        P = (P - np.outer(k, pphi)) / lam
        P = 0.5 * (P + P.T)
        dmax = float(np.max(np.diag(P)))
        if dmax > self.p_max:
            P *= self.p_max / dmax
        self.P = P
        self.n_updates += 1
        return True

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready state (bit-exact through ``json``)."""
        d = {"format": _FMT_FULL, **self._base_dict()}
        d.update(P=[[float(v) for v in row] for row in self.P], p_max=self.p_max)
        return d

    @classmethod
    def from_dict(cls, d: Any, *, source: str | None = None) -> FullRLS:
        """Rebuild from :meth:`to_dict` output (validated)."""
        from exo_codmp.dmp.serialization import check_format, get_float, get_float_list

        check_format(d, _FMT_FULL, _VERSION, source=source)
        c = get_float_list(d, "centers", None, source=source)
        m = len(c)
        rows = d.get("P")
        if not isinstance(rows, list) or len(rows) != m:
            raise DMPInputError(f"must be a list of {m} rows", source=source, key="P")
        pm = np.array(
            [get_float_list({"row": row}, "row", m, source=source, prefix=f"P[{i}].")
             for i, row in enumerate(rows)]
        )
        obj = cls(
            c,
            get_float_list(d, "h", m, source=source),
            get_float(d, "r", source=source),
            weights=get_float_list(d, "weights", m, source=source),
            P=pm,
            memory_s=_opt_float(d, "memory_s", source),
            memory_cycles=_opt_float(d, "memory_cycles", source),
            p_max=get_float(d, "p_max", source=source),
            min_phase_step=get_float(d, "min_phase_step", source=source),
        )
        obj.P = pm  # exact (no re-symmetrisation on load)
        obj._restore_progress(d, source)
        return obj
