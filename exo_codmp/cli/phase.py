"""``exo-codmp phase DATASET [--json]``: how well the streaming gait-phase estimator does.

For every trial and participant with a heel force (``heel_pK_n``, else ``grf_pK_n``) the
estimator (:class:`exo_codmp.signals.gait_phase.GaitPhaseEstimator`, with the thigh from
``thigh_pK_deg`` when the trial has it) runs causally, sample by sample, over the recording
resampled onto a uniform grid; its phase is scored against the truth from heel strikes
(linear in time between consecutive strikes; :mod:`exo_codmp.signals.phase_metrics`). The
truth strikes are the dataset's labelled events when it has them (the trial's
``heel_strikes_pK_s``, or a ``heel_strike_pK`` column), else detected offline from the heel /
GRF channel. Bad input exits with status 2 and one line. ``docs/phase.md`` has the metric.

``--json`` prints exactly one object::

    {"dataset": str, "period_s": float,
     "recordings": [{"pair": int, "trial": int, "participant": "P1" | "P2",
                     "thigh": bool, "truth": "labelled" | "detected",
                     "strides": int, "samples": int, "coverage": float | null,
                     "rmse_pct": float | null, "steady_rmse_pct": float | null,
                     "steady_samples": int, "cadence_changes": int,
                     "after_change_rmse_pct": float | null, "after_change_samples": int,
                     "recovery_strides": [int | null], "recovery_strides_max": int | null,
                     "cost_us_per_sample": float}],
     "skipped": [{"pair": int, "trial": int, "participant": str, "reason": str}],
     "overall": {"rmse_pct", "steady_rmse_pct", "after_change_rmse_pct": float | null,
                 "recovery_strides_max": int | null, "cost_us_per_sample": float}}
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

__all__ = ["evaluate", "register", "run"]


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = subparsers.add_parser(
        "phase",
        help="score the streaming gait-phase estimator on a dataset (RMSE in percent of the cycle)",
        description="Run the streaming gait-phase estimator (heel strikes + thigh IMU) "
        "causally over every participant's recording of every trial and report its phase "
        "RMSE in percent of the gait cycle against the truth from heel strikes (linear in "
        "time between strikes; the dataset's labelled strikes, else detected offline): "
        "overall, in steady walking, in the 3 strides after every cadence change > 10 %, the "
        "strides to recover below 5 % and the cost per sample. Bad input exits with status "
        "2 and one line (docs/phase.md).",
    )
    p.add_argument("dataset", metavar="DATASET", help="dataset folder (holding dataset.toml)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the table")
    p.add_argument("--period-s", type=float, default=1.1, metavar="S",
                   help="stride period assumed before two heel strikes (default 1.1 s)")
    p.set_defaults(func=run)


def _labelled(raw: Any, k: int) -> Any:
    """The labelled heel strikes of participant ``k`` (s), or None."""
    import numpy as np

    v = raw.events.get(f"heel_strikes_p{k}_s")
    if v is not None:
        return np.asarray(v, dtype=np.float64)
    col = raw.columns.get(f"heel_strike_p{k}")
    if col is not None:
        return raw.t_s[np.asarray(col) == 1.0]
    return None


def evaluate(path: str, period_s: float = 1.1) -> dict[str, Any]:
    """The ``--json`` object for the dataset at ``path`` (raises InputError on bad input)."""
    import numpy as np

    from exo_codmp.dataset import load_dataset
    from exo_codmp.errors import InputError
    from exo_codmp.runtime.clock import MonotonicClock  # only the runtime reads the clock
    from exo_codmp.signals import detect_heel_strikes, estimate_sample_rate, resample_uniform
    from exo_codmp.signals.gait_phase import GaitPhaseEstimator
    from exo_codmp.signals.phase_metrics import phase_error_report, pooled_rmse_pct, run_estimator
    from exo_codmp.units import RAD_PER_DEG
    from exo_codmp.userfiles import finite_float

    period = finite_float(period_s, "--period-s", lo=0.2, hi=5.0)
    ds = load_dataset(path)
    recs: list[dict[str, Any]] = []
    skipped: list[dict[str, Any]] = []
    clock = MonotonicClock()
    cost_total = 0.0
    n_total = 0
    for entry in ds.trials:
        raw = ds.read_trial(entry.pair, entry.trial)
        t_raw = raw.t_s
        fs = estimate_sample_rate(t_raw)
        for k, role in ((1, "P1"), (2, "P2")):
            where = {"pair": entry.pair, "trial": entry.trial, "participant": role}
            heel_col = next((c for c in (f"heel_p{k}_n", f"grf_p{k}_n") if c in raw.columns),
                            None)
            if heel_col is None:
                skipped.append({**where, "reason": "no heel force (heel_pK_n or grf_pK_n)"})
                continue
            t, heel = resample_uniform(t_raw, raw.columns[heel_col], fs)
            thigh_col = raw.columns.get(f"thigh_p{k}_deg")
            if thigh_col is not None:
                thigh = resample_uniform(t_raw, thigh_col, fs)[1] * RAD_PER_DEG
            else:
                thigh = np.full(t.shape, np.nan)
            strikes = _labelled(raw, k)
            truth = "labelled"
            if strikes is None:
                good = np.isfinite(heel)
                strikes = detect_heel_strikes(t[good], heel[good])
                truth = "detected"
            strikes = np.sort(strikes[np.isfinite(strikes)])
            if strikes.size < 2:
                skipped.append({**where, "reason": "fewer than 2 heel strikes"})
                continue
            est = GaitPhaseEstimator(period, thigh=thigh_col is not None)
            t0 = clock.now()
            ph = run_estimator(est, t, heel, thigh)
            dt = clock.now() - t0
            cost_total += dt
            n_total += t.size
            rep = phase_error_report(t, ph, strikes)
            recs.append({**where, "thigh": thigh_col is not None, "truth": truth, **rep,
                         "cost_us_per_sample": round(dt / max(t.size, 1) * 1e6, 3)})
    if not recs:
        why = "; ".join(f"pair {s['pair']} trial {s['trial']} {s['participant']}: "
                        f"{s['reason']}" for s in skipped[:2])
        raise InputError(f"no recording to score ({why})", source=str(path))

    def pool(key: str, nkey: str) -> float | None:
        return pooled_rmse_pct([(r[key], r[nkey]) for r in recs])

    recov = [v for r in recs for v in r["recovery_strides"]]
    overall = {
        "rmse_pct": pooled_rmse_pct([(r["rmse_pct"], round(r["samples"] * (r["coverage"] or 0)))
                                     for r in recs]),
        "steady_rmse_pct": pool("steady_rmse_pct", "steady_samples"),
        "after_change_rmse_pct": pool("after_change_rmse_pct", "after_change_samples"),
        "cadence_changes": sum(r["cadence_changes"] for r in recs),
        "recovery_strides_max": (None if not recov or any(v is None for v in recov)
                                 else max(v for v in recov if v is not None)),
        "cost_us_per_sample": round(cost_total / max(n_total, 1) * 1e6, 3),
    }
    return {"dataset": str(path), "period_s": period, "recordings": recs, "skipped": skipped,
            "overall": overall}


def _f(v: Any) -> str:
    return "-" if v is None else f"{v:.2f}"


def run(args: argparse.Namespace) -> int:
    out = evaluate(args.dataset, args.period_s)
    if args.json:
        print(json.dumps(out))
        return 0
    w = sys.stdout.write
    w(f"{'pair':>4} {'trial':>5} {'who':>3} {'thigh':>5} {'truth':>9} {'strides':>7} "
      f"{'rmse%':>6} {'steady%':>7} {'changes':>7} {'after%':>6} {'recover':>7} {'us':>6}\n")
    for r in out["recordings"]:
        rec = "-" if r["recovery_strides_max"] is None else str(r["recovery_strides_max"])
        w(f"{r['pair']:>4} {r['trial']:>5} {r['participant']:>3} "
          f"{'yes' if r['thigh'] else 'no':>5} {r['truth']:>9} {r['strides']:>7} "
          f"{_f(r['rmse_pct']):>6} {_f(r['steady_rmse_pct']):>7} {r['cadence_changes']:>7} "
          f"{_f(r['after_change_rmse_pct']):>6} {rec:>7} {r['cost_us_per_sample']:>6.2f}\n")
    o = out["overall"]
    rec = "-" if o["recovery_strides_max"] is None else str(o["recovery_strides_max"])
    w(f"overall: rmse {_f(o['rmse_pct'])} %, steady {_f(o['steady_rmse_pct'])} %, after "
      f"{o['cadence_changes']} cadence change(s) {_f(o['after_change_rmse_pct'])} %, "
      f"recovery {rec} stride(s), {o['cost_us_per_sample']:.2f} us per sample\n")
    for s in out["skipped"]:
        w(f"skipped: pair {s['pair']} trial {s['trial']} {s['participant']}: {s['reason']}\n")
    return 0
