"""The tracking QP: agreement with the closed form, limits for any input, forced failures."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from control_helpers import gait, knee_plant_step
from hypothesis import given
from hypothesis import strategies as st

from exo_codmp.config import ControllerConfig, OsqpConfig
from exo_codmp.control import TrackingController, acceleration_bounds, closed_form_1dof
from exo_codmp.errors import InputError
from exo_codmp.model import LegModel

A = np.array


def random_tick(rng: np.random.Generator, n_act: int, nv: int = 2):
    q = rng.uniform(-0.3, 2.2, nv)
    qd = rng.uniform(-9, 9, nv)
    qdd_m = rng.uniform(-60, 60, nv)
    q_ref = rng.uniform(0.0, 1.5, n_act)
    qd_ref = rng.uniform(-6, 6, n_act)
    qdd_ref = rng.uniform(-80, 80, n_act)
    ti = rng.uniform(-10, 10, n_act)
    prev = rng.uniform(-18, 18, n_act)
    return q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, prev


def test_closed_form_matches_brute_force_minimisation() -> None:
    rng = np.random.default_rng(10)
    for _ in range(300):
        m = rng.uniform(0.05, 1.0)
        e = rng.uniform(-20, 20)
        d = rng.uniform(-300, 300)
        a_lo, a_hi = sorted(rng.uniform(-300, 300, 2))
        t_lo = rng.uniform(-18, 10)
        t_hi = t_lo + rng.uniform(0, 8)
        wq, wt, ws = 1.0, rng.choice([0.0, 1e-4, 1e-2]), rng.choice([1.0, 1e2])
        tau, qdd = closed_form_1dof(m, e, d, a_lo, a_hi, t_lo, t_hi, wq, wt, ws)
        grid = np.linspace(t_lo, t_hi, 20001)
        x = (grid - e) / m
        dist = np.maximum(a_lo - x, 0) + np.maximum(x - a_hi, 0)
        cost = 0.5 * wq * (x - d) ** 2 + 0.5 * wt * grid ** 2 + 0.5 * ws * dist ** 2
        best = grid[np.argmin(cost)]
        assert t_lo <= tau <= t_hi
        assert qdd == pytest.approx((tau - e) / m)
        assert abs(tau - best) <= (t_hi - t_lo) / 20000 + 1e-9


def test_acceleration_bounds() -> None:
    # far from limits: velocity bounds over one step, clipped to a_max
    assert acceleration_bounds(1.0, 0.0, 0.0, 2.0, 8.0, 1e-3, 1e-3, 300.0) == (-300.0, 300.0)
    # close to the velocity limit: the upper bound brakes within one step
    lo, hi = acceleration_bounds(1.0, 7.9, 0.0, 2.0, 8.0, 1e-3, 1e-3, 300.0)
    assert hi == pytest.approx(100.0) and lo == -300.0
    # past the upper position limit and moving on: conflict resolved, then clipped
    lo, hi = acceleration_bounds(2.5, 3.0, 0.0, 2.0, 8.0, 1e-3, 1e-3, 300.0)
    assert lo == hi == -300.0
    # a longer horizon brakes earlier
    _, hi_long = acceleration_bounds(1.9, 2.0, 0.0, 2.0, 8.0, 1e-3, 0.1, 300.0)
    assert hi_long == pytest.approx(2 * (2.0 - 1.9 - 0.2) / 0.01)


def test_qp_agrees_with_closed_form_over_random_states(knee_model: LegModel) -> None:
    # OSQP's time limit is wall time: lifted so the solve count does not depend on the load
    cfg = ControllerConfig(osqp=dataclasses.replace(OsqpConfig(), time_limit_s=1.0))
    qp = TrackingController(knee_model, cfg)
    cf = TrackingController(knee_model, cfg, solver="closed_form")
    rng = np.random.default_rng(11)
    errs = []
    for _ in range(1500):
        q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, prev = random_tick(rng, 1)
        a = qp.step(q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, tau_prev=prev)[0]
        b = cf.step(q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, tau_prev=prev)[0]
        if qp.last_status == "solved":
            errs.append(abs(a - b))
        else:  # the fallback of the 1-DoF problem is the closed form itself
            assert a == b
    assert len(errs) >= 0.97 * 1500
    assert max(errs) < 2e-3  # eps_abs = eps_rel = 1e-6: measured median ~1e-6 N·m
    assert qp.stats.ticks == 1500 and qp.stats.solved + qp.stats.fallbacks == 1500


def _accel_bounds(q, qd, q_min, q_max, qd_max, dt, horizon, a_max):
    """The soft acceleration bounds of ``docs/controller.md``, written here from the formula
    (not the package's function): velocity within ``±qd_max`` after one step, position within
    ``[q_min, q_max]`` after the horizon, a conflict replaced by its midpoint, then ±a_max."""
    lo, hi = (-qd_max - qd) / dt, (qd_max - qd) / dt
    t2 = 0.5 * horizon ** 2
    lo = max(lo, (q_min - q - qd * horizon) / t2)
    hi = min(hi, (q_max - q - qd * horizon) / t2)
    if lo > hi:
        lo = hi = 0.5 * (lo + hi)
    return float(np.clip(lo, -a_max, a_max)), float(np.clip(hi, -a_max, a_max))


def _exact_2dof(maa, e, d, ab, lo, hi, cfg):
    """The exact optimum of the 2-DoF tracking QP by enumeration (no iterative solver, no
    tolerance): the optimal slack is ``s = clip(x, a_lo, a_hi) - x``, so the QP is
    ``min_x f(x) = wq/2 |x - d|^2 + wt/2 |M x + e|^2 + ws/2 dist(x, [a_lo, a_hi])^2`` over
    ``lo <= M x + e <= hi``. On each of the 3^2 slack regions (below, inside, above) ``f``
    equals a strictly convex quadratic ``f_r >= f``; for each of the 3^2 torque active sets
    (free, at lo, at hi per joint) the equality-constrained minimiser of ``f_r`` solves one
    KKT linear system. The optimum ``x*`` is the minimiser for its own region and active set
    (``f`` is C1 and convex), so it is among the 81 candidates, and no other primal-feasible
    candidate has a lower ``f``: the feasible candidate of least ``f`` is ``x*``. Returns
    ``(tau*, f)``."""
    wq, wt, ws = cfg.w_tracking, cfg.w_torque, cfg.w_slack
    a_lo, a_hi = ab

    def f(x):
        tau = maa @ x + e
        dist = np.maximum(a_lo - x, 0.0) + np.maximum(x - a_hi, 0.0)
        return 0.5 * (wq * (x - d) @ (x - d) + wt * tau @ tau + ws * dist @ dist)

    best, best_f = None, math.inf
    for regions in itertools.product((-1, 0, 1), repeat=2):
        sel = np.array([r != 0 for r in regions], dtype=float)
        target = np.array([a_lo[i] if r < 0 else a_hi[i] for i, r in enumerate(regions)])
        h = wq * np.eye(2) + wt * maa.T @ maa + ws * np.diag(sel)
        g = -wq * d + wt * maa.T @ e - ws * sel * target
        for active in itertools.product((None, "lo", "hi"), repeat=2):
            rows = [i for i, a in enumerate(active) if a is not None]
            c = maa[rows, :]
            b = np.array([(lo if active[i] == "lo" else hi)[i] - e[i] for i in rows])
            k = len(rows)
            kkt = np.block([[h, c.T], [c, np.zeros((k, k))]])
            x = np.linalg.solve(kkt, np.concatenate([-g, b]))[:2]
            tau = maa @ x + e
            scale = 1e-9 * (1.0 + np.abs(tau))
            if np.all(tau >= lo - scale) and np.all(tau <= hi + scale):
                fx = f(x)
                if fx < best_f:
                    best, best_f = np.clip(tau, lo, hi), fx
    assert best is not None  # the box is never empty: some candidate is feasible
    return best, f


def test_two_actuated_joints_agree_with_an_independent_solver(hip_knee_model: LegModel) -> None:
    """OSQP's 2-DoF solution against the exact optimum (:func:`_exact_2dof`): inside the
    torque and rate box exactly (the controller clips), within 5e-3 N·m of the optimum's
    torque and within 1e-5 (relative) of its cost. Independent of any solver's version and
    tolerance: the oracle is a finite enumeration of linear systems. 5e-3 N·m bounds OSQP's
    error here (eps_abs = eps_rel = 1e-6 on the normalised problem); measured with OSQP
    1.1.3: max 2.1e-5 N·m and a cost gap of at most 5.4e-7 (relative) over the 60 ticks."""
    cfg = ControllerConfig(osqp=dataclasses.replace(OsqpConfig(), max_iter=4000,
                                                     time_limit_s=1.0))
    ctrl = TrackingController(hip_knee_model, cfg)
    data = hip_knee_model.create_data()
    rng = np.random.default_rng(12)
    checked = 0
    for _ in range(60):
        q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, prev = random_tick(rng, 2)
        tau = ctrl.step(q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, tau_prev=prev).copy()
        assert ctrl.last_status == "solved"
        maa = hip_knee_model.mass_matrix(data, q).copy()
        e = hip_knee_model.nonlinear_effects(data, q, qd) - ti
        d = np.clip(qdd_ref + 100 * (q_ref - q) + 20 * (qd_ref - qd), -300, 300)
        ab = np.array([_accel_bounds(q[i], qd[i], -0.05, 2.0, 8.0, 1e-3, 1e-3, 300.0)
                       for i in range(2)]).T
        step = 500 * 1e-3
        p = np.clip(prev, -18, 18)
        lo, hi = np.maximum(-18, p - step), np.minimum(18, p + step)
        assert np.all(lo <= tau) and np.all(tau <= hi)  # feasibility, checked on its own
        ref, f = _exact_2dof(maa, e, d, ab, lo, hi, cfg)
        np.testing.assert_allclose(tau, ref, atol=5e-3)
        x_ctrl = np.linalg.solve(maa, tau - e)
        x_ref = np.linalg.solve(maa, ref - e)
        assert f(x_ctrl) - f(x_ref) <= 1e-5 * max(1.0, f(x_ref))
        checked += 1
    assert checked == 60


def test_exact_2dof_oracle_against_a_brute_force_grid() -> None:
    """The enumeration oracle itself, on random problems: no point of a fine feasible grid
    has a lower cost than its optimum, and its optimum is feasible."""
    rng = np.random.default_rng(5)
    cfg = ControllerConfig()
    for _ in range(20):
        a = rng.uniform(0.05, 0.6, (2, 2))
        maa = a @ a.T + 0.05 * np.eye(2)
        e = rng.uniform(-10, 10, 2)
        d = rng.uniform(-300, 300, 2)
        ab = np.sort(rng.uniform(-300, 300, (2, 2)), axis=0)
        p = rng.uniform(-18, 18, 2)
        lo, hi = np.maximum(-18, p - 0.5), np.minimum(18, p + 0.5)
        tau, f = _exact_2dof(maa, e, d, ab, lo, hi, cfg)
        assert np.all(lo <= tau) and np.all(tau <= hi)
        g = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 81),
                                 np.linspace(lo[1], hi[1], 81)), -1).reshape(-1, 2)
        xs = np.linalg.solve(maa, (g - e).T).T
        f_opt = f(np.linalg.solve(maa, tau - e))
        assert min(f(x) for x in xs) >= f_opt - 1e-9 * max(1.0, abs(f_opt))


@pytest.mark.parametrize("solver", ["osqp", "closed_form"])
def test_closed_loop_gait_tracking(knee_model: LegModel, solver: str) -> None:
    ctrl = TrackingController(knee_model, ControllerConfig(), solver=solver)
    data = knee_model.create_data()
    q, qd = np.array([0.1, 0.1]), np.zeros(2)
    dt = 1e-3
    errs = []
    for k in range(3000):
        hip, hipd, hipdd, kr, kdr, kddr = gait(k * dt)
        q[0], qd[0] = hip, hipd
        ti = 2.0 * math.sin(3 * k * dt)
        tau = ctrl.step(q, qd, A([hipdd, 0.0]), A([kr]), A([kdr]), A([kddr]), A([ti]))[0]
        knee_plant_step(knee_model, data, q, qd, hipdd, tau, ti, dt)
        if k > 1000:
            errs.append(q[1] - kr)
    rms = float(np.sqrt(np.mean(np.square(errs))))
    assert rms < 0.02, rms  # rad
    assert ctrl.stats.non_finite == 0


def test_two_actuated_closed_loop(hip_knee_model: LegModel) -> None:
    model = hip_knee_model
    # per-joint soft limits: the hip's range differs from the knee's
    ctrl = TrackingController(model, ControllerConfig(
        q_min_rad=(-0.6, -0.05), q_max_rad=(1.2, 2.0),
        osqp=dataclasses.replace(OsqpConfig(), time_limit_s=1.0)))  # deterministic on load
    data = model.create_data()
    q, qd = np.array([0.1, 0.1]), np.zeros(2)
    dt = 1e-3
    errs = []
    for k in range(2000):
        hip, hipd, hipdd, kr, kdr, kddr = gait(k * dt)
        tau = A(ctrl.step(q, qd, None, A([hip, kr]), A([hipd, kdr]), A([hipdd, kddr]),
                          np.zeros(2)))
        qdd = model.forward_dynamics(data, q, qd, tau)
        qd += qdd * dt
        q += qd * dt
        if k > 1000:
            errs.append(q - A([hip, kr]))
    assert float(np.sqrt(np.mean(np.square(errs)))) < 0.01
    assert ctrl.stats.solved >= 0.9 * ctrl.stats.ticks


def test_rate_and_torque_limits_hold_under_a_huge_demand(knee_model: LegModel) -> None:
    # OSQP's time limit is wall time: lifted so that a loaded machine does not turn a solve
    # into a fallback (seen: 2.9999956 instead of 3.0 after a time_limit_reached)
    ctrl = TrackingController(knee_model, ControllerConfig(
        osqp=dataclasses.replace(OsqpConfig(), time_limit_s=1.0)))
    taus = []
    for _ in range(100):
        taus.append(ctrl.step(A([0.0, 0.2]), A([0.0, 0.0]), None, A([1.9]), A([0.0]), A([0.0]),
                              A([0.0]))[0])
    diffs = np.abs(np.diff([0.0, *taus]))
    assert np.all(diffs <= 0.5 + 1e-9)  # 500 N·m/s * 1 ms
    assert taus[10] == pytest.approx(5.5, abs=1e-4)  # still ramping at the rate limit
    assert max(taus) == pytest.approx(18.0) and all(abs(t) <= 18.0 for t in taus)
    # an external limit (the safety's soft start) is respected too
    t = ctrl.step(A([0.0, 0.2]), A([0.0, 0.0]), None, A([1.9]), A([0.0]), A([0.0]), A([0.0]),
                  tau_limit_nm=(3.0,))[0]
    assert t == pytest.approx(3.0)


def test_forced_solver_failure_uses_the_counted_fallback(knee_model: LegModel) -> None:
    # a generous time limit so that only max_iter can end the solve, even on a loaded machine
    cfg = ControllerConfig(osqp=dataclasses.replace(OsqpConfig(), max_iter=1, time_limit_s=1.0))
    ctrl = TrackingController(knee_model, cfg)
    ref = TrackingController(knee_model, cfg, solver="closed_form")
    rng = np.random.default_rng(13)
    for _ in range(50):
        q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, prev = random_tick(rng, 1)
        a = ctrl.step(q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, tau_prev=prev)[0]
        b = ref.step(q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, tau_prev=prev)[0]
        assert ctrl.last_fallback and not ctrl.last_ok
        assert a == b
    assert ctrl.stats.fallbacks == 50 and ctrl.stats.solved == 0
    assert ctrl.stats.status_counts == {"max_iter_reached": 50}


def test_forced_time_limit_on_two_joints(hip_knee_model: LegModel) -> None:
    cfg = ControllerConfig(osqp=dataclasses.replace(OsqpConfig(), time_limit_s=1e-9,
                                                     check_termination=1))
    ctrl = TrackingController(hip_knee_model, cfg)
    rng = np.random.default_rng(14)
    for _ in range(30):
        q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, prev = random_tick(rng, 2)
        tau = ctrl.step(q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti, tau_prev=prev)
        p = np.clip(prev, -18, 18)
        assert np.all(np.abs(tau) <= 18) and np.all(np.abs(tau - p) <= 0.5 + 1e-12)
    assert ctrl.stats.fallbacks == 30
    assert ctrl.stats.status_counts.get("time_limit_reached", 0) == 30


def test_closed_form_refuses_two_joints(hip_knee_model: LegModel) -> None:
    with pytest.raises(InputError, match="1 actuated joint"):
        TrackingController(hip_knee_model, ControllerConfig(), solver="closed_form")
    with pytest.raises(InputError, match="entries"):
        TrackingController(hip_knee_model, ControllerConfig(kp=(1.0, 2.0, 3.0)))


def test_zero_torque_weight_keeps_the_sparsity(knee_model: LegModel) -> None:
    qp = TrackingController(knee_model, ControllerConfig(w_torque=0.0))
    cf = TrackingController(knee_model, ControllerConfig(w_torque=0.0), solver="closed_form")
    args = (A([0.2, 0.8]), A([1.0, -1.0]), A([3.0, 0.0]), A([0.9]), A([0.0]), A([0.0]), A([1.0]))
    for _ in range(20):
        a = qp.step(*args)[0]
        b = cf.step(*args, tau_prev=(a,))[0]
    assert qp.last_status == "solved" and a == pytest.approx(b, abs=1e-3)


# ------------------------------------------------------------- any input, limits hold
WILD = st.one_of(st.floats(-5.0, 5.0), st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 1e30, 5e-324]))


def _vec(n: int):
    return st.lists(WILD, min_size=n, max_size=n).map(lambda v: np.array(v, dtype=float))


_CTRL: dict[tuple[str, int], TrackingController] = {}


def _controller(solver: str, n_act: int) -> TrackingController:
    key = (solver, n_act)
    if key not in _CTRL:
        act = ("knee",) if n_act == 1 else ("hip", "knee")
        _CTRL[key] = TrackingController(LegModel.from_anthropometrics(1.58, 55, actuated=act),
                                        ControllerConfig(), solver=solver)
    return _CTRL[key]


@given(case=st.sampled_from([("osqp", 1), ("closed_form", 1), ("osqp", 2)]),
       data=st.data())
def test_output_always_finite_and_within_torque_and_rate_limits(case, data) -> None:
    solver, n = case
    ctrl = _controller(solver, n)
    q, qd, qdd_m = data.draw(_vec(2)), data.draw(_vec(2)), data.draw(_vec(2))
    q_ref, qd_ref, qdd_ref, ti = (data.draw(_vec(n)) for _ in range(4))
    prev = data.draw(st.lists(st.floats(-18, 18), min_size=n, max_size=n))
    limit = data.draw(st.one_of(st.none(), st.lists(WILD, min_size=n, max_size=n)))
    tau = np.array(ctrl.step(*(x.tolist() for x in (q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti)),
                             tau_prev=prev, tau_limit_nm=limit))
    lim = np.full(n, 18.0)
    if limit is not None:
        lim = np.minimum(lim, [x if x > 0 else 0.0 for x in limit])
    assert np.all(np.isfinite(tau))
    assert np.all(np.abs(tau) <= lim + 1e-12)
    p = np.clip(prev, -lim, lim)
    assert np.all(np.abs(tau - p) <= 0.5 + 1e-12)
    finite = all(np.isfinite(x).all() for x in (q, qd, qdd_m, q_ref, qd_ref, qdd_ref, ti))
    if not finite:
        assert ctrl.last_status == "non_finite_input" and not ctrl.last_ok
