"""Writing an evaluation: ``rmse.csv`` (Table II), ``results.json``, model files, plots.

The output folder is written under the output contract (:mod:`exo_codmp.output_contract`,
``docs/outputs.md``): built beside its destination and swapped in only when complete, with a
manifest; it replaces only an earlier ``fit`` output, and a failed run leaves an existing
folder untouched.

Folder layout::

    DIR/rmse.csv        pair,trial,rmse_p1_codmp_deg,rmse_p1_baseline_deg,
                        rmse_p2_codmp_deg,rmse_p2_baseline_deg   (Table II, one row per trial)
    DIR/results.json    the ``exo-codmp fit --json`` document
    DIR/model.json      combined model for the runtime (``model_file`` module)
    DIR/models/pair{P}_trial{K}_{ID}.json   one per participant and trial
    DIR/plots/pair{P}_trial{K}_knee.png     force, measured knee vs Co-DMP vs baseline (Figs 4, 6)
    DIR/plots/pair{P}_force_rms.png         RMS interaction force per cycle per trial (Fig. 5)
    DIR/.exo-codmp-manifest.json            what ``fit`` wrote (the output contract)
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from exo_codmp.evaluation.model_file import MODEL_FORMAT, MODEL_VERSION, PARTICIPANT_FORMAT
from exo_codmp.evaluation.protocol import ROLES, EvaluationResult, learner_config
from exo_codmp.output_contract import OutputClaim, as_claim, output_dir

if TYPE_CHECKING:  # pragma: no cover
    from exo_codmp.dataset import Dataset

__all__ = ["RMSE_COLUMNS", "rmse_csv_text", "write_evaluation"]

RMSE_COLUMNS = ("pair", "trial", "rmse_p1_codmp_deg", "rmse_p1_baseline_deg",
                "rmse_p2_codmp_deg", "rmse_p2_baseline_deg")


def _fmt(x: float) -> str:
    return "nan" if x != x else f"{x:.3f}"


def rmse_csv_text(result: EvaluationResult) -> str:
    """Table II as CSV text (3 decimals, degrees)."""
    lines = [",".join(RMSE_COLUMNS)]
    for t in result.trials:
        r = {row.role: row for row in t.rows}
        lines.append(",".join([str(t.pair), str(t.trial),
                               _fmt(r["P1"].rmse_codmp_deg), _fmt(r["P1"].rmse_baseline_deg),
                               _fmt(r["P2"].rmse_codmp_deg), _fmt(r["P2"].rmse_baseline_deg)]))
    return "\n".join(lines) + "\n"


def _learner_dict(result: EvaluationResult) -> dict[str, Any]:
    lc = learner_config(result.config)
    if dataclasses.is_dataclass(lc):
        out = {}
        for f in dataclasses.fields(lc):
            v = getattr(lc, f.name)
            out[f.name] = v if isinstance(v, (int, float, str, bool, type(None))) else repr(v)
        return out
    return {"repr": repr(lc)}  # pragma: no cover


def model_documents(result: EvaluationResult, ds: Dataset) -> tuple[dict[str, Any],
                                                                    dict[str, dict[str, Any]]]:
    """(model.json document, {relative path: participant document})."""
    per: dict[str, dict[str, Any]] = {}
    last: dict[int, Any] = {}
    for t in result.trials:
        ilc = None if t.ilc is None else t.ilc.to_dict()
        for i, role in enumerate(ROLES):
            pid = t.rows[i].participant
            per[f"models/pair{t.pair}_trial{t.trial}_{pid}.json"] = {
                "format": PARTICIPANT_FORMAT, "version": MODEL_VERSION, "pair": t.pair,
                "trial": t.trial, "participant": pid, "role": role,
                "coupling_sign": 1 if role == "P1" else -1,
                "dmp": t.dmp[role].to_dict(), "ilc": ilc,
            }
        if t.pair not in last or t.trial > last[t.pair].trial:
            last[t.pair] = t
    pairs = []
    for pair in sorted(last):
        t = last[pair]
        parts = {}
        for role in ROLES:
            p = ds.participant(pair, role)
            parts[role] = {"id": p.id, "role": role, "tied_leg": p.tied_leg,
                           "height_cm": p.height_cm, "mass_kg": p.mass_kg,
                           "coupling_sign": 1 if role == "P1" else -1,
                           "dmp": t.dmp[role].to_dict()}
        pairs.append({"pair": pair, "trial": t.trial,
                      "ilc": None if t.ilc is None else t.ilc.to_dict(),
                      "participants": parts})
    model = {"format": MODEL_FORMAT, "version": MODEL_VERSION, "dataset": result.dataset,
             "method": result.config.method, "cycles": result.config.cycles,
             "learner": _learner_dict(result), "pairs": pairs}
    return model, per


def _dump(obj: Any) -> str:
    return json.dumps(obj, indent=1, allow_nan=False) + "\n"


def write_evaluation(
    result: EvaluationResult, ds: Dataset, out: str | os.PathLike[str] | OutputClaim, *,
    plots: bool = True
) -> Path:
    """Write the whole output folder ``out`` atomically; returns its path.

    ``out`` is a path (claimed as command ``fit`` with the dataset as input) or a claim
    from :func:`exo_codmp.output_contract.claim_output`.
    """
    model, per = model_documents(result, ds)
    texts = {"rmse.csv": rmse_csv_text(result),
             "results.json": json.dumps(result.to_json(), indent=1) + "\n",
             "model.json": _dump(model)}
    texts.update({k: _dump(v) for k, v in per.items()})
    claim = as_claim(out, command="fit", inputs=(ds.root,))
    with output_dir(claim) as tmp:
        for rel, text in texts.items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        if plots:
            from exo_codmp.evaluation.plots import plot_force_rms, plot_trial

            (tmp / "plots").mkdir()
            for t in result.trials:
                plot_trial(t, tmp / "plots" / f"pair{t.pair}_trial{t.trial}_knee.png",
                           method=result.config.method)
            for pair in sorted({t.pair for t in result.trials}):
                plot_force_rms([t for t in result.trials if t.pair == pair],
                               tmp / "plots" / f"pair{pair}_force_rms.png")
    return claim.path
