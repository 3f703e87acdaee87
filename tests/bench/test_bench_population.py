"""A population of wearers on the bench (issue 16 item 4): the draw, the per-walker score,
``exo-codmp bench --population``, the walker's stride variability, the ILC's low-pass."""

from __future__ import annotations

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.cli import main
from exo_codmp.errors import InputError
from exo_codmp.runtime.codmp_options import CoDMPOptions
from sim_bench import population
from sim_bench.population import (
    CADENCE_STEPS,
    RANGES,
    draw_population,
    draw_walker,
    run_population,
    score_walker,
)
from sim_bench.scenario import ScenarioError, parse_scenario
from sim_bench.walker import Walker, WalkerParams


@settings(max_examples=40, deadline=None, derandomize=True)
@given(n=st.integers(1, 30), seed=st.integers(0, 2 ** 32 - 1), m=st.integers(1, 30))
def test_the_draw_is_seeded_inside_the_ranges_and_independent_of_n(n: int, seed: int,
                                                                   m: int) -> None:
    pop = draw_population(n, seed)
    assert pop == draw_population(n, seed)
    k = min(n, m)
    assert draw_population(m, seed)[:k] == pop[:k]  # walker i is the same whatever N
    assert [draw_walker(seed, i) for i in reversed(range(n))][::-1] == pop  # any order
    steps = {s for s, _ in CADENCE_STEPS}
    for i, spec in enumerate(pop):
        assert spec["index"] == i
        for name, (lo, hi) in RANGES.items():
            assert lo <= spec[name] <= hi, (name, spec[name])
        assert spec["cadence_step"] in steps
        assert 0 <= spec["bench_seed"] < 2 ** 31
        WalkerParams(**{k: spec[k] for k in RANGES})  # a valid walker


def test_the_draw_covers_the_ranges_and_both_kinds_of_walker() -> None:
    pop = draw_population(400, 11)
    for name, (lo, hi) in RANGES.items():
        v = np.array([s[name] for s in pop])
        assert v.min() < lo + 0.05 * (hi - lo) and v.max() > hi - 0.05 * (hi - lo), name
    steps = [s["cadence_step"] for s in pop]
    assert 0.4 < steps.count(0.0) / len(steps) < 0.6
    assert steps.count(0.2) > 60 and steps.count(-0.2) > 60
    assert draw_population(5, 12) != draw_population(5, 11)


def test_the_per_walker_score_is_a_picklable_pure_function() -> None:
    fn = pickle.loads(pickle.dumps(score_walker))
    assert fn is score_walker  # a top-level function: a process pool can send it
    spec = {**draw_walker(4, 1), "cadence_step": 0.2}
    run_settings = {"duration_s": 2.5, "at_limit_after_s": 1.0}
    a = score_walker(spec, run_settings, 17)
    b = fn(dict(spec), dict(run_settings), 17)
    assert a == b
    assert json.loads(json.dumps(a)) == a  # plain data
    assert a["index"] == 1 and a["seed"] == 17 and a["cadence_step"] == 0.2
    assert a["checks"]["interaction"] is None  # a cadence step: the ratio is not judged
    assert a["tracking_rmse_deg"] is not None and a["at_limit_pct"] is not None
    assert a["pass"] == (not a["failed"])
    assert score_walker(spec, {"duration_s": 2.5}, 17)["at_limit_pct"] is None  # < 5 s
    with pytest.raises(InputError) as err:
        score_walker(spec, {"duration": 3}, 1)
    assert err.value.key == "duration"


