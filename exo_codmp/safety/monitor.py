"""The safety monitor: a pure state machine over timestamped inputs.

States (``docs/controller.md`` has the diagram)::

    DISABLED --enable()--> ENABLING --ramp done--> ACTIVE
    ENABLING/ACTIVE --stop()--> SAFE_STOP --fade done--> DISABLED
    ENABLING/ACTIVE/SAFE_STOP --any fault condition--> FAULT (latched)
    FAULT --reset(), no condition active--> DISABLED

Torque command per state (per actuated joint, N·m), always finally clipped into
``|tau| <= tau_max`` and ``|tau - tau_prev| <= rate * dt`` except for a ZERO_TORQUE fault,
which drops to 0 at once:

- DISABLED: 0 (reached at the rate limit after the reset of a DAMPING fault);
- ENABLING: the request, limited to ``tau_max * (now - t_enable) / enable_ramp_s``;
- ACTIVE: the request, limited to ``tau_max``;
- SAFE_STOP: the request, limited to a limit fading linearly to 0 over ``fade_out_s``;
  DISABLED once the fade is over and the command is 0;
- FAULT: 0 (ZERO_TORQUE) or ``clip(-b qd, ±damping_tau_max)`` (DAMPING).

Pure code: no I/O, no clock; ``now_s`` is an argument and every input carries its time.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from typing import Any, Final

from exo_codmp.config import SafetyConfig
from exo_codmp.errors import InputError

__all__ = ["FAULT_REACTIONS", "FaultReason", "Reaction", "SafetyInputs", "SafetyMonitor",
           "SafetyState", "SafetyVerdict"]


_NONE: Final[frozenset[Any]] = frozenset()


class SafetyState(enum.Enum):
    """The controller's states."""

    DISABLED = "disabled"
    ENABLING = "enabling"
    ACTIVE = "active"
    SAFE_STOP = "safe_stop"
    FAULT = "fault"


class FaultReason(enum.Enum):
    """Every reason the monitor can latch a fault for."""

    NON_FINITE_INPUT = "non_finite_input"
    STALE_ACTUATOR = "stale_actuator"
    STALE_INTERACTION_SENSOR = "stale_interaction_sensor"
    STALE_IMU = "stale_imu"
    STALE_FOOT = "stale_foot"
    POSITION_LIMIT = "position_limit"
    VELOCITY_LIMIT = "velocity_limit"
    INTERACTION_TORQUE_LIMIT = "interaction_torque_limit"
    OVER_TEMPERATURE = "over_temperature"
    ACTUATOR_ERROR = "actuator_error"
    BUS_ERROR = "bus_error"
    DEADLINE_MISS = "deadline_miss"
    SOLVER_FAILURE_STREAK = "solver_failure_streak"
    OPERATOR_STOP = "operator_stop"
    CLOCK_ERROR = "clock_error"
    SENSOR_STUCK = "sensor_stuck"


class Reaction(enum.Enum):
    """What the command does in FAULT."""

    ZERO_TORQUE = "zero_torque"
    DAMPING = "damping"


R = Reaction
_DISABLED: Final = SafetyState.DISABLED
_ENABLING: Final = SafetyState.ENABLING
_ACTIVE: Final = SafetyState.ACTIVE
_SAFE_STOP: Final = SafetyState.SAFE_STOP
_FAULT: Final = SafetyState.FAULT
#: The defined reaction of every fault (ZERO_TORQUE wins when several are latched).
FAULT_REACTIONS: dict[FaultReason, Reaction] = {
    FaultReason.NON_FINITE_INPUT: R.ZERO_TORQUE,
    FaultReason.STALE_ACTUATOR: R.ZERO_TORQUE,
    FaultReason.STALE_INTERACTION_SENSOR: R.DAMPING,
    FaultReason.STALE_IMU: R.DAMPING,
    FaultReason.STALE_FOOT: R.DAMPING,
    FaultReason.POSITION_LIMIT: R.DAMPING,
    FaultReason.VELOCITY_LIMIT: R.DAMPING,
    FaultReason.INTERACTION_TORQUE_LIMIT: R.DAMPING,
    FaultReason.OVER_TEMPERATURE: R.ZERO_TORQUE,
    FaultReason.ACTUATOR_ERROR: R.ZERO_TORQUE,
    FaultReason.BUS_ERROR: R.ZERO_TORQUE,
    FaultReason.DEADLINE_MISS: R.DAMPING,
    FaultReason.SOLVER_FAILURE_STREAK: R.DAMPING,
    FaultReason.OPERATOR_STOP: R.ZERO_TORQUE,
    FaultReason.CLOCK_ERROR: R.ZERO_TORQUE,
    FaultReason.SENSOR_STUCK: R.DAMPING,
}


