"""Plots a person reads (issue 14 item 7): the fit plots and the demo's figures.

Each figure is checked by :func:`readability_problems`, written from what a reader needs and
independent of how the figures are built:
  * every axes has a y label with its unit in parentheses, the bottom one an x label;
  * the figure has a title;
  * a legend lies outside its axes (it covers no data) and inside the figure (not clipped);
  * every shaded band (a span or a fill) is named in its axes' legend;
  * no two visible texts (titles, axis labels, tick labels, legend entries, notes) overlap,
    and none is cut by the figure's edge.
And each figure's content is checked against numbers the test computes from the inputs: the
error panels hold the differences of the curves above them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from exo_codmp.dataset import load_dataset
from exo_codmp.evaluation import EvalConfig, evaluate_dataset
from exo_codmp.evaluation.plots import force_rms_figure, trial_figure
from sim_bench.cli_demo import interaction_figure, knee_figure, torque_figure


def _texts(fig: Any) -> list[Any]:
    out = []
    for ax in fig.axes:
        out += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label]
        # only the tick labels drawn: those of ticks inside the view limits
        x0, x1 = sorted(ax.get_xlim())
        y0, y1 = sorted(ax.get_ylim())
        out += [t for t in ax.get_xticklabels() if x0 <= t.get_position()[0] <= x1]
        out += [t for t in ax.get_yticklabels() if y0 <= t.get_position()[1] <= y1]
        out += list(ax.texts)
        leg = ax.get_legend()
        if leg is not None:
            out += list(leg.get_texts())
    return [t for t in out if t.get_visible() and t.get_text().strip()]


def readability_problems(fig: Any) -> list[str]:
    """What a reader would stumble on in ``fig`` (empty: nothing)."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import to_rgba
    from matplotlib.patches import Patch

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    problems = []
    axes = [ax for ax in fig.axes if ax.get_visible()]
    if not any(ax.get_title() for ax in axes) and fig.get_suptitle() == "":
        problems.append("no title")
    lowest = min(axes, key=lambda a: a.get_position().y0)
    if not lowest.get_xlabel():
        problems.append("no x label on the bottom axes")
    for i, ax in enumerate(axes):
        ylabel = ax.get_ylabel()
        if not ylabel or "(" not in ylabel:
            problems.append(f"axes {i}: y label {ylabel!r} without a unit in parentheses")
        leg = ax.get_legend()
        legend_texts = set() if leg is None else {t.get_text() for t in leg.get_texts()}
        if leg is not None:
            lb = leg.get_window_extent(renderer)
            if lb.overlaps(ax.get_window_extent(renderer)):
                problems.append(f"axes {i}: the legend overlaps the data area")
            if not (fig.bbox.x0 <= lb.x0 and lb.x1 <= fig.bbox.x1 and fig.bbox.y0 <= lb.y0
                    and lb.y1 <= fig.bbox.y1):
                problems.append(f"axes {i}: the legend is clipped by the figure edge")
        # shaded bands: filled patches (axvspan) and filled collections (fill_between),
        # grouped by colour; each group needs one member named in the legend
        bands: dict[tuple[float, ...], set[str]] = {}
        for art in list(ax.patches) + [c for c in ax.collections
                                       if isinstance(c, PolyCollection)]:
            if isinstance(art, Patch):
                colour = tuple(round(v, 3) for v in to_rgba(art.get_facecolor()))
            else:
                fc = art.get_facecolor()
                colour = tuple(round(float(v), 3) for v in (fc[0] if len(fc) else (0, 0, 0, 0)))
            if colour[3] == 0:
                continue
            bands.setdefault(colour, set()).add(art.get_label())
        for colour, labels in bands.items():
            if not labels & legend_texts:
                problems.append(f"axes {i}: a shaded band {colour} is not named in a legend")
    texts = _texts(fig)
    boxes = [(t, t.get_window_extent(renderer)) for t in texts]
    fb = fig.bbox
    for t, bb in boxes:
        if bb.x0 < fb.x0 - 1 or bb.x1 > fb.x1 + 1 or bb.y0 < fb.y0 - 1 or bb.y1 > fb.y1 + 1:
            problems.append(f"text cut by the figure edge: {t.get_text()!r}")
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            ta, ba = boxes[a]
            tb, bb = boxes[b]
            if ba.width and bb.width and ba.overlaps(bb):
                # a 1-pixel touch of neighbouring tick labels is not an overlap
                ix = min(ba.x1, bb.x1) - max(ba.x0, bb.x0)
                iy = min(ba.y1, bb.y1) - max(ba.y0, bb.y0)
                if ix > 1.0 and iy > 1.0:
                    problems.append(f"texts overlap: {ta.get_text()!r} and {tb.get_text()!r}")
    return problems


