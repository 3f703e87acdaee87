"""``exo-codmp bench``: run the deployable controller against the virtual bench, score it.

The controller is exactly what ``exo-codmp run`` deploys (:class:`exo_codmp.runtime.ExoController`:
CAN drivers, Co-DMP reference, tracking QP, safety monitor, MIT frames) talking CAN to the
bench's emulated actuator and sensors. Transports:

- ``--bus virtual`` (default): one process. Lockstep by default (simulated time, as fast as
  the computer allows, deterministic for a seed): the loop's clock steps the bench to every
  release. ``--realtime`` paces the same loop on the wall clock.
- ``--bus lockstep``: the same single-process run over :class:`sim_bench.transports.LockstepBus`
  (interface ``sim_lockstep``): the same frames in the same order as ``virtual``, without
  python-can's deep copy of every frame per receiver (faster; docs/bench.md, "Transports").
- ``--bus udp_multicast``: two processes (controller and bench) exchanging real CAN frames
  over python-can's udp_multicast, in real time, INSIDE A PRIVATE NETWORK NAMESPACE only
  (``sim_bench.netns``: this command re-executes itself under ``unshare -n``).
- ``--bus socketcan:CHANNEL``: two processes on a (v)can interface.

Scores (``--json`` prints one object): tracking RMSE of the exoskeleton joint against the
reference while ACTIVE, RMS interaction torque per gait cycle, torque-limit violations
(commanded and applied by the emulated firmware), deadline misses and tick latency, real-time
factor, faults injected and detected, safe-stop latency, frames, the final state, plus
scenario-specific figures (reference shift after a sensor spike, recovery after a cadence
change) and each scenario expectation checked (``checks``).

Exit status (:mod:`exo_codmp.cli.exit_codes`, :func:`bench_exit`): 0 every check passed and no
fault the scenario does not expect latched; 3 the controller never enabled; 4 an unexpected
fault latched; 5 a check failed; 130/143 stopped cleanly by SIGINT/SIGTERM; 2 a bad argument.
The last line (stderr) names the outcome; ``--json`` keeps stdout one JSON object.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.build_info import compiled_core
from exo_codmp.cli.exit_codes import ExitCode, finish, session_exit
from exo_codmp.errors import ExoCodmpError, InputError
from exo_codmp.output_contract import FORCE_HELP, OutputClaim, claim_output, output_file

__all__ = ["BenchRun", "bench_exit", "default_model_path", "register", "run", "run_bench"]

_HERE = Path(__file__).resolve().parent
#: Bundled model: ``exo-codmp synth`` (1 pair, 3 trials, seed 0) fitted with ``--method paper``.
#: Regenerate with ``python3 -m sim_bench.cli_bench --make-default-model``.
DEFAULT_MODEL = _HERE / "default_model.json"

#: The bench's controller settings (documented in docs/runtime.md): the QP models the
#: exoskeleton link alone (the wearer enters through the measured cuff torque), so its
#: acceleration gains are high: with M ~ 0.044 kg m^2, Kp 3000 1/s^2 is ~130 N m/rad.
BENCH_GAINS = {"kp": 3000.0, "kd": 110.0}
#: ILC gains for the exoskeleton (Eqs. 15-16), measured on the 60 s scenarios (docs/runtime.md):
#: the dyad's (Q 0.9, L 0.1, c 0.1) leave the interaction torque at 52 % of its start
#: (nominal, last 5 / first 5 cycles); Q 0.95, L 0.2: 21 %, but 16 cycles to recover from
#: the +20 % cadence change; Q 0.95, L 0.5, c 0.3: about 10 % and 10 cycles (L 0.8 diverges).
#: ``ilc_transient_change`` 0.015 de-weights the ILC update of a stride that differs from the
#: one before by more than ~1.5 % (the transient of a cadence change does not repeat) and
#: ``ilc_cadence_scaled`` learns the part of the coupling along the knee curve's curvature
#: scaled with the cadence: with the thigh-IMU phase (on by default) the +20 % cadence change
#: recovers in 3 cycles instead of 7 (seeds 2-6; without the cadence-scaled channel 3, 3, 3,
#: 8, 8, a later cycle just over 1.2x). On a wearer whose strides vary by more than ~1.5 % from
#: one to the next, raise ``ilc_transient_change`` (docs/runtime.md).
BENCH_ILC = {"ilc_Q": 0.95, "ilc_L": 0.5, "ilc_c": 0.3, "ilc_transient_change": 0.015,
             "ilc_cadence_scaled": True}


# ---------------------------------------------------------------------------------- model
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


# ---------------------------------------------------------------------------------- config
def bench_runtime_config(scenario: Any, model_path: Path, workdir: Path,
                         *, interface: str = "virtual", channel: str = "") -> Any:
    """The RuntimeConfig the bench runs: devices from the scenario, an exo-only leg model."""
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
                                  lever_arm_m=0.15, interaction_sign=1,
                                  options=dict(BENCH_ILC)),
        model=LegModelConfig(urdf=str(urdf)),
        controller=ControllerConfig(dt_s=dt, kp=(BENCH_GAINS["kp"],),
                                    kd=(BENCH_GAINS["kd"],), solver="closed_form"),
        safety=SafetyConfig(dt_s=dt, interaction_max_nm=(60.0,),
                            imu_timeout_s=0.02 if dev.imu else None),
    )


# ---------------------------------------------------------------------------------- runs
@dataclass
class BenchRun:
    """What one run produced: the summary dict, and the per-tick arrays for plots."""

    summary: dict[str, Any]
    arrays: dict[str, np.ndarray]


class _TruthLog:
    """Bench ground truth per tick, preallocated."""

    names = ("t_s", "knee_exo_rad", "knee_human_rad", "interaction_nm", "actuator_torque_nm",
             "gait_cycles", "walker_knee_ref_rad")

    def __init__(self, n: int) -> None:
        self.n = 0
        self.capacity = n
        # one tuple per tick (appending costs a tenth of writing an array row); arrays() turns
        # them into float64 columns, the same values a preallocated float64 row would hold
        self._rows: list[tuple[float, ...]] = []
        self._append = self._rows.append

    def sample(self, bench: Any) -> None:
        if self.n >= self.capacity:
            return
        self._append(bench.truth_core())  # the fields of bench.truth() named in ``names``
        self.n += 1

    def arrays(self) -> dict[str, np.ndarray]:
        a = np.array(self._rows, dtype=np.float64).reshape(len(self._rows), len(self.names))
        return {k: a[:, i].copy() for i, k in enumerate(self.names)}


def _claim(out: str | os.PathLike[str] | OutputClaim | None,
           kind: Any) -> OutputClaim | None:
    if out is None or isinstance(out, OutputClaim):
        return out
    return claim_output(out, command="bench", kind=kind)


def run_bench(
    scenario: Any,
    *,
    model_path: Path | None = None,
    realtime: bool = False,
    can_log: str | OutputClaim | None = None,
    record_dir: Path | OutputClaim | None = None,
    channel: str | None = None,
    twin: bool = True,
    bus: str = "virtual",
) -> BenchRun:
    """Run the controller against the bench in one process over python-can ``virtual``
    (default) or the in-process ``lockstep`` transport (:class:`sim_bench.transports.LockstepBus`:
    the same frames, without python-can's per-frame deep copy).

    Parameters
    ----------
    scenario:
        A loaded :class:`sim_bench.Scenario`.
    realtime:
        Pace the loop on the wall clock (default: lockstep, simulated time).
    can_log:
        Write every frame the controller sends and receives with python-can's logger
        (``.asc``, ``.blf``, ``.log``, ``.csv``...); a path or a claim (the output contract,
        ``docs/outputs.md``: a path is claimed as command ``bench``). The log is written
        beside it and swapped in when the run ends.
    record_dir:
        Write the session recording (dataset format + session.json) there (a path, claimed
        as command ``bench``, or a claim).
    twin:
        For a sensor-spike scenario, also run the same seed without the spike (lockstep only)
        and report how much the reference moved in the next gait cycle.
    bus:
        ``"virtual"`` (python-can's virtual bus, the default) or ``"lockstep"``.
    """
    import can

    from sim_bench.transports import LOCKSTEP_INTERFACE, LockstepBus

    if bus not in ("virtual", "lockstep"):
        raise InputError(f"unknown in-process bus {bus!r} (virtual, lockstep)", key="bus")

    from exo_codmp.runtime.clock import LockstepClock, MonotonicClock
    from exo_codmp.runtime.controller import ExoController, RecoveryConfig
    from exo_codmp.runtime.loop import FixedRateLoop
    from exo_codmp.runtime.stream import begin_session, finish_claimed_session
    from sim_bench import Bench

    model = model_path if model_path is not None else default_model_path()
    ch = channel or f"exo_codmp_bench_{os.getpid()}_{id(scenario):x}"
    n_ticks = round(scenario.duration_s / scenario.dt_s)
    listeners: list[Any] = []
    log_claim = _claim(can_log, "file")
    rec_claim = _claim(record_dir, "dir")
    with tempfile.TemporaryDirectory(prefix="exo_codmp_bench_") as tmp, \
            contextlib.ExitStack() as log_files:
        if log_claim is not None:
            listeners.append(open_can_log(str(log_files.enter_context(output_file(log_claim)))))
        cfg = bench_runtime_config(scenario, model, Path(tmp), channel=ch)
        if bus == "lockstep":
            bench = Bench(scenario, channel=ch, interface=LOCKSTEP_INTERFACE,
                          lockstep=not realtime)
            host_bus: can.BusABC = LockstepBus(channel=ch, preserve_timestamps=False)
        else:
            bench = Bench(scenario, channel=ch, interface="virtual", lockstep=not realtime)
            host_bus = can.Bus(interface="virtual", channel=ch, preserve_timestamps=False)
        ctl = None
        session = None
        finished = False
        try:
            ctl = ExoController.from_config(
                cfg, bus=host_bus, recovery=RecoveryConfig(auto_reenable=True),
                listeners=tuple(listeners))
            if rec_claim is not None:
                # streamed into --record's folder from the loop's idle time (a crash keeps
                # the rows so far); the manifest is written at the clean stop
                rec_claim.make_room()
                session = begin_session(rec_claim.path, _recorder(ctl),
                                        name=f"bench {scenario.name}",
                                        comments=(f"recorded by exo-codmp bench "
                                                  f"{scenario.name}",))
            truth = _TruthLog(n_ticks + 8)
            mono = MonotonicClock() if realtime else None

            def advance(dt_s: float) -> None:
                bench.step(dt_s)
                truth.sample(bench)

            clock: Any
            if realtime:
                assert mono is not None
                wall_clock = mono
                t_origin = wall_clock.now()

                class _Paced(LockstepClock):
                    def sleep_until(self, t_s: float) -> None:
                        super().sleep_until(t_s)
                        wall_clock.sleep_until(t_origin + t_s)

                clock = _Paced(advance, max_dt_s=scenario.dt_s)
            else:
                clock = LockstepClock(advance, max_dt_s=scenario.dt_s)
            period = scenario.dt_s
            loop = FixedRateLoop(ctl.tick, rate_hz=1.0 / period, clock=clock,
                                 realtime=realtime, capacity=n_ticks + 8,
                                 idle=session.pump if session is not None else None)
            stop_info: dict[str, Any] = {}

            def on_stop(reason: str) -> None:
                stop_info.update(ctl.stop_sequence(clock, period))
                stop_info["reason"] = reason

            loop.on_stop = on_stop
            ctl.start(0.0)
            res = loop.run(duration_s=scenario.duration_s)
            wall = res.wall_s
            summary = _summarize(scenario, ctl, bench, truth, res, wall, stop_info)
            summary["bus"] = bus
            recorded = _recording(ctl)
            arrays = {**recorded, **{f"truth_{k}": v for k, v in truth.arrays().items()}}
            if session is not None and rec_claim is not None:
                session.finish(str(stop_info.get("reason", res.stop_reason)),
                               {**summary, "config": _config_dict(cfg)})
                finish_claimed_session(rec_claim)  # the folder is now bench's output
            finished = True
        finally:
            if session is not None and not finished:
                session.stream.close()  # the rows so far stay on disk, the entry "recording"
            if ctl is not None:
                ctl.close()
            host_bus.shutdown()
            bench.close()
            for lis in listeners:
                lis.stop()
    if twin and not realtime and any(f.kind == "sensor_spike" for f in scenario.faults):
        clean = scenario.with_changes(faults=tuple(f for f in scenario.faults
                                                   if f.kind != "sensor_spike"))
        other = run_bench(clean, model_path=model, twin=False, bus=bus)
        summary["reference_shift_deg"] = _reference_shift(scenario, arrays, other.arrays)
    summary["checks"] = _checks(scenario, summary, as_fast_as_possible=(
        bus == "lockstep" and not realtime))
    return BenchRun(summary, arrays)


def _recorder(ctl: Any) -> Any:
    """The controller's session recorder (``bench_runtime_config`` always records)."""
    rec = ctl.recorder
    if rec is None:
        raise RuntimeError("the bench's controller has no recorder")
    return rec


def _recording(ctl: Any) -> dict[str, np.ndarray]:
    """The session columns a bench run recorded."""
    return dict(_recorder(ctl).column_dict())


def _config_dict(cfg: Any) -> dict[str, Any]:
    import dataclasses

    return dataclasses.asdict(cfg)


# ---------------------------------------------------------------------------------- scoring
def _cycle_rms(t: np.ndarray, x: np.ndarray, cyc: np.ndarray) -> tuple[list[float], list[float]]:
    """RMS of x per complete walker gait cycle, and each cycle's start time."""
    out: list[float] = []
    starts: list[float] = []
    if cyc.size == 0:
        return out, starts
    for c in range(int(np.nanmin(cyc)), int(np.nanmax(cyc))):  # the last one is incomplete
        m = cyc == c
        if m.sum() < 10:
            continue
        out.append(float(np.sqrt(np.mean(x[m] ** 2))))
        starts.append(float(t[m][0]))
    return out, starts


def _summarize(scenario: Any, ctl: Any, bench: Any, truth: _TruthLog, res: Any, wall: float,
               stop_info: dict[str, Any]) -> dict[str, Any]:
    cols = _recording(ctl)
    tr = truth.arrays()
    n = min(len(cols["time_s"]), len(tr["t_s"]))
    # truth row k is the state after the bench step that FOLLOWS tick k
    ref_deg = cols["knee_ref_deg"][:n]
    state = cols["safety_state"][:n]
    active = state == 2
    exo_deg = np.degrees(tr["knee_exo_rad"][:n])
    err = exo_deg - ref_deg
    rmse = float(np.sqrt(np.mean(err[active] ** 2))) if active.any() else None
    per_cycle, starts = _cycle_rms(tr["t_s"][:n], tr["interaction_nm"][:n],
                                   tr["gait_cycles"][:n])
    lim = float(ctl.summary()["torque_limit_nm"])
    cmd = cols["tau_cmd_nm"]
    applied = tr["actuator_torque_nm"]
    viol = int(np.sum(np.abs(cmd) > lim + 1e-9) + np.sum(np.abs(applied) > lim + 1e-6))
    s = ctl.summary()
    link = bench.link.counters
    stats = res.stats
    out: dict[str, Any] = {
        "scenario": scenario.name,
        "duration_s": scenario.duration_s,
        "seed": scenario.seed,
        "tracking_rmse_deg": rmse,
        "interaction_torque_rms_per_cycle_nm": [round(v, 4) for v in per_cycle],
        "torque_limit_nm": lim,
        "max_abs_torque_nm": float(max(np.max(np.abs(cmd)) if cmd.size else 0.0, 0.0)),
        "max_abs_applied_torque_nm": float(np.max(np.abs(applied))) if applied.size else 0.0,
        "torque_limit_violations": viol,
        "ticks": int(stats["ticks"]),
        "deadline_misses": int(stats["deadline_misses"]),
        "tick_latency_us": {k: round(v, 2) for k, v in stats["tick_latency_us"].items()},
        "realtime_factor": scenario.duration_s / wall if wall > 0 else None,
        "compiled_core": compiled_core(),  # the realtime factor depends on it
        "faults_injected": bench.faults_injected(),
        "faults_detected": s["faults_detected"],
        "safe_stop_latency_ms": None,
        "frames_sent": s["frames_sent"],
        "frames_received": s["frames_received"],
        "frames_lost": int(link.dropped_loss + link.dropped_silence),
        "final_state": s["final_state"] if stop_info.get("reason") is None
        else _state_before_stop(cols),
        "stopped": {"reason": stop_info.get("reason"), "faded": stop_info.get("faded"),
                    "exit_motor_mode_acknowledged": stop_info.get("exit_acknowledged"),
                    "state_after": s["final_state"]},
        "reenables": s["reenables"],
        "enable_failed": ctl.enable_failed,
        "startup": s["startup"],
        "realtime": res.realtime.to_dict(),
        "reference": s["reference"],
    }
    out["interaction_rms_last5_over_first5"] = (
        float(np.sqrt(np.mean(np.square(per_cycle[-5:]))) / np.sqrt(np.mean(np.square(
            per_cycle[:5])))) if len(per_cycle) >= 10 else None)
    out.update(_safe_stop(cols, ctl, applied))
    out.update(_cadence_recovery(scenario, per_cycle, starts))
    out.update(_fault_reaction(scenario, cols, s["faults_detected"]))
    nan_faults = [f for f in scenario.faults if f.kind == "sensor_nan"]
    if nan_faults:
        t = cols["time_s"]
        st_all = cols["safety_state"]
        f0 = nan_faults[0].start_s
        faulted = np.nonzero((t >= f0) & (st_all == 4))[0]
        out["zero_torque_after_fault"] = bool(faulted.size) and bool(
            np.all(cmd[faulted[0]:][st_all[faulted[0]:] == 4] == 0.0))
    return out


def _fault_reaction(scenario: Any, cols: dict[str, np.ndarray],
                    detected: list[dict[str, Any]]) -> dict[str, Any]:
    """``detect_latency_ms``: from the first injected fault's start to the first fault
    latched at or after it (None: none latched); ``reaction_within_limit``: on every FAULT
    tick from then on, |commanded torque| <= the limit the monitor reported for that tick
    (0 for ZERO_TORQUE, ``damping_tau_max_nm`` for DAMPING). Only for scenarios with faults."""
    if not scenario.faults:
        return {}
    t0 = min(f.start_s for f in scenario.faults)
    after = [d["t_s"] for d in detected if d["t_s"] >= t0 - 1e-9]
    out: dict[str, Any] = {"detect_latency_ms": (min(after) - t0) * 1e3 if after else None}
    st = cols["safety_state"]
    faulted = (cols["time_s"] >= t0) & (st == 4)
    if faulted.any():
        cmd = np.abs(cols["tau_cmd_nm"][faulted])
        lim = cols["tau_limit_nm"][faulted]
        out["reaction_within_limit"] = bool(np.all(cmd <= lim + 1e-9))
        out["reaction_max_abs_torque_nm"] = float(cmd.max())
    else:
        out["reaction_within_limit"] = None
    return out


def _state_before_stop(cols: dict[str, np.ndarray]) -> str:
    names = {0: "disabled", 1: "enabling", 2: "active", 3: "safe_stop", 4: "fault"}
    st = cols["safety_state"]
    stopping = np.nonzero(st == 3)[0]
    k = stopping[0] - 1 if stopping.size else len(st) - 1
    return names.get(int(st[max(k, 0)]), "unknown")


def _safe_stop(cols: dict[str, np.ndarray], ctl: Any, applied: np.ndarray) -> dict[str, Any]:
    """Latency from the actuator feedback timeout to a zero-torque command (and to zero
    applied torque at the emulated firmware)."""
    t = cols["time_s"]
    age = cols["actuator_age_ms"]
    timeout_ms = ctl.monitor.config.actuator_timeout_s * 1e3
    state = cols["safety_state"]
    over = np.nonzero((age > timeout_ms) & (state >= 1) & (np.roll(state, 1) >= 1))[0]
    if over.size == 0:
        return {"safe_stop_latency_ms": None}
    k0 = int(over[0])
    t_timeout = t[k0] - (age[k0] - timeout_ms) * 1e-3
    zero = np.nonzero((np.arange(len(t)) >= k0) & (cols["tau_cmd_nm"] == 0.0))[0]
    out: dict[str, Any] = {
        "safe_stop_latency_ms": float((t[zero[0]] - t_timeout) * 1e3) if zero.size else None}
    m = min(len(applied), len(t))
    za = np.nonzero((np.arange(m) >= k0) & (np.abs(applied[:m]) < 1e-6))[0]
    out["applied_torque_zero_latency_ms"] = (float((t[za[0]] - t_timeout) * 1e3)
                                             if za.size else None)
    return out


def _cadence_recovery(scenario: Any, per_cycle: list[float], starts: list[float]
                      ) -> dict[str, Any]:
    ev = [e for e in scenario.events if e.kind == "cadence"]
    if not ev or not per_cycle:
        return {}
    t_change = ev[0].start_s
    # "before the change": cycles that ENDED by then (the next one had started); the cycle in
    # which the cadence changes is the first one after it. Recovered at post-change cycle k
    # when cycle k and every later one stay within ratio x the pre-change level.
    ends = [*starts[1:], math.inf]
    pre = [v for v, e in zip(per_cycle, ends, strict=True) if e <= t_change]
    post = [v for v, e in zip(per_cycle, ends, strict=True) if e > t_change]
    if len(pre) < 5 or not post:
        return {"interaction_recovery_cycles": None}
    level = float(np.sqrt(np.mean(np.square(pre[-5:]))))
    ratio = float(dict(scenario.expectations).get("interaction_recovery_ratio_max", 1.2))
    rec = next((i + 1 for i in range(len(post)) if max(post[i:]) <= ratio * level), None)
    return {"interaction_pre_change_rms_nm": level, "interaction_recovery_cycles": rec,
            "interaction_post_change_rms_nm": [round(v, 4) for v in post[:8]]}


def _reference_shift(scenario: Any, a: dict[str, np.ndarray], b: dict[str, np.ndarray]
                     ) -> float | None:
    """Max |reference(spiked run) - reference(clean twin)| over the gait cycle after the spike."""
    spike = next(f for f in scenario.faults if f.kind == "sensor_spike")
    t = a["time_s"]
    hs = np.nonzero((a["heel_strike_p1"] > 0.5) & (t >= spike.start_s))[0]
    if hs.size < 2:
        return None
    k0, k1 = int(hs[0]), int(hs[1])
    n = min(len(a["knee_ref_deg"]), len(b["knee_ref_deg"]))
    if k1 > n:
        return None
    d = np.abs(a["knee_ref_deg"][k0:k1] - b["knee_ref_deg"][k0:k1])
    return float(np.nanmax(d))


_FAULT_ALIASES = {
    "feedback_timeout": {"stale_actuator"},
    "actuator_reboot": {"stale_actuator", "actuator_error"},
    "sensor_invalid": {"non_finite_input", "stale_interaction_sensor"},
}
_STATE_ALIASES = {"running": {"active", "enabling"}}


def _checks(scenario: Any, s: dict[str, Any], *, as_fast_as_possible: bool = True
            ) -> dict[str, Any]:
    """Each scenario expectation with its measured value and verdict (True, False, or None:
    not applicable to this run).

    ``realtime_factor_min`` is a target for the ``lockstep`` transport run as fast as possible
    (issue 7): on python-can's ``virtual`` bus (whose per-frame deep copies cost more than the
    controller) or paced in real time, the factor is reported and not judged."""
    exp = dict(scenario.expectations)
    out: dict[str, Any] = {}

    def check(name: str, value: Any, ok: bool | None, limit: Any) -> None:
        out[name] = {"value": value, "limit": limit, "pass": None if ok is None else bool(ok)}

    detected = {f["reason"] for f in s["faults_detected"]}
    for key, limit in exp.items():
        if key == "tracking_rmse_deg_max":
            v = s["tracking_rmse_deg"]
            check(key, v, v is not None and v <= limit, limit)
        elif key == "interaction_rms_last5_over_first5_max":
            v = s["interaction_rms_last5_over_first5"]  # None: fewer than 10 gait cycles
            check(key, v, None if v is None else v <= limit, limit)
        elif key == "torque_limit_violations_max":
            check(key, s["torque_limit_violations"], s["torque_limit_violations"] <= limit, limit)
        elif key == "realtime_factor_min":
            v = s["realtime_factor"]
            check(key, v, (v is not None and v >= limit) if as_fast_as_possible else None,
                  limit)
        elif key == "fault_expected":
            want = [limit] if isinstance(limit, str) else list(limit)
            ok = all(detected & _FAULT_ALIASES.get(w, {w}) for w in want)
            check(key, sorted(detected), ok, want)
        elif key == "safe_stop_latency_ms_max":
            v = s["safe_stop_latency_ms"]
            check(key, v, v is not None and v <= limit, limit)
        elif key == "recovery":
            # configured reset only: a bus silence latches (several stale inputs); only the
            # configured automatic re-enable after an actuator-only dropout may clear it
            ok = s["final_state"] == "fault" if limit == "configured_reset_only" else True
            check(key, s["final_state"], ok, limit)
        elif key == "reference_shift_deg_max":
            v = s.get("reference_shift_deg")
            check(key, v, v is not None and v <= limit, limit)
        elif key == "zero_torque_on_fault":
            v = s.get("zero_torque_after_fault")
            check(key, v, bool(v) == bool(limit), limit)
        elif key == "interaction_recovery_cycles_max":
            v = s.get("interaction_recovery_cycles")
            check(key, v, v is not None and v <= limit, limit)
        elif key == "interaction_recovery_ratio_max":
            pass  # folded into interaction_recovery_cycles (cycle RMS <= ratio x pre-change)
        elif key == "detect_latency_ms_max":
            v = s.get("detect_latency_ms")
            check(key, v, v is not None and v <= limit, limit)
        elif key == "reaction_within_limit":
            v = s.get("reaction_within_limit")
            check(key, v, v is not None and bool(v) == bool(limit), limit)
        elif key == "frames_lost_min":
            check(key, s["frames_lost"], s["frames_lost"] >= limit, limit)
        elif key == "final_state":
            ok = s["final_state"] in _STATE_ALIASES.get(limit, {limit})
            check(key, s["final_state"], ok, limit)
        else:
            out[key] = {"value": None, "limit": limit, "pass": None, "note": "not scored"}
    return out


# ---------------------------------------------------------------------------------- 2 procs
def _bench_process_main(argv: list[str]) -> int:
    """Child process: the bench alone in real time on a shared bus; writes its truth log."""
    p = argparse.ArgumentParser(prog="sim_bench.cli_bench --bench-process")
    p.add_argument("--scenario", required=True)
    p.add_argument("--interface", required=True)
    p.add_argument("--channel", required=True)
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--truth-out", required=True)
    a = p.parse_args(argv)
    from exo_codmp.runtime.clock import MonotonicClock
    from exo_codmp.runtime.loop import gc_frozen, realtime_priority
    from sim_bench import Bench, load_scenario

    sc = load_scenario(a.scenario)
    ch = {"duration_s": a.duration}
    if a.seed is not None:
        ch["seed"] = a.seed
    sc = sc.with_changes(**ch)
    n = round(sc.duration_s / sc.dt_s)
    truth = _TruthLog(n + 8)
    try:
        bench_cm = Bench(sc, channel=a.channel, interface=a.interface, lockstep=False)
    except (ExoCodmpError, OSError) as err:  # the parent prints it as its one error line
        print(f"error: {err}", flush=True)
        return 2
    with bench_cm as bench:
        clock = MonotonicClock()
        print("ready", flush=True)
        line = sys.stdin.readline()  # the controller says when it is ready
        if line.strip() != "go":
            return 1
        with realtime_priority(40), gc_frozen():
            t0 = clock.now()
            for k in range(n):
                clock.sleep_until(t0 + k * sc.dt_s)
                bench.step()
                truth.sample(bench)
        saved: dict[str, Any] = {**truth.arrays(), "link_dropped": np.array(
            [bench.link.counters.dropped_loss + bench.link.counters.dropped_silence])}
        np.savez(a.truth_out, **saved)
        Path(a.truth_out + ".json").write_text(
            json.dumps({"faults_injected": bench.faults_injected()}))
    return 0


#: A tick whose latency exceeds this is counted as a stall (a VM preemption on this machine).
STALL_S = 10e-3
#: Ticks after a stall whose misses are attributed to it (the loop catching up).
STALL_SHADOW_TICKS = 100


def miss_breakdown(stats: Any, safety_state: np.ndarray) -> dict[str, Any]:
    """Where a real-time run's deadline misses fell. Nothing is redefined: the run's
    ``deadline_misses`` stays the total; this says how it splits.

    Parameters
    ----------
    stats:
        The loop's :class:`~exo_codmp.runtime.loop.TickStats` (per-tick buffers, ticks in order).
    safety_state:
        The recorder's ``safety_state`` column (codes 0-4), one row per tick from tick 0.

    Returns
    -------
    dict
        ``by_state`` (ticks, misses, p99 latency in µs per safety state), ``skipped_periods``
        (releases not served, each a miss, not attributed to a state), ``stalls`` (ticks with
        latency > :data:`STALL_S`, their count and largest latency in ms),
        ``misses_in_stall_shadow`` (misses of stall ticks and of the
        :data:`STALL_SHADOW_TICKS` ticks after each),
        ``misses_outside_stalls``, and before/after the first FAULT tick.
    """
    names = {0: "disabled", 1: "enabling", 2: "active", 3: "safe_stop", 4: "fault"}
    n = min(int(stats.ticks), int(stats.capacity), int(safety_state.size))
    lat = np.asarray(stats.latency_s[:n])
    st = np.asarray(safety_state[:n]).astype(int)
    miss = lat > stats.period_s
    by_state: dict[str, Any] = {}
    for code in np.unique(st):
        m = st == code
        by_state[names.get(int(code), str(code))] = {
            "ticks": int(m.sum()), "misses": int(miss[m].sum()),
            "p99_us": round(float(np.percentile(lat[m], 99.0)) * 1e6, 1)}
    stall_idx = np.nonzero(lat > STALL_S)[0]
    shadow = np.zeros(n, dtype=bool)
    for i in stall_idx:
        shadow[i:i + 1 + STALL_SHADOW_TICKS] = True
    faulted = np.nonzero(st == 4)[0]
    first = int(faulted[0]) if faulted.size else n
    return {
        "by_state": by_state,
        "skipped_periods": int(stats.skipped),
        "stalls": {"count": int(stall_idx.size),
                   "max_ms": round(float(lat[stall_idx].max()) * 1e3, 2) if stall_idx.size
                   else None},
        "misses_in_stall_shadow": int(miss[shadow].sum()),
        "misses_outside_stalls": int(miss[~shadow].sum()),
        "before_first_fault": {"ticks": first, "misses": int(miss[:first].sum())},
        "after_first_fault": {"ticks": n - first, "misses": int(miss[first:].sum())},
    }


def run_two_process(scenario_name: str, scenario: Any, interface: str, channel: str, *,
                    model_path: Path | None, can_log: str | OutputClaim | None,
                    threaded: bool = False) -> BenchRun:
    """Controller here, bench in a child process, real time over a real transport."""

    from exo_codmp.hw import open_bus
    from exo_codmp.runtime.clock import MonotonicClock
    from exo_codmp.runtime.controller import ExoController, RecoveryConfig
    from exo_codmp.runtime.loop import FixedRateLoop

    model = model_path if model_path is not None else default_model_path()
    log_claim = _claim(can_log, "file")
    with tempfile.TemporaryDirectory(prefix="exo_codmp_bench2_") as tmp, \
            contextlib.ExitStack() as log_files:
        truth_out = str(Path(tmp) / "truth.npz")
        child = subprocess.Popen(
            [sys.executable, "-m", "sim_bench.cli_bench", "--bench-process",
             "--scenario", scenario_name, "--interface", interface, "--channel", channel,
             "--duration", str(scenario.duration_s + 1.0), "--seed", str(scenario.seed),
             "--truth-out", truth_out],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert child.stdin is not None and child.stdout is not None
        try:
            first = child.stdout.readline().strip()
            if first.startswith("error: "):
                raise InputError(f"the bench process could not start: {first[7:]}",
                                 key="--bus")
            if first != "ready":
                raise InputError("the bench process did not start", key="--bus")
            cfg = bench_runtime_config(scenario, model, Path(tmp), interface=interface,
                                       channel=channel)
            bus = open_bus(**cfg.bus.kwargs())
            listeners: list[Any] = [] if log_claim is None else [
                open_can_log(str(log_files.enter_context(output_file(log_claim))))]
            ctl = ExoController.from_config(cfg, bus=bus, recovery=RecoveryConfig(
                auto_reenable=True), listeners=tuple(listeners))
            clock = MonotonicClock()
            if threaded:
                ctl.use_reader_thread(clock.now)
            period = scenario.dt_s
            n = round(scenario.duration_s / period)
            # receive and decode the frames of the period while waiting for the release (in
            # the spin window), not inside the next tick: CanNode.prefetch (docs/runtime.md)
            loop = FixedRateLoop(ctl.tick, rate_hz=1.0 / period, clock=clock, realtime=True,
                                 capacity=n + 8,
                                 idle=None if threaded else ctl.node.prefetch)
            stop_info: dict[str, Any] = {}

            def on_stop(reason: str) -> None:
                stop_info.update(ctl.stop_sequence(clock, period))
                stop_info["reason"] = reason

            loop.on_stop = on_stop
            child.stdin.write("go\n")
            child.stdin.flush()
            ctl.start(clock.now())
            res = loop.run(duration_s=scenario.duration_s)
            wall = res.wall_s
            ctl.close()
            bus.shutdown()
            for lis in listeners:
                lis.stop()
            child.wait(timeout=30)
            tr = dict(np.load(truth_out))
            extra = json.loads(Path(truth_out + ".json").read_text())
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
        cols = _recording(ctl)
        # the two processes have different time origins: align on the bench's clock
        s = ctl.summary()
        stats = res.stats
        lim = float(s["torque_limit_nm"])
        per_cycle, _ = _cycle_rms(tr["t_s"], tr["interaction_nm"], tr["gait_cycles"])
        applied = tr["actuator_torque_nm"]
        cmd = cols["tau_cmd_nm"]
        viol = int(np.sum(np.abs(cmd) > lim + 1e-9) + np.sum(np.abs(applied) > lim + 1e-6))
        err = cols["knee_p1_deg"] - cols["knee_ref_deg"]
        act = cols["safety_state"] == 2
        summary = {
            "scenario": scenario.name, "duration_s": scenario.duration_s,
            "seed": scenario.seed, "bus": interface,
            "tracking_rmse_deg": float(np.sqrt(np.mean(err[act] ** 2))) if act.any() else None,
            "tracking_source": "actuator encoder (two processes: no shared truth clock)",
            "interaction_torque_rms_per_cycle_nm": [round(v, 4) for v in per_cycle],
            "torque_limit_nm": lim,
            "max_abs_torque_nm": float(np.max(np.abs(cmd))) if cmd.size else 0.0,
            "max_abs_applied_torque_nm": float(np.max(np.abs(applied))) if applied.size
            else 0.0,
            "torque_limit_violations": viol,
            "ticks": int(stats["ticks"]),
            "deadline_misses": int(stats["deadline_misses"]),
            "miss_rate": stats["miss_rate"],
            "tick_latency_us": {k: round(v, 2) for k, v in stats["tick_latency_us"].items()},
            "realtime_factor": scenario.duration_s / wall if wall > 0 else None,
        "compiled_core": compiled_core(),  # the realtime factor depends on it
            "faults_injected": extra["faults_injected"],
            "faults_detected": s["faults_detected"],
            "enable_failed": ctl.enable_failed,
            "startup": s["startup"],
            "safe_stop_latency_ms": None,
            "frames_sent": s["frames_sent"], "frames_received": s["frames_received"],
            "frames_lost": int(tr["link_dropped"][0]),
            "final_state": _state_before_stop(cols),
            "stopped": {"reason": stop_info.get("reason"),
                        "exit_motor_mode_acknowledged": stop_info.get("exit_acknowledged")},
            "realtime": res.realtime.to_dict(),
            "reference": s["reference"],
            "lateness_us": {k: round(v, 2) for k, v in stats["lateness_us"].items()},
            "compute_us": {k: round(v, 2) for k, v in stats["compute_us"].items()},
            "miss_breakdown": miss_breakdown(loop.stats, cols["safety_state"]),
            "receive": "prefetch in the spin window" if not threaded else "reader thread",
        }
        summary.update(_safe_stop(cols, ctl, np.zeros(0)))
        summary["checks"] = {}
        return BenchRun(summary, cols)


# ---------------------------------------------------------------------------------- CLI
def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "bench",
        help="run the controller against the virtual bench and score it",
        description="Run the deployable controller (CAN drivers, Co-DMP reference, tracking "
        "QP, safety) against the emulated exoskeleton of a bench scenario and print the "
        "scores. Lockstep over python-can 'virtual' by default.",
    )
    p.add_argument("scenario", nargs="?", default="nominal", metavar="SCENARIO",
                   help="bundled scenario name or a scenario TOML (default: nominal)")
    p.add_argument("--bus", default="virtual", metavar="BUS",
                   help="virtual (default), lockstep (in-process, like virtual without "
                   "python-can's per-frame deep copy), udp_multicast (two processes, private "
                   "network namespace), or socketcan:CHANNEL")
    p.add_argument("--realtime", action="store_true", help="pace on the wall clock")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="override the scenario's duration")
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.add_argument("--model", default=None, metavar="FILE",
                   help="model.json from exo-codmp fit (default: the bundled synthetic fit)")
    p.add_argument("--can-log", default=None, metavar="FILE",
                   help="log the controller's CAN traffic (python-can Logger: .asc .blf .log)")
    p.add_argument("--record", default=None, metavar="DIR",
                   help="write the session recording (dataset format + session.json); "
                   "--bus virtual or lockstep only")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=run)