@dataclass(slots=True)
class SafetyInputs:
    """One tick's inputs, filled in place by the caller (no allocation per tick).

    Lists hold one float per actuated joint. Times are seconds on the caller's time base.
    The monitor judges the values (NaN, inf, stale, out of range); their types are the
    annotated ones (in the compiled core a native class: setting a field to another type
    raises ``TypeError`` there).
    """

    n_joints: int = 1
    joint_q_rad: list[float] = field(default_factory=list)
    joint_qd_rad_s: list[float] = field(default_factory=list)
    actuator_t_s: float = -math.inf
    actuator_temperature_c: float = 25.0
    actuator_error: bool = False
    interaction_nm: list[float] = field(default_factory=list)
    interaction_t_s: float = -math.inf  # ignored when no interaction sensor is configured
    imu_t_s: float | None = None
    foot_t_s: float | None = None
    torque_request_nm: list[float] = field(default_factory=list)
    other: Sequence[float] = ()
    solver_ok: bool = True
    bus_error: bool = False
    deadline_missed: bool = False
    operator_stop: bool = False

    def __post_init__(self) -> None:
        n = self.n_joints
        for name in ("joint_q_rad", "joint_qd_rad_s", "interaction_nm", "torque_request_nm"):
            if not getattr(self, name):
                setattr(self, name, [0.0] * n)


@dataclass(frozen=True)
class SafetyVerdict:
    """A snapshot of the monitor after a step."""

    state: SafetyState
    fault: FaultReason | None
    faults: frozenset[FaultReason]
    reaction: Reaction | None
    command_nm: tuple[float, ...]
    limits_nm: tuple[float, ...]
    active_conditions: frozenset[FaultReason]


