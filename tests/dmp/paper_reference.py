"""An independent re-implementation of the paper's Algorithm 1, for tests only.

Written from the paper's Sections III-IV (Eqs. 2-17) and the interpretation choices stated
once in docs/formulation.md ("Where the paper is silent"); it does NOT import
``exo_codmp.dmp``: its own basis (Eq. 5), batch regression (Eqs. 4, 7), per-basis RLS
(Eqs. 8-10 as printed: every kernel, every sample, no freeze, no bound on P), its own ILC
(Eqs. 15-17) and its own integrator: classical RK4 of Eqs. 11-14 over each sample step, with
the phase advancing continuously inside the step (Eq. 6) and the force terms C, C_dot held
over the step. The package instead uses the exact zero-order-hold discretisation with the
forcing at the step's midpoint, so the two differ by the integration scheme only.

Inputs are one trial's arrays as the evaluation protocol hands them to the learner (uniform
time, knees, causally filtered sagittal force, gait cycles [start, end)).
"""

from __future__ import annotations

import math

import numpy as np

TAU_2PI = 2.0 * math.pi


def _psi(phase: float, m: int) -> np.ndarray:
    """Eq. 5 with c_i evenly spaced over [0, 2 pi) and h_i = m."""
    c = TAU_2PI * np.arange(m) / m
    return np.exp(m * (np.cos(phase - c) - 1.0))


def _wrap(x: float) -> float:
    return (x + math.pi) % TAU_2PI - math.pi


class _Participant:
    def __init__(self, y: np.ndarray, cycles: list[tuple[int, int]], dt: float,
                 alpha: float, beta: float, m: int, memory_cycles: float) -> None:
        self.y, self.cycles, self.dt = y, cycles, dt
        self.alpha, self.beta, self.m, self.mem = alpha, beta, m, memory_cycles
        s0, e0 = cycles[0]
        n0c = e0 - s0
        demo = y[s0:e0]
        self.tau = n0c * dt / TAU_2PI            # Eq. 6: 2 pi per period
        self.g = float(demo.mean())              # anchor: the mean (Section III-A)
        # Eq. 7 on the first cycle (periodic central differences), Eq. 4 per basis (lwr)
        yp, ym = np.roll(demo, -1), np.roll(demo, 1)
        yd = (yp - ym) / (2 * dt)
        ydd = (yp - 2 * demo + ym) / dt**2
        fg = self.tau**2 * ydd - alpha * (beta * (self.g - demo) - self.tau * yd)
        ph = TAU_2PI * np.arange(n0c) / n0c
        psi = np.array([_psi(p, m) for p in ph])          # (n0c, m)
        self.w = (fg @ psi) / psi.sum(axis=0)             # r = 1
        self.P = np.ones(m)                               # P_i,0 = 1
        self.last_phase: float | None = None
        # free-running phase from the first heel strike of cycle 1 (Eq. 6, tau fixed)
        n = y.size
        self.s1 = cycles[1][0]
        self.phase = np.full(n, np.nan)
        idx0 = np.arange(s0, e0)
        self.phase[idx0] = TAU_2PI * (idx0 - s0) / n0c
        if self.s1 > e0:
            gap = np.arange(e0, self.s1)
            self.phase[gap] = (TAU_2PI * (gap - s0) / n0c) % TAU_2PI
        later = np.arange(self.s1, n)
        self.phase[later] = ((later - self.s1) * dt / self.tau) % TAU_2PI
        self.n0 = self.s1 - 1
        self.state = (float(y[self.n0]), self.tau * (y[self.n0] - y[self.n0 - 1]) / dt)

    def rls(self, k: int) -> None:
        """Eqs. 8-10 with sample k (its f_goal needs y[k +- 1])."""
        y, dt, tau = self.y, self.dt, self.tau
        ph = float(self.phase[k])
        if self.last_phase is None:
            lam = 1.0
        else:
            lam = math.exp(-abs(_wrap(ph - self.last_phase)) / (TAU_2PI * self.mem))
        self.last_phase = ph
        yd = (y[k + 1] - y[k - 1]) / (2 * dt)
        ydd = (y[k + 1] - 2 * y[k] + y[k - 1]) / dt**2
        fg = tau**2 * ydd - self.alpha * (self.beta * (self.g - y[k]) - tau * yd)
        psi = _psi(ph, self.m)
        e = fg - self.w                                            # Eq. 10 (r = 1)
        self.P = (self.P - self.P**2 / (lam / psi + self.P)) / lam  # Eq. 9 as printed
        self.w = self.w + psi * self.P * e                         # Eq. 8

    def step(self, n: int, c_term: float, c_dot: float, c1: float, c2: float) -> float:
        """RK4 of Eqs. 11-12 from sample n-1 to n; returns y[n]."""
        tau, a, b, g, dt = self.tau, self.alpha, self.beta, self.g, self.dt
        ph0 = float(self.phase[n - 1])
        w = self.w

        def f(t: float) -> float:
            p = _psi(ph0 + t / tau, self.m)
            return float(p @ w / p.sum())

        def rhs(t: float, yy: float, zz: float) -> tuple[float, float]:
            return ((zz + c1 * c_term) / tau,
                    (a * (b * (g - yy) - zz) + f(t) + c2 * c_dot) / tau)

        yy, zz = self.state
        k1 = rhs(0.0, yy, zz)
        k2 = rhs(dt / 2, yy + dt / 2 * k1[0], zz + dt / 2 * k1[1])
        k3 = rhs(dt / 2, yy + dt / 2 * k2[0], zz + dt / 2 * k2[1])
        k4 = rhs(dt, yy + dt * k3[0], zz + dt * k3[1])
        yy += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        zz += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        self.state = (yy, zz)
        return yy


