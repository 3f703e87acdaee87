"""The bench's configuration: the controller settings it runs, its bundled model, its
RuntimeConfig.

Every tuning constant of ``exo-codmp bench`` is a field of :class:`BenchSettings` (a frozen
dataclass; :data:`BENCH` holds the values the bench uses, documented in docs/bench.md, "The
bench's controller settings"). Regenerate the bundled model with
``python3 -m sim_bench.bench_config --make-default-model``.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from exo_codmp.errors import InputError

__all__ = ["BENCH", "BENCH_GAINS", "BENCH_ILC", "DEFAULT_MODEL", "BenchSettings",
           "bench_runtime_config", "default_model_path", "fit_synthetic_model"]

_HERE = Path(__file__).resolve().parent
#: Bundled model: ``exo-codmp synth`` (1 pair, 3 trials, seed 0) fitted with ``--method paper``.
DEFAULT_MODEL = _HERE / "default_model.json"


@dataclasses.dataclass(frozen=True)
class BenchSettings:
    """The constants the bench tunes its controller and its scoring with (SI units).

    Tracking gains: the QP models the exoskeleton link alone (the wearer enters through the
    measured cuff torque), so its acceleration gains are high: with M ~ 0.044 kg m^2,
    ``kp_1_s2`` 3000 1/s^2 is ~130 N m/rad.

    ILC gains for the exoskeleton (Eqs. 15-16), measured on the 60 s scenarios
    (docs/runtime.md): the dyad's (Q 0.9, L 0.1, c 0.1) leave the interaction torque at 52 %
    of its start (nominal, last 5 / first 5 cycles); Q 0.95, L 0.2: 21 %, but 16 cycles to
    recover from the +20 % cadence change; Q 0.95, L 0.5, c 0.3: about 10 % and 10 cycles
    (L 0.8 diverges). ``ilc_transient_change`` 0.015 de-weights the ILC update of a stride
    that differs from the one before by more than ~1.5 % (the transient of a cadence change
    does not repeat) and ``ilc_cadence_scaled`` learns the part of the coupling along the knee
    curve's curvature scaled with the cadence: with the thigh-IMU phase the +20 % cadence
    change recovers in 3 cycles instead of 7 (seeds 2-6). On a wearer whose strides vary by
    more than ~1.5 % from one to the next, raise ``ilc_transient_change``.

    ``ilc_harmonics`` 10: the ILC's feedforward keeps harmonics 0-10 of the gait cycle (a
    low-pass Q-filter). Without it, on a fast, soft walker with a large knee and hip range
    (1.05 Hz, 1.1 rad, 35 N m/rad, hip x1.2) the table grows a bin-to-bin (25th-harmonic)
    pattern in stance that reaches ``ilc_bound`` (+-60 N in alternate bins) and the tracking
    error grows from 1.5 deg (15-30 s) to 2.7 deg (45-60 s); with it, 1.29 deg from 15 s on
    and the interaction torque at 4 % of its start instead of 43 %. Chosen on the tuning
    population (seed 1), scored on another (seed 2): docs/bench.md, "A population of
    wearers".
    """

    #: Tracking QP position gain (1/s^2) and velocity gain (1/s).
    kp_1_s2: float = 3000.0
    kd_1_s: float = 110.0
    #: ILC options of the Co-DMP reference (``CoDMPReference`` keywords).
    ilc_Q: float = 0.95
    ilc_L: float = 0.5
    ilc_c: float = 0.3
    ilc_transient_change: float = 0.015
    ilc_cadence_scaled: bool = True
    ilc_harmonics: int | None = 10
    #: Cuff lever arm (m) of the reference's interaction input.
    lever_arm_m: float = 0.15
    #: Safety monitor: interaction torque limit (N m) and IMU timeout (s).
    interaction_max_nm: float = 60.0
    imu_timeout_s: float = 0.02
    #: Scoring: a tick slower than ``stall_s`` (s) is a stall (a VM preemption); the misses of
    #: the ``stall_shadow_ticks`` ticks after it are attributed to it.
    stall_s: float = 10e-3
    stall_shadow_ticks: int = 100
    #: Two-process runs: the udp_multicast group the controller and the bench share.
    udp_multicast_group: str = "239.74.163.2"
    #: The progress line on stderr: one update per this many wall-clock seconds.
    progress_period_s: float = 1.0

    def ilc_options(self) -> dict[str, Any]:
        """The reference's ILC keyword options."""
        out: dict[str, Any] = {"ilc_Q": self.ilc_Q, "ilc_L": self.ilc_L, "ilc_c": self.ilc_c,
                               "ilc_transient_change": self.ilc_transient_change,
                               "ilc_cadence_scaled": self.ilc_cadence_scaled}
        if self.ilc_harmonics is not None:
            out["ilc_harmonics"] = self.ilc_harmonics
        return out