def test_cli_population_json_and_table(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["bench", "--population", "2", "--seed", "5", "--duration", "3", "--json"])
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert doc["population"] == 2 and doc["seed"] == 5 and doc["bus"] == "lockstep"
    walkers = doc["walkers"]
    assert [w["index"] for w in walkers] == [0, 1]
    for w, spec in zip(walkers, draw_population(2, 5), strict=True):
        assert w["walker"] == {k: spec[k] for k in RANGES}
        assert w["seed"] == spec["bench_seed"] and w["duration_s"] == 3.0
    assert doc["worst"]["index"] in (0, 1)
    assert doc["worst"]["badness"] == max(w["badness"] for w in walkers)
    assert doc["failed"] == [w["index"] for w in walkers if not w["pass"]]
    assert rc == (5 if doc["failed"] else 0)
    assert "2 tasks, 0 reused" in err and err.strip().splitlines()[-1].endswith(
        f"[exit {rc}]")
    # the table prints the same walkers (printed from the same results, not run again)
    from sim_bench.cli_bench import print_population

    print_population(walkers, doc["worst"], seed=5, duration_s=3.0)
    table = capsys.readouterr().out.splitlines()
    assert table[0] == "bench population: 2 walkers, seed 5, 3 s each"
    assert table[2].split()[0] == "0" and table[3].split()[0] == "1"
    assert table[-1].startswith(f"worst: walker {doc['worst']['index']} ")