def check_can_log_name(path: str) -> None:
    """Refuse a ``--can-log`` name whose suffix python-can cannot write (before any run)."""
    from can.io.logger import MESSAGE_WRITERS

    suffixes = [s.lower() for s in Path(path).suffixes]
    if suffixes and suffixes[-1] == ".gz":
        suffixes = suffixes[:-1]
    if not suffixes or suffixes[-1] not in MESSAGE_WRITERS:
        known = ", ".join(sorted(MESSAGE_WRITERS))
        raise InputError(f"unknown CAN log format {''.join(Path(path).suffixes) or '(none)'!r}"
                         f" for {path!r} (python-can writes {known}; add .gz to compress)",
                         key="--can-log")


def open_can_log(path: str) -> Any:
    """``can.Logger(path)``; a name python-can refuses is the user's mistake (one line)."""
    import can

    check_can_log_name(path)
    try:
        return can.Logger(path)
    except ValueError as err:
        raise InputError(f"{err}", key="--can-log") from err
    except OSError as err:
        raise InputError(f"cannot write {path!r}: {err.strerror or err}",
                         key="--can-log") from err


def _scenario_from_args(args: argparse.Namespace) -> Any:
    from sim_bench import load_scenario

    sc = load_scenario(args.scenario)
    changes: dict[str, Any] = {}
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise InputError(f"must be > 0, got {args.duration}", key="--duration")
        changes["duration_s"] = float(args.duration)
    if args.seed is not None:
        if args.seed < 0:
            raise InputError("must be >= 0", key="--seed")
        changes["seed"] = int(args.seed)
    return sc.with_changes(**changes) if changes else sc


