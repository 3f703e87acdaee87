"""Phase accuracy: an estimated gait phase against the truth from heel strikes.

The truth (the field's usual definition) is linear in time between consecutive heel strikes:
``phi(t) = 2 pi (t - s_k) / (s_{k+1} - s_k)`` for ``s_k <= t < s_{k+1}``; samples before the
first or after the last strike have no truth and are left out. The error of a sample is the
estimate minus the truth brought into [-pi, pi] (phases are circular), reported as RMSE in
percent of the cycle (``100 rms / 2 pi``). Whole arrays, offline (numpy); ``docs/phase.md``.

Stride ``k`` is ``[s_k, s_{k+1})`` with duration ``T_k``. Reported:

- ``rmse_pct``: every sample with a truth;
- ``steady_rmse_pct``: the strides after the first ``warmup_strides`` that are not among the
  ``after_strides`` strides following a cadence change;
- a cadence change at stride ``k`` when ``|T_k / T_{k-1} - 1| > change`` (stride to stride),
  or, given ``change_times_s``, the stride in progress at each time;
  ``after_change_rmse_pct``: the samples of the ``after_strides`` strides from each change
  on; ``recovery_strides``: per change, how many strides from it pass before the first stride
  whose own RMSE is below ``recover_pct`` (0: the first stride already is; None: never
  within the recording).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["phase_error_report", "phase_errors", "pooled_rmse_pct", "run_estimator",
           "truth_phase"]

_TWO_PI = 2.0 * math.pi


def truth_phase(t_s: ArrayLike, strikes_s: ArrayLike) -> tuple[NDArray[np.float64],
                                                                 NDArray[np.int64]]:
    """The truth phase (rad) at ``t_s`` and each sample's stride index (NaN / -1 outside
    the first and last strike). ``strikes_s`` must be increasing."""
    t = np.asarray(t_s, dtype=np.float64)
    s = np.asarray(strikes_s, dtype=np.float64)
    s = s[np.isfinite(s)]
    phase = np.full(t.shape, np.nan)
    idx = np.full(t.shape, -1, dtype=np.int64)
    if s.size < 2:
        return phase, idx
    k = np.searchsorted(s, t, side="right") - 1
    ok = (k >= 0) & (k < s.size - 1)
    kk = k[ok]
    phase[ok] = _TWO_PI * (t[ok] - s[kk]) / (s[kk + 1] - s[kk])
    idx[ok] = kk
    return phase, idx


def phase_errors(est_rad: ArrayLike, truth_rad: ArrayLike) -> NDArray[np.float64]:
    """``est - truth`` brought into [-pi, pi) (rad); NaN where either is NaN."""
    d = np.asarray(est_rad, dtype=np.float64) - np.asarray(truth_rad, dtype=np.float64)
    return (d + math.pi) % _TWO_PI - math.pi


def pooled_rmse_pct(parts: list[tuple[float | None, int]]) -> float | None:
    """RMSE (%) of several recordings together from their ``(rmse_pct, samples)``."""
    num = sum(r * r * n for r, n in parts if r is not None)
    den = sum(n for r, n in parts if r is not None)
    return float(math.sqrt(num / den)) if den else None


def _rmse_pct(e: NDArray[np.float64]) -> float | None:
    e = e[np.isfinite(e)]
    if e.size == 0:
        return None
    return float(100.0 * math.sqrt(float(np.mean(e * e))) / _TWO_PI)


def phase_error_report(t_s: ArrayLike, est_rad: ArrayLike, strikes_s: ArrayLike, *,
                       truth_rad: ArrayLike | None = None, change: float = 0.10,
                       change_times_s: ArrayLike | None = None, after_strides: int = 3,
                       recover_pct: float = 5.0, warmup_strides: int = 3) -> dict[str, Any]:
    """The figures of the module docstring for one recording.

    ``truth_rad``: a known true phase per sample (e.g. a simulated walker's); the strikes
    then only delimit the strides. A NaN estimate counts as missing (``coverage``).
    """
    t = np.asarray(t_s, dtype=np.float64)
    est = np.asarray(est_rad, dtype=np.float64)
    s = np.asarray(strikes_s, dtype=np.float64)
    s = np.sort(s[np.isfinite(s)])
    tru, stride = truth_phase(t, s)
    if truth_rad is not None:
        given = np.asarray(truth_rad, dtype=np.float64) % _TWO_PI
        tru = np.where(stride >= 0, given, np.nan)
    err = phase_errors(est, tru)
    has_truth = stride >= 0
    n_strides = max(int(s.size) - 1, 0)
    durations = np.diff(s) if n_strides else np.zeros(0)
    changes: list[int] = []
    if change_times_s is not None:
        for tc in np.atleast_1d(np.asarray(change_times_s, dtype=np.float64)):
            k = int(np.searchsorted(s[1:], tc, side="right")) if n_strides else 0
            if k < n_strides and k not in changes:
                changes.append(k)
    else:
        for k in range(1, n_strides):
            if abs(durations[k] / durations[k - 1] - 1.0) > change:
                changes.append(k)
    per_stride = [_rmse_pct(err[stride == k]) for k in range(n_strides)]
    after = np.zeros(n_strides, dtype=bool)
    recovery: list[int | None] = []
    for k in changes:
        after[k:k + after_strides] = True
        rec: int | None = None
        for j in range(k, n_strides):
            v = per_stride[j]
            if v is not None and v < recover_pct:
                rec = j - k
                break
        recovery.append(rec)
    steady = np.zeros(n_strides, dtype=bool)
    steady[warmup_strides:] = True
    steady &= ~after
    in_after = has_truth & after[np.clip(stride, 0, None)] if n_strides else has_truth & False
    in_steady = has_truth & steady[np.clip(stride, 0, None)] if n_strides else has_truth & False
    n_truth = int(np.count_nonzero(has_truth))
    cover = float(np.count_nonzero(has_truth & np.isfinite(est)) / n_truth) if n_truth else None
    return {
        "strides": n_strides,
        "samples": n_truth,
        "coverage": cover,
        "rmse_pct": _rmse_pct(err[has_truth]),
        "steady_rmse_pct": _rmse_pct(err[in_steady]),
        "steady_samples": int(np.count_nonzero(in_steady & np.isfinite(err))),
        "cadence_changes": len(changes),
        "after_change_rmse_pct": _rmse_pct(err[in_after]) if changes else None,
        "after_change_samples": int(np.count_nonzero(in_after & np.isfinite(err))),
        "recovery_strides": recovery,
        "recovery_strides_max": (None if not recovery or any(r is None for r in recovery)
                                 else max(r for r in recovery if r is not None)),
    }


def run_estimator(estimator: Any, t_s: ArrayLike, heel_force_n: ArrayLike,
                  thigh_rad: ArrayLike) -> NDArray[np.float64]:
    """Feed a :class:`~exo_codmp.signals.gait_phase.GaitPhaseEstimator` (reset at the first
    time) one sample at a time, causally; its phase (rad) per sample."""
    t = np.asarray(t_s, dtype=np.float64)
    f = np.asarray(heel_force_n, dtype=np.float64)
    h = np.asarray(thigh_rad, dtype=np.float64)
    out = np.empty(t.shape)
    if t.size == 0:
        return out
    estimator.reset(float(t[0]))
    upd = estimator.update
    tl, fl, hl = t.tolist(), f.tolist(), h.tolist()
    prev = tl[0] - (tl[1] - tl[0] if len(tl) > 1 else 0.01)
    for i, ti in enumerate(tl):
        out[i] = upd(ti, ti - prev, fl[i], hl[i])
        prev = ti
    return out
