"""The Fourier-series knee reference: the simplest generator of the plug-in contract."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from exo_codmp.errors import InputError
from exo_codmp.runtime.reference import Measurements, Reference, make_reference
from exo_codmp.signals.gait_phase import TWO_PI, GaitClock

__all__ = ["FourierReference", "fourier_factory"]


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
