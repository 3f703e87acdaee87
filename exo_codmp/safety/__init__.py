"""The safety layer: a pure state machine with limits, staleness checks and latched faults.

It does no I/O and reads no clock: every call takes ``now_s`` (seconds, the caller's
monotonic time base) and every input carries its own timestamp. See ``docs/controller.md``
for the state diagram and the fault table.

Public API
----------
``SafetyState``: enum ``DISABLED``, ``ENABLING``, ``ACTIVE``, ``SAFE_STOP``, ``FAULT``.
``FaultReason``: enum of named reasons (``NON_FINITE_INPUT``, ``STALE_ACTUATOR``,
``STALE_INTERACTION_SENSOR``, ``STALE_IMU``, ``STALE_FOOT``, ``POSITION_LIMIT``,
``VELOCITY_LIMIT``, ``INTERACTION_TORQUE_LIMIT``, ``OVER_TEMPERATURE``, ``ACTUATOR_ERROR``,
``BUS_ERROR``, ``DEADLINE_MISS``, ``SOLVER_FAILURE_STREAK``, ``OPERATOR_STOP``,
``CLOCK_ERROR``, ``SENSOR_STUCK``).
``Reaction``: enum ``ZERO_TORQUE``, ``DAMPING``; ``FAULT_REACTIONS: dict[FaultReason,
Reaction]`` (the fault table).
``SafetyInputs(n_joints=1)``: a mutable record the caller fills in place every tick:
``joint_q_rad``, ``joint_qd_rad_s`` (lists, one per actuated joint, from the actuator),
``actuator_t_s``, ``actuator_temperature_c``, ``actuator_error``, ``interaction_nm`` (list),
``interaction_t_s``, ``imu_t_s`` (None if no IMU), ``foot_t_s`` (None if no foot sensor),
``torque_request_nm`` (list, the controller's output), ``other`` (sequence of further values
that must be finite: references, the measured hip state), ``solver_ok``, ``bus_error``,
``deadline_missed``, ``operator_stop`` (bools).
``SafetyMonitor(config: exo_codmp.config.SafetyConfig, n_joints: int = 1)``:
    ``step(now_s, inputs) -> tuple[float, ...]``: evaluate every check, update the state,
    return the final torque command (within torque AND rate limits, always finite);
    ``enable(now_s) -> bool`` (DISABLED -> ENABLING, refused while any condition is active;
    ``refused_reasons`` says why); ``stop(now_s)`` (ENABLING/ACTIVE -> SAFE_STOP, fade-out to
    DISABLED); ``reset(now_s, *, solver_restarted=False) -> bool`` (FAULT -> DISABLED,
    refused while a cause persists; ``solver_restarted``: the caller set its QP solver up
    again, which clears the solver-failure streak);
    ``limits_nm(now_s) -> tuple[float, ...]`` (the torque limit the controller may use this
    tick: ``tau_max`` in ACTIVE, ramped in ENABLING, fading in SAFE_STOP, ``damping_tau_max``
    in a DAMPING fault, 0 otherwise);
    ``interaction_stuck(now_s, interaction_nm, qd_rad_s) -> bool`` (the SENSOR_STUCK check,
    advanced by ``step``; idempotent within one ``now_s``; ``interaction_repeat_one`` is its
    one-joint entry for the controller's fast path);
    attribute ``refused_reasons`` (frozenset, why the last enable/reset was refused);
    properties ``state``, ``fault`` (first latched reason or None), ``faults`` (frozenset of
    latched reasons), ``reaction``, ``active_conditions`` (frozenset, last step), ``command_nm``
    (last output), ``counts`` (dict reason -> times latched);
    ``verdict() -> SafetyVerdict`` (frozen snapshot: state, fault, faults, reaction,
    command_nm, limits_nm, active_conditions).
"""

from __future__ import annotations

from exo_codmp.safety.monitor import (
    FAULT_REACTIONS,
    FaultReason,
    Reaction,
    SafetyInputs,
    SafetyMonitor,
    SafetyState,
    SafetyVerdict,
)

__all__ = ["FAULT_REACTIONS", "FaultReason", "Reaction", "SafetyInputs", "SafetyMonitor",
           "SafetyState", "SafetyVerdict"]
