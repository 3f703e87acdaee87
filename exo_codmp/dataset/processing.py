"""Post-processing of one trial (paper Section II-B), from :class:`RawTrial` to
:class:`ProcessedTrial`.

Steps, in order:

1. NaN runs in every used channel are filled by linear interpolation in time; runs of at most
   :data:`MAX_INTERPOLATED_NAN_RUN` samples give a warning, longer ones a problem (fit refuses).
2. Everything is resampled by linear interpolation onto a uniform grid ``t_s[0] + i / fs_hz``
   (``fs_hz`` default: the file's mean rate, snapped to whole Hz within 1 %).
3. Force: ``force_n`` and ``yaw_deg`` are projected with Eq. 1 using the trial's ``yaw0_deg``
   (or ``force_sagittal_n`` is taken as is), then filtered with the zero-phase 2nd-order
   Butterworth low-pass at 10 Hz.
4. Heel strikes per participant: from ``heel_strike_pK`` (the times of its 0 -> 1 samples),
   otherwise detected (:func:`exo_codmp.signals.detect_heel_strikes`) on the resampled
   heel channel ``heel_pK_n`` or total vertical force ``grf_pK_n``.
5. Cycles: :func:`exo_codmp.signals.segment_cycles`; fewer than 2 cycles is a warning and a
   problem.

Format 1.2: the thigh angle columns are filled and resampled like the knee (not filtered);
fit does not use them, so a long NaN run in one is a warning only. The labelled gait events
of the trial's entry are passed on unchanged (they are times on the same axis); cycles are
still segmented from the CSV's gait-event channel.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from exo_codmp.dataset.model import (
    MAX_INTERPOLATED_NAN_RUN,
    ProcessedTrial,
    RawTrial,
    TrialProblem,
)
from exo_codmp.errors import InputError
from exo_codmp.signals import (
    HeelStrikeConfig,
    detect_heel_strikes,
    estimate_sample_rate,
    fill_nan_linear,
    lowpass_zero_phase,
    nan_runs,
    resample_uniform,
    sagittal_force_from_deg,
    segment_cycles,
)

__all__ = ["FORCE_CUTOFF_HZ", "FORCE_FILTER_ORDER", "cut_short_message", "process_raw"]

FORCE_CUTOFF_HZ = 10.0
FORCE_FILTER_ORDER = 2
FloatArray = NDArray[np.float64]


#: ``fs_hz`` may be at most this many times the file's own mean rate.
MAX_UPSAMPLING = 10


def cut_short_message(raw: RawTrial, file: str) -> str:
    """The warning for a trial whose recording never finished (``status = "recording"``)."""
    tail = (f"; an incomplete last row ({raw.ignored_tail_bytes} bytes) ignored"
            if raw.ignored_tail_bytes else "")
    return (f"pair {raw.pair} trial {raw.trial} ({file}) was cut short: its recording did not "
            f"finish (status = \"recording\"); using the {raw.t_s.size} complete rows, "
            f"t = {raw.t_s[0]:.3f}-{raw.t_s[-1]:.3f} s{tail}")


def process_raw(
    raw: RawTrial,
    file: str,
    source: str,
    *,
    fs_hz: float | None = None,
    heel_strike: HeelStrikeConfig | None = None,
) -> ProcessedTrial:
    """Post-process a validated raw trial (module docstring). ``source`` names the CSV."""
    cfg = HeelStrikeConfig() if heel_strike is None else heel_strike
    t = raw.t_s
    warnings: list[str] = []
    problems: list[TrialProblem] = []
    if raw.cut_short:
        warnings.append(cut_short_message(raw, file))

    def clean(name: str, used_by_fit: bool = True) -> FloatArray:
        x = raw.columns[name]
        runs = nan_runs(x)
        if not runs:
            return x
        if bool(np.isnan(x).all()):
            if used_by_fit:
                problems.append(TrialProblem("column has no valid sample", source, None,
                                             name))
            warnings.append(f"{name}: no valid sample")
            return np.zeros_like(x)
        for a, b in runs:
            n = b - a
            la, lb = int(raw.line_numbers[a]), int(raw.line_numbers[b - 1])
            where = f"lines {la}-{lb} (t = {t[a]:.3f}-{t[b - 1]:.3f} s)"
            if n <= MAX_INTERPOLATED_NAN_RUN:
                warnings.append(f"{name}: {n} NaN sample(s) at {where} interpolated")
            else:
                msg = (f"NaN run of {n} samples at {where}, longer than "
                       f"{MAX_INTERPOLATED_NAN_RUN}: cannot be evaluated")
                warnings.append(f"{name}: {msg}")
                if used_by_fit:
                    problems.append(TrialProblem(msg, source, la, name))
        return fill_nan_linear(t, x)

    fs = estimate_sample_rate(t) if fs_hz is None else float(fs_hz)
    if not (np.isfinite(fs) and fs > 0):
        raise InputError(f"sample rate must be positive, got {fs_hz!r}", key="fs_hz")
    own = estimate_sample_rate(t)
    if fs_hz is not None and fs > MAX_UPSAMPLING * own:
        # the grid would hold more than MAX_UPSAMPLING samples per recorded one: no
        # information gained, and memory without bound (fs = 1e9 asked for 33 GiB)
        raise InputError(f"sample rate {fs:g} Hz is more than {MAX_UPSAMPLING} times the "
                         f"file's own rate {own:.6g} Hz", source=source, key="fs_hz")
    tu, _ = resample_uniform(t, t, fs)

    def uniform(x: FloatArray) -> FloatArray:
        return np.interp(tu, t, x)

    knee = {"P1": uniform(clean("knee_p1_deg")), "P2": uniform(clean("knee_p2_deg"))}
    thigh: dict[str, FloatArray] = {}
    for role, col in raw.thigh_columns.items():
        if bool(np.isnan(raw.columns[col]).all()):  # no made-up zeros: left out
            warnings.append(f"{col}: no valid sample (no thigh angle for {role})")
            continue
        thigh[role] = uniform(clean(col, used_by_fit=False))

    force: FloatArray | None = None
    if raw.force_kind == "force_sagittal_n":
        fn = clean("force_sagittal_n")
    elif raw.force_kind == "force_n+yaw_deg":
        if raw.yaw0_deg is None:  # pragma: no cover - the reader refuses this
            raise InputError("yaw0_deg is required with force_n", source=source)
        fn = sagittal_force_from_deg(clean("force_n"), clean("yaw_deg"), raw.yaw0_deg)
    else:
        fn = None
    if fn is not None:
        if fs <= 2 * FORCE_CUTOFF_HZ:
            raise InputError(
                f"sample rate {fs:g} Hz is too low for the {FORCE_CUTOFF_HZ:g} Hz force filter",
                source=source, column="time_s")
        force = lowpass_zero_phase(uniform(fn), fs, FORCE_CUTOFF_HZ, FORCE_FILTER_ORDER)

    strikes: dict[str, FloatArray] = {}
    cycles: dict[str, list[tuple[int, int]]] = {}
    for role in ("P1", "P2"):
        col = raw.events_columns[role]
        if raw.events_kind[role] == "heel_strike":
            v = raw.columns[col]
            rise = np.flatnonzero((v == 1) & (np.concatenate(([0.0], v[:-1])) != 1))
            strikes[role] = t[rise].astype(np.float64)
        else:
            strikes[role] = detect_heel_strikes(tu, uniform(clean(col)), cfg)
        cycles[role] = segment_cycles(tu, strikes[role])
        n = len(cycles[role])
        if n < 2:
            msg = f"{role}: only {n} gait cycle(s) ({strikes[role].size} heel strikes), " \
                  "at least 2 are needed"
            warnings.append(msg)
            problems.append(TrialProblem(msg, source, None, col))

    return ProcessedTrial(
        pair=raw.pair, trial=raw.trial, file=file, t_s=tu, fs_hz=fs, knee_deg=knee,
        force_sagittal_n=force, heel_strikes_s=strikes, cycles=cycles, warnings=warnings,
        problems=problems, channels=raw.channels, events_kind=dict(raw.events_kind),
        force_kind=raw.force_kind, thigh_deg=thigh, events=dict(raw.events))
