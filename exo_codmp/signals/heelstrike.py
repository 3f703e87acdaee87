"""Heel-strike detection from a heel force or a total vertical force.

Rule (the same in :func:`detect_heel_strikes` and :class:`HeelStrikeDetector`):

1. The detector ARMS once the force has stayed below ``off_threshold_n`` continuously for at
   least ``min_swing_s`` (the foot is in the air: a swing, not a noise dip).
2. An armed detector FIRES when the force reaches ``on_threshold_n`` (a real load, not noise).
3. The heel strike is placed at the moment the force last rose through ``off_threshold_n``
   before firing, linearly interpolated between the two samples around that crossing. So the
   reported time is earlier than the sample at which it is confirmed (by the rise time from
   off to on threshold, about 20-40 ms in walking).
4. A strike less than ``min_stride_s`` after the previous accepted strike is dropped (the
   detector disarms and must see a new swing).

A person standing, whatever the load, never drops below ``off_threshold_n`` on a loaded foot,
so it never arms and gives no heel strikes; a noise blip above ``off_threshold_n`` during a
swing does not disarm an armed detector, and noise below ``on_threshold_n`` never fires it.
Times may be non-uniform; NaN samples are ignored (they neither arm nor fire).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from mypy_extensions import mypyc_attr
from numpy.typing import ArrayLike, NDArray

from exo_codmp.errors import InputError

__all__ = ["HeelStrikeConfig", "HeelStrikeDetector", "HeelStrikeState", "detect_heel_strikes"]


@mypyc_attr(native_class=False)  # a config: its own checks name the key
@dataclass(frozen=True)
class HeelStrikeConfig:
    """Thresholds and times of the heel-strike rule (module docstring).

    Parameters
    ----------
    on_threshold_n:
        Force [N] that confirms a contact; must exceed ``off_threshold_n``.
    off_threshold_n:
        Force [N] below which the foot counts as unloaded.
    min_swing_s:
        Minimum continuous time [s] below ``off_threshold_n`` that arms the detector.
    min_stride_s:
        Minimum time [s] between accepted strikes of the same foot.
    """

    on_threshold_n: float = 60.0
    off_threshold_n: float = 25.0
    min_swing_s: float = 0.15
    min_stride_s: float = 0.4

    def __post_init__(self) -> None:
        for name in ("on_threshold_n", "off_threshold_n", "min_swing_s", "min_stride_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
                value
            ):
                raise InputError(f"must be a finite number, got {value!r}", key=name)
        if self.on_threshold_n <= self.off_threshold_n:
            raise InputError(
                f"on_threshold_n ({self.on_threshold_n}) must exceed off_threshold_n "
                f"({self.off_threshold_n})",
                key="on_threshold_n",
            )
        if self.min_swing_s < 0 or self.min_stride_s < 0:
            raise InputError("min_swing_s and min_stride_s must be >= 0", key="min_swing_s")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, source: str | None = None,
                  prefix: str = "") -> HeelStrikeConfig:
        """Build from a mapping (e.g. a TOML table); unknown or bad keys raise InputError
        naming ``source`` and ``prefix + key``. Missing keys keep their defaults."""
        known = {f.name for f in fields(cls)}
        for k in d:
            if k not in known:
                raise InputError(f"unknown key (known: {', '.join(sorted(known))})",
                                 source=source, key=prefix + str(k))
        try:
            return cls(**dict(d))
        except InputError as err:
            raise InputError(err.message, source=source, key=prefix + (err.key or "")) from None


@dataclass
class HeelStrikeState:
    """The detector's memory (all times in seconds; NaN means "none yet")."""

    below_since_s: float = math.nan  # start of the current run below off_threshold_n
    armed: bool = False
    rise_s: float = math.nan  # last interpolated rise through off_threshold_n
    last_strike_s: float = math.nan
    prev_t_s: float = math.nan
    prev_f_n: float = math.nan


