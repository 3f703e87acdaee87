"""Periodic DMPs, incremental regression, Co-DMP coupling and iterative learning (paper
Eqs. 2-17).

Pure numpy/scipy: no CAN, no clock, no I/O beyond ``save``/``load``; unit-agnostic (degrees
for knee data), time in seconds. Start with :class:`PeriodicDMP` (one participant's curve)
and :class:`CoDMPLearner` (a coupled pair); ``docs/formulation.md`` has the equations and
where the code deviates from the paper.
"""

from __future__ import annotations

from exo_codmp.dmp._validate import DMPInputError
from exo_codmp.dmp.codmp import CoDMP
from exo_codmp.dmp.force_coupling import CouplingPool, CouplingState
from exo_codmp.dmp.ilc import PhaseILC
from exo_codmp.dmp.learner import (
    CoDMPLearner,
    CoDMPPrediction,
    LearnerConfig,
    PreparedTrial,
    baseline_predict,
)
from exo_codmp.dmp.periodic import DMPState, PeriodicDMP, estimate_period, f_goal
from exo_codmp.dmp.rls import FullRLS, PerBasisRLS, forgetting_factor
from exo_codmp.dmp.synthetic import knee_like

__all__ = [
    "CoDMP",
    "CoDMPLearner",
    "CoDMPPrediction",
    "CouplingPool",
    "CouplingState",
    "DMPInputError",
    "DMPState",
    "FullRLS",
    "LearnerConfig",
    "PerBasisRLS",
    "PeriodicDMP",
    "PhaseILC",
    "PreparedTrial",
    "baseline_predict",
    "estimate_period",
    "f_goal",
    "forgetting_factor",
    "knee_like",
]
