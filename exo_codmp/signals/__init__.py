"""Signal processing of gait (paper Section II-B): filtering, Eq. 1's projection, heel
strikes, cycle segmentation, and the gait phase.

numpy/scipy only: no clock, no I/O, no CAN. The offline functions work on whole arrays; the
filter, the heel-strike detector and the gait-phase estimators (:mod:`.gait_phase`) also run
sample by sample, with the same results; :mod:`.phase_metrics` scores a phase against the
heel-strike truth. ``docs/dataset-format.md`` has the processing chain, ``docs/phase.md`` the
gait phase.
"""

from __future__ import annotations

from exo_codmp.signals.filters import (
    LowpassState,
    StreamingLowpass,
    butter_lowpass_sos,
    lowpass_causal,
    lowpass_zero_phase,
)
from exo_codmp.signals.gait_phase import (
    GaitClock,
    GaitPhaseEstimator,
    StrideMeanClock,
    ThighPhaseEstimator,
)
from exo_codmp.signals.heelstrike import (
    HeelStrikeConfig,
    HeelStrikeDetector,
    HeelStrikeState,
    detect_heel_strikes,
)
from exo_codmp.signals.projection import sagittal_force, sagittal_force_from_deg
from exo_codmp.signals.segmentation import (
    cycle_rms,
    estimate_sample_rate,
    fill_nan_linear,
    nan_runs,
    resample_uniform,
    segment_cycles,
)

__all__ = [
    "GaitClock",
    "GaitPhaseEstimator",
    "HeelStrikeConfig",
    "HeelStrikeDetector",
    "HeelStrikeState",
    "LowpassState",
    "StreamingLowpass",
    "StrideMeanClock",
    "ThighPhaseEstimator",
    "butter_lowpass_sos",
    "cycle_rms",
    "detect_heel_strikes",
    "estimate_sample_rate",
    "fill_nan_linear",
    "lowpass_causal",
    "lowpass_zero_phase",
    "nan_runs",
    "resample_uniform",
    "sagittal_force",
    "sagittal_force_from_deg",
    "segment_cycles",
]
