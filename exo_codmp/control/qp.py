"""The torque-limited tracking QP (OSQP) and its closed-form 1-DoF solution.

Problem solved every tick (``docs/controller.md``), for the n actuated joints ``a`` given the
measured joints ``m`` (the human's hip, whose acceleration is measured/estimated)::

    min_{qdd, tau, s}  1/2 w_q |qdd - qdd_des|^2 + 1/2 w_tau |tau|^2 + 1/2 w_s |s|^2
    s.t.  M_aa qdd - tau = -(h_a + M_am qdd_m - tau_int)        (actuated rows of the dynamics)
          tau_lo <= tau <= tau_hi                                (hard: torque and rate box)
          a_lo <= qdd + s <= a_hi                                (soft: joint limits)

    qdd_des = qdd_ref + Kp (q_ref - q) + Kd (qd_ref - qd)        (clipped to ±a_max)
    tau_lo = max(-tau_max, tau_prev' - rate dt),  tau_hi = min(tau_max, tau_prev' + rate dt)
    tau_prev' = clip(tau_prev, -tau_max, tau_max)                (so the box is never empty)

The rows of the measured joints are not imposed: the human supplies the hip torque. With
the hip also actuated (n = 2) there are no measured rows and the full dynamics is used.

Scaling
-------
OSQP solves the same problem in normalised units, ``u = qdd / a_s``, ``v = tau / t_s``,
``w = s / a_s`` per joint, with ``a_s = a_max`` and ``t_s = min(tau_max, M_ii(0) a_max / 10)``
(``DYNAMICS_COUPLING`` = 10, ``M_ii(0)`` the actuated joint's inertia at q = 0); the dynamics
and torque rows are divided by ``t_s`` (``(M_aa a_s / t_s) u - v = -e / t_s``) and the cost by
``kappa = w_q max(a_s)^2``. Variables, bounds and multipliers are then O(1)-O(10), and
``eps_abs`` is a fraction of ``t_s`` (N·m) and of ``a_s`` (rad/s²). In SI units (rad/s² of
order 1e2 against N·m of order 1-10, and a light link, M = 0.044 kg·m²) the multiplier of an
active torque bound is ``w_q (qdd - qdd_des) / M``: ~1e-3 while the box is inactive, 20-2,500
when it is active, and OSQP (fixed ``max_iter``, adaptive rho) hit its iteration limit on most
ticks where the torque or rate bound was active. Measured in ``docs/controller.md``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
import osqp
import pinocchio as pin
import scipy.sparse as sp

from exo_codmp.config import ControllerConfig
from exo_codmp.errors import InputError
from exo_codmp.model.leg import LegModel

__all__ = ["ControllerStats", "TrackingController", "acceleration_bounds", "closed_form_1dof",
           "constant_joint_inertia"]

_SOLVED: Final = int(osqp.SolverStatus.OSQP_SOLVED)
#: status of a tick whose QP data were out of range (not sent to OSQP; see QP_DATA_MAX)
_DATA_OUT_OF_RANGE: Final = -1000


def closed_form_1dof(m: float, e: float, qdd_des: float, a_lo: float, a_hi: float,
                     tau_lo: float, tau_hi: float, w_tracking: float, w_torque: float,
                     w_slack: float) -> tuple[float, float]:
    """Exact solution of the 1-DoF tracking QP.

    With the torque eliminated, ``tau = m qdd + e``, the QP becomes the 1-D convex problem
    ``min 1/2 w_q (qdd - qdd_des)^2 + 1/2 w_tau (m qdd + e)^2 + 1/2 w_s dist(qdd, [a_lo,
    a_hi])^2`` over ``qdd`` in ``[(tau_lo - e)/m, (tau_hi - e)/m]``: find the unconstrained
    minimiser of the (C1, piecewise quadratic) cost, then project it on the interval.

    Parameters
    ----------
    m:
        Inertia of the actuated joint M_aa (kg·m², > 0).
    e:
        ``h_a + M_am qdd_m - tau_int`` (N·m): the torque needed at zero acceleration.
    qdd_des:
        Desired acceleration (rad/s²).
    a_lo, a_hi:
        Soft acceleration bounds (rad/s², ``a_lo <= a_hi``).
    tau_lo, tau_hi:
        Hard torque box (N·m, ``tau_lo <= tau_hi``).
    w_tracking, w_torque, w_slack:
        Cost weights.

    Returns
    -------
    (tau, qdd):
        Torque (N·m) inside ``[tau_lo, tau_hi]`` and the resulting acceleration (rad/s²).
    """
    num = w_tracking * qdd_des - w_torque * m * e
    den = w_tracking + w_torque * m * m
    x = num / den
    if x < a_lo:
        x = (num + w_slack * a_lo) / (den + w_slack)
    elif x > a_hi:
        x = (num + w_slack * a_hi) / (den + w_slack)
    x_lo = (tau_lo - e) / m
    x_hi = (tau_hi - e) / m
    if x < x_lo:
        x = x_lo
    elif x > x_hi:
        x = x_hi
    tau = m * x + e
    if tau < tau_lo:
        tau = tau_lo
    elif tau > tau_hi:
        tau = tau_hi
    return tau, x


def acceleration_bounds(q: float, qd: float, q_min: float, q_max: float, qd_max: float,
                        dt_s: float, horizon_s: float, a_max: float) -> tuple[float, float]:
    """Joint position and velocity limits as acceleration bounds over the next step.

    ``qd + qdd dt`` within ``±qd_max`` and ``q + qd T + qdd T^2/2`` within ``[q_min, q_max]``
    (T = ``horizon_s``). Conflicting bounds (lower above upper, e.g. past a limit) are
    replaced by their midpoint; both are then clipped to ``±a_max`` so a joint far past its
    limit cannot produce huge bounds that wreck the conditioning.

    Returns
    -------
    (a_lo, a_hi):
        rad/s², ``-a_max <= a_lo <= a_hi <= a_max`` for finite inputs.
    """
    lo = (-qd_max - qd) / dt_s
    hi = (qd_max - qd) / dt_s
    t2 = 0.5 * horizon_s * horizon_s
    pred = q + qd * horizon_s
    lo_p = (q_min - pred) / t2
    hi_p = (q_max - pred) / t2
    if lo_p > lo:
        lo = lo_p
    if hi_p < hi:
        hi = hi_p
    if lo > hi:
        lo = hi = 0.5 * (lo + hi)
    if lo < -a_max:
        lo = -a_max
    elif lo > a_max:
        lo = a_max
    if hi < -a_max:
        hi = -a_max
    elif hi > a_max:
        hi = a_max
    return lo, hi


def constant_joint_inertia(model: LegModel, data: Any, index: int) -> float | None:
    """``M[index, index]`` if it cannot depend on the configuration, else None.

    The inertia of a joint about its own axis depends only on the joints below it in the
    kinematic tree; a leaf joint (the knee of a knee-only exoskeleton model) has none, so
    its ``M_ii`` is a constant. Checked structurally (no joint below) and numerically: the
    same bits from ``crba`` at q = 0 and at 16 seeded random configurations.
    """
    pm = model.model
    jid = next((j for j in range(1, pm.njoints) if int(pm.idx_vs[j]) == index), None)
    if jid is None or len(pm.subtrees[jid]) != 1:
        return None
    value = float(model.mass_matrix(data, np.zeros(model.nv))[index, index])
    rng = np.random.default_rng(0)
    for _ in range(16):
        q = rng.uniform(-math.pi, math.pi, model.nv)
        if float(model.mass_matrix(data, q)[index, index]) != value:
            return None
    return value if math.isfinite(value) and value > 0.0 else None


@dataclass
class ControllerStats:
    """Counters of the tracking controller (reported by the runtime)."""

    ticks: int = 0
    solved: int = 0
    fallbacks: int = 0
    non_finite: int = 0
    last_iterations: int = 0
    status_counts: dict[str, int] = field(default_factory=dict)


class TrackingController:
    """The tracking QP with fallback and final clip (module docstring).

    Parameters
    ----------
    model:
        The leg model; its ``actuated_idx`` selects the QP's joints (1 or 2).
    config:
        Gains, limits, weights, solver and OSQP settings.
    solver:
        Overrides ``config.solver``: ``"osqp"`` or ``"closed_form"`` (1 actuated joint).

    Raises
    ------
    InputError
        Per-joint settings that do not match the number of actuated joints, or the closed
        form asked for more than one actuated joint.
    """

    #: Target of ``M_ii a_max / tau_scale``, the coefficient of the normalised acceleration
    #: in the normalised dynamics row (see the module docstring, "Scaling").
    DYNAMICS_COUPLING = 10.0
    #: Largest |right-hand side| of the normalised dynamics row, ``|e_i| / t_s``, that is sent
    #: to OSQP (``e = h_a + M_am qdd_m - tau_int``: 1e6 t_s is ~4e5 N·m on the paper's leg,
    #: ~4e4 times any actuator's limit). A larger value (an absurd interaction torque or hip
    #: acceleration that is still finite) is not solved: the tick takes the counted fallback
    #: with status ``qp_data_out_of_range`` and OSQP's state is left untouched. Such data
    #: used to drive OSQP's iterates to values it never recovered from (max_iter on every
    #: later tick).
    QP_DATA_MAX = 1e6

    def __init__(self, model: LegModel, config: ControllerConfig, *,
                 solver: str | None = None) -> None:
        self.model = model
        self.config = config
        self.solver = solver if solver is not None else config.solver
        if self.solver not in ("osqp", "closed_form"):
            raise InputError(f"unknown solver {self.solver!r}", key="solver")
        n = self.n_act = model.n_act
        if self.solver == "closed_form" and n != 1:
            raise InputError("the closed form solves 1 actuated joint only", key="solver")
        pj = config.per_joint
        self._horizon = config.limit_horizon_s or config.dt_s
        self._data = model.create_data()
        self._act_idx = [int(i) for i in model.actuated_idx]
        self._meas_idx = [int(i) for i in model.measured_idx]
        # per-joint parameters and preallocated work lists (plain floats: scalar work in
        # numpy is ~25x slower)
        self._tau_max_nm = list(pj("tau_max_nm", n))
        self._tau_step_nm = [r * config.dt_s for r in pj("tau_rate_max_nm_s", n)]
        self._kp = list(pj("kp", n))
        self._kd = list(pj("kd", n))
        self._accel_max_rad_s2 = list(pj("accel_max_rad_s2", n))
        self._q_min_rad = list(pj("q_min_rad", n))
        self._q_max_rad = list(pj("q_max_rad", n))
        self._qd_max_rad_s = list(pj("qd_max_rad_s", n))
        #: per joint (kp, kd, accel_max_rad_s2, q_min_rad, q_max_rad, qd_max_rad_s): what
        #: the QP data of one tick need, unpacked at once
        self._joint_terms: list[tuple[float, float, float, float, float, float]] = [
            (self._kp[i], self._kd[i], self._accel_max_rad_s2[i], self._q_min_rad[i],
             self._q_max_rad[i], self._qd_max_rad_s[i]) for i in range(n)]
        self._tau_last_nm = [0.0] * n
        self._tau_lo_nm = [0.0] * n
        self._tau_hi_nm = [0.0] * n
        self._e_nm = [0.0] * n
        self._qdd_des = [0.0] * n
        self._m_aa = [0.0] * (n * n)
        self._accel_bounds = [0.0] * (2 * n)
        self._tau_solved_nm = [0.0] * n
        self._lin_cost = [0.0] * (3 * n)
        self._lower = [0.0] * (3 * n)
        self._upper = [0.0] * (3 * n)
        self._nv = int(model.nv)
        self._q_model = np.zeros(model.nv)  # the model's inputs (copied from step's)
        self._qd_model = np.zeros(model.nv)
        self._closed = self.solver == "closed_form"
        self._mass = model.mass_matrix
        #: ``nle(q, qd)``: the same call without LegModel's Python frame (when not overridden)
        self._nle_of = (functools.partial(pin.nonLinearEffects, model.model, self._data)
                       if type(model).nonlinear_effects is LegModel.nonlinear_effects
                       else functools.partial(model.nonlinear_effects, self._data))
        self._dt = config.dt_s
        self._weights = (config.w_tracking, config.w_torque, config.w_slack)
        #: M_aa when it is a constant (1 actuated leaf joint), else None
        self.constant_inertia = (constant_joint_inertia(model, self._data, self._act_idx[0])
                                 if n == 1 else None)
        self.last_ok = True
        self.last_fallback = False
        #: the last step's inputs were numbers of the right sizes, every one finite (as were
        #: the model terms they gave); False: the tick was ``non_finite_input``
        self.last_inputs_accepted = True
        self.last_status = "init"
        self.stats = ControllerStats()
        # scales of the normalised OSQP variables (module docstring, "Scaling")
        self._accel_scale, self._tau_scale = self._variable_scales()
        self._kappa = config.w_tracking * max(self._accel_scale) ** 2
        self._osqp: Any = None
        #: the QP data gate in use (``QP_DATA_MAX``; ``inf`` turns it off, for tests)
        self.qp_data_max = self.QP_DATA_MAX
        #: whether OSQP failed since its last set-up (:meth:`reset` then sets it up again)
        self._failed_since_setup = False
        #: times OSQP was set up again after failures (:meth:`rebuild_solver`)
        self.solver_rebuilds = 0
        if self.solver == "osqp":
            self._setup_osqp()

    # ------------------------------------------------------------------ OSQP
    def _variable_scales(self) -> tuple[list[float], list[float]]:
        """Units of the normalised QP variables: ``a_max`` (rad/s²) for qdd and s, and for
        tau ``min(tau_max, M_ii(0) a_max / DYNAMICS_COUPLING)`` (N·m)."""
        m0 = self.model.mass_matrix(self._data, np.zeros(self.model.nv))
        sa = [float(a) for a in self._accel_max_rad_s2]
        st = []
        for i, k in enumerate(self._act_idx):
            mii = float(m0[k, k])
            t = self._tau_max_nm[i]
            if math.isfinite(mii) and mii > 0.0:
                t = min(t, mii * sa[i] / self.DYNAMICS_COUPLING)
            st.append(t)
        return sa, st

    def _setup_osqp(self) -> None:
        self._failed_since_setup = False
        n = self.n_act
        c = self.config
        nx = 3 * n
        # Normalised variables (module docstring, "Scaling"): u = qdd / a_s, v = tau / t_s,
        # w = s / a_s; dynamics and torque rows divided by t_s; cost divided by kappa.
        sa, st = self._accel_scale, self._tau_scale
        kappa = self._kappa
        pdiag = np.concatenate([[c.w_tracking * a * a / kappa for a in sa],
                                [max(c.w_torque, 0.0) * t * t / kappa for t in st],
                                [c.w_slack * a * a / kappa for a in sa]])
        # P: diagonal (upper triangle). A zero torque weight must keep its entry.
        p_mat = sp.csc_matrix((np.where(pdiag > 0.0, pdiag, 0.0), (np.arange(nx),
                               np.arange(nx))), shape=(nx, nx))
        # Structural mask of A with unique ids, so a momentarily zero M entry keeps its slot.
        ids = np.zeros((nx, nx))
        k = 1
        slots = []
        for i in range(n):  # dynamics rows: [M_aa, -I, 0]
            for j in range(n):
                ids[i, j] = k
                slots.append((i, j))
                k += 1
            ids[i, n + i] = k
            slots.append((i, n + i))
            k += 1
        for i in range(n):  # torque box rows: [0, I, 0]
            ids[n + i, n + i] = k
            slots.append((n + i, n + i))
            k += 1
        for i in range(n):  # soft acceleration rows: [I, 0, I]
            ids[2 * n + i, i] = k
            slots.append((2 * n + i, i))
            k += 1
            ids[2 * n + i, 2 * n + i] = k
            slots.append((2 * n + i, 2 * n + i))
            k += 1
        a_ids = sp.csc_matrix(ids)
        a_ids.sort_indices()
        order = a_ids.data.astype(int) - 1  # position in CSC data -> slot id
        values = {}
        for i in range(n):
            values[slots.index((i, n + i))] = -1.0
            values[slots.index((n + i, n + i))] = 1.0
            values[slots.index((2 * n + i, i))] = 1.0
            values[slots.index((2 * n + i, 2 * n + i))] = 1.0
        ax = np.array([values.get(int(s), 1.0) for s in order])
        pos_of = {int(s): p for p, s in enumerate(order)}
        self._m_pos = np.array([pos_of[slots.index((i, j))] for i in range(n) for j in range(n)],
                               dtype=np.intp)
        self._ax = ax
        a_mat = sp.csc_matrix((ax.copy(), a_ids.indices.copy(), a_ids.indptr.copy()),
                              shape=(nx, nx))
        self._lin_cost_arr = np.zeros(nx)
        self._lower_arr = np.zeros(nx)
        self._upper_arr = np.zeros(nx)
        self._lower_arr[n:2 * n] = -1.0
        self._upper_arr[n:2 * n] = 1.0
        self._lower_arr[2 * n:] = -1.0
        self._upper_arr[2 * n:] = 1.0
        # M_aa[i, j] enters A as M_aa[i, j] * a_s[j] / t_s[i]
        self._mscale = [sa[j] / st[i] for i in range(n) for j in range(n)]
        self._axm = np.array(self._mscale)
        # the values of M_aa that OSQP holds (NaN: none yet, the first tick sends them)
        self._m_aa_sent = [math.nan] * (n * n)
        o = c.osqp
        solver = osqp.OSQP()
        solver.setup(p_mat, self._lin_cost_arr, a_mat, self._lower_arr, self._upper_arr,
                     verbose=False,
                     eps_abs=o.eps_abs, eps_rel=o.eps_rel, max_iter=o.max_iter,
                     time_limit=o.time_limit_s, adaptive_rho=True,
                     adaptive_rho_interval=o.adaptive_rho_interval, rho=o.rho,
                     polishing=o.polishing, check_termination=o.check_termination,
                     scaling=o.scaling, warm_starting=True)
        self._osqp = solver
        # OSQP's Python wrapper rebuilds a namespace of every info field on each solve
        # (~17 µs here); the extension object underneath is called directly when present.
        raw = getattr(solver, "_solver", None)
        needed = ("update_data_vec", "update_data_mat", "solve", "info", "solution")
        self._osqp_raw = raw if raw is not None and all(hasattr(raw, a) for a in needed) \
            else None
        self._x_ws = np.zeros(nx)

    # ------------------------------------------------------------------ the tick
    def reset(self) -> None:
        """Forget the last command and the warm start (keeps the counters); an OSQP solver
        that failed since its last set-up is set up again from scratch."""
        self._tau_last_nm[:] = [0.0] * self.n_act
        if self._osqp is not None:
            if self._failed_since_setup:
                self.rebuild_solver()
            else:
                self._x_ws[:] = 0.0
                self._osqp.warm_start(x=self._x_ws, y=np.zeros(3 * self.n_act))

    def rebuild_solver(self) -> None:
        """Set OSQP up again from scratch (the same problem structure and settings): no
        iterate, multiplier, rho or factorisation of earlier ticks survives. Done by
        :meth:`reset` after any failure, not inside a tick (a set-up takes ~0.65 ms here,
        more than a tick; a failed tick restarts the warm start instead). A no-op for the
        closed form."""
        if self.solver != "osqp":
            return
        self._setup_osqp()
        self.solver_rebuilds += 1

    def step(self, q: Sequence[float], qd: Sequence[float],
             qdd_measured: Sequence[float] | None, q_ref: Sequence[float],
             qd_ref: Sequence[float], qdd_ref: Sequence[float],
             tau_interaction: Sequence[float], *, tau_prev: Sequence[float] | None = None,
             tau_limit_nm: Sequence[float] | None = None) -> list[float]:
        """One tick: model update, QP (or closed form), fallback, final clip.

        Lists of plain Python floats are the input (the runtime's). Any sequence of numbers
        is read (numpy arrays too, but their scalars' arithmetic warns on absurd values:
        pass ``array.tolist()``).

        Parameters
        ----------
        q, qd:
            (nv,) measured joint positions (rad) and velocities (rad/s), order of
            ``model.joint_names``.
        qdd_measured:
            (nv,) measured/estimated accelerations (rad/s²); only the measured (non-actuated)
            joints' entries are used. None: zero.
        q_ref, qd_ref, qdd_ref:
            (n_act,) reference of the actuated joints (rad, rad/s, rad/s²).
        tau_interaction:
            (n_act,) measured interaction torque at the actuated joints (N·m, positive in the
            joint's positive direction).
        tau_prev:
            (n_act,) previous command for the rate box (None: this controller's last output).
        tau_limit_nm:
            (n_act,) additional torque limit (e.g. the safety's soft-start ramp), applied as
            ``min(tau_max, tau_limit)``. None: ``tau_max``.

        Returns
        -------
        list of float
            (n_act,) torque (N·m), finite, in ``[tau_lo, tau_hi]``: an internal buffer,
            overwritten by the next call. Inputs that are not finite numbers of the right
            sizes skip the solve (status ``non_finite_input``): the box point nearest 0.
        """
        st = self.stats
        st.ticks += 1
        n = self.n_act
        isf = math.isfinite
        # ---- the torque box first: every exit path clips into it
        tmax = self._tau_max_nm
        step = self._tau_step_nm
        last = self._tau_last_nm
        lo, hi = self._tau_lo_nm, self._tau_hi_nm
        for i in range(n):
            lim = tmax[i]
            if tau_limit_nm is not None:
                tl = float(tau_limit_nm[i])
                if not tl > 0.0:  # NaN or <= 0
                    tl = 0.0
                if tl < lim:
                    lim = tl
            p = last[i] if tau_prev is None else float(tau_prev[i])
            if not p - p == 0.0:  # NaN or inf
                p = 0.0
            p = -lim if p < -lim else (lim if p > lim else p)
            a = p - step[i]
            b = p + step[i]
            lo[i] = -lim if a < -lim else a
            hi[i] = lim if b > lim else b

        try:
            ok = self._prepare(q, qd, qdd_measured, q_ref, qd_ref, qdd_ref, tau_interaction)
        except (TypeError, ValueError, IndexError, ArithmeticError):
            ok = False  # not numbers, or not indexable
        self.last_inputs_accepted = ok
        if not ok:
            st.non_finite += 1
            self._book("non_finite_input", False, False)
            for i in range(n):
                v = 0.0 if lo[i] <= 0.0 <= hi[i] else (lo[i] if lo[i] > 0.0 else hi[i])
                last[i] = v
            return last

        if self._closed:
            self._solve_closed_form()
            st.solved += 1
            self._book("closed_form", True, False)
        else:
            status = self._solve_osqp()
            if status == _SOLVED:
                st.solved += 1
                self._book("solved", True, False)
            else:
                st.fallbacks += 1
                self._book(self._status_name(status), False, True)
                self._fallback()
        # independent final clip (also catches a non-finite solver output)
        out = self._tau_solved_nm
        for i in range(n):
            v = out[i]
            if not isf(v):
                v = 0.0 if lo[i] <= 0.0 <= hi[i] else (lo[i] if lo[i] > 0.0 else hi[i])
            last[i] = lo[i] if v < lo[i] else (hi[i] if v > hi[i] else v)
        return last

    def _book(self, status: str, ok: bool, fallback: bool) -> None:
        """Count the tick's status and set ``last_status``, ``last_ok``, ``last_fallback``."""
        sc = self.stats.status_counts
        sc[status] = sc.get(status, 0) + 1
        self.last_ok = ok
        self.last_fallback = fallback
        self.last_status = status

    @staticmethod
    def _status_name(status: int) -> str:
        if status == _DATA_OUT_OF_RANGE:
            return "qp_data_out_of_range"
        try:
            return str(osqp.SolverStatus(status).name).lower().replace("osqp_", "")
        except ValueError:
            return f"status_{status}"

    def _prepare(self, q: Sequence[float], qd: Sequence[float],
                 qms: Sequence[float] | None, q_ref: Sequence[float],
                 qd_ref: Sequence[float], qdd_ref: Sequence[float],
                 tis: Sequence[float]) -> bool:
        """Check the inputs, update the model and fill the QP data in plain floats; False if
        an input has the wrong size or anything is non-finite."""
        n = self.n_act
        nv = self._nv
        if not (len(q) == nv and len(qd) == nv and len(q_ref) == n and len(qd_ref) == n
                and len(qdd_ref) == n and len(tis) == n and (qms is None or len(qms) == nv)):
            return False
        # one sum is finite only if every term is (math.fsum: plain floats even from numpy
        # scalars; inf - inf raises ValueError, a finite overflow OverflowError: rechecked
        # term by term)
        values = [*q, *qd, *q_ref, *qd_ref, *qdd_ref, *tis]
        if qms is not None:
            values.extend(qms)
        try:
            s = math.fsum(values)
        except OverflowError:
            s = 0.0 if all(map(math.isfinite, values)) else math.nan
        if not s - s == 0.0:
            return False
        qm, qdm = self._q_model, self._qd_model
        for i in range(nv):
            qm[i] = q[i]
            qdm[i] = qd[i]
        data = self._data
        ai, mi = self._act_idx, self._meas_idx
        h = self._nle_of(qm, qdm)
        # the row of M is needed unless M_aa is a constant and no measured joint accelerates
        m_const = self.constant_inertia
        maa = self._m_aa
        rows: list[list[float]] | None = None
        if m_const is None:
            rows = self._mass(data, qm).tolist()
        else:
            maa[0] = m_const  # n = 1 (constant_inertia is only set then)
            if qms is not None:
                for j in mi:
                    if qms[j]:
                        rows = self._mass(data, qm).tolist()
                        break
        e, d, ab = self._e_nm, self._qdd_des, self._accel_bounds
        dt, hor = self._dt, self._horizon
        ok = True
        acc = 0.0  # sum of everything that must be finite (one check at the end)
        r = 0
        for kp, kd, am, qmin, qmax, qdmax in self._joint_terms:
            k = ai[r]
            v = h.item(k) - tis[r]
            if rows is not None:
                row = rows[k]
                if qms is not None:
                    for j in mi:
                        v += row[j] * qms[j]
                for c in range(n):
                    maa[r * n + c] = row[ai[c]]
            e[r] = v
            qa = q[k]
            qda = qd[k]
            x = qdd_ref[r] + kp * (q_ref[r] - qa) + kd * (qd_ref[r] - qda)
            dr = d[r] = -am if x < -am else (am if x > am else x)
            a_lo, a_hi = acceleration_bounds(qa, qda, qmin, qmax, qdmax, dt, hor, am)
            ab[2 * r] = a_lo
            ab[2 * r + 1] = a_hi
            acc += v + dr + a_lo + a_hi
            if not maa[r * n + r] > 0.0:
                ok = False
            r += 1
        acc += sum(maa)
        if not acc - acc == 0.0:  # some term is NaN/inf, or the sum overflowed: look closely
            isf = math.isfinite
            if not (all(map(isf, e)) and all(map(isf, d)) and all(map(isf, ab))
                    and all(map(isf, maa))):
                ok = False
        return ok

    def _solve_closed_form(self) -> None:
        ab = self._accel_bounds
        wq, wt, ws = self._weights
        tau, _ = closed_form_1dof(self._m_aa[0], self._e_nm[0], self._qdd_des[0], ab[0], ab[1],
                                  self._tau_lo_nm[0], self._tau_hi_nm[0], wq, wt, ws)
        self._tau_solved_nm[0] = tau

    def _solve_osqp(self) -> int:
        n = self.n_act
        wk = self.config.w_tracking / self._kappa
        sa, st = self._accel_scale, self._tau_scale
        e, d, ab = self._e_nm, self._qdd_des, self._accel_bounds
        lo, hi = self._tau_lo_nm, self._tau_hi_nm
        lv, uv, qv = self._lower, self._upper, self._lin_cost
        big = self.qp_data_max
        for i in range(n):
            a = sa[i]
            t = st[i]
            qv[i] = -wk * a * d[i]
            r = -e[i] / t
            if not -big <= r <= big:
                return _DATA_OUT_OF_RANGE  # not sent: OSQP keeps its state
            lv[i] = uv[i] = r
            lv[n + i] = lo[i] / t
            uv[n + i] = hi[i] / t
            lv[2 * n + i] = ab[2 * i] / a
            uv[2 * n + i] = ab[2 * i + 1] / a
        self._lin_cost_arr[:] = qv
        self._lower_arr[:] = lv
        self._upper_arr[:] = uv
        # the matrix (and OSQP's factorisation) is updated only when M_aa changed: for a
        # knee-only exoskeleton M_aa (the shank's inertia about the knee) is constant
        mat_changed = self._m_aa != self._m_aa_sent
        if mat_changed:
            self._m_aa_sent[:] = self._m_aa
            self._axm[:] = [m * k for m, k in zip(self._m_aa, self._mscale, strict=True)]
        raw = self._osqp_raw
        if raw is not None:
            raw.update_data_vec(q=self._lin_cost_arr, l=self._lower_arr, u=self._upper_arr)
            if mat_changed:
                raw.update_data_mat(P_x=None, P_i=None, A_x=self._axm, A_i=self._m_pos)
            raw.solve()
            info = raw.info
            status = int(info.status_val)
            self.stats.last_iterations = int(info.iter)
            if status == _SOLVED:
                x = raw.solution.x
                self._tau_solved_nm[:] = [v * t for v, t in zip(x[n:2 * n].tolist(), st,
                                                                strict=True)]
            return status
        solver = self._osqp
        self._ax[self._m_pos] = self._axm
        solver.update(q=self._lin_cost_arr, l=self._lower_arr, u=self._upper_arr, Ax=self._ax)
        res = solver.solve(raise_error=False)
        status = int(res.info.status_val)
        self.stats.last_iterations = int(res.info.iter)
        if status == _SOLVED:
            self._tau_solved_nm[:] = [v * t for v, t in zip(res.x[n:2 * n].tolist(), st,
                                                            strict=True)]
        return status

    def _fallback(self) -> None:
        """Saturated PD inside the same limits: the closed form (1-DoF, exact) or the
        computed torque of the bounded desired acceleration (n > 1), clipped into the box."""
        n = self.n_act
        if n == 1:
            self._solve_closed_form()
        else:
            ab = self._accel_bounds
            dd = [min(max(self._qdd_des[i], ab[2 * i]), ab[2 * i + 1]) for i in range(n)]
            maa = self._m_aa
            for r in range(n):
                v = self._e_nm[r] + sum(maa[r * n + c] * dd[c] for c in range(n))
                self._tau_solved_nm[r] = min(max(v, self._tau_lo_nm[r]), self._tau_hi_nm[r])
        if self._osqp is not None:
            self._restart_after_failure()

    def _restart_after_failure(self) -> None:
        """After a failed tick, the next solve starts afresh: primal iterate from the
        fallback's solution (0 if that is not finite or out of range), multipliers at 0,
        rho back at its configured value (a failed solve can leave the multipliers and rho
        at values OSQP never recovers from: max_iter on every later tick). Costs a few µs;
        the full set-up is :meth:`rebuild_solver`. A tick whose data were out of range was
        not sent: nothing to restart."""
        n = self.n_act
        if self.last_status == "qp_data_out_of_range":
            return
        self._failed_since_setup = True
        x = self._x_ws
        tau = np.array(self._tau_solved_nm)
        x[n:2 * n] = tau / np.array(self._tau_scale)
        with np.errstate(all="ignore"):
            m_aa = np.array(self._m_aa).reshape(n, n)
            try:
                x[:n] = (np.linalg.solve(m_aa, tau - np.array(self._e_nm))
                         / np.array(self._accel_scale))
            except np.linalg.LinAlgError:
                x[:n] = 0.0
        x[2 * n:] = 0.0
        if not np.isfinite(x).all() or np.abs(x).max() > self.qp_data_max:
            x[:] = 0.0
        self._osqp.warm_start(x=x, y=np.zeros(3 * n))
        self._osqp.update_settings(rho=self.config.osqp.rho)
