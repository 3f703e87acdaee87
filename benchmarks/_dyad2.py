"""A SECOND, independent synthetic dyad generator (benchmark only, never used for tuning).

Written differently from ``sim_bench.synth`` on purpose, to check that what the coupling
learns is not a property of one simulator:

- oscillators: plain Kuramoto-type phase oscillators ``theta_i' = omega_i(t) + K_i F_i
  cos(theta_i) + noise`` (no adaptive cadence state); omega_i is a random walk around a
  per-person cadence (stride 0.95-1.25 s), so the stride period varies by a few percent;
- tie: a spring-damper between the two ankles with SLACK (tension only when the ankles are
  further apart than ``slack_m``), acting along the sagittal line (no lateral geometry, no yaw);
  ankles ``x_i = A_i (sin theta_i + 0.15 sin 2 theta_i)``;
- knee: two raised-cosine bumps (stance flexion at 15 %, swing peak at 72 %) on an offset,
  plus a deflection ``c_i * F_N`` (c_i 0.01-0.03 deg/N) through a 40 ms lag (the tie pulls each knee its own way);
- control: K = 0, c = 0, and the recorded force is the tie of an independent walk.

Writes a dataset folder (format of docs/dataset-format.md) with ``force_sagittal_n`` and
``grf_pK_n`` (heel strikes), 100 Hz, 2 pairs x 3 trials; coupling grows across trials.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from exo_codmp.dataset import write_dataset

TWO_PI = 2.0 * math.pi


def _knee(u: np.ndarray) -> np.ndarray:
    def bump(c: float, w: float) -> np.ndarray:
        d = np.mod(u - c + 0.5, 1.0) - 0.5
        return np.where(np.abs(d) < w, 0.5 * (1 + np.cos(np.pi * d / w)), 0.0)
    return 5.0 + 15.0 * bump(0.15, 0.14) + 58.0 * bump(0.72, 0.22)


def _walk(rng: np.random.Generator, om: tuple[float, float], amp: tuple[float, float],
          k_ent: float, comp: tuple[float, float], dur: float, fs: float, slack: float,
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    dt = 1e-3
    n = int(dur / dt)
    th = np.array([rng.uniform(0, TWO_PI), 0.0])
    th[1] = th[0] + rng.uniform(-1.2, 1.2)
    omv = np.array(om, dtype=float)
    phase = np.zeros((2, n))
    fn = np.zeros(n)
    prev = 0.0
    for j in range(n):
        x = [amp[i] * (math.sin(th[i]) + 0.15 * math.sin(2 * th[i])) for i in range(2)]
        d = x[0] - x[1]
        dd = (d - prev) / dt if j else 0.0
        prev = d
        ext = abs(d) - slack
        f = max(0.0, 2000.0 * ext + 40.0 * dd * math.copysign(1.0, d)) if ext > 0 else 0.0
        fsag = f * math.copysign(1.0, d)  # pulls ankle 1 back, ankle 2 forward
        fn[j] = fsag
        phase[:, j] = th
        for i, sgn in ((0, -1.0), (1, 1.0)):
            dxdth = amp[i] * (math.cos(th[i]) + 0.3 * math.cos(2 * th[i]))
            th[i] += dt * (omv[i] + k_ent * sgn * fsag * dxdth) + rng.normal(0, 0.004)
            omv[i] += rng.normal(0, 0.012) * math.sqrt(dt) * om[i] - dt * 0.2 * (omv[i] - om[i])
    t = np.arange(n) * dt
    ts = np.arange(int(dur * fs)) / fs
    ph = np.array([np.interp(ts, t, phase[i]) for i in range(2)])
    fs_ = np.interp(ts, t, fn)
    lag = math.exp(-1.0 / (fs * 0.04))
    knees = []
    for i, sgn in ((0, -1.0), (1, 1.0)):
        defl = np.zeros(ts.size)
        for j in range(1, ts.size):
            defl[j] = lag * defl[j - 1] + (1 - lag) * sgn * comp[i] * fs_[j - 1]
        knees.append(_knee(np.mod(ph[i] / TWO_PI, 1.0)) + defl)
    return ts, np.array(knees), np.vstack([fs_, ph])


def write_dyad2(out: str | Path, seed: int, informative: bool) -> Path:
    rng = np.random.default_rng(seed + 1000)
    parts = []
    trials = []
    for pair in (1, 2):
        periods = rng.uniform(0.95, 1.25, 2)
        comp = rng.uniform(0.01, 0.03, 2)
        amp = rng.uniform(0.25, 0.33, 2)
        for role, tied in (("P1", "R"), ("P2", "L")):
            parts.append({"id": f"{pair}{role[1]}", "pair": pair, "role": role, "tied_leg": tied})
        for k in (1, 2, 3):
            om = tuple(TWO_PI / p for p in 0.5 * (periods + periods.mean() * (k - 1)) / (
                0.5 * (1 + (k - 1))))
            k_ent = 0.004 * k if informative else 0.0
            c = tuple(comp) if informative else (0.0, 0.0)
            ts, knees, extra = _walk(rng, om, tuple(amp), k_ent, c, 12.0, 100.0, 0.05)
            force = extra[0]
            if not informative:
                _t2, _k2, extra2 = _walk(rng, om, tuple(amp), 0.0, (0.0, 0.0), 12.0, 100.0, 0.05)
                force = extra2[0]
            cols = {"time_s": ts, "knee_p1_deg": knees[0] + rng.normal(0, 0.1, ts.size),
                    "knee_p2_deg": knees[1] + rng.normal(0, 0.1, ts.size),
                    "force_sagittal_n": force + rng.normal(0, 0.5, ts.size)}
            for i in (0, 1):
                u = np.mod(extra[1 + i] / TWO_PI, 1.0)
                cols[f"grf_p{i + 1}_n"] = np.where(u < 0.6, 600.0, 0.0) + rng.normal(0, 2, ts.size)
            trials.append({"pair": pair, "trial": k, "file": f"pair{pair}_trial{k}.csv",
                           "columns": cols})
    write_dataset(out, name=f"dyad2 seed {seed} {'informative' if informative else 'control'}",
                  participants=parts, trials=trials)
    return Path(out)
