"""One full controller step: model update + tracking QP + safety monitor.

:class:`SafeController` is what the runtime calls once per tick. The QP solves inside the
torque limit the safety monitor allows at this instant (soft-start ramp, fade-out), and the
monitor then checks every input and makes the final command; a non-finite input yields a
fault, never a torque.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from exo_codmp.config import ControllerConfig, SafetyConfig, check_controller_within_safety
from exo_codmp.control.qp import TrackingController, acceleration_bounds, closed_form_1dof
from exo_codmp.model.leg import LegModel
from exo_codmp.safety.monitor import SafetyInputs, SafetyMonitor, SafetyState

_ACTIVE = SafetyState.ACTIVE
_NONE: frozenset = frozenset()

__all__ = ["ControlInputs", "SafeController"]


@dataclass(slots=True)
class ControlInputs:
    """One tick's measurements and reference, filled in place (arrays preallocated).

    Attributes
    ----------
    q, qd, qdd_measured:
        (nv,) joint positions (rad), velocities (rad/s) and measured/estimated
        accelerations (rad/s²) in the model's joint order; the actuated entries come from
        the actuator, the measured ones (hip) from the IMU.
    q_ref, qd_ref, qdd_ref:
        (n_act,) reference of the actuated joints (e.g. the Co-DMP knee trajectory).
    interaction_nm:
        (n_act,) measured interaction torque at the actuated joints (N·m).
    actuator_t_s, interaction_t_s, imu_t_s, foot_t_s:
        Receive time of each input (s, the caller's time base); None: input not present.
    temperature_c, actuator_error, bus_error, deadline_missed, operator_stop:
        Actuator temperature (°C) and status flags.
    """

    nv: int
    n_act: int
    q: np.ndarray = field(init=False)
    qd: np.ndarray = field(init=False)
    qdd_measured: np.ndarray = field(init=False)
    q_ref: np.ndarray = field(init=False)
    qd_ref: np.ndarray = field(init=False)
    qdd_ref: np.ndarray = field(init=False)
    interaction_nm: np.ndarray = field(init=False)
    actuator_t_s: float = -math.inf
    interaction_t_s: float = -math.inf
    imu_t_s: float | None = None
    foot_t_s: float | None = None
    temperature_c: float = 25.0
    actuator_error: bool = False
    bus_error: bool = False
    deadline_missed: bool = False
    operator_stop: bool = False

    def __post_init__(self) -> None:
        self.q = np.zeros(self.nv)
        self.qd = np.zeros(self.nv)
        self.qdd_measured = np.zeros(self.nv)
        self.q_ref = np.zeros(self.n_act)
        self.qd_ref = np.zeros(self.n_act)
        self.qdd_ref = np.zeros(self.n_act)
        self.interaction_nm = np.zeros(self.n_act)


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
        self._sin = SafetyInputs(n_joints=n)
        self._ai_l = [int(i) for i in model.actuated_idx]
        self._mi_l = [int(i) for i in model.measured_idx]
        self._other: list[float] = []
        self._sin.other = self._other
        self._zeros = (0.0,) * n
        #: use the 1-DoF closed-form fast path of :meth:`step_values` (False: always the
        #: general path; the tests compare both)
        self.fast = n == 1 and self.controller.solver == "closed_form"
        self._init_fast()

    def _init_fast(self) -> None:
        """Constants of the fast path, taken from the (frozen) configurations."""
        tc, mon = self.controller, self.monitor
        sc = mon.config
        self._f_a = self._ai_l[0]
        self._f_zeros = [0.0] * self.model.nv
        self._f_nv = int(tc._qn.shape[0])
        self._f_mi = tuple(self._mi_l)
        # the controller's torque box limit in ACTIVE (its _step with tau_limit = tau_max)
        lim = tc._tau_max_l[0]
        tl = mon._tau_max[0]
        if not tl > 0.0:
            tl = 0.0
        if tl < lim:
            lim = tl
        self._f_lim = lim
        self._f_cstep = tc._step_l[0]
        self._f_gains = (tc._kp_l[0], tc._kd_l[0], tc._amax_l[0])
        self._f_climits = (tc._qmin_l[0], tc._qmax_l[0], tc._qdmax_l[0], tc._dt, tc._horizon)
        self._f_m = tc.constant_inertia
        self._f_tmax = mon._tau_max[0]
        self._f_mstep = mon._step_max[0]
        self._f_mlimits = (mon._q_min[0], mon._q_max[0], mon._qd_max[0], mon._int_max[0])
        self._f_timeouts = (sc.actuator_timeout_s, sc.temperature_max_c)
        self._f_stuck_one = mon.interaction_repeat_one  # bound once
        self._f_ti_prev = math.nan  # the interaction reading of this path's previous tick

    def inputs(self) -> ControlInputs:
        """A fresh :class:`ControlInputs` sized for this model."""
        return ControlInputs(self.model.nv, self.model.n_act)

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

        The command is finite and within the safety's torque and rate limits for any input;
        a non-finite or stale input, an out-of-range value or a flag latches a named fault.
        """
        return self.step_values(now_s, inp, inp.q.tolist(), inp.qd.tolist(),
                                inp.qdd_measured.tolist(),
                                inp.q_ref.tolist() + inp.qd_ref.tolist() + inp.qdd_ref.tolist(),
                                inp.interaction_nm.tolist())

    def step_values(self, now_s: float, inp: ControlInputs, q: list[float], qd: list[float],
                    qdd_measured: list[float] | None, refs: list[float],
                    interaction_nm: list[float]) -> tuple[float, ...]:
        """:meth:`step` with the array fields of ``inp`` given as lists of plain floats (the
        runtime's hot path: no numpy conversion); the scalar fields (times, temperature,
        flags) are read from ``inp``. Same checks, same arithmetic, same result.

        Parameters
        ----------
        q, qd, qdd_measured:
            (nv,) joint positions (rad), velocities (rad/s), measured accelerations (rad/s²;
            None: zero).
        refs:
            (3 n_act,) ``q_ref + qd_ref + qdd_ref`` (rad, rad/s, rad/s²).
        interaction_nm:
            (n_act,) measured interaction torque (N·m).
        """
        if self.fast:
            try:
                out = self._step_fast(now_s, inp, q, qd, qdd_measured, refs, interaction_nm)
            except (TypeError, ValueError, IndexError, ArithmeticError):
                out = None  # not plain numbers: the general path judges them
            if out is not None:
                return out
        mon = self.monitor
        limits = mon.limits_nm(now_s) if now_s - now_s == 0.0 else self._zeros
        tau = self.controller.step_values(q, qd, qdd_measured, refs, interaction_nm,
                                          tau_prev=mon._cmd, tau_limit_nm=limits)
        s = self._sin
        jq, jqd = s.joint_q_rad, s.joint_qd_rad_s
        other = self._other
        try:
            for k, i in enumerate(self._ai_l):
                jq[k] = q[i]
                jqd[k] = qd[i]
            # everything else that must be finite: references, the measured joints' state
            other[:] = refs
            if qdd_measured is not None:
                other += qdd_measured
            for i in self._mi_l:
                other.append(q[i])
                other.append(qd[i])
        except (IndexError, TypeError):
            jq[:] = [math.nan] * len(jq)  # unreadable inputs: a NON_FINITE_INPUT fault
        s.interaction_nm[:] = interaction_nm
        s.torque_request_nm[:] = tau
        s.actuator_t_s = inp.actuator_t_s
        s.interaction_t_s = inp.interaction_t_s
        s.imu_t_s = inp.imu_t_s
        s.foot_t_s = inp.foot_t_s
        s.actuator_temperature_c = inp.temperature_c
        s.actuator_error = inp.actuator_error
        s.bus_error = inp.bus_error
        s.deadline_missed = inp.deadline_missed
        s.operator_stop = inp.operator_stop
        s.solver_ok = not self.controller.last_fallback
        return mon.step(now_s, s)

    def _step_fast(self, now_s: float, inp: ControlInputs, q: list[float], qd: list[float],
                   qms: list[float] | None, refs: list[float],
                   tis: list[float]) -> tuple[float, ...] | None:
        """The common tick of the 1-DoF closed-form controller, in straight-line floats.

        Taken only when the monitor is ACTIVE and no fault condition holds (every input
        fresh, finite and within its limits, no flag); then it computes exactly what the
        general path computes (the torque box, the model terms, the closed-form QP, the final
        clip, the monitor's clip into the torque and rate limits) and updates the same
        state. Anything else returns None BEFORE changing any state, and the general path
        (``TrackingController._step`` + ``SafetyMonitor.step``) handles the tick and names
        the fault. ``tests/control/test_control_fastpath.py`` checks both paths agree.
        """
        mon = self.monitor
        if mon._state is not _ACTIVE:
            return None
        tc = self.controller
        nv = self._f_nv
        if qms is None:
            qms = self._f_zeros
        if not (len(q) == nv and len(qd) == nv and len(qms) == nv and len(refs) == 3
                and len(tis) == 1):
            return None
        if (inp.actuator_error or inp.bus_error or inp.deadline_missed or inp.operator_stop
                or not now_s >= mon._last_now):
            return None
        to_act, temp_max = self._f_timeouts
        t_act = inp.actuator_t_s
        temp = inp.temperature_c
        if not (abs(now_s - t_act) <= to_act and temp <= temp_max):
            return None
        a = self._f_a
        qa = q[a]
        qda = qd[a]
        ti = tis[0]
        m_qmin, m_qmax, m_qdmax, m_imax = self._f_mlimits
        if not (m_qmin <= qa <= m_qmax and abs(qda) <= m_qdmax and abs(ti) <= m_imax):
            return None
        # finite only if every term is (an overflow sends the tick to the general path)
        stamps = mon.sensor_stamps_if_fresh(now_s, inp.interaction_t_s, inp.imu_t_s,
                                            inp.foot_t_s)
        if stamps != stamps:
            return None
        total = now_s + t_act + temp + sum(q) + sum(qd) + sum(qms) + sum(refs) + ti + stamps
        if not total - total == 0.0:
            return None
        # the monitor's stuck-sensor check, on a reading repeated from this path's previous
        # tick only (idempotent within a tick: the general path may repeat it below)
        if ti == self._f_ti_prev:
            if self._f_stuck_one(now_s, ti, qda):
                return None
        else:
            self._f_ti_prev = ti
        # ---- TrackingController._step: the torque box (tau_limit = the ACTIVE tau_max)
        lim = self._f_lim
        cmd = mon._cmd
        p = cmd[0]
        if not p - p == 0.0:
            p = 0.0
        p = -lim if p < -lim else (lim if p > lim else p)
        step = self._f_cstep
        lo = p - step
        hi = p + step
        if lo < -lim:
            lo = -lim
        if hi > lim:
            hi = lim
        # ---- _prepare: the model terms and the QP data
        qn, qdn = tc._qn, tc._qdn
        if nv == 2:  # hip + knee: the loop below, unrolled
            qn[0] = q[0]
            qn[1] = q[1]
            qdn[0] = qd[0]
            qdn[1] = qd[1]
        else:
            for i in range(nv):
                qn[i] = q[i]
                qdn[i] = qd[i]
        v = tc.nle_of(qn, qdn).item(a) - ti
        m = self._f_m
        if m is not None:
            for j in self._f_mi:
                if qms[j]:  # a measured acceleration: M_am qdd_m needs the row of M
                    m = None
        if m is None:
            row = tc._mass(tc._data, qn).tolist()[a]
            m = row[a]
            for j in self._f_mi:
                v += row[j] * qms[j]
        kp, kd, am = self._f_gains
        x = refs[2] + kp * (refs[0] - qa) + kd * (refs[1] - qda)
        d = -am if x < -am else (am if x > am else x)
        qmin, qmax, qdmax, dt, hor = self._f_climits
        a_lo, a_hi = acceleration_bounds(qa, qda, qmin, qmax, qdmax, dt, hor, am)
        x = v + d + a_lo + a_hi + m
        if not (m > 0.0 and x - x == 0.0):
            return None
        wq, wt, ws = tc._weights
        tau = closed_form_1dof(m, v, d, a_lo, a_hi, lo, hi, wq, wt, ws)[0]
        raw = tau
        # the final clip of TrackingController._step
        if not tau - tau == 0.0:
            tau = 0.0 if lo <= 0.0 <= hi else (lo if lo > 0.0 else hi)
        tau = lo if tau < lo else (hi if tau > hi else tau)
        # ---- commit the controller's state (as _step does; its scratch lists are
        # rewritten by the next general tick before they are read)
        tc.stats.ticks += 1
        tc._note_solved("closed_form")
        tc._out[0] = raw
        tc._last[0] = tau
        # ---- SafetyMonitor.step with no condition, ACTIVE: clip into the limits
        mon._active = _NONE
        mon._deadline_streak = 0
        mon._solver_streak = 0
        if now_s > mon._last_now:
            mon._last_now = now_s
        lim = self._f_tmax
        step = self._f_mstep
        p = cmd[0]
        lo = p - step
        hi = p + step
        if -lim > lo:
            lo = -lim
        if lim < hi:
            hi = lim
        if lo > hi:
            lo = hi = (p - step) if p > lim else (p + step)
        out = lo if tau < lo else (hi if tau > hi else tau)
        cmd[0] = out
        return (out,)
