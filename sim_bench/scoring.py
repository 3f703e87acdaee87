"""Scoring of a bench run: the summary of one run and each scenario expectation checked.

The same summary, checks and verdicts for every bus (virtual, lockstep, udp_multicast, socketcan):
:func:`summarize` builds the summary from what the controller recorded and the bench's ground
truth, :func:`checks` judges each expectation of the scenario (True, False, or None: "not
judged", when the run is too short or of a kind for which the metric cannot be computed, never
a failure), and :func:`bench_exit` turns that into the exit status. Pure functions of arrays and
dicts: no bus, no controller, no clock.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from exo_codmp.build_info import compiled_core
from exo_codmp.cli.exit_codes import ExitCode, session_exit
from sim_bench.bench_config import BENCH

__all__ = ["STALL_S", "STALL_SHADOW_TICKS", "bench_exit", "cadence_recovery", "checks",
           "cycle_rms", "miss_breakdown", "reference_shift", "summarize"]

#: A tick whose latency exceeds this is counted as a stall (a VM preemption on this machine).
STALL_S = BENCH.stall_s
#: Ticks after a stall whose misses are attributed to it (the loop catching up).
STALL_SHADOW_TICKS = BENCH.stall_shadow_ticks
#: Safety-state codes of the recorder's ``safety_state`` column.
_STATE_NAMES = {0: "disabled", 1: "enabling", 2: "active", 3: "safe_stop", 4: "fault"}


def summarize(scenario: Any, ctl_summary: dict[str, Any], cols: dict[str, np.ndarray],
              truth: dict[str, np.ndarray], loop_result: Any, stop_info: dict[str, Any], *,
              faults_injected: list[dict[str, Any]], frames_lost: int, enable_failed: Any,
              actuator_timeout_s: float, truth_aligned: bool = True) -> dict[str, Any]:
    """The summary of one run.

    Parameters
    ----------
    ctl_summary, cols:
        The controller's ``summary()`` and its recorded session columns (one row per tick).
    truth:
        The bench's ground truth per tick (:class:`sim_bench.orchestrate.TruthLog` columns).
    loop_result:
        The loop's :class:`~exo_codmp.runtime.loop.LoopResult`.
    truth_aligned:
        True (one process): truth row k is the state after the bench step that follows tick
        k, and the tracking error is the exoskeleton joint's true angle against the reference;
        False (two processes, no shared clock): the tracking error is taken from the
        actuator's encoder and the applied-torque latency is not measured.
    """
    s = ctl_summary
    tr = truth
    n = min(len(cols["time_s"]), len(tr["t_s"])) if truth_aligned else len(tr["t_s"])
    state = cols["safety_state"]
    if truth_aligned:
        active = state[:n] == 2
        err = np.degrees(tr["knee_exo_rad"][:n]) - cols["knee_ref_deg"][:n]
    else:
        active = state == 2
        err = cols["knee_p1_deg"] - cols["knee_ref_deg"]
    rmse = float(np.sqrt(np.mean(err[active] ** 2))) if active.any() else None
    per_cycle, starts = cycle_rms(tr["t_s"][:n], tr["interaction_nm"][:n],
                                  tr["gait_cycles"][:n])
    lim = float(s["torque_limit_nm"])
    cmd = cols["tau_cmd_nm"]
    applied = tr["actuator_torque_nm"]
    viol = int(np.sum(np.abs(cmd) > lim + 1e-9) + np.sum(np.abs(applied) > lim + 1e-6))
    stats = loop_result.stats
    wall = loop_result.wall_s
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
        "faults_injected": faults_injected,
        "faults_detected": s["faults_detected"],
        "safe_stop_latency_ms": None,
        "frames_sent": s["frames_sent"],
        "frames_received": s["frames_received"],
        "frames_lost": int(frames_lost),
        "final_state": s["final_state"] if stop_info.get("reason") is None
        else _state_before_stop(cols),
        "stopped": {"reason": stop_info.get("reason"), "faded": stop_info.get("faded"),
                    "exit_motor_mode_acknowledged": stop_info.get("exit_acknowledged"),
                    "state_after": s["final_state"]},
        "reenables": s["reenables"],
        "enable_failed": enable_failed,
        "startup": s["startup"],
        "realtime": loop_result.realtime.to_dict(),
        "reference": s["reference"],
    }
    out["interaction_rms_last5_over_first5"] = (
        float(np.sqrt(np.mean(np.square(per_cycle[-5:]))) / np.sqrt(np.mean(np.square(
            per_cycle[:5])))) if len(per_cycle) >= 10 else None)
    out.update(_safe_stop(cols, actuator_timeout_s,
                          applied if truth_aligned else np.zeros(0)))
    out.update(cadence_recovery(scenario, per_cycle, starts))
    out.update(phase_scores(scenario, cols, tr) if truth_aligned else _NO_PHASE)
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


#: The phase fields of a run without a shared truth clock (two processes).
_NO_PHASE: dict[str, Any] = {"phase_rmse_pct": None, "phase_steady_rmse_pct": None,
                             "phase_after_change_rmse_pct": None,
                             "phase_recovery_strides": None, "reference_phase_rmse_pct": None}


def phase_scores(scenario: Any, cols: dict[str, np.ndarray], truth: dict[str, np.ndarray]
                 ) -> dict[str, Any]:
    """The gait-phase estimator against the walker's true phase (docs/phase.md).

    The estimator (:class:`exo_codmp.signals.gait_phase.GaitPhaseEstimator`, default options)
    is run causally over what the controller recorded of its sensors (the heel force and the
    thigh angle, tick by tick, the same samples its own estimator saw) and scored against the
    walker's phase (truth row k: the walker after the step that follows tick k), strides
    delimited by the walker's heel strikes, the strides in progress at the scenario's cadence
    events as the changes (:func:`exo_codmp.signals.phase_metrics.phase_error_report`).
    ``reference_phase_rmse_pct``: the same RMSE of the phase the reference generator played
    (the DMP phase, locked to its own estimate: it lags by the lock), over the ticks the
    controller was active.
    """
    from exo_codmp.signals.gait_phase import GaitPhaseEstimator
    from exo_codmp.signals.phase_metrics import phase_error_report, run_estimator

    n = min(len(cols["time_s"]), len(truth["t_s"]))
    if n < 2 or "walker_phase_rad" not in truth:
        return dict(_NO_PHASE)
    t = cols["time_s"][:n]
    true_ph = truth["walker_phase_rad"][:n]
    cyc = truth["gait_cycles"][:n]
    strikes = t[1:][np.diff(cyc) > 0]
    est = GaitPhaseEstimator(1.1)  # the stride assumed before two strikes (like `phase`)
    ph = run_estimator(est, t, cols["heel_force_n"][:n], np.radians(cols["hip_deg"][:n]))
    changes = [e.start_s for e in scenario.events if e.kind == "cadence"]
    rep = phase_error_report(t, ph, strikes, truth_rad=true_ph,
                             change_times_s=changes if changes else None)
    active = cols["safety_state"][:n] == 2  # the reference's phase matters while it drives
    ref = phase_error_report(t, np.where(active, cols["phase_rad"][:n], np.nan), strikes,
                             truth_rad=true_ph)

    def r4(v: float | None) -> float | None:
        return None if v is None else round(v, 4)

    return {"phase_rmse_pct": r4(rep["rmse_pct"]),
            "phase_steady_rmse_pct": r4(rep["steady_rmse_pct"]),
            "phase_after_change_rmse_pct": r4(rep["after_change_rmse_pct"]),
            "phase_recovery_strides": rep["recovery_strides_max"] if changes else None,
            "reference_phase_rmse_pct": r4(ref["rmse_pct"])}


def cycle_rms(t: np.ndarray, x: np.ndarray, cyc: np.ndarray) -> tuple[list[float], list[float]]:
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
    st = cols["safety_state"]
    stopping = np.nonzero(st == 3)[0]
    k = stopping[0] - 1 if stopping.size else len(st) - 1
    return _STATE_NAMES.get(int(st[max(k, 0)]), "unknown")


def _safe_stop(cols: dict[str, np.ndarray], actuator_timeout_s: float, applied: np.ndarray
               ) -> dict[str, Any]:
    """Latency from the actuator feedback timeout to a zero-torque command (and to zero
    applied torque at the emulated firmware)."""
    t = cols["time_s"]
    age = cols["actuator_age_ms"]
    timeout_ms = actuator_timeout_s * 1e3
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


def cadence_recovery(scenario: Any, per_cycle: list[float], starts: list[float]
                     ) -> dict[str, Any]:
    """The recovery after a cadence change: ``interaction_recovery_cycles`` (None: fewer than
    5 cycles before the change or none after it; then no ``interaction_pre_change_rms_nm``)."""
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


def reference_shift(scenario: Any, a: dict[str, np.ndarray], b: dict[str, np.ndarray]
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


def checks(scenario: Any, s: dict[str, Any], *, as_fast_as_possible: bool = True
           ) -> dict[str, Any]:
    """Each scenario expectation with its measured value and verdict: True, False, or None
    (not judged: the metric cannot be computed for this run, e.g. too few gait cycles for
    the last-5 / first-5 ratio, a fault window that had not opened, or no cycle after a
    cadence change; never counted as a failure).

    ``realtime_factor_min`` is a target for the ``lockstep`` transport run as fast as possible
    (issue 7): on python-can's ``virtual`` bus (whose per-frame deep copies cost more than the
    controller), paced in real time or over two processes, the factor is reported and not
    judged."""
    exp = dict(scenario.expectations)
    out: dict[str, Any] = {}

    def check(name: str, value: Any, ok: bool | None, limit: Any) -> None:
        out[name] = {"value": value, "limit": limit, "pass": None if ok is None else bool(ok)}

    def judged(value: Any, ok: bool) -> bool | None:
        """``ok``, or None when the value could not be computed in this run."""
        return None if value is None else ok

    detected = {f["reason"] for f in s["faults_detected"]}
    # a fault the run ended before: what it should provoke cannot be judged
    injected = bool(s["faults_injected"]) or not scenario.faults
    t_fault = min((f.start_s for f in scenario.faults), default=0.0)

    def after_fault(value: Any, ok: bool, within_ms: float = 0.0) -> bool | None:
        """``ok``; None when the value is missing because the run ended before the first
        fault (or less than ``within_ms`` after it)."""
        if value is None and (not injected
                              or s["duration_s"] < t_fault + within_ms * 1e-3):
            return None
        return ok

    # never ACTIVE because the run ended while the controller was still enabling
    too_short_to_enable = (s["tracking_rmse_deg"] is None and s["final_state"] in (
        "disabled", "enabling") and not s.get("enable_failed"))
    for key, limit in exp.items():
        if key == "tracking_rmse_deg_max":
            v = s["tracking_rmse_deg"]
            check(key, v, None if too_short_to_enable else v is not None and v <= limit,
                  limit)
        elif key == "interaction_rms_last5_over_first5_max":
            v = s["interaction_rms_last5_over_first5"]  # None: fewer than 10 gait cycles
            check(key, v, judged(v, v is not None and v <= limit), limit)
        elif key == "torque_limit_violations_max":
            check(key, s["torque_limit_violations"], s["torque_limit_violations"] <= limit, limit)
        elif key == "realtime_factor_min":
            v = s["realtime_factor"]
            check(key, v, (v is not None and v >= limit) if as_fast_as_possible else None,
                  limit)
        elif key == "fault_expected":
            want = [limit] if isinstance(limit, str) else list(limit)
            ok = all(detected & _FAULT_ALIASES.get(w, {w}) for w in want)
            check(key, sorted(detected), ok if injected else None, want)
        elif key == "safe_stop_latency_ms_max":
            v = s["safe_stop_latency_ms"]
            check(key, v, after_fault(v, v is not None and v <= limit, limit), limit)
        elif key == "recovery":
            # configured reset only: a bus silence latches (several stale inputs); only the
            # configured automatic re-enable after an actuator-only dropout may clear it
            ok = s["final_state"] == "fault" if limit == "configured_reset_only" else True
            check(key, s["final_state"], ok if injected else None, limit)
        elif key == "reference_shift_deg_max":
            v = s.get("reference_shift_deg")  # None: no gait cycle after the spike, no twin
            check(key, v, judged(v, v is not None and v <= limit), limit)
        elif key == "zero_torque_on_fault":
            v = s.get("zero_torque_after_fault")
            check(key, v, after_fault(v, bool(v) == bool(limit)) if injected else None, limit)
        elif key == "interaction_recovery_cycles_max":
            v = s.get("interaction_recovery_cycles")
            computable = "interaction_pre_change_rms_nm" in s  # cycles before and after
            check(key, v, (v is not None and v <= limit) if computable else None, limit)
        elif key == "interaction_recovery_ratio_max":
            pass  # folded into interaction_recovery_cycles (cycle RMS <= ratio x pre-change)
        elif key == "detect_latency_ms_max":
            v = s.get("detect_latency_ms")
            check(key, v, after_fault(v, v is not None and v <= limit, limit), limit)
        elif key == "reaction_within_limit":
            v = s.get("reaction_within_limit")
            check(key, v, after_fault(v, v is not None and bool(v) == bool(limit)), limit)
        elif key == "frames_lost_min":
            check(key, s["frames_lost"], s["frames_lost"] >= limit if injected else None,
                  limit)
        elif key == "final_state":
            ok = s["final_state"] in _STATE_ALIASES.get(limit, {limit})
            check(key, s["final_state"], ok, limit)
        else:
            out[key] = {"value": None, "limit": limit, "pass": None, "note": "not scored"}
    return out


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
    n = min(int(stats.ticks), int(stats.capacity), int(safety_state.size))
    lat = np.asarray(stats.latency_s[:n])
    st = np.asarray(safety_state[:n]).astype(int)
    miss = lat > stats.period_s
    by_state: dict[str, Any] = {}
    for code in np.unique(st):
        m = st == code
        by_state[_STATE_NAMES.get(int(code), str(code))] = {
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