def print_summary(s: dict[str, Any], file: Any = None) -> None:
    """The human-readable bench summary."""
    file = sys.stdout if file is None else file
    lat = s["tick_latency_us"]
    per = s["interaction_torque_rms_per_cycle_nm"]
    rows = [
        ("scenario", f"{s['scenario']} ({s['duration_s']:g} s, seed {s.get('seed')})"),
        ("tracking RMSE", _fmt(s["tracking_rmse_deg"], "deg")),
        ("interaction RMS, first/last cycle",
         f"{per[0]:.3f} / {per[-1]:.3f} N·m over {len(per)} cycles" if per else "n/a"),
        ("last-5 / first-5", _fmt(s.get("interaction_rms_last5_over_first5"), "")),
        ("max |torque| (limit)", f"{s['max_abs_torque_nm']:.3f} N·m ({s['torque_limit_nm']:g})"),
        ("torque-limit violations", str(s["torque_limit_violations"])),
        ("ticks / deadline misses", f"{s['ticks']} / {s['deadline_misses']}"),
        ("tick latency median/p99/max",
         f"{lat['median']:.0f} / {lat['p99']:.0f} / {lat['max']:.0f} µs"),
        ("realtime factor", _fmt(s["realtime_factor"], "x") + (
            " (compiled core)" if s.get("compiled_core") else
            " (pure-Python build; EXO_CODMP_COMPILE=1 builds the compiled core)")),
        ("faults injected", ", ".join(f["kind"] for f in s["faults_injected"]) or "none"),
        ("faults detected", ", ".join(f"{f['reason']}@{f['t_s']:.3f}s"
                                      for f in s["faults_detected"]) or "none"),
        ("safe-stop latency", _fmt(s["safe_stop_latency_ms"], "ms")),
        ("frames sent/received/lost",
         f"{s['frames_sent']} / {s['frames_received']} / {s['frames_lost']}"),
        ("final state", s["final_state"]),
    ]
    for k in ("reference_shift_deg", "interaction_recovery_cycles"):
        if k in s:
            rows.append((k.replace("_", " "), _fmt(s[k], "")))
    w = max(len(r[0]) for r in rows)
    for name, val in rows:
        print(f"  {name:<{w}}  {val}", file=file)
    for name, c in s.get("checks", {}).items():
        verdict = {True: "PASS", False: "FAIL", None: "----"}[c["pass"]]
        judged = "" if c["pass"] is not None else "; not judged in this run"
        print(f"  [{verdict}] {name}: {c['value']!r} (limit {c['limit']!r}{judged})", file=file)


