"""Phase-indexed iterative learning of the coupling term, paper Eqs. 15-17.

::

    C_k    = c e_k + F_c,k                    (15)
    F_c,k  = Q (F_c,k-1 + L e_k-1)            (16)
    e_k    = -F_k                             (17)

k counts gait cycles. The learned feedforward ``F_c`` is stored per PHASE BIN (``n_bins``
bins evenly on [0, 2 pi), read by circular linear interpolation between bin centres), so a
cycle of another length maps onto the same bins. During a cycle :meth:`record` accumulates
e per bin; :meth:`end_cycle` applies Eq. 16 with the per-bin mean of the recorded errors
(bins that received no sample are filled by circular interpolation from the others).
``bound`` clips F_c to [-bound, bound].
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from exo_codmp.dmp._validate import DMPInputError, positive_float, positive_int
from exo_codmp.dmp.periodic import TWO_PI

__all__ = ["PhaseILC", "bin_interp", "fill_bins"]

FloatArray = NDArray[np.float64]
_FMT = "exo-codmp/phase-ilc"
_VERSION = 1


def bin_interp(phase: Any, n_bins: int) -> tuple[NDArray[np.intp], NDArray[np.intp], FloatArray]:
    """Interpolation indices for reading a per-bin table at ``phase``.

    Returns ``(j0, j1, a)`` so that ``value = (1 - a) table[j0] + a table[j1]``; bin centres
    are at ``(j + 0.5) 2 pi / n_bins``.
    """
    ph = np.mod(np.asarray(phase, dtype=np.float64), TWO_PI)
    x = ph * (n_bins / TWO_PI) - 0.5
    j0f = np.floor(x)
    a = x - j0f
    j0 = np.mod(j0f.astype(np.intp), n_bins)
    j1 = np.mod(j0 + 1, n_bins)
    return j0, j1, np.asarray(a)


def phase_bin(phase: Any, n_bins: int) -> NDArray[np.intp]:
    """Bin index of ``phase`` (bin j covers [j, j + 1) 2 pi / n_bins)."""
    ph = np.mod(np.asarray(phase, dtype=np.float64), TWO_PI)
    return np.minimum((ph * (n_bins / TWO_PI)).astype(np.intp), n_bins - 1)


def fill_bins(sums: FloatArray, counts: FloatArray) -> FloatArray | None:
    """Per-bin mean; empty bins filled by circular linear interpolation. None if all empty."""
    n = sums.size
    have = counts > 0
    if not have.any():
        return None
    mean = np.zeros(n)
    mean[have] = sums[have] / counts[have]
    if have.all():
        return mean
    idx = np.flatnonzero(have)
    xs = np.arange(n, dtype=np.float64)
    return np.asarray(np.interp(xs, idx.astype(np.float64), mean[idx], period=float(n)))


class PhaseILC:
    """The ILC coupling of Eqs. 15-17 with a phase-binned, bounded feedforward.

    Parameters
    ----------
    n_bins : int
        Number of phase bins of F_c.
    Q, L, c : float
        Q-filter, learning gain and force gain (paper's search result 0.9, 0.1, 0.1).
    bound : float, optional
        |F_c| <= bound after every update (None: unbounded, the paper).
    """

    def __init__(
        self,
        n_bins: int = 50,
        Q: float = 0.9,
        L: float = 0.1,
        c: float = 0.1,
        *,
        bound: float | None = None,
    ) -> None:
        self.n_bins = positive_int(n_bins, "n_bins", minimum=1)
        self.Q = positive_float(Q, "Q", allow_zero=True)
        self.L = positive_float(L, "L", allow_zero=True)
        self.c = positive_float(c, "c", allow_zero=True)
        self.bound = None if bound is None else positive_float(bound, "bound")
        self._bins_per_rad = self.n_bins / TWO_PI
        self.feedforward = np.zeros(self.n_bins)
        self._sums = [0.0] * self.n_bins
        self._counts = [0.0] * self.n_bins
        self.cycles = 0

    @property
    def feedforward(self) -> FloatArray:
        """The learned F_c per phase bin, shape (n_bins,), read-only. Assign a new array to
        change it (assigning refreshes the plain-float copy the per-sample methods read)."""
        return self._ff

    @feedforward.setter
    def feedforward(self, value: Any) -> None:
        ff = np.array(value, dtype=np.float64)
        if ff.shape != (self.n_bins,):
            raise DMPInputError(f"must have shape ({self.n_bins},), got {ff.shape}",
                                key="feedforward")
        ff.flags.writeable = False  # an in-place edit would bypass the plain-float copy
        self._ff = ff
        self._ff_list = ff.tolist()

    def reset(self) -> None:
        """Forget everything learned (F_c = 0) and the running cycle's record."""
        self.feedforward = np.zeros(self.n_bins)
        self._sums = [0.0] * self.n_bins
        self._counts = [0.0] * self.n_bins
        self.cycles = 0

    def feedforward_at(self, phase: float) -> float:
        """F_c at ``phase`` (circular linear interpolation between bin centres; the same
        arithmetic as :func:`bin_interp`, in plain floats)."""
        n = self.n_bins
        x = (phase % TWO_PI) * self._bins_per_rad - 0.5
        j0f = math.floor(x)
        a = x - j0f
        j0 = j0f % n
        ff = self._ff_list
        return (1.0 - a) * ff[j0] + a * ff[j0 + 1 if j0 + 1 < n else 0]

    def coupling(self, phase: float, e: float) -> float:
        """Eq. 15: ``C = c e + F_c(phase)``; ``e = -force`` (Eq. 17)."""
        if not (phase - phase == 0.0 and e - e == 0.0):  # not finite
            raise DMPInputError("phase and e must be finite", key="e")
        return self.c * e + self.feedforward_at(phase)

    def coupling_record(self, phase: float, e: float) -> float:
        """:meth:`coupling` then :meth:`record` (the online tick's pair, Eq. 15 and the
        cycle's accumulation), in one call: the same value, checks and state."""
        if not (phase - phase == 0.0 and e - e == 0.0):  # not finite
            raise DMPInputError("phase and e must be finite", key="e")
        n = self.n_bins
        xr = (phase % TWO_PI) * self._bins_per_rad
        # feedforward_at(phase)
        x = xr - 0.5
        j0f = math.floor(x)
        a = x - j0f
        j0 = j0f % n
        ff = self._ff_list
        out = self.c * e + ((1.0 - a) * ff[j0] + a * ff[j0 + 1 if j0 + 1 < n else 0])
        # record(phase, e)
        j = int(xr)
        if j >= n:
            j = n - 1
        self._sums[j] += e
        self._counts[j] += 1.0
        return out

    def record(self, phase: float, e: float) -> None:
        """Accumulate the error ``e`` of the running cycle in the bin of ``phase``."""
        if not (phase - phase == 0.0 and e - e == 0.0):
            raise DMPInputError("phase and e must be finite", key="e")
        n = self.n_bins
        j = int((phase % TWO_PI) * self._bins_per_rad)
        if j >= n:
            j = n - 1
        self._sums[j] += e
        self._counts[j] += 1.0

    def cycle_error(self) -> FloatArray | None:
        """Per-bin mean of the errors recorded in the running cycle, shape (n_bins,) (empty
        bins filled by circular interpolation), or None if nothing was recorded."""
        return fill_bins(np.array(self._sums), np.array(self._counts))

    def remove_from_cycle(self, values: Any) -> None:
        """Subtract ``values`` (per bin, shape (n_bins,)) from every error recorded in the
        running cycle: the next :meth:`end_cycle` learns ``e - values`` in the visited bins."""
        v = np.asarray(values, dtype=np.float64)
        if v.shape != (self.n_bins,) or not np.all(np.isfinite(v)):
            raise DMPInputError(f"must be {self.n_bins} finite values", key="values")
        self._sums = (np.array(self._sums) - v * np.array(self._counts)).tolist()

    def end_cycle(self, weight: float = 1.0) -> None:
        """Eq. 16 with the recorded cycle: ``F_c <- Q (F_c + L e)``, clipped to ``bound``.

        ``weight`` in [0, 1] blends the update with keeping F_c as it is,
        ``F_c <- F_c + weight (Q (F_c + L e) - F_c)``: 1 (default) is Eq. 16, 0 skips the cycle
        (neither learning nor forgetting), for cycles known not to repeat (a transient).
        """
        if not 0.0 <= weight <= 1.0:
            raise DMPInputError(f"must be in [0, 1], got {weight!r}", key="weight")
        e = fill_bins(np.array(self._sums), np.array(self._counts))
        if e is not None and weight > 0.0:
            ff = self.Q * (self._ff + self.L * e)
            if weight < 1.0:
                ff = self._ff + weight * (ff - self._ff)
            if self.bound is not None:
                np.clip(ff, -self.bound, self.bound, out=ff)
            self.feedforward = ff
            self.cycles += 1
        self._sums = [0.0] * self.n_bins
        self._counts = [0.0] * self.n_bins

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready state (learned feedforward and the running cycle's record)."""
        return {
            "format": _FMT,
            "version": _VERSION,
            "n_bins": self.n_bins,
            "Q": self.Q,
            "L": self.L,
            "c": self.c,
            "bound": self.bound,
            "feedforward": [float(v) for v in self.feedforward],
            "sums": [float(v) for v in self._sums],
            "counts": [float(v) for v in self._counts],
            "cycles": self.cycles,
        }

    @classmethod
    def from_dict(cls, d: Any, *, source: str | None = None) -> PhaseILC:
        """Rebuild from :meth:`to_dict` output (validated)."""
        from exo_codmp.dmp.serialization import check_format, get_float, get_float_list, get_int
        from exo_codmp.userfiles import check_keys

        check_format(d, _FMT, _VERSION, source=source)
        check_keys(d, ("format", "version", "n_bins", "Q", "L", "c", "bound", "feedforward",
                       "sums", "counts", "cycles"), source=source, error=DMPInputError)
        n = get_int(d, "n_bins", source=source, minimum=1)
        bound = None if d.get("bound") is None else get_float(d, "bound", source=source)
        try:
            obj = cls(
                n,
                get_float(d, "Q", source=source),
                get_float(d, "L", source=source),
                get_float(d, "c", source=source),
                bound=bound,
            )
        except DMPInputError as err:
            raise DMPInputError(err.message, source=source, key=err.key) from err
        obj.feedforward = np.array(get_float_list(d, "feedforward", n, source=source))
        obj._sums = [float(v) for v in get_float_list(d, "sums", n, source=source)]
        obj._counts = [float(v) for v in get_float_list(d, "counts", n, source=source)]
        if any(c < 0 for c in obj._counts):
            raise DMPInputError("must be >= 0", source=source, key="counts")
        obj.cycles = get_int(d, "cycles", source=source)
        return obj
