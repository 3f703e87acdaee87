"""The torque-limited tracking controller: an OSQP QP with a closed-form 1-DoF option.

See ``docs/controller.md`` for the equations, the limits and the measured settings.

Public API
----------
``TrackingController(model: LegModel, config: ControllerConfig, *, solver=None)``
    ``solver`` overrides ``config.solver`` (``"osqp"`` or ``"closed_form"``, 1-DoF only).
    ``step(q, qd, qdd_measured, q_ref, qd_ref, qdd_ref, tau_interaction, *, tau_prev=None,
    tau_limit_nm=None) -> np.ndarray`` (``step_values(q, qd, qdd_measured, refs,
    tau_interaction, ...) -> list[float]``: the same on lists of floats, ``refs`` = q_ref +
    qd_ref + qdd_ref); ``constant_inertia``: M_aa when it cannot depend on q (one actuated
    leaf joint), else None. q, qd, qdd_measured are (nv,) (rad, rad/s, rad/s²;
    only the measured joints' entries of qdd_measured are used); q_ref, qd_ref, qdd_ref,
    tau_interaction, tau_prev, tau_limit_nm are (n_act,) (or None: the last command / the
    configured tau_max). Returns the torque (n_act,) N·m, always finite and inside
    ``|tau| <= min(tau_max, tau_limit)`` and ``|tau - tau_prev| <= rate * dt`` (the returned
    array is an internal buffer: copy it to keep it). Non-finite or wrong-sized inputs skip
    the solve (status ``non_finite_input``, output the box point nearest 0). Attributes:
    ``n_act``, ``solver``,
    ``last_ok`` (False after a fallback or bad input), ``last_fallback`` (True after a solver
    failure), ``last_status`` (str: ``solved``, ``closed_form``, ``non_finite_input`` or the
    OSQP status name, e.g. ``max_iter_reached``), ``stats``
    (``ControllerStats``: ``ticks``, ``solved``, ``fallbacks``, ``non_finite``,
    ``status_counts`` dict, ``last_iterations``); ``reset()``. OSQP solves the QP in
    normalised units (qdd / a_max, tau / min(tau_max, M_ii a_max / ``DYNAMICS_COUPLING``));
    its ``eps_abs``/``eps_rel`` are therefore dimensionless (``exo_codmp.control.qp``).
``closed_form_1dof(m, e, qdd_des, a_lo, a_hi, tau_lo, tau_hi, w_tracking, w_torque, w_slack)
-> tuple[float, float]``: exact solution (tau, qdd) of the 1-DoF QP (plain floats).
``acceleration_bounds(q, qd, q_min, q_max, qd_max, dt_s, horizon_s, a_max) ->
tuple[float, float]``: joint limits turned into acceleration bounds (conflicts resolved,
clipped to ±a_max).
``ControlInputs(nv, n_act)``: mutable record filled in place each tick: ``q``, ``qd``,
``qdd_measured`` (nv arrays), ``q_ref``, ``qd_ref``, ``qdd_ref``, ``interaction_nm``
(n_act arrays), ``actuator_t_s``, ``interaction_t_s``, ``imu_t_s``, ``foot_t_s``,
``temperature_c``, ``actuator_error``, ``bus_error``, ``deadline_missed``,
``operator_stop``.
``SafeController(model, controller: ControllerConfig, safety: SafetyConfig, *, solver=None)``
    One full controller step (model update + QP + safety): ``step(now_s, inputs) ->
    tuple[float, ...]`` (the final command from the safety monitor); ``step_values(now_s,
    inputs, q, qd, qdd_measured, refs, interaction_nm)``: the same with the array fields
    given as lists of plain floats (``refs`` = q_ref + qd_ref + qdd_ref; the runtime's hot
    path). With one actuated joint and the closed form, ``fast`` (default True) serves the
    common tick (ACTIVE, every input fresh, finite and within limits) in straight-line floats
    and leaves every other tick to the general path: bit-identical results
    (``tests/control/test_control_fastpath.py``); ``inputs() ->
    ControlInputs`` (a record sized for the model); ``controller`` (TrackingController, its
    ``stats`` are the solver report), ``monitor`` (SafetyMonitor), ``enable(now_s) -> bool``,
    ``stop(now_s)``, ``reset(now_s) -> bool``. Raises ``InputError`` if the controller's
    limits do not lie within the safety's.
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
