"""The torque-limited tracking controller: an OSQP QP, with a closed-form 1-DoF option.

Turns a joint reference and the measured state into a joint torque within the actuator's
limits, from the leg model's dynamics (:mod:`exo_codmp.model`). Start with
:class:`TrackingController`; ``docs/controller.md`` has the equations, the limits and the
measured settings.
"""

from __future__ import annotations

from exo_codmp.control.qp import (
    ControllerStats,
    TrackingController,
    acceleration_bounds,
    closed_form_1dof,
    constant_joint_inertia,
)
from exo_codmp.control.safe import ControlInputs, SafeController

__all__ = ["ControlInputs", "ControllerStats", "SafeController", "TrackingController",
           "acceleration_bounds", "closed_form_1dof", "constant_joint_inertia"]