def test_the_checker_finds_what_it_claims() -> None:
    """A figure breaking every rule: the checker must name each break."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 3))
    t = np.linspace(0, 1, 50)
    ax.plot(t, t, label="a curve")
    ax.axvspan(0.2, 0.4, color="0.9")
    ax.legend(loc="upper left")  # inside: on the data
    ax.text(0.5, 0.5, "note", transform=ax.transAxes)
    ax.text(0.5, 0.5, "note again", transform=ax.transAxes)
    ax.set_ylabel("no unit")
    ax.text(-0.5, 0.2, "a note far to the left", transform=ax.transAxes)
    found = readability_problems(fig)
    plt.close(fig)
    assert "no title" in found
    assert "no x label on the bottom axes" in found
    assert any("without a unit" in p for p in found)
    assert any("legend overlaps the data area" in p for p in found)
    assert any("shaded band" in p for p in found)
    assert any("texts overlap" in p for p in found)
    assert any("cut by the figure edge" in p for p in found)


@pytest.fixture(scope="module")
def evaluations(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """One pair, two trials of 8 s, evaluated with both methods."""
    from sim_bench.synth import SynthConfig, write_synth

    out = tmp_path_factory.mktemp("plots") / "small"
    write_synth(out, SynthConfig(pairs=1, trials=2, seed=3, duration_s=8.0))
    ds = load_dataset(out)
    return {m: evaluate_dataset(ds, EvalConfig(method=m), label="small")
            for m in ("paper", "improved")}


@pytest.mark.parametrize("method", ["paper", "improved"])
def test_trial_plot_has_error_panels_and_named_band(evaluations: dict[str, Any],
                                                    method: str) -> None:
    import matplotlib.pyplot as plt

    t = evaluations[method].trials[0]
    fig = trial_figure(t, method=method)
    try:
        assert readability_problems(fig) == []
        force_ax, p1, p1_err, p2, p2_err = fig.axes
        assert method in force_ax.get_title() and "Co-DMP" in force_ax.get_title()
        for role, knee_ax, err_ax in (("P1", p1, p1_err), ("P2", p2, p2_err)):
            measured = t.knee_deg[role]
            want = {"Co-DMP - measured": t.codmp_deg[role] - measured,
                    "baseline - measured": t.baseline_deg[role] - measured}
            lines = {ln.get_label(): ln for ln in err_ax.get_lines()}
            for label, diff in want.items():
                np.testing.assert_allclose(lines[label].get_ydata(), diff)
            assert "error" in err_ax.get_ylabel() and "(deg)" in err_ax.get_ylabel()
            legend = {x.get_text() for x in knee_ax.get_legend().get_texts()}
            assert any(x.startswith("scored cycles") for x in legend)
            assert any("RMSE" in x for x in legend)
    finally:
        plt.close(fig)


def test_force_rms_plot(evaluations: dict[str, Any]) -> None:
    import matplotlib.pyplot as plt

    trials = evaluations["paper"].trials
    fig = force_rms_figure(trials)
    try:
        assert readability_problems(fig) == []
        ax = fig.axes[0]
        for t, line in zip(trials, ax.get_lines(), strict=True):
            np.testing.assert_allclose(line.get_ydata(), t.force_rms_per_cycle_n)
    finally:
        plt.close(fig)


def _bench_arrays(seconds: float = 8.0, dt: float = 1e-3) -> tuple[dict[str, Any],
                                                                   dict[str, Any]]:
    """Arrays shaped like a bench run's: ramps at enable and at the stop, 2 s of stop."""
    t = np.arange(0.0, seconds, dt)
    ref = 30.0 + 25.0 * np.sin(2 * np.pi * t)
    human = np.radians(ref + 2.0 * np.sin(2 * np.pi * 3 * t))
    exo = np.radians(ref + 0.5 * np.cos(2 * np.pi * 2 * t))
    state = np.where(t < 0.5, 1, np.where(t < seconds - 2.0, 2, 3))
    lim = 18.0
    ramp = np.clip(np.minimum(t / 1.0, (seconds - t) / 1.0), 0.0, 1.0) * lim
    arrays = {"time_s": t, "truth_t_s": t, "knee_ref_deg": ref,
              "truth_knee_human_rad": human, "truth_knee_exo_rad": exo,
              "safety_state": state, "tau_cmd_nm": 5 * np.sin(2 * np.pi * t),
              "tau_limit_nm": ramp}
    summary = {"torque_limit_nm": lim,
               "interaction_torque_rms_per_cycle_nm": [4.0, 2.0, 1.0, 0.6, 0.5]}
    return arrays, summary