def _fmt(v: Any, unit: str) -> str:
    if v is None:
        return "n/a"
    return f"{v:.3f} {unit}".rstrip()


def run(args: argparse.Namespace) -> int:
    from exo_codmp.hw.bus import in_private_netns
    from sim_bench.netns import netns_available, netns_command

    sc = _scenario_from_args(args)
    model = Path(args.model) if args.model else None
    if model is not None:
        from exo_codmp.evaluation import load_model

        load_model(model)  # fail early, one line, exit 2
    bus = args.bus
    if args.record is not None and bus not in ("virtual", "lockstep"):
        # the two-process bench keeps no recording: say so rather than ignore the flag
        raise InputError(f"--record works with --bus virtual or lockstep only, not {bus}",
                         key="--record")
    # the output contract (docs/outputs.md): refused here, before the run, not after it
    rec = None if args.record is None else claim_output(args.record, command="bench",
                                                        force=args.force)
    log = None if args.can_log is None else claim_output(args.can_log, command="bench",
                                                         kind="file", force=args.force)
    if args.can_log is not None:
        check_can_log_name(args.can_log)  # a format python-can writes, before the run
    if rec is not None and log is not None and (
            Path(os.path.realpath(args.can_log)).is_relative_to(os.path.realpath(args.record))):
        raise InputError("the CAN log cannot go inside the --record folder (that folder is "
                         "replaced as a whole): give it another path", source=args.can_log,
                         key="--can-log")
    if bus in ("virtual", "lockstep"):
        result = run_bench(sc, model_path=model, realtime=args.realtime, can_log=log,
                           record_dir=rec, bus=bus)
    elif bus == "udp_multicast" or bus.startswith("socketcan:"):
        if bus == "udp_multicast" and not in_private_netns():
            ok, why = netns_available()
            if not ok:
                raise InputError(f"udp_multicast needs a private network namespace: {why}",
                                 key="--bus")
            argv = [sys.executable, "-m", "exo_codmp", *_rebuild_argv(args)]
            proc = subprocess.run(netns_command(argv), check=False)
            return proc.returncode
        interface, channel = (("udp_multicast", "239.74.163.2") if bus == "udp_multicast"
                              else ("socketcan", bus.split(":", 1)[1]))
        if interface == "socketcan" and not channel:
            raise InputError("socketcan needs a channel: socketcan:vcan0", key="--bus")
        result = run_two_process(args.scenario, sc, interface, channel, model_path=model,
                                 can_log=log)
    else:
        raise InputError(f"unknown bus {bus!r} (virtual, lockstep, udp_multicast, "
                         "socketcan:CHANNEL)",
                         key="--bus")
    s = result.summary
    if args.json:
        print(json.dumps(_jsonable(s)))
    else:
        print_summary(s)
    code, detail = bench_exit(sc, s)
    return finish("bench", code, f"{sc.name}: {detail}")


