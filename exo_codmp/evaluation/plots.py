"""PNG plots of an evaluation (matplotlib, Agg backend, imported only here).

Every figure is built by a ``*_figure`` function that returns it (what the tests inspect) and
saved by its ``plot_*`` wrapper. The rules the figures follow, for a person reading them:
axis labels with their units, a title that says what is compared, legends outside the axes
(:func:`legend_outside`) so they never cover data, every shaded band named in a legend, and a
panel of differences where curves lie on top of each other. The demo's figures
(``exo-codmp demo``) use the same helpers.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.evaluation.protocol import ROLES, TrialEvaluation

__all__ = ["force_rms_figure", "legend_outside", "new_figure", "plot_force_rms", "plot_trial",
           "save_figure", "trial_figure"]

#: The colours and line styles of the curves of a fit plot (one look for every figure).
STYLE: dict[str, dict[str, Any]] = {
    "measured": {"color": "k", "lw": 1.3},
    "codmp": {"color": "tab:red", "lw": 1.0},
    "uncoupled": {"color": "tab:green", "lw": 1.0, "ls": ":"},
    "baseline": {"color": "tab:blue", "lw": 1.0, "ls": "--"},
}
#: The fill of the scored cycles (the cycles the RMSE of Table II is taken over).
SCORED_BAND = {"color": "0.90", "lw": 0}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def new_figure(nrows: int = 1, *, figsize: tuple[float, float], height_ratios: Sequence[float]
               | None = None, sharex: bool = True) -> tuple[Any, Any]:
    """A figure with ``nrows`` axes stacked (constrained layout, which makes room for the
    legends outside the axes); returns ``(figure, axes)``, axes an array when nrows > 1."""
    plt = _plt()
    kw: dict[str, Any] = {}
    if height_ratios is not None:
        kw["gridspec_kw"] = {"height_ratios": list(height_ratios)}
    return plt.subplots(nrows, 1, figsize=figsize, sharex=sharex, layout="constrained", **kw)


def legend_outside(ax: Any, **kw: Any) -> Any:
    """The axes' legend to the right of it, outside the data area."""
    kw.setdefault("fontsize", 8)
    kw.setdefault("frameon", False)
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **kw)


def save_figure(fig: Any, path: Path, *, dpi: int = 80) -> None:
    """Write the figure as PNG and free it."""
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)


def trial_figure(t: TrialEvaluation, *, method: str = "paper") -> Any:
    """Force and, per participant, measured knee vs Co-DMP vs the same learner without the
    force (uncoupled) vs baseline (paper Figs. 4, 6), each knee panel followed by a panel of
    the predictions' errors (prediction - measured). The scored cycles are shaded and named."""
    fig, axes = new_figure(5, figsize=(10.0, 9.0), height_ratios=(1.0, 1.5, 0.9, 1.5, 0.9))
    ax = axes[0]
    if t.force_n is not None:
        ax.plot(t.t_s, t.force_n, color="0.3", lw=0.9, label="F_N, the force the\n"
                "Co-DMP sees (Eq. 1)")
        legend_outside(ax)
    else:
        ax.text(0.5, 0.5, "no interaction force recorded (solo trial)", ha="center",
                va="center", transform=ax.transAxes)
    ax.set_ylabel("sagittal force\nF_N (N)")
    ax.set_title(f"Pair {t.pair}, trial {t.trial} ({method} method): the measured knee vs "
                 "the predictions of\nthe Co-DMP, the same learner without the force "
                 "(uncoupled) and the baseline DMP")
    for k, (role, row) in enumerate(zip(ROLES, t.rows, strict=True)):
        ax, err_ax = axes[1 + 2 * k], axes[2 + 2 * k]
        for a_ in (ax, err_ax):
            for i, (a, b) in enumerate(t.scored[role]):
                name = (f"scored cycles ({len(t.scored[role])}):\nthe RMSE window"
                        if a_ is ax else "scored cycles")
                a_.axvspan(t.t_s[a], t.t_s[min(b, len(t.t_s) - 1)], **SCORED_BAND,
                           label=name if i == 0 else None)
        measured = t.knee_deg[role]
        ax.plot(t.t_s, measured, label="measured", **STYLE["measured"])
        ax.plot(t.t_s, t.codmp_deg[role], label=f"Co-DMP, RMSE {row.rmse_codmp_deg:.2f} deg",
                **STYLE["codmp"])
        ax.plot(t.t_s, t.uncoupled_deg[role],
                label=f"uncoupled, {row.rmse_uncoupled_deg:.2f} deg",
                **STYLE["uncoupled"])
        ax.plot(t.t_s, t.baseline_deg[role],
                label=f"baseline DMP, {row.rmse_baseline_deg:.2f} deg", **STYLE["baseline"])
        ax.set_ylabel(f"{role} ({row.participant})\nknee flexion (deg)")
        legend_outside(ax)
        err_ax.axhline(0.0, color="k", lw=0.6)
        err_ax.plot(t.t_s, t.codmp_deg[role] - measured, label="Co-DMP - measured",
                    **STYLE["codmp"])
        err_ax.plot(t.t_s, t.baseline_deg[role] - measured, label="baseline - measured",
                    **STYLE["baseline"])
        err_ax.set_ylabel(f"{role} error\n(deg)")
        legend_outside(err_ax)
    axes[-1].set_xlabel("time in the trial (s)")
    return fig


def plot_trial(t: TrialEvaluation, path: Path, *, method: str = "paper") -> None:
    """Write :func:`trial_figure` as a PNG."""
    save_figure(trial_figure(t, method=method), path)


def force_rms_figure(trials: Sequence[TrialEvaluation]) -> Any:
    """RMS sagittal interaction force per gait cycle (of P1) for each trial (paper Fig. 5)."""
    fig, ax = new_figure(1, figsize=(7.0, 3.4))
    drawn = 0
    for t in trials:
        f = np.asarray(t.force_rms_per_cycle_n)
        if f.size:
            ax.plot(np.arange(1, f.size + 1), f, marker="o", label=f"trial {t.trial}")
            drawn += 1
    ax.set_xlabel("gait cycle of P1")
    ax.set_ylabel("RMS sagittal force\nF_N (N)")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3)
    if trials:
        ax.set_title(f"Pair {trials[0].pair}: RMS interaction force per gait cycle, by trial")
    if drawn:
        legend_outside(ax)
    else:
        ax.text(0.5, 0.5, "no interaction force recorded", ha="center", va="center",
                transform=ax.transAxes)
    return fig


def plot_force_rms(trials: Sequence[TrialEvaluation], path: Path) -> None:
    """Write :func:`force_rms_figure` as a PNG."""
    save_figure(force_rms_figure(trials), path)
