"""PNG plots of an evaluation (matplotlib, Agg backend, imported only here)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.evaluation.protocol import ROLES, TrialEvaluation

__all__ = ["plot_force_rms", "plot_trial"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_trial(t: TrialEvaluation, path: Path, *, method: str = "paper") -> None:
    """Force and, per participant, measured knee vs Co-DMP vs the same learner without the
    force (uncoupled) vs baseline (paper Figs. 4, 6).

    The scored cycles are shaded.
    """
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(8.0, 6.4), sharex=True, dpi=80)
    ax = axes[0]
    if t.force_n is not None:
        ax.plot(t.t_s, t.force_n, color="0.3", lw=0.9)
    ax.set_ylabel("F_N (N)")
    ax.set_title(f"pair {t.pair}, trial {t.trial} ({method})")
    for ax, role, row in zip(axes[1:], ROLES, t.rows, strict=True):
        for a, b in t.scored[role]:
            ax.axvspan(t.t_s[a], t.t_s[min(b, len(t.t_s) - 1)], color="0.93", lw=0)
        ax.plot(t.t_s, t.knee_deg[role], color="k", lw=1.2, label="measured")
        ax.plot(t.t_s, t.codmp_deg[role], color="tab:red", lw=1.0,
                label=f"Co-DMP ({row.rmse_codmp_deg:.2f} deg)")
        ax.plot(t.t_s, t.uncoupled_deg[role], color="tab:green", lw=0.9, ls=":",
                label=f"uncoupled ({row.rmse_uncoupled_deg:.2f} deg)")
        ax.plot(t.t_s, t.baseline_deg[role], color="tab:blue", lw=1.0, ls="--",
                label=f"baseline ({row.rmse_baseline_deg:.2f} deg)")
        ax.set_ylabel(f"{role} ({row.participant}) knee (deg)")
        ax.legend(loc="upper right", fontsize=7, frameon=False)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_force_rms(trials: Sequence[TrialEvaluation], path: Path) -> None:
    """RMS sagittal interaction force per gait cycle (of P1) for each trial (paper Fig. 5)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 3.4), dpi=80)
    drawn = 0
    for t in trials:
        f = np.asarray(t.force_rms_per_cycle_n)
        if f.size:
            ax.plot(np.arange(1, f.size + 1), f, marker="o", label=f"trial {t.trial}")
            drawn += 1
    ax.set_xlabel("gait cycle")
    ax.set_ylabel("RMS F_N (N)")
    if trials:
        ax.set_title(f"pair {trials[0].pair}: RMS interaction force per cycle")
    if drawn:
        ax.legend(frameon=False)
    else:
        ax.text(0.5, 0.5, "no interaction force recorded", ha="center", va="center",
                transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