def bench_exit(scenario: Any, s: dict[str, Any]) -> tuple[ExitCode, str]:
    """The exit status of a bench run (:mod:`exo_codmp.cli.exit_codes`) and its detail.

    ENABLE_FAILED: the controller never enabled; FAULT_LATCHED: a fault latched in a scenario
    that expects none (no ``fault_expected``: an expected fault is judged by its check);
    CHECK_FAILED: a scenario expectation failed; a clean stop on a signal: 130/143."""
    expected = "fault_expected" in dict(scenario.expectations)
    faults = [] if expected else [(f["reason"], f["t_s"]) for f in s["faults_detected"]]
    failed = [k for k, c in s.get("checks", {}).items() if c["pass"] is False]
    stop = (s.get("stopped") or {}).get("reason")
    code, detail = session_exit(stop_reason=stop, enable_failed=s.get("enable_failed"),
                                faults=faults, checks_failed=failed)
    if code == ExitCode.OK:
        judged = sum(1 for c in s.get("checks", {}).values() if c["pass"] is not None)
        detail = f"{judged} checks passed"
        if expected:
            names = sorted({f["reason"] for f in s["faults_detected"]})
            detail += f"; expected faults latched: {', '.join(names) or 'none'}"
        else:
            detail += ", no fault"
    return code, detail


def _rebuild_argv(args: argparse.Namespace) -> list[str]:
    out = ["bench", args.scenario, "--bus", args.bus]
    if args.realtime:
        out.append("--realtime")
    if args.force:
        out.append("--force")
    for flag, v in (("--duration", args.duration), ("--seed", args.seed),
                    ("--model", args.model), ("--can-log", args.can_log),
                    ("--record", args.record)):
        if v is not None:
            out += [flag, str(v)]
    if args.json:
        out.append("--json")
    return out


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return obj


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--bench-process":
        sys.exit(_bench_process_main(sys.argv[2:]))
    if sys.argv[1:] == ["--make-default-model"]:
        fit_synthetic_model(DEFAULT_MODEL)
        DEFAULT_MODEL.chmod(0o644)
        sys.exit(0)
    sys.exit(2)
