"""The options of the Co-DMP reference generator: one frozen, validated dataclass.

:class:`CoDMPOptions` is what ``[reference.options]`` of a runtime config (plus ``[reference]``'s
``lever_arm_m``, ``interaction_sign`` and ``online_regression``) and the keyword options of
``CoDMPReference.from_model_file`` become; every value is checked once, here, by the package's
number rule (:func:`exo_codmp.userfiles.finite_float` / :func:`~exo_codmp.userfiles.finite_int`),
and a bad one names its dotted key (``reference.options.ilc_Q``). ``docs/runtime.md`` ("The
Co-DMP generator's options") says what each option does. Kept out of the compiled
``codmp_reference`` module: it is read once, at construction, never per tick.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from exo_codmp.config import config_from_dict
from exo_codmp.errors import InputError
from exo_codmp.signals.gait_phase import ThighPhaseEstimator
from exo_codmp.userfiles import finite_float, finite_int

__all__ = ["FROM_MODEL_FILE_KEYS", "CoDMPOptions"]

#: Keys a generator-options table may hold that select the model, not an option.
FROM_MODEL_FILE_KEYS = ("model", "pair", "participant")

# name -> (lower bound, lower bound open, upper bound); every one a finite float
_FLOATS: dict[str, tuple[float | None, bool, float | None]] = {
    "lever_arm_m": (0.0, True, None),
    "c1": (None, False, None),
    "c2": (None, False, None),
    "e_max_n": (0.0, True, None),
    "spike_gate_n": (0.0, True, None),
    "spike_hold_s": (0.0, True, None),
    "phase_gain": (0.0, False, None),
    "memory_cycles": (0.0, True, None),
    "cuff_stiffness_nm_rad": (0.0, True, None),
    "thigh_phase_gain": (0.0, False, None),
    "thigh_phase_max_dev": (0.0, True, 0.5),
    "ilc_cadence_power": (0.0, False, 3.0),
}
# the same, None allowed (None: keep the model's value, or off)
_OPTIONAL_FLOATS: dict[str, tuple[float | None, bool, float | None]] = {
    "period_s": (0.0, True, None),
    "ilc_Q": (0.0, False, 1.0),
    "ilc_L": (0.0, False, None),
    "ilc_c": (0.0, False, None),
    "ilc_bound": (0.0, False, None),
    "ilc_transient_change": (0.0, True, None),
}
_FLAGS = ("online_regression", "thigh_phase", "ilc_cadence_scaled")


@dataclass(frozen=True)
class CoDMPOptions:
    """The Co-DMP generator's options (SI; ``docs/runtime.md`` for what each one does).

    Construct it directly (values are checked and numbers normalised to ``float``) or from a
    table with :meth:`from_mapping` (unknown keys and wrong types refused, naming the key).
    """

    coupling_sign: int = 1
    lever_arm_m: float = 0.15
    interaction_sign: float = 1.0
    c1: float = 1.0
    c2: float = 0.0
    e_max_n: float = 300.0
    spike_gate_n: float = 60.0
    spike_hold_s: float = 0.02
    phase_gain: float = 4.0
    online_regression: bool = False
    memory_cycles: float = 3.0
    cuff_stiffness_nm_rad: float = 300.0
    period_s: float | None = None
    ilc_Q: float | None = None
    ilc_L: float | None = None
    ilc_c: float | None = None
    ilc_bound: float | None = 60.0
    stride_window: int = 2
    thigh_phase: bool = True
    thigh_phase_gain: float = 30.0
    thigh_phase_max_dev: float = 0.25
    forcing_table: int | str | None = "auto"
    thigh_options: dict[str, Any] | None = None
    ilc_transient_change: float | None = None
    ilc_cadence_scaled: bool = False
    ilc_cadence_power: float = 1.0
    ilc_harmonics: int | None = None

    def __post_init__(self) -> None:
        def put(name: str, value: Any) -> None:
            object.__setattr__(self, name, value)

        for name, (lo, lo_open, hi) in _FLOATS.items():
            put(name, finite_float(getattr(self, name), name, lo=lo, lo_open=lo_open, hi=hi))
        for name, (lo, lo_open, hi) in _OPTIONAL_FLOATS.items():
            if getattr(self, name) is not None:
                put(name, finite_float(getattr(self, name), name, lo=lo, lo_open=lo_open,
                                       hi=hi))
        for name in _FLAGS:
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"must be true or false, got {getattr(self, name)!r}", key=name)
        if finite_int(self.coupling_sign, "coupling_sign") not in (1, -1):
            raise InputError(f"must be 1 or -1, got {self.coupling_sign!r}", key="coupling_sign")
        if finite_float(self.interaction_sign, "interaction_sign") not in (1.0, -1.0):
            raise InputError(f"must be 1 or -1, got {self.interaction_sign!r}",
                             key="interaction_sign")
        put("interaction_sign", float(self.interaction_sign))
        finite_int(self.stride_window, "stride_window", lo=1, hi=8)
        if self.ilc_harmonics is not None:
            # bounded by the ILC's bins (n_bins // 2) when the reference is built
            put("ilc_harmonics", finite_int(self.ilc_harmonics, "ilc_harmonics", lo=1,
                                            hi=1000))
        ft = self.forcing_table
        if isinstance(ft, str):
            if ft != "auto":
                raise InputError(f"must be a number of points, \"auto\" or absent, got {ft!r}",
                                 key="forcing_table")
        elif ft is not None:
            n = finite_int(ft, "forcing_table", lo=0, hi=65536)
            if 0 < n < 64:
                raise InputError(f"must be 0 or in [64, 65536] points, got {n}",
                                 key="forcing_table")
        self._check_thigh_options()

    def _check_thigh_options(self) -> None:
        opts = self.thigh_options
        if opts is None:
            return
        if not isinstance(opts, dict):
            raise InputError("must be a table of ThighPhaseEstimator options",
                             key="thigh_options")
        try:
            ThighPhaseEstimator(**opts)
        except InputError as err:
            raise InputError(err.message, key=f"thigh_options.{err.key}") from err
        except TypeError as err:
            raise InputError(f"not a ThighPhaseEstimator option ({err})",
                             key="thigh_options") from err

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any], *, prefix: str = "",
                     source: str | None = None) -> CoDMPOptions:
        """Build from a table (a config's ``[reference.options]``, keyword arguments): unknown
        keys and wrong types refused; errors name ``source`` and ``prefix.key``."""
        return config_from_dict(cls, options, source=source, prefix=prefix)

    def replace(self, **changes: Any) -> CoDMPOptions:
        """A copy with ``changes`` (checked like the constructor's arguments)."""
        return dataclasses.replace(self, **changes)