def test_demo_knee_plot_shows_the_tracking_error() -> None:
    import matplotlib.pyplot as plt

    arrays, _ = _bench_arrays()
    fig = knee_figure(arrays, window_s=4.0)
    try:
        assert readability_problems(fig) == []
        ax, err_ax = fig.axes
        t = arrays["time_s"]
        # the window: the last 4 s of ACTIVE control (state 2 ends 2 s before the end)
        t_end = t[arrays["safety_state"] == 2][-1]
        win = (t >= t_end - 4.0) & (t <= t_end)
        exo_err = np.degrees(arrays["truth_knee_exo_rad"]) - arrays["knee_ref_deg"]
        human_err = np.degrees(arrays["truth_knee_human_rad"]) - arrays["knee_ref_deg"]
        lines = {ln.get_label().split("\n")[0]: ln for ln in err_ax.get_lines()}
        np.testing.assert_allclose(lines["exoskeleton - reference"].get_ydata(), exo_err[win])
        np.testing.assert_allclose(lines["wearer - reference,"].get_ydata(), human_err[win])
        # the RMS printed in the legend is the window's
        label = lines["exoskeleton - reference"].get_label()
        assert f"RMS {np.sqrt(np.mean(exo_err[win] ** 2)):.2f} deg" in label
        assert "difference (deg)" == err_ax.get_ylabel()
        assert {ln.get_label() for ln in ax.get_lines()} == {
            "Co-DMP reference", "wearer's knee", "exoskeleton joint"}
    finally:
        plt.close(fig)


def test_demo_torque_and_interaction_plots() -> None:
    import matplotlib.pyplot as plt

    arrays, summary = _bench_arrays()
    for fig in (torque_figure(arrays, summary), interaction_figure(summary)):
        try:
            assert readability_problems(fig) == []
        finally:
            plt.close(fig)
    fig = torque_figure(arrays, summary)
    legend = {x.get_text() for x in fig.axes[0].get_legend().get_texts()}
    plt.close(fig)
    assert any(x.startswith("allowed now") for x in legend)  # the shaded band is named
    assert any("±18 N·m" in x for x in legend)


def test_demo_plots_written(tmp_path: Path) -> None:
    from sim_bench.cli_demo import _plots

    arrays, summary = _bench_arrays(seconds=3.0)
    names = _plots(arrays, summary, tmp_path)
    assert sorted(names) == ["interaction_per_cycle.png", "knee_reference.png", "torque.png"]
    for n in names:
        assert (tmp_path / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_demo_prints_table2_of_both_methods_with_what_each_is(
        evaluations: dict[str, Any]) -> None:
    """The demo's Table II text: what a cell is, the paper's count, then per method one
    sentence saying what it is, its table and a count that agrees with the table."""
    import re

    from sim_bench.cli_demo import METHOD_SENTENCES, table2_text

    text = table2_text(evaluations)
    flat = " ".join(text.split())
    assert "each of the 4 cells is one participant in one trial" in flat
    assert "first 5 predicted gait cycles" in flat and "5 of 12 cells" in flat
    for method in ("paper", "improved"):
        assert " ".join(METHOD_SENTENCES[method].split()) in flat
        assert METHOD_SENTENCES[method].startswith(f"--method {method} is ")
    # the two tables, in order: rows of numbers, then the count line
    blocks = re.findall(r"pair trial who.*?\n(.*?)\n(paper|improved): Co-DMP beats the "
                        r"baseline in (\d+) of (\d+) cells", text, flags=re.S)
    assert [b[1] for b in blocks] == ["paper", "improved"]
    for rows_text, method, wins, cells in blocks:
        rows = rows_text.splitlines()
        res = evaluations[method]
        assert len(rows) == int(cells) == len(res.rows)
        # the count agrees with the stars, and each star with its two numbers
        starred = 0
        for line, row in zip(rows, res.rows, strict=True):
            fields = line.split()
            codmp, base = float(fields[3]), float(fields[4])
            assert (codmp, base) == (round(row.rmse_codmp_deg, 3),
                                     round(row.rmse_baseline_deg, 3))
            star = line.rstrip().endswith("*")
            assert star == (row.rmse_codmp_deg < row.rmse_baseline_deg)
            starred += star
        assert starred == int(wins)
    assert "docs/fitting.md" in text
    assert max(len(line) for line in text.splitlines()) <= 92
