"""Benchmark: gait-phase accuracy of the streaming estimator (issue 16 items 1 and 3).

Run: ``python3 benchmarks/phase.py [--seeds 3-9] [--moore DIR]``. Prints one JSON object per
line (``name``, the figures of :func:`exo_codmp.signals.phase_metrics.phase_error_report`,
``cost_us_per_sample``):

- ``moore2015_left`` / ``moore2015_right``: the real treadmill data of Moore et al. (2015,
  ``../shared/data/moore2015``): hip flexion angle as the thigh, the belt's vertical GRF as
  the heel force, resampled onto a uniform 100 Hz grid; truth from the dataset's labelled
  heel strikes. Read here by a small loader (:func:`load_moore`), not the dataset importer.
- ``walker_steady_seedN``, ``walker_step_up_seedN`` / ``walker_step_down_seedN``: the
  bench's walker (``sim_bench.walker.Walker``) alone at 1 kHz, 60 s, stride-to-stride
  variability (cadence CV 2 %, drawn per stride), sensor noise (thigh 0.3 deg, heel
  force 5 N), cadence 0.8-1.0 Hz drawn per seed; the steps scale the cadence by 1.2 / 0.8
  at 30 s with a fast cadence response (``t_freq_s`` 0.2 s, a step within a stride; the
  bench's own walker ramps over ~3 s). Truth: the walker's phase.

Parameters of the estimator were chosen on the left leg's first 30 s of the Moore data and
walker seeds 0-2 (``--seeds 0-2``); the scored cells are the right leg (and the left leg's
second half) and seeds 3-9 (docs/phase.md).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.signals.gait_phase import GaitPhaseEstimator
from exo_codmp.signals.phase_metrics import phase_error_report, run_estimator

MOORE_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "moore2015"


def load_moore(directory: Path, leg: str, fs_hz: float = 100.0) -> dict[str, np.ndarray]:
    """Time, heel force (vertical GRF, N), thigh (hip flexion, rad) on a uniform grid, and the
    labelled heel strikes (s) of one leg (``"left"`` / ``"right"``)."""
    d = np.genfromtxt(directory / "UnpertPre_data.csv", delimiter=",", names=True)
    ev = np.genfromtxt(directory / "UnpertPre__event.csv", delimiter=",", names=True)
    side = leg.capitalize()
    t = d["time"]
    tu = np.arange(0.0, float(t[-1]), 1.0 / fs_hz)
    hs = ev["lhs" if leg == "left" else "rhs"]
    return {"t_s": tu, "heel_n": np.interp(tu, t, d[f"{side}GRF_y"]),
            "thigh_rad": np.interp(tu, t, d[f"{side}HipFlexionAngle"]),
            "strikes_s": hs[np.isfinite(hs)]}


def warp_cadence(rec: dict[str, Any], step: float, at_s: float) -> dict[str, Any]:
    """A cadence step in a real recording: after ``at_s`` the recording plays ``step`` times
    faster (its time axis compressed), resampled back onto the same uniform grid; the heel
    strikes move with it. The thigh's real stride-to-stride variation and noise stay."""
    t = rec["t_s"]
    dt = float(t[1] - t[0])

    def src_time(tn: np.ndarray) -> np.ndarray:  # new time -> original time
        return np.where(tn < at_s, tn, at_s + (tn - at_s) * step)

    t_end = at_s + (float(t[-1]) - at_s) / step
    tn = np.arange(0.0, t_end, dt)
    ts = src_time(tn)
    s = rec["strikes_s"]
    new_s = np.where(s < at_s, s, at_s + (s - at_s) / step)
    return {"t_s": tn, "heel_n": np.interp(ts, t, rec["heel_n"]),
            "thigh_rad": np.interp(ts, t, rec["thigh_rad"]), "strikes_s": new_s,
            "change_s": [at_s]}


def walker_recording(seed: int, *, step: float | None = None, duration_s: float = 60.0,
                     dt_s: float = 0.001, cv: float = 0.02) -> dict[str, Any]:
    """The bench's walker alone (no exoskeleton): thigh, heel force and its true phase."""
    from sim_bench.walker import Walker, WalkerParams

    rng = np.random.default_rng(seed)
    cad = float(rng.uniform(0.8, 1.0))
    w = Walker(WalkerParams(cadence_hz=cad, t_freq_s=0.2, hip_scale=float(rng.uniform(0.8, 1.2)),
                            adapt=False))
    n = round(duration_s / dt_s)
    t = np.arange(n) * dt_s
    hip = np.empty(n)
    heel = np.empty(n)
    phase = np.empty(n)
    strikes: list[float] = []
    scale = 1.0
    cycles = -1
    step_t = 0.5 * duration_s
    for i in range(n):
        st = w.state
        if st.cycles != cycles:  # a new stride: its own cadence (stride-to-stride variability)
            cycles = st.cycles
            if cycles > 0:
                strikes.append(float(t[i]))
            base = step if (step is not None and t[i] >= step_t) else 1.0
            scale = base * (1.0 + cv * float(rng.standard_normal()))
            w.set_cadence_scale(scale)
        if step is not None and t[i] >= step_t and abs(t[i] - step_t) < 0.5 * dt_s:
            w.set_cadence_scale(step * (1.0 + cv * float(rng.standard_normal())))
        hip[i] = w.hip()[0]
        h, toe, _, load = w.foot_truth()
        heel[i] = load * (0.5 if h and toe else 1.0 if h else 0.0)
        phase[i] = st.phase_rad % (2.0 * math.pi)
        w.advance(dt_s, float(t[i] + dt_s), 0.0)
    hip += rng.normal(0.0, math.radians(0.3), n)
    heel += rng.normal(0.0, 5.0, n)
    return {"t_s": t, "heel_n": heel, "thigh_rad": hip, "phase_rad": phase,
            "strikes_s": np.array(strikes), "cadence_hz": cad,
            "change_s": None if step is None else [step_t]}