class SafetyMonitor:
    """The safety state machine (module docstring).

    Parameters
    ----------
    config:
        Limits and timeouts.
    n_joints:
        Number of actuated joints (per-joint config fields broadcast to it).
    """

    def __init__(self, config: SafetyConfig, n_joints: int = 1) -> None:
        if isinstance(n_joints, bool) or not isinstance(n_joints, int) or n_joints < 1:
            raise InputError("must be an integer >= 1", key="n_joints")
        self.config = config
        self.n = n = n_joints
        pj = config.per_joint
        self._tau_max = pj("tau_max_nm", n)
        self._step_max = tuple(r * config.dt_s for r in pj("tau_rate_max_nm_s", n))
        self._q_min = pj("q_min_rad", n)
        self._q_max = pj("q_max_rad", n)
        self._qd_max = pj("qd_max_rad_s", n)
        self._int_max = pj("interaction_max_nm", n)
        self._b = pj("damping_nm_s_per_rad", n)
        self._d_max = pj("damping_tau_max_nm", n)
        self._state = SafetyState.DISABLED
        self._faults: list[FaultReason] = []
        self._active: AbstractSet[FaultReason] = _NONE
        self._found: set[FaultReason] = set()
        self._cmd = [0.0] * n
        #: the last command (N·m per joint), as :meth:`step` returned it
        self.command_nm: tuple[float, ...] = (0.0,) * n
        self._t_enter = 0.0
        self._fade_from = list(self._tau_max)
        self._last_now = -math.inf
        self._deadline_streak = 0
        self._solver_streak = 0
        self._counts: dict[FaultReason, int] = {r: 0 for r in FaultReason}
        self.refused_reasons: frozenset[FaultReason] = frozenset()
        # the fast check's constants (the configuration is frozen)
        self._to_act = config.actuator_timeout_s
        self._to_int = config.interaction_timeout_s
        self._to_imu = config.imu_timeout_s
        self._to_foot = config.foot_timeout_s
        self._temp_max = config.temperature_max_c
        self._ramp_s = config.enable_ramp_s
        self._fade_s = config.fade_out_s
        # the stuck-sensor check (interaction_stuck): per joint, the last reading and the
        # moving time it has been frozen for
        self._stuck_s = (config.interaction_stuck_s
                         if config.interaction_timeout_s is not None else None)
        self._stuck_speed = config.stuck_joint_speed_rad_s
        self._stuck_value = [math.nan] * n
        self._stuck_moving_s = [0.0] * n
        # a non-zero reading seen: the joint has a sensor (the one joint of a one-joint
        # monitor has it by construction: interaction_timeout_s is set)
        self._stuck_live = [n == 1] * n
        # a gap between two calls longer than this restarts the count (see _stuck_joint)
        self._stuck_gap = 2.5 * config.dt_s
        self._stuck_t = -math.inf

    # ------------------------------------------------------------------ properties
    @property
    def state(self) -> SafetyState:
        return self._state

    @property
    def state_name(self) -> str:
        """The state's value (``"disabled"``, ``"enabling"``, ``"active"``, ``"safe_stop"``,
        ``"fault"``): ``state.value`` at the cost of one attribute read (the runtime reads it
        every tick)."""
        return self._state._value_  # type: ignore[no-any-return]

    @property
    def fault(self) -> FaultReason | None:
        """The first latched fault reason (None when not in FAULT)."""
        return self._faults[0] if self._faults else None

    @property
    def faults(self) -> frozenset[FaultReason]:
        return frozenset(self._faults)

    @property
    def reaction(self) -> Reaction | None:
        if not self._faults:
            return None
        if any(FAULT_REACTIONS[f] is Reaction.ZERO_TORQUE for f in self._faults):
            return Reaction.ZERO_TORQUE
        return Reaction.DAMPING

    @property
    def active_conditions(self) -> frozenset[FaultReason]:
        return frozenset(self._active)

    @property
    def counts(self) -> dict[FaultReason, int]:
        """How many times each reason was latched since construction."""
        return dict(self._counts)

    def verdict(self) -> SafetyVerdict:
        """A frozen snapshot of the state after the last step."""
        return SafetyVerdict(self._state, self.fault, self.faults, self.reaction,
                             tuple(self._cmd), self.limits_nm(self._last_now),
                             frozenset(self._active))

    # ------------------------------------------------------------------ requests
    def enable(self, now_s: float) -> bool:
        """DISABLED -> ENABLING (soft start). Refused (False) unless DISABLED with no active
        condition in the last step; ``refused_reasons`` then names the conditions."""
        self.refused_reasons = frozenset(self._active)
        if self._state is not SafetyState.DISABLED or self._active or not math.isfinite(now_s):
            return False
        if self._last_now == -math.inf:  # never stepped: nothing is known to be fresh
            self.refused_reasons = frozenset({FaultReason.STALE_ACTUATOR})
            return False
        self._state = SafetyState.ENABLING
        self._t_enter = float(now_s)
        return True

    def stop(self, now_s: float) -> None:
        """ENABLING/ACTIVE -> SAFE_STOP: fade the torque limit to 0, then DISABLED."""
        if self._state in (SafetyState.ENABLING, SafetyState.ACTIVE):
            self._fade_from = list(self.limits_nm(now_s))
            self._state = SafetyState.SAFE_STOP
            self._t_enter = float(now_s) if math.isfinite(now_s) else self._last_now

    def reset(self, now_s: float, *, solver_restarted: bool = False) -> bool:
        """FAULT -> DISABLED, refused (False) while any condition seen in the last step
        persists (``refused_reasons`` names them); the latched faults are cleared.

        ``solver_restarted``: the caller has set its QP solver up again from scratch
        (:meth:`exo_codmp.control.SafeController.reset` does): the failure streak counts a
        solver that no longer exists, so it is cleared and SOLVER_FAILURE_STREAK does not
        refuse the reset (a solver that still fails latches it again after
        ``max_solver_failures`` ticks, and ``enable`` is refused meanwhile)."""
        if solver_restarted:
            self._solver_streak = 0
            if FaultReason.SOLVER_FAILURE_STREAK in self._active:
                self._active = frozenset(self._active) - {FaultReason.SOLVER_FAILURE_STREAK}
        self.refused_reasons = frozenset(self._active)
        if self._state is not SafetyState.FAULT or self._active:
            return False
        self._faults.clear()
        self._state = SafetyState.DISABLED
        return True

    # ------------------------------------------------------------------ limits
    def limits_nm(self, now_s: float) -> tuple[float, ...]:
        """The torque limit per joint that applies at ``now_s`` in the current state."""
        st = self._state
        if st is _ACTIVE:
            return self._tau_max
        if st is _ENABLING:
            ramp = self._ramp_s
            frac = 1.0 if ramp <= 0.0 else (now_s - self._t_enter) / ramp
            frac = 0.0 if not frac > 0.0 else (1.0 if frac > 1.0 else frac)
            return tuple(t * frac for t in self._tau_max)
        if st is _SAFE_STOP:
            frac = 1.0 - (now_s - self._t_enter) / self._fade_s
            frac = 0.0 if not frac > 0.0 else (1.0 if frac > 1.0 else frac)
            return tuple(t * frac for t in self._fade_from)
        if st is _FAULT and self.reaction is Reaction.DAMPING:
            return self._d_max
        return (0.0,) * self.n

    # ------------------------------------------------------------------ the tick
    def _conditions(self, now_s: float, inp: SafetyInputs) -> AbstractSet[FaultReason]:
        """Every fault condition that holds at ``now_s``, by name (the shared empty set on
        the common tick, when none does); advances the deadline and solver streaks and the
        stuck-sensor check.

        One pass: every comparison is written so that NaN fails it, and finiteness is judged
        through one sum (finite only if every term is), term by term only when the sum is not
        finite (a NaN or inf, or an overflow of finite values, which is no fault). A clock
        that is not finite or goes back is CLOCK_ERROR alone; inputs of the wrong sizes or
        that are not numbers are NON_FINITE_INPUT alone (nothing else can be judged then).
        """
        found = self._found  # scratch, emptied here: what is returned is _NONE or a copy
        found.clear()
        if not (now_s - now_s == 0.0 and now_s >= self._last_now):
            found.add(FaultReason.CLOCK_ERROR)
        else:
            n = self.n
            q, qd, ti, req = (inp.joint_q_rad, inp.joint_qd_rad_s, inp.interaction_nm,
                              inp.torque_request_nm)
            try:
                if not (len(q) == n and len(qd) == n and len(ti) == n and len(req) == n):
                    raise IndexError("sizes")
                temp = inp.actuator_temperature_c
                other = inp.other
                try:
                    total = math.fsum([temp, *q, *qd, *ti, *req, *other])
                    finite = total - total == 0.0
                except (ValueError, OverflowError):  # inf - inf, or finite values that overflow
                    finite = False
                if not finite:
                    isf = math.isfinite
                    finite = (all(map(isf, q)) and all(map(isf, qd)) and all(map(isf, ti))
                              and all(map(isf, req)) and all(map(isf, other)) and isf(temp))
                # staleness: |now - t| > timeout (a time from the future is stale too); a time that
                # passes is finite (now is), one that fails may be non-finite too
                t_act = inp.actuator_t_s
                if not abs(now_s - t_act) <= self._to_act:
                    found.add(FaultReason.STALE_ACTUATOR)
                    finite = finite and math.isfinite(t_act)
                to = self._to_int
                if to is not None:
                    t_int = inp.interaction_t_s
                    if not abs(now_s - t_int) <= to:
                        found.add(FaultReason.STALE_INTERACTION_SENSOR)
                        finite = finite and math.isfinite(t_int)
                to = self._to_imu
                if to is not None:
                    t_opt = inp.imu_t_s
                    if t_opt is None or not abs(now_s - t_opt) <= to:
                        found.add(FaultReason.STALE_IMU)
                        finite = finite and (t_opt is None or math.isfinite(t_opt))
                to = self._to_foot
                if to is not None:
                    t_opt = inp.foot_t_s
                    if t_opt is None or not abs(now_s - t_opt) <= to:
                        found.add(FaultReason.STALE_FOOT)
                        finite = finite and (t_opt is None or math.isfinite(t_opt))
                if not finite:
                    found.add(FaultReason.NON_FINITE_INPUT)
                qmin, qmax, qdmax, imax = self._q_min, self._q_max, self._qd_max, self._int_max
                for i in range(n):
                    if not qmin[i] <= q[i] <= qmax[i]:
                        found.add(FaultReason.POSITION_LIMIT)
                    if not abs(qd[i]) <= qdmax[i]:
                        found.add(FaultReason.VELOCITY_LIMIT)
                    if not abs(ti[i]) <= imax[i]:
                        found.add(FaultReason.INTERACTION_TORQUE_LIMIT)
                if not temp <= self._temp_max:
                    found.add(FaultReason.OVER_TEMPERATURE)
                if inp.actuator_error:
                    found.add(FaultReason.ACTUATOR_ERROR)
                if inp.bus_error:
                    found.add(FaultReason.BUS_ERROR)
                if inp.deadline_missed:
                    self._deadline_streak += 1
                    if self._deadline_streak >= self.config.max_deadline_misses:
                        found.add(FaultReason.DEADLINE_MISS)
                else:
                    self._deadline_streak = 0
                if inp.solver_ok:
                    self._solver_streak = 0
                else:
                    self._solver_streak += 1
                    if self._solver_streak >= self.config.max_solver_failures:
                        found.add(FaultReason.SOLVER_FAILURE_STREAK)
                if inp.operator_stop:
                    found.add(FaultReason.OPERATOR_STOP)
            except (TypeError, ValueError, IndexError):
                found.clear()
                found.add(FaultReason.NON_FINITE_INPUT)
        try:
            if self.interaction_stuck(now_s, inp.interaction_nm, inp.joint_qd_rad_s):
                found.add(FaultReason.SENSOR_STUCK)
        except (TypeError, ValueError, IndexError, ArithmeticError):
            pass  # unreadable inputs: NON_FINITE_INPUT names them
        return frozenset(found) if found else _NONE

    # ------------------------------------------------------------------ stuck sensor
    def interaction_stuck(self, now_s: float, interaction_nm: Sequence[float],
                          qd_rad_s: Sequence[float]) -> bool:
        """Advance the stuck-sensor check to ``now_s``; True if SENSOR_STUCK holds.

        Per actuated joint: while the interaction reading stays bit-identical, the time
        during which ``|qd| > stuck_joint_speed_rad_s`` adds up (each step counts the time
        since the previous call); the condition holds once it reaches
        ``interaction_stuck_s``. A reading that changes (or is NaN) restarts it; a joint at
        rest adds nothing, so a constant reading at rest never latches. Calling it twice for
        the same ``now_s`` adds nothing the second time. Inputs are assumed finite here (the other
        checks judge them); a clock going back adds nothing. Always False when the check is
        off (``interaction_stuck_s = None`` or no interaction sensor).

        A joint whose reading has never been anything but exactly 0.0 is taken as having no
        interaction sensor (the documented way to report an absent one, e.g. the hip of a
        hip + knee exoskeleton with a knee cuff sensor) and is not judged; once it has read
        non-zero it is, a later freeze at 0.0 included (a one-joint monitor's joint always
        is). A gap of more than 2.5 ticks between two calls restarts the count.
        """
        if self._stuck_s is None:
            return False
        t_prev = self._stuck_t
        if now_s - now_s == 0.0:  # finite
            self._stuck_t = now_s
        stuck = False
        last = self._stuck_value
        for i in range(self.n):
            v = interaction_nm[i]
            if v != last[i]:  # changed (the common tick), or NaN: the count restarts
                last[i] = v
                self._stuck_moving_s[i] = 0.0
                if v:
                    self._stuck_live[i] = True
            elif self._stuck_joint(i, qd_rad_s[i], now_s - t_prev):
                stuck = True
        return stuck

    def _stuck_joint(self, i: int, qd: float, dt: float) -> bool:
        """One joint's step of the stuck check for a reading equal to the last one (``dt``:
        time since the previous call)."""
        if not 0.0 <= dt <= self._stuck_gap:
            # the first call, NaN, a clock going back, or a gap (ticks not seen, a late
            # tick): the count restarts, so an unseen change can never be counted as frozen
            self._stuck_moving_s[i] = 0.0
            return False
        if not (self._stuck_live[i] and abs(qd) > self._stuck_speed):
            return False
        m = self._stuck_moving_s[i] + dt
        self._stuck_moving_s[i] = m
        limit = self._stuck_s
        return limit is not None and m >= limit

    def step(self, now_s: float, inputs: SafetyInputs) -> tuple[float, ...]:
        """Check every input, advance the state machine, return the final torque command.

        Parameters
        ----------
        now_s:
            Current time (s) on the same base as the inputs' timestamps; must not decrease.
        inputs:
            This tick's :class:`SafetyInputs`.

        Returns
        -------
        tuple of float
            (n_joints,) torque (N·m): finite, ``|tau| <= tau_max``, and
            ``|tau - tau_prev| <= rate * dt`` unless a ZERO_TORQUE fault set it to 0.
        """
        found = self._conditions(now_s, inputs)
        self._active = found
        if now_s > self._last_now and now_s - now_s == 0.0:  # finite and later
            self._last_now = now_s
        now = self._last_now
        st = self._state
        if found:
            if st is _ENABLING or st is _ACTIVE or st is _SAFE_STOP:
                order = list(FaultReason)
                for reason in sorted(found, key=order.index):
                    self._faults.append(reason)
                    self._counts[reason] += 1
                self._state = st = _FAULT
            elif st is _FAULT:
                for reason in found:  # newly appearing causes are latched too
                    if reason not in self._faults:
                        self._faults.append(reason)
                        self._counts[reason] += 1
        elif st is _ENABLING and now - self._t_enter >= self._ramp_s:
            self._state = st = _ACTIVE

        cmd = self._cmd
        n = self.n
        clip = self._clip
        if st is _ACTIVE:
            req = inputs.torque_request_nm
            limits = self._tau_max
            for i in range(n):
                cmd[i] = clip(i, req[i], limits[i])
        elif st is _DISABLED:
            # 0, reached at the rate limit (only differs from 0 just after the reset of a
            # DAMPING fault)
            limits = self._tau_max
            for i in range(n):
                cmd[i] = clip(i, 0.0, limits[i])
        elif st is _FAULT:
            if self.reaction is Reaction.ZERO_TORQUE:
                for i in range(n):
                    cmd[i] = 0.0
            else:
                qd = inputs.joint_qd_rad_s
                for i in range(n):
                    v = qd[i] if i < len(qd) else 0.0
                    target = -self._b[i] * v if math.isfinite(v) else 0.0
                    cmd[i] = clip(i, target, self._d_max[i])
        else:
            limits = self.limits_nm(now)  # ENABLING, SAFE_STOP
            req = inputs.torque_request_nm
            for i in range(n):
                cmd[i] = clip(i, req[i], limits[i])
            if st is _SAFE_STOP and now - self._t_enter >= self._fade_s and not any(cmd):
                self._state = _DISABLED
        out = self.command_nm = tuple(cmd)
        return out

    def _clip(self, i: int, target: float, limit: float) -> float:
        """Clip ``target`` into ±limit, ±tau_max and the rate box around the last command."""
        if not math.isfinite(target):
            target = 0.0
        lim = limit if limit < self._tau_max[i] else self._tau_max[i]
        prev = self._cmd[i]
        step = self._step_max[i]
        lo = prev - step
        hi = prev + step
        if -lim > lo:
            lo = -lim
        if lim < hi:
            hi = lim
        if lo > hi:  # the previous command lies outside the limit: move towards it by one step
            lo = hi = (prev - step) if prev > lim else (prev + step)
        out = lo if target < lo else (hi if target > hi else target)
        return out