#: The settings ``exo-codmp bench`` runs with.
BENCH = BenchSettings()
#: :data:`BENCH`'s tracking gains and ILC options as keyword dicts (for scripts and docs).
BENCH_GAINS = {"kp": BENCH.kp_1_s2, "kd": BENCH.kd_1_s}
BENCH_ILC = BENCH.ilc_options()


def default_model_path() -> Path:
    """The bundled model (fitted on a synthetic dataset); regenerated into a cache if the
    bundled file cannot be loaded (e.g. after a model-format change)."""
    from exo_codmp.evaluation import load_model

    try:
        load_model(DEFAULT_MODEL)
        return DEFAULT_MODEL
    except InputError:
        pass
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "exo_codmp"
    target = cache / "bench_default_model.json"
    try:
        load_model(target)
        return target
    except InputError:
        pass
    fit_synthetic_model(target)
    return target


def fit_synthetic_model(target: Path, *, seed: int = 0, pairs: int = 1, trials: int = 3,
                        method: str = "paper") -> Path:
    """Synthesise a dyad dataset, fit it, copy its ``model.json`` to ``target``."""
    from exo_codmp._atomic import atomic_write_bytes
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation import EvalConfig, evaluate_dataset, write_evaluation
    from sim_bench.synth import SynthConfig, write_synth

    with tempfile.TemporaryDirectory(prefix="exo_codmp_model_") as tmp:
        ds_dir = Path(tmp) / "dataset"
        write_synth(ds_dir, SynthConfig(pairs=pairs, trials=trials, seed=seed))
        ds = load_dataset(ds_dir)
        res = evaluate_dataset(ds, EvalConfig(method=method), label="synthetic")
        out = write_evaluation(res, ds, Path(tmp) / "fit", plots=False)
        atomic_write_bytes(target, (out / "model.json").read_bytes())
    return target


def bench_runtime_config(scenario: Any, model_path: Path, workdir: Path,
                         *, interface: str = "virtual", channel: str = "",
                         settings: BenchSettings | None = None) -> Any:
    """The RuntimeConfig the bench runs: devices from the scenario, an exo-only leg model,
    the controller tuned by ``settings`` (default :data:`BENCH`)."""
    if settings is None:
        settings = BENCH
    from exo_codmp.config import ControllerConfig, LegModelConfig, SafetyConfig
    from exo_codmp.model import winter_segments
    from exo_codmp.runtime.config import (
        ActuatorConfig,
        BusConfig,
        ReferenceConfig,
        RuntimeConfig,
        SensorsConfig,
    )
    from exo_codmp.runtime.exo_model import exo_only_urdf

    pl = scenario.plant
    seg = winter_segments(pl.height_m, pl.body_mass_kg)
    urdf = workdir / "exo_only.urdf"
    urdf.write_text(exo_only_urdf(
        thigh_length_m=seg.thigh.length_m, link_mass_kg=pl.exo_link_mass_kg,
        link_com_m=pl.exo_link_com_m, link_inertia_kgm2=pl.exo_link_inertia_kgm2,
        armature_kgm2=pl.rotor_inertia_kgm2 * pl.gear_ratio ** 2))
    dt = scenario.dt_s
    dev = scenario.devices
    return RuntimeConfig(
        rate_hz=1.0 / dt,
        realtime=True,
        bus=BusConfig(interface=interface, channel=channel or None),
        actuator=ActuatorConfig(profile=dev.actuator, motor_id=dev.motor_id),
        sensors=SensorsConfig(interaction=dev.interaction, foot=dev.foot, imu=dev.imu),
        reference=ReferenceConfig(generator="codmp", model=str(model_path),
                                  lever_arm_m=settings.lever_arm_m, interaction_sign=1,
                                  options=settings.ilc_options()),
        model=LegModelConfig(urdf=str(urdf)),
        controller=ControllerConfig(dt_s=dt, kp=(settings.kp_1_s2,), kd=(settings.kd_1_s,),
                                    solver="closed_form"),
        safety=SafetyConfig(dt_s=dt, interaction_max_nm=(settings.interaction_max_nm,),
                            imu_timeout_s=settings.imu_timeout_s if dev.imu else None),
    )


if __name__ == "__main__":
    if sys.argv[1:] == ["--make-default-model"]:
        fit_synthetic_model(DEFAULT_MODEL)
        DEFAULT_MODEL.chmod(0o644)
        sys.exit(0)
    sys.exit(2)