def score(rec: dict[str, Any], period_s: float, *, from_s: float | None = None,
          **options: Any) -> dict[str, Any]:
    """The estimator run causally over the whole recording, scored on the strides from
    ``from_s`` on (all: None; then the first 3 strides are the warm-up of "steady")."""
    est = GaitPhaseEstimator(period_s, **options)
    t0 = time.perf_counter()
    ph = run_estimator(est, rec["t_s"], rec["heel_n"], rec["thigh_rad"])
    cost = (time.perf_counter() - t0) / max(len(ph), 1) * 1e6
    s = rec["strikes_s"]
    if from_s is not None:
        s = s[s >= from_s]
    rep = phase_error_report(rec["t_s"], ph, s, truth_rad=rec.get("phase_rad"),
                             change_times_s=rec.get("change_s"),
                             warmup_strides=3 if from_s is None else 0)
    rep["cost_us_per_sample"] = round(cost, 2)
    return rep


def score_runtime(rec: dict[str, Any], **options: Any) -> dict[str, Any]:
    """The control case of today's runtime: the Co-DMP reference (the bench's bundled model,
    its default phase options: heel clock + thigh portrait within a quarter cycle, the DMP
    phase locked to it) driven over the same samples with no interaction torque; the phase
    it plays, scored the same way."""
    from exo_codmp.runtime.codmp_reference import CoDMPReference
    from exo_codmp.runtime.reference import Measurements
    from sim_bench.bench_config import default_model_path

    ref = CoDMPReference.from_model_file(default_model_path(), **options)
    t, heel, thigh = rec["t_s"], rec["heel_n"], rec["thigh_rad"]
    m = Measurements(knee_rad=0.3, interaction_torque_nm=0.0)
    ref.reset(float(t[0]), m)
    out = np.empty(t.size)
    prev = float(t[0]) - float(t[1] - t[0])
    for i in range(t.size):
        m.heel_force_n = float(heel[i])
        m.hip_rad = float(thigh[i])
        ti = float(t[i])
        out[i] = ref.update(ti, ti - prev, m).phase_rad
        prev = ti
    return phase_error_report(t, out, rec["strikes_s"], truth_rad=rec.get("phase_rad"),
                              change_times_s=rec.get("change_s"))


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(v) for v in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="3-9")
    ap.add_argument("--moore", type=Path, default=MOORE_DIR)
    ap.add_argument("--control", action="store_true",
                    help="also score the filter on heel strikes alone (no thigh) and the "
                    "runtime's Co-DMP reference phase (today's combination)")
    a = ap.parse_args()
    rows: list[tuple[str, dict[str, Any]]] = []
    controls: list[tuple[str, dict[str, Any], float]] = []
    if (a.moore / "UnpertPre_data.csv").is_file():
        for leg in ("left", "right"):
            rec = load_moore(a.moore, leg)
            rows.append((f"moore2015_{leg}", score(rec, 1.3)))
            controls.append((f"moore2015_{leg}", rec, 1.3))
            if leg == "left":  # its first 30 s chose the parameters: the held-out half
                rows.append(("moore2015_left_after_30s", score(rec, 1.3, from_s=30.0)))
            for label, step in (("step_up", 1.2), ("step_down", 0.8)):
                wrec = warp_cadence(rec, step, 30.0)
                rows.append((f"moore2015_{leg}_{label}", score(wrec, 1.3)))
                controls.append((f"moore2015_{leg}_{label}", wrec, 1.3))
    for seed in _seeds(a.seeds):
        for label, step in (("steady", None), ("step_up", 1.2), ("step_down", 0.8)):
            rec = walker_recording(seed, step=step)
            rows.append((f"walker_{label}_seed{seed}", score(rec, 1.0 / rec["cadence_hz"])))
            controls.append((f"walker_{label}_seed{seed}", rec, 1.0 / rec["cadence_hz"]))
    for name, r in rows:
        print(json.dumps({"name": name, "estimator": "filter", **r}))
    if a.control:  # the control case: heel strikes alone (the thigh's contribution vanishes)
        for name, rec, per in controls:
            print(json.dumps({"name": name, "estimator": "heel_only",
                              **score(rec, per, thigh=False)}))
            print(json.dumps({"name": name, "estimator": "runtime_reference",
                              **score_runtime(rec)}))


if __name__ == "__main__":
    main()
