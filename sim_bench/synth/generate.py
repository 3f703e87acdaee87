"""The synthetic three-legged dataset: participants, trials, ground truth, writing.

:func:`synthesize` is pure (a :class:`SynthConfig` in, arrays out, deterministic for the seed);
:func:`write_synth` writes the dataset with :func:`exo_codmp.dataset.write_dataset` (format
version 1, ``docs/dataset-format.md``) plus ``ground_truth.json`` beside ``dataset.toml``.

Design (see :mod:`sim_bench.synth.dyad` for the dynamics)
--------------------------------------------------------
- Participants: pair 1 = ids "11" (P1, tied R) and "12" (P2, tied L), pair 2 = "21" and "22",
  with the sex, age, height, mass and dominant leg of the paper's Table I; further pairs get ids
  "K1"/"K2" with heights 155-185 cm drawn from the seed.
- A walker's preferred stride period is ``1.12 s * sqrt(height / 1.60 m)`` times a personal
  factor (+/- 4 %); the ankle's half excursion ``0.19 * height``; knee offset 2-6 deg, range
  54-62 deg; knee deflection by the cable 0.05-0.12 deg/N.
- Learning across trials ``k = 1, 2, ...``: the preferred cadences move toward the pair's mean
  by ``0.5**(k-1)``, the initial phase offset shrinks by ``0.5**(k-1)``, the stride-to-stride
  cadence noise by ``0.4 + 0.6 * 0.5**(k-1)`` and the coupling gains grow by ``k``; the RMS
  interaction force therefore falls from trial 1 to 3.
- ``cadence_change``: P1 of pair ``min(2, pairs)`` changes cadence by +15 % half-way through
  trial ``min(2, trials)`` (the paper's Fig. 6a, pair 2 trial 2).
- ``force_spike``: a stumble jerks the cable during the third gait cycle of P1 of pair 1 in
  trial ``min(3, trials)`` (the paper's Fig. 4, pair 1 trial 3); it shows in the force, not in
  the gait.
- Channels per trial CSV: ``time_s`` (nominal ``fs_hz``, jittered +/- 5 % of a period),
  ``knee_p1_deg``, ``knee_p2_deg`` (400 CPR encoder in quadrature: 0.225 deg steps),
  ``force_n`` (load-cell tension, >= 0), ``yaw_deg`` (IMU yaw of the cable; ``yaw0_deg`` in
  dataset.toml is its value with the legs parallel), ``heel_pK_n``, ``mtp1_pK_n``, ``mtp4_pK_n``,
  ``toe_pK_n`` (smart shoes of the tied feet, N).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from exo_codmp.output_contract import OutputClaim
from sim_bench.synth.dyad import TrialEvents, TrialSim, WalkerParams, simulate_trial

__all__ = [
    "GROUND_TRUTH_FILE",
    "GROUND_TRUTH_VERSION",
    "TABLE_I",
    "SynthConfig",
    "SynthDataset",
    "synthesize",
    "write_synth",
]

GROUND_TRUTH_FILE = "ground_truth.json"
GROUND_TRUTH_VERSION = 1

#: The paper's Table I: (pair, id, role, sex, age, height_cm, mass_kg, dominant, tied).
TABLE_I: tuple[tuple[int, str, str, str, int, float, float, str, str], ...] = (
    (1, "11", "P1", "F", 27, 158.0, 55.0, "R", "R"),
    (1, "12", "P2", "F", 25, 165.0, 58.0, "R", "L"),
    (2, "21", "P1", "F", 28, 159.0, 56.0, "R", "R"),
    (2, "22", "P2", "F", 27, 158.0, 58.0, "R", "L"),
)


@dataclass(frozen=True)
class SynthConfig:
    """What to synthesise. ``fs_hz`` 100 Hz and 12 s trials (a 10 m walk, about 10 strides)."""

    pairs: int = 2
    trials: int = 3
    seed: int = 0
    fs_hz: float = 100.0
    duration_s: float = 12.0
    cadence_change: bool = False
    force_spike: bool = False
    name: str = "synthetic three-legged walking"

    def __post_init__(self) -> None:
        if not (isinstance(self.pairs, int) and 1 <= self.pairs <= 9):
            raise ValueError("pairs must be an integer in 1..9")
        if not (isinstance(self.trials, int) and 1 <= self.trials <= 20):
            raise ValueError("trials must be an integer in 1..20")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError("seed must be a non-negative integer")
        if not (20.0 <= self.fs_hz <= 1000.0):
            raise ValueError("fs_hz must be in [20, 1000]")
        if not (4.0 <= self.duration_s <= 600.0):
            raise ValueError("duration_s must be in [4, 600] s")


@dataclass
class SynthDataset:
    """The in-memory result of :func:`synthesize`."""

    config: SynthConfig
    participants: list[dict[str, Any]]
    trials: list[dict[str, Any]]           # keys pair, trial, file, yaw0_deg, columns, notes
    sims: dict[tuple[int, int], TrialSim]
    ground_truth: dict[str, Any]


@dataclass(frozen=True)
class _Person:
    pair: int
    id: str
    role: str
    sex: str
    age: int
    height_cm: float
    mass_kg: float
    dominant: str
    tied: str
    omega: float
    knee_offset: float
    knee_range: float
    gamma: float
    kappa: float


def _people(cfg: SynthConfig, rng: np.random.Generator) -> list[_Person]:
    rows = [r for r in TABLE_I if r[0] <= cfg.pairs]
    for pair in range(3, cfg.pairs + 1):
        for role, tied in (("P1", "R"), ("P2", "L")):
            h = float(np.round(rng.uniform(155.0, 185.0)))
            m = float(np.round(22.0 * (h / 100.0) ** 2 * rng.uniform(0.9, 1.15)))
            rows.append((pair, f"{pair}{role[1]}", role, str(rng.choice(["F", "M"])),
                         int(rng.integers(20, 40)), h, m, "R", tied))
    out = []
    for pair, pid, role, sex, age, h, m, dom, tied in rows:
        period = 1.12 * math.sqrt(h / 160.0) * (1.0 + rng.uniform(-0.04, 0.04))
        out.append(_Person(
            pair=pair, id=pid, role=role, sex=sex, age=age, height_cm=h, mass_kg=m,
            dominant=dom, tied=tied, omega=2.0 * math.pi / period,
            knee_offset=float(rng.uniform(2.0, 6.0)), knee_range=float(rng.uniform(54.0, 62.0)),
            gamma=float(rng.uniform(0.05, 0.12)), kappa=float(rng.uniform(0.025, 0.04)),
        ))
    return out


def _walker(p: _Person, omega: float, kappa: float, phase0: float) -> WalkerParams:
    return WalkerParams(
        mass_kg=p.mass_kg, omega_rad_s=omega, half_excursion_m=0.19 * p.height_cm / 100.0,
        knee_offset_deg=p.knee_offset, knee_range_deg=p.knee_range, kappa=kappa,
        eta=0.5 * kappa, gamma_deg_per_n=p.gamma, phase0_rad=phase0,
    )


def _r(x: np.ndarray, nd: int) -> list[float]:
    return [float(v) for v in np.round(x, nd)]


def synthesize(cfg: SynthConfig) -> SynthDataset:
    """Simulate every trial of every pair; deterministic for ``cfg`` (in particular its seed)."""
    rng = np.random.default_rng(cfg.seed)
    people = _people(cfg, rng)
    participants = [
        {"id": p.id, "pair": p.pair, "role": p.role, "tied_leg": p.tied, "sex": p.sex,
         "age": p.age, "height_cm": p.height_cm, "mass_kg": p.mass_kg,
         "dominant_leg": p.dominant}
        for p in people
    ]
    trials: list[dict[str, Any]] = []
    sims: dict[tuple[int, int], TrialSim] = {}
    gt_trials: list[dict[str, Any]] = []
    for pair in range(1, cfg.pairs + 1):
        p1, p2 = (next(p for p in people if p.pair == pair and p.role == r) for r in ("P1", "P2"))
        mean_om = 0.5 * (p1.omega + p2.omega)
        offset1 = float(rng.uniform(0.5, 0.8)) * float(rng.choice([-1.0, 1.0]))
        for k in range(1, cfg.trials + 1):
            shrink = 0.5 ** (k - 1)
            grow = 1.0 + 1.0 * (k - 1)
            ph1 = float(rng.uniform(0.0, 2.0 * math.pi))
            ph2 = ph1 - offset1 * shrink
            w1 = _walker(p1, mean_om + (p1.omega - mean_om) * shrink, p1.kappa * grow, ph1)
            w2 = _walker(p2, mean_om + (p2.omega - mean_om) * shrink, p2.kappa * grow, ph2)
            ev_kw: dict[str, float] = {}
            if cfg.cadence_change and pair == min(2, cfg.pairs) and k == min(2, cfg.trials):
                ev_kw["cadence_change_s"] = 0.5 * cfg.duration_s
            if cfg.force_spike and pair == 1 and k == min(3, cfg.trials):
                # During P1's third cycle: 2.3 cycles after P1's first heel strike.
                first_hs = ((-ph1) % (2.0 * math.pi)) / w1.omega_rad_s
                ev_kw["spike_s"] = first_hs + 2.3 * 2.0 * math.pi / w1.omega_rad_s
            events = TrialEvents(**ev_kw)
            yaw0 = float(np.round(rng.uniform(-20.0, 20.0), 1))
            sim = simulate_trial((w1, w2), duration_s=cfg.duration_s, fs_hz=cfg.fs_hz,
                                 rng=rng, events=events, yaw0_deg=yaw0,
                                 cadence_noise=0.015 * (0.4 + 0.6 * shrink))
            sims[(pair, k)] = sim
            cols: dict[str, np.ndarray] = {
                "time_s": sim.time_s,
                "knee_p1_deg": sim.knee_deg["P1"],
                "knee_p2_deg": sim.knee_deg["P2"],
                "force_n": sim.force_n,
                "yaw_deg": sim.yaw_deg,
            }
            for role in ("P1", "P2"):
                kk = role[1]
                for ch in ("heel", "mtp1", "mtp4", "toe"):
                    cols[f"{ch}_p{kk}_n"] = sim.shoe_n[role][ch]
            notes = []
            if "cadence_change_s" in ev_kw:
                notes.append(f"P1 cadence +15 % at {ev_kw['cadence_change_s']:.2f} s")
            if "spike_s" in ev_kw:
                notes.append(f"force spike (stumble) at {ev_kw['spike_s']:.2f} s")
            fname = f"pair{pair}_trial{k}.csv"
            trials.append({"pair": pair, "trial": k, "file": fname, "yaw0_deg": yaw0,
                           "columns": cols, "notes": "; ".join(notes) or None})
            gt_trials.append({
                "pair": pair, "trial": k, "file": fname, "yaw0_deg": yaw0,
                "events": {"cadence_change_s": events.cadence_change_s,
                           "cadence_step": events.cadence_step if events.cadence_change_s
                           is not None else None,
                           "spike_s": events.spike_s},
                "walkers": {"P1": asdict(w1), "P2": asdict(w2)},
                "time_s": _r(sim.time_s, 6),
                "force_true_n": _r(sim.force_true_n, 4),
                "force_sagittal_true_n": _r(sim.force_sagittal_true_n, 4),
                "force_sagittal_rms_n": float(np.sqrt(np.mean(sim.force_sagittal_true_n**2))),
                "participants": {
                    role: {
                        "heel_strikes_s": _r(sim.heel_strikes_s[role], 6),
                        "phase_rad": _r(sim.phase_rad[role], 5),
                        "freq_hz": _r(sim.freq_hz[role], 5),
                        "knee_true_deg": _r(sim.knee_true_deg[role], 4),
                    }
                    for role in ("P1", "P2")
                },
            })
    gt = {"format": "exo-codmp/synth-ground-truth", "version": GROUND_TRUTH_VERSION,
          "config": asdict(cfg), "trials": gt_trials}
    return SynthDataset(cfg, participants, trials, sims, gt)


def write_synth(out: str | os.PathLike[str] | OutputClaim, cfg: SynthConfig) -> SynthDataset:
    """Synthesise and write the dataset folder ``out`` (atomically) with its ground truth.

    ``out`` is a path (claimed as command ``synth``: absent, empty or an earlier ``synth``
    output) or a claim (:func:`exo_codmp.output_contract.claim_output`).
    """
    from exo_codmp.dataset import write_dataset
    from exo_codmp.output_contract import as_claim, output_dir

    ds = synthesize(cfg)
    gt_text = json.dumps(ds.ground_truth, separators=(",", ":")) + "\n"
    trials = []
    for tr in ds.trials:
        d = dict(tr)
        if d.get("notes") is None:
            d.pop("notes", None)
        d["comments"] = (f"synthetic, sim_bench.synth, seed {cfg.seed}",)
        trials.append(d)
    claim = as_claim(out, command="synth")
    meta = {"generator": "sim_bench.synth", "seed": cfg.seed, "fs_hz": cfg.fs_hz,
            "duration_s": cfg.duration_s, "cadence_change": cfg.cadence_change,
            "force_spike": cfg.force_spike, "ground_truth": GROUND_TRUTH_FILE}
    # The dataset and its ground truth appear together or not at all.
    with output_dir(claim) as tmp:
        write_dataset(tmp, name=cfg.name, participants=ds.participants, trials=trials,
                      description="Synthetic three-legged walking (sim_bench.synth); "
                      "true phases, cadences, heel strikes and noiseless knees in "
                      f"{GROUND_TRUTH_FILE}.", metadata=meta, float_format="%.7g")
        (tmp / GROUND_TRUTH_FILE).write_text(gt_text, encoding="utf-8")
    return ds