def test_cli_population_exit_status_when_a_walker_fails(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    # a target no walker can meet: the run must say so with status 5 (check failed)
    monkeypatch.setitem(population.TARGETS, "tracking_rmse_deg_max", 0.001)
    rc = main(["bench", "--population", "1", "--seed", "2", "--duration", "2"])
    out, err = capsys.readouterr()
    assert rc == 5
    assert "FAIL tracking" in out
    assert err.strip().splitlines()[-1] == (
        "exo-codmp bench: check failed (population seed 2: 1 of 1 walkers missed a target "
        "(walkers 0)) [exit 5]")


@pytest.mark.parametrize("argv", [
    ["--population", "0"],
    ["--population", "2", "--realtime"],
    ["--population", "2", "--bus", "udp_multicast"],
    ["--population", "2", "--seed", "-1"],
    ["--population", "2", "--jobs", "0"],
    ["stumble", "--population", "2"],
    ["--jobs", "2"],
])
def test_cli_population_bad_arguments_are_one_line(argv: list[str],
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", *argv]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_jobs_give_the_same_results_as_the_local_loop() -> None:
    one = run_population(2, 8, {"duration_s": 1.5})
    two = run_population(2, 8, {"duration_s": 1.5}, jobs=2)
    assert one.walkers == two.walkers and len(one.walkers) == 2
    assert not one.campaign.failures and not two.campaign.failures


def _stride_times(params: WalkerParams, strides: int, h_s: float = 0.005) -> np.ndarray:
    """Heel strikes from the phase sampled every ``h_s`` (the crossings of 2 pi k, linear
    interpolation between samples): stride times counted here, not by the walker."""
    w = Walker(params)
    n = int(strides / params.cadence_hz / h_s) + 10
    phase = np.empty(n)
    for k in range(n):
        w.advance(h_s, (k + 1) * h_s, 0.0)
        phase[k] = w.state.phase_rad
    t = np.arange(1, n + 1) * h_s
    cyc = np.floor(phase / (2.0 * math.pi))
    i = np.flatnonzero(np.diff(cyc) > 0)
    strikes = t[i] + (2.0 * math.pi * cyc[i + 1] - phase[i]) / (phase[i + 1] - phase[i]) * h_s
    return np.diff(strikes)


@pytest.mark.slow
@pytest.mark.parametrize("cv", [0.01, 0.02, 0.03])
def test_the_walkers_stride_time_cv_is_the_requested_one(cv: float) -> None:
    p = WalkerParams(cadence_hz=1.1, stride_cv=cv, seed=3)
    T = _stride_times(p, 900)
    assert len(T) >= 880
    got = float(np.std(T, ddof=1) / np.mean(T))
    # 900 strides: the CV's standard error is about cv / sqrt(2 * 900) = 2.4 % of it
    assert got == pytest.approx(cv, rel=0.1)
    assert float(np.mean(T)) == pytest.approx(1.0 / 1.1, rel=0.005)
    assert np.array_equal(T, _stride_times(p, 900))  # seeded
    other = _stride_times(WalkerParams(cadence_hz=1.1, stride_cv=cv, seed=4), 900)
    assert not np.array_equal(T[:100], other[:100])


def test_a_walker_without_variability_repeats_every_stride() -> None:
    T = _stride_times(WalkerParams(cadence_hz=0.9), 40)
    assert float(np.std(T) / np.mean(T)) < 1e-6


def test_stride_cv_and_the_walker_seed_are_validated() -> None:
    with pytest.raises(InputError) as err:
        WalkerParams(stride_cv=0.2)
    assert err.value.key == "stride_cv"
    with pytest.raises(InputError) as err:
        WalkerParams(seed=-1)
    assert err.value.key == "seed"
    doc = {"scenario": {"name": "x", "duration_s": 5.0, "seed": 9},
           "walker": {"stride_cv": 0.02}}
    sc = parse_scenario(doc, source="x.toml")
    assert sc.walker.stride_cv == 0.02 and sc.walker.seed == 9
    assert sc.with_changes(seed=4).walker.seed == 4  # the walker's generator follows
    with pytest.raises(ScenarioError) as err2:
        parse_scenario({**doc, "walker": {"stride_cv": -0.01}}, source="x.toml")
    assert err2.value.key == "walker.stride_cv"
    with pytest.raises(ScenarioError) as err2:
        parse_scenario({**doc, "walker": {"seed": 3}}, source="x.toml")
    assert err2.value.key == "walker.seed"


def test_the_ilc_lowpass_keeps_the_first_harmonics_of_the_cycle() -> None:
    """Oracle: cosines and sines of the bin centres, written out here."""
    from exo_codmp.runtime.codmp_reference import CoDMPReference

    n, h = 50, 8
    P = CoDMPReference._harmonic_lowpass(n, h)
    x = (np.arange(n) + 0.5) * 2.0 * math.pi / n
    for k in range(n // 2):
        for f in (np.cos(k * x + 0.3), np.sin(k * x)):
            want = f if k <= h else np.zeros(n)
            assert np.allclose(P @ f, want, atol=1e-9), k
    with pytest.raises(InputError) as err:
        CoDMPReference._harmonic_lowpass(n, 26)
    assert err.value.key == "reference.ilc_harmonics"
    with pytest.raises(InputError) as err:
        CoDMPOptions(ilc_harmonics=0)
    assert err.value.key == "ilc_harmonics"
    assert CoDMPOptions(ilc_harmonics=10).ilc_harmonics == 10


def test_a_walker_stopped_by_a_signal_ends_the_population(monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str],
                                                          tmp_path: Path) -> None:
    """A run the bench's loop stopped cleanly on SIGTERM (its summary's stop reason) is not
    a whole walker: it is not kept as a result, no further walker runs, the command exits
    143, and a rerun of the campaign folder computes it (and only what is missing)."""
    calls: list[dict] = []
    real_stop = population._signal_stop

    def stop_second(summary: dict) -> str | None:
        calls.append(summary)
        return "signal SIGTERM" if len(calls) == 2 else real_stop(summary)

    monkeypatch.setattr(population, "_signal_stop", stop_second)
    camp = tmp_path / "camp"
    argv = ["bench", "--population", "3", "--seed", "1", "--duration", "1",
            "--campaign", str(camp)]
    rc = main(argv)
    assert len(calls) == 2  # walker 0 whole, walker 1 stopped, walker 2 never started
    assert rc == 143
    err = capsys.readouterr().err
    assert "stopped by a signal (signal SIGTERM)" in err and str(camp) in err
    assert len(list((camp / "tasks").glob("*.json"))) == 1  # only the whole walker is kept
    monkeypatch.setattr(population, "_signal_stop", real_stop)
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "3 tasks, 1 reused" in err
    doc = json.loads((camp / "population.json").read_text())
    assert [w["index"] for w in doc["walkers"]] == [0, 1, 2] and doc["reused"] == 1