def paper_algorithm1(t: np.ndarray, y1: np.ndarray, y2: np.ndarray, force: np.ndarray | None,
                     cycles1: list[tuple[int, int]], cycles2: list[tuple[int, int]], *,
                     Q: float = 0.9, L: float = 0.1, c: float = 0.1, c1: float = 1.0,
                     c2: float = 0.0, alpha: float = 8.0, beta: float = 2.0, m: int = 25,
                     n_bins: int = 50, memory_cycles: float = 2.0,
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Causal Co-DMP outputs of both participants (NaN outside cycles 2..)."""
    dt = float(t[1] - t[0])
    n = t.size
    parts = [_Participant(y, cy, dt, alpha, beta, m, memory_cycles)
             for y, cy in ((y1, cycles1), (y2, cycles2))]
    e = np.zeros(n) if force is None else -np.asarray(force, dtype=float)   # Eq. 17
    # ILC (Eqs. 15-16) on participant 1's gait cycles, F_c per phase bin
    fc = np.zeros(n_bins)
    ends = {en: k for k, (_s, en) in enumerate(cycles1)}
    p1 = parts[0]

    def binned_error(k: int) -> np.ndarray:
        s, en = cycles1[k]
        idx = np.arange(s, en)
        ph = TAU_2PI * (idx - s) / (en - s) if k == 0 else p1.phase[idx] % TAU_2PI
        b = np.minimum((ph / TAU_2PI * n_bins).astype(int), n_bins - 1)
        sums = np.bincount(b, weights=e[idx], minlength=n_bins)
        cnt = np.bincount(b, minlength=n_bins)
        have = np.flatnonzero(cnt > 0)
        mean = np.zeros(n_bins)
        mean[have] = sums[have] / cnt[have]
        if have.size < n_bins:  # empty bins: circular interpolation between neighbours
            mean = np.interp(np.arange(n_bins), have, mean[have], period=n_bins)
        return mean

    def read(ph: float) -> float:
        x = (ph % TAU_2PI) / TAU_2PI * n_bins - 0.5
        j = math.floor(x)
        a = x - j
        return (1 - a) * fc[j % n_bins] + a * fc[(j + 1) % n_bins]

    out = [np.full(n, np.nan), np.full(n, np.nan)]
    c_prev = 0.0
    for step in range(1, n):
        if step in ends:  # a cycle of participant 1 ended at step - 1: Eq. 16
            fc = Q * (fc + L * binned_error(ends[step]))
        ph1 = p1.phase[step - 1]
        ff = read(float(ph1)) if np.isfinite(ph1) else 0.0
        c12 = c * e[step - 1] + ff if force is not None else 0.0     # Eq. 15
        c_dot = (c12 - c_prev) / dt if step >= 2 else 0.0
        c_prev = c12
        for sign, part, o in zip((1.0, -1.0), parts, out, strict=True):
            if step <= part.n0:
                continue
            k = step - 2
            if k >= part.s1:
                part.rls(k)
            o[step] = part.step(step, sign * c12, sign * c_dot, c1, c2)
    for part, o in zip(parts, out, strict=True):
        mask = np.zeros(n, bool)
        for s, en in part.cycles[1:]:
            mask[s:en] = True
        o[~mask] = np.nan
    return out[0], out[1]
