"""One full controller step: model update + tracking QP + safety monitor.

:class:`SafeController` is what the runtime calls once per tick. The QP solves inside the
torque limit the safety monitor allows at this instant (soft-start ramp, fade-out), and the
monitor then checks every input and makes the final command; a non-finite input yields a
fault, never a torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from exo_codmp.config import ControllerConfig, SafetyConfig, check_controller_within_safety
from exo_codmp.control.qp import TrackingController
from exo_codmp.model.leg import LegModel
from exo_codmp.safety.monitor import SafetyInputs, SafetyMonitor, SafetyState

__all__ = ["ControlInputs", "SafeController"]


@dataclass(slots=True, kw_only=True)
class ControlInputs(SafetyInputs):
    """One tick's inputs of :meth:`SafeController.step`: the safety monitor's
    :class:`~exo_codmp.safety.SafetyInputs` plus the model-space state and reference the QP
    needs, filled in place by the caller (plain floats in lists).

    The caller fills the joint state and reference below and, of the monitor's fields,
    ``interaction_nm``, the receive times (``actuator_t_s``, ``interaction_t_s``,
    ``imu_t_s``, ``foot_t_s``), ``actuator_temperature_c`` and the flags
    (``actuator_error``, ``bus_error``, ``deadline_missed``, ``operator_stop``).
    :meth:`SafeController.step` writes the rest (``joint_q_rad``, ``joint_qd_rad_s``,
    ``torque_request_nm``, ``other``, ``solver_ok``) before the monitor reads them.

    Attributes
    ----------
    nv:
        Number of joints of the model.
    q, qd, qdd_measured:
        (nv,) joint positions (rad), velocities (rad/s) and measured/estimated
        accelerations (rad/s²; None: zero) in the model's joint order; the actuated entries
        come from the actuator, the measured ones (hip) from the IMU.
    q_ref, qd_ref, qdd_ref:
        (n_joints,) reference of the actuated joints (rad, rad/s, rad/s²; e.g. the Co-DMP
        knee trajectory).
    """

    nv: int = 1
    q: list[float] = field(default_factory=list)
    qd: list[float] = field(default_factory=list)
    qdd_measured: list[float] | None = field(default_factory=list)
    q_ref: list[float] = field(default_factory=list)
    qd_ref: list[float] = field(default_factory=list)
    qdd_ref: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        SafetyInputs.__post_init__(self)
        n, nv = self.n_joints, self.nv
        for name, size in (("q", nv), ("qd", nv), ("qdd_measured", nv), ("q_ref", n),
                           ("qd_ref", n), ("qdd_ref", n)):
            if not getattr(self, name):
                setattr(self, name, [0.0] * size)


class SafeController:
    """Model update + QP + safety in one call (module docstring).

    Parameters
    ----------
    model:
        The leg model (actuated joints from its configuration).
    controller, safety:
        Configurations; the controller's limits must lie inside the safety's
        (:func:`exo_codmp.config.check_controller_within_safety`).
    solver:
        Overrides ``controller.solver``.
    """

    def __init__(self, model: LegModel, controller: ControllerConfig, safety: SafetyConfig,
                 *, solver: str | None = None) -> None:
        check_controller_within_safety(controller, safety, model.n_act)
        self.model = model
        self.controller = TrackingController(model, controller, solver=solver)
        self.monitor = SafetyMonitor(safety, model.n_act)
        n = model.n_act
        #: (joint of the monitor, index in the model's joints) per actuated joint
        self._act_joints = list(enumerate(int(i) for i in model.actuated_idx))
        self._meas_idx = [int(i) for i in model.measured_idx]
        self._zero_limits_nm = (0.0,) * n

    def inputs(self) -> ControlInputs:
        """A fresh :class:`ControlInputs` sized for this model."""
        return ControlInputs(n_joints=self.model.n_act, nv=self.model.nv)

    def enable(self, now_s: float) -> bool:
        """Ask the monitor to start (soft start)."""
        ok = self.monitor.enable(now_s)
        if ok:
            self.controller.reset()
        return ok

    def stop(self, now_s: float) -> None:
        """Orderly stop: the torque limit fades to zero."""
        self.monitor.stop(now_s)

    def reset(self, now_s: float) -> bool:
        """Clear a latched fault (refused while its cause persists): the documented reset.

        The QP solver is restarted first (:meth:`TrackingController.reset`: set up again
        from scratch if it failed since its last set-up), so a SOLVER_FAILURE_STREAK is
        cleared with it (``SafetyMonitor.reset(solver_restarted=True)``); a solver that
        still fails latches it again after ``max_solver_failures`` ticks."""
        if self.monitor.state is not SafetyState.FAULT:
            return self.monitor.reset(now_s)  # nothing latched: refused, solver untouched
        self.controller.reset()
        return self.monitor.reset(now_s, solver_restarted=True)

    def step(self, now_s: float, inp: ControlInputs) -> tuple[float, ...]:
        """One tick. Returns the final torque command (n_act,) in N·m.

        The tracking QP solves inside the torque limit the monitor allows now, from the
        monitor's last command; the monitor then checks every input and makes the command:
        finite and within the safety's torque and rate limits for any input; a non-finite
        or stale input, an out-of-range value or a flag latches a named fault.
        """
        mon = self.monitor
        tc = self.controller
        limits = mon.limits_nm(now_s) if now_s - now_s == 0.0 else self._zero_limits_nm
        q, qd, qdd_measured = inp.q, inp.qd, inp.qdd_measured
        tau = tc.step(q, qd, qdd_measured, inp.q_ref, inp.qd_ref, inp.qdd_ref,
                      inp.interaction_nm, tau_prev=mon.command_nm, tau_limit_nm=limits)
        # the monitor's own view: the actuated joints' state and the request; the values
        # only the QP reads (references, the measured joints' state and accelerations) go
        # into ``other`` when the QP refused them (the QP checked them all finite otherwise,
        # and they reach the command only through the request, which the monitor checks)
        jq, jqd = inp.joint_q_rad, inp.joint_qd_rad_s
        try:
            for k, i in self._act_joints:
                jq[k] = q[i]
                jqd[k] = qd[i]
            if tc.last_inputs_accepted:
                inp.other = ()
            else:
                other = [*inp.q_ref, *inp.qd_ref, *inp.qdd_ref]
                if qdd_measured is not None:
                    other.extend(qdd_measured)
                for i in self._meas_idx:
                    other.append(q[i])
                    other.append(qd[i])
                inp.other = other
        except (IndexError, TypeError):
            jq[:] = [math.nan] * len(jq)  # unreadable inputs: a NON_FINITE_INPUT fault
        inp.torque_request_nm = tau
        inp.solver_ok = not tc.last_fallback
        return mon.step(now_s, inp)