class HeelStrikeDetector:
    """Streaming heel-strike detector (module docstring for the rule).

    Examples
    --------
    >>> det = HeelStrikeDetector()
    >>> [det.update(t, f) for t, f in [(0.0, 0.0), (0.2, 0.0), (0.3, 50.0), (0.4, 100.0)]]
    [None, None, None, 0.25]
    """

    def __init__(self, config: HeelStrikeConfig | None = None) -> None:
        self.config = HeelStrikeConfig() if config is None else config
        self._s = HeelStrikeState()

    def reset(self) -> None:
        self._s = HeelStrikeState()

    @property
    def state(self) -> HeelStrikeState:
        return replace(self._s)

    @state.setter
    def state(self, value: HeelStrikeState) -> None:
        self._s = replace(value)

    def update(self, t_s: float, force_n: float) -> float | None:
        """Feed one sample; return the heel-strike time [s] when one is confirmed, else None.

        ``t_s`` must increase from call to call (not checked per sample, for speed; the batch
        function checks its input).
        """
        f = float(force_n)
        t = float(t_s)
        if math.isnan(f):
            return None
        s = self._s
        cfg = self.config
        off = cfg.off_threshold_n
        result: float | None = None
        if f < off:
            if math.isnan(s.below_since_s):
                s.below_since_s = t
            if not s.armed and t - s.below_since_s >= cfg.min_swing_s:
                s.armed = True
        else:
            if not math.isnan(s.below_since_s):
                # rising through the off threshold between the previous sample and this one
                pf, pt = s.prev_f_n, s.prev_t_s
                if f > pf:
                    s.rise_s = pt + (off - pf) / (f - pf) * (t - pt)
                else:  # pragma: no cover - f >= off > pf always holds here
                    s.rise_s = t
                s.below_since_s = math.nan
            if s.armed and f >= cfg.on_threshold_n:
                s.armed = False
                strike = s.rise_s
                if math.isnan(s.last_strike_s) or strike - s.last_strike_s >= cfg.min_stride_s:
                    s.last_strike_s = strike
                    result = strike
        s.prev_t_s = t
        s.prev_f_n = f
        return result


def detect_heel_strikes(
    t_s: ArrayLike, force_n: ArrayLike, config: HeelStrikeConfig | None = None
) -> NDArray[np.float64]:
    """Heel-strike times [s] of a whole recording (same rule and result as the streaming one).

    Parameters
    ----------
    t_s:
        Sample times [s], shape (n,), strictly increasing (need not be uniform).
    force_n:
        Heel or total vertical force [N], shape (n,).
    config:
        Thresholds; default :class:`HeelStrikeConfig`.

    Returns
    -------
    ndarray, shape (n_strikes,), increasing.

    Notes
    -----
    Vectorised: candidate crossings are found with numpy and only they are walked in Python,
    reproducing :class:`HeelStrikeDetector` exactly (a test compares both).
    """
    cfg = HeelStrikeConfig() if config is None else config
    t = np.asarray(t_s, dtype=np.float64)
    f = np.asarray(force_n, dtype=np.float64)
    if t.ndim != 1 or f.shape != t.shape:
        raise InputError(f"t_s and force_n must have the same shape (n,), got {t.shape} and "
                         f"{f.shape}", key="force_n")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise InputError("t_s must be strictly increasing", key="t_s")
    keep = ~np.isnan(f)
    t = t[keep]
    f = f[keep]
    if t.size == 0:
        return np.zeros(0)
    below = f < cfg.off_threshold_n
    # runs of "below": start index and end index (exclusive)
    edges = np.diff(np.concatenate(([0], below.astype(np.int8), [0])))
    run_start = np.flatnonzero(edges == 1)
    run_end = np.flatnonzero(edges == -1)  # first sample not below (may be == len)
    on_idx = np.flatnonzero(f >= cfg.on_threshold_n)
    strikes: list[float] = []
    last = math.nan
    search_from = 0  # sample index from which the next arming may be looked for
    for rs, re_ in zip(run_start.tolist(), run_end.tolist(), strict=True):
        if rs < search_from:
            continue  # this run lies before the sample that fired the previous strike
        # armed at the first sample of the run with t - t[rs] >= min_swing_s (computed as the
        # streaming detector computes it, so both agree to the last bit)
        armed_at = np.flatnonzero(t[rs:re_] - t[rs] >= cfg.min_swing_s)
        if armed_at.size == 0:
            continue
        # first sample at/after the end of this run reaching the on threshold
        k = int(np.searchsorted(on_idx, re_, side="left"))
        if k >= on_idx.size:
            break
        fire = int(on_idx[k])
        # the last rise through off before `fire`: end of the last below-run before fire
        j = int(np.searchsorted(run_end, fire, side="right")) - 1
        r = int(run_end[j])  # first not-below sample of that run, r <= fire, r >= 1
        pf, pt, ff, tt = f[r - 1], t[r - 1], f[r], t[r]
        strike = float(pt + (cfg.off_threshold_n - pf) / (ff - pf) * (tt - pt))
        if math.isnan(last) or strike - last >= cfg.min_stride_s:
            strikes.append(strike)
            last = strike
        search_from = fire + 1
    return np.asarray(strikes, dtype=np.float64)
