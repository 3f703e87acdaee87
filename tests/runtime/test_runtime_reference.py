"""The plug-in API (protocol, loader), the Fourier generator and the gait-phase estimators."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from exo_codmp.errors import InputError
from exo_codmp.runtime.fourier_reference import FourierReference
from exo_codmp.runtime.reference import (
    ENTRY_POINT_GROUP,
    Measurements,
    ReferenceGenerator,
    available_reference_generators,
    load_reference_generator,
)
from exo_codmp.signals.gait_phase import GaitClock, ThighPhaseEstimator
from sim_bench.walker import hip_shape

TWO_PI = 2.0 * math.pi


def _heel(t: float, stride: float) -> float:
    return 400.0 if (t % stride) < 0.6 * stride else 0.0


def test_gait_clock_estimates_the_stride_and_resets_phase_at_strikes() -> None:
    gc_ = GaitClock(1.0)
    strikes = []
    for k in range(1, 12001):
        t = k / 1000
        ph, hs = gc_.update(t, _heel(t, 1.25))
        assert 0.0 <= ph < 2 * math.pi
        if hs:
            strikes.append(t)
            assert ph < 0.05
    assert len(strikes) == 9
    np.testing.assert_allclose(np.diff(strikes), 1.25, atol=2e-3)
    assert gc_.period_s == pytest.approx(1.25, abs=0.01)


def test_gait_clock_phase_saturates_when_the_gait_stops() -> None:
    gc_ = GaitClock(1.0)
    ph = 0.0
    for k in range(1, 10001):
        ph, _ = gc_.update(k / 1000, 0.0)  # never loaded: no strike
    assert ph < 2 * math.pi and ph == pytest.approx(2 * math.pi)


def test_gait_clock_ignores_nan_heel_samples() -> None:
    gc_ = GaitClock(1.0)
    for k in range(1, 3001):
        t = k / 1000
        f = math.nan if 1.3 < t < 1.35 or 1.7 < t < 1.75 else _heel(t, 1.0)
        gc_.update(t, f)
    assert gc_.strikes == 3  # at 1, 2 and 3 s


def test_fourier_reference_reproduces_its_cycle_with_consistent_derivatives() -> None:
    phi = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    q = 0.3 + 0.4 * np.sin(phi) + 0.1 * np.cos(3 * phi)
    gen = FourierReference.from_samples(q, period_s=1.0, n_harmonics=5)
    vals = np.array([gen.evaluate(p) for p in phi])
    np.testing.assert_allclose(vals[:, 0], q, atol=1e-12)
    np.testing.assert_allclose(vals[:, 1], 0.4 * np.cos(phi) - 0.3 * np.sin(3 * phi), atol=1e-12)
    np.testing.assert_allclose(vals[:, 2], -0.4 * np.sin(phi) - 0.9 * np.cos(3 * phi), atol=1e-11)


def test_fourier_update_scales_derivatives_by_the_phase_rate() -> None:
    gen = FourierReference([0.0, 0.0], [0.0, 0.5], period_s=2.0)
    m = Measurements()
    gen.reset(0.0, m)
    ref = gen.update(0.1, 1e-3, m)  # no strike yet: phase from t0 at the assumed period
    w = 2 * math.pi / 2.0
    assert ref.phase_rad == pytest.approx(0.1 * w)
    assert ref.q_rad == pytest.approx(0.5 * math.sin(0.1 * w))
    assert ref.qd_rad_s == pytest.approx(0.5 * w * math.cos(0.1 * w))
    assert ref.qdd_rad_s2 == pytest.approx(-0.5 * w * w * math.sin(0.1 * w))
    assert ref.valid and ref.finite


def test_loader_finds_builtins_and_module_paths() -> None:
    names = available_reference_generators()
    assert {"fourier", "codmp"} <= set(names)
    gen = load_reference_generator("fourier", {"a": [0.1, 0.0], "b": [0.0, 0.2]})
    assert isinstance(gen, ReferenceGenerator) and gen.name == "fourier"
    gen2 = load_reference_generator("exo_codmp.runtime.reference:FourierReference",
                                    a=[0.0], b=[0.0])
    assert isinstance(gen2, FourierReference)
    assert ENTRY_POINT_GROUP == "exo_codmp.reference_generators"


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("no-such-generator", "unknown reference generator"),
        ("no_such_module_xyz:f", "cannot import"),
        ("exo_codmp.runtime.reference:nope", "has no attribute"),
        ("exo_codmp.runtime.reference:ENTRY_POINT_GROUP", "not callable"),
        ("exo_codmp.runtime.reference:Measurements", "did not build a ReferenceGenerator"),
    ],
)
def test_loader_errors_name_the_key(name: str, match: str) -> None:
    with pytest.raises(InputError, match=match) as info:
        load_reference_generator(name)
    assert "reference.generator" in str(info.value)


def test_bad_fourier_options_are_input_errors() -> None:
    with pytest.raises(InputError, match="bad options"):
        load_reference_generator("fourier", {"a": [0.0], "b": [0.0], "colour": "red"})
    with pytest.raises(InputError):
        FourierReference([math.nan], [0.0])


def test_the_documented_example_runs(repo_root) -> None:  # type: ignore[no-untyped-def]
    proc = subprocess.run([sys.executable, str(repo_root / "docs/examples/reference_plugin.py")],
                          capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    lines = [ln.split() for ln in proc.stdout.splitlines()]
    strikes = [float(ln[0]) for ln in lines if len(ln) == 5 and ln[1] == "fourier"]
    # the simulated wearer strikes every 1.1 s from t = 1.1 s
    np.testing.assert_allclose(strikes, [1.1, 2.2, 3.3, 4.4], atol=2e-3)
    assert "'heel_strikes': 4" in proc.stdout


# ------------------------------------------------------------------ the thigh-IMU phase
def _walk(est: ThighPhaseEstimator, rate, seconds: float, *, noise_rad: float = 2e-4,
          nan_between: tuple[float, float] | None = None, seed: int = 0):  # type: ignore[no-untyped-def]
    """Drive ``est`` with the typical thigh curve at the phase rate ``rate(t)`` (rad/s), 1 kHz,
    exact heel strikes at every phase wrap; rows (t, true phase, estimate, heel-strike phase
    extrapolated from the last stride)."""
    rng = np.random.default_rng(seed)
    dt = 1e-3
    phi = 0.0
    last = prev = math.nan
    rows = []
    for k in range(1, round(seconds / dt) + 1):
        t = k * dt
        w = rate(t)
        old = phi
        phi += w * dt
        if math.floor(phi / TWO_PI) > math.floor(old / TWO_PI):
            ts = t - dt + (math.floor(phi / TWO_PI) * TWO_PI - old) / w
            stride = ts - last if math.isfinite(last) else 1.0 / 0.9
            est.heel_strike(ts, stride)
            prev, last = stride, ts
        h = hip_shape(phi % TWO_PI)[0] + noise_rad * rng.standard_normal()
        if nan_between is not None and nan_between[0] <= t < nan_between[1]:
            h = math.nan
        ph = est.update(t, dt, h)
        hs_phase = TWO_PI * (t - last) / prev if math.isfinite(prev) else math.nan
        rows.append((t, phi % TWO_PI, ph, hs_phase))
    return np.array(rows)


def _err_pct(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return 100.0 * np.abs((a - b + math.pi) % TWO_PI - math.pi) / TWO_PI


W0 = TWO_PI * 0.9  # 0.9 strides/s, as the bench's walker


def test_thigh_phase_follows_a_cadence_step_within_the_stride() -> None:
    est = ThighPhaseEstimator()
    r = _walk(est, lambda t: W0 * (1.2 if t >= 10.0 else 1.0), 16.0)
    t, true, ph, hs = r.T
    ready = np.isfinite(ph)
    # ready at the 5th heel strike: a stride to anchor, one for the thigh's mean, one for the
    # integral's, two strides of the map
    assert not ready[t < 5.5].any()
    assert ready[t > 5.6].all()
    before = (t > 5.6) & (t < 10.0)
    assert _err_pct(ph[before], true[before]).max() < 0.15  # % of a cycle
    # the first stride after the +20 % step: the heel-strike extrapolation ends it 1/6 of a
    # cycle behind; the thigh phase stays within ~1 %
    first = (t >= 10.0) & (t < 10.0 + 1.0 / 1.08)
    assert _err_pct(hs[first], true[first]).max() > 12.0
    assert _err_pct(ph[first], true[first]).max() < 1.5
    settled = t > 14.0
    assert _err_pct(ph[settled], true[settled]).max() < 0.25
    assert est.omega_rad_s == pytest.approx(1.2 * W0, rel=0.01)


def test_thigh_phase_on_a_cadence_ramp_like_the_walker() -> None:
    # the walker's cadence relaxes to +20 % with a 3 s time constant
    def rate(t: float) -> float:
        return W0 * (1.0 + (0.2 * (1.0 - math.exp(-(t - 10.0) / 3.0)) if t > 10.0 else 0.0))

    r = _walk(ThighPhaseEstimator(), rate, 20.0)
    t, true, ph, hs = r.T
    ramp = (t > 10.0) & (t < 14.0)
    assert _err_pct(ph[ramp], true[ramp]).max() < 1.0
    assert _err_pct(hs[ramp], true[ramp]).max() > 4.0  # what the heel strikes alone give
    late = t > 17.0
    assert _err_pct(ph[late], true[late]).max() < 0.15


def test_thigh_phase_withholds_nan_and_does_not_learn_that_stride() -> None:
    est = ThighPhaseEstimator()
    _walk(est, lambda t: W0, 6.0)
    n_learned = est.strides_learned
    r = _walk(est, lambda t: W0, 0.0)  # no samples: nothing changes
    assert r.size == 0 and est.strides_learned == n_learned
    assert math.isnan(est.update(6.001, 1e-3, math.nan))
    assert math.isnan(est.update(6.002, 1e-3, math.inf))
    est.heel_strike(6.5, 1.0 / 0.9)  # that stride had NaN: not learned
    assert est.strides_learned == n_learned


def test_thigh_phase_stops_when_the_heel_strikes_stop() -> None:
    est = ThighPhaseEstimator()
    r = _walk(est, lambda t: W0 if t < 8.0 else 0.2 * W0, 12.0)
    t, _, ph, _ = r.T
    assert np.isfinite(ph[(t > 6.0) & (t < 7.9)]).all()
    assert np.isnan(ph[t > 10.0]).all()  # slowing to a stop, then no strike for 1.5 strides


def test_thigh_phase_is_not_used_before_the_thigh_swings() -> None:
    est = ThighPhaseEstimator()
    for k in range(1, 5001):  # a thigh held still, heel strikes from another source
        t = k / 1000
        if k % 1100 == 0:
            est.heel_strike(t, 1.1)
        assert math.isnan(est.update(t, 1e-3, 0.1))
    assert not est.ready


@pytest.mark.parametrize(("options", "key"), [
    ({"n_bins": 4}, "n_bins"),
    ({"n_bins": 64.0}, "n_bins"),
    ({"min_strides": 0}, "min_strides"),
    ({"learn_rate": 0.0}, "learn_rate"),
    ({"learn_rate": 1.5}, "learn_rate"),
    ({"rate_time_constant_s": math.nan}, "rate_time_constant_s"),
    ({"leak_rad_s": -1.0}, "leak_rad_s"),
    ({"max_stride_change": True}, "max_stride_change"),
])
def test_thigh_phase_options_are_validated(options: dict, key: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InputError) as info:
        ThighPhaseEstimator(**options)
    assert key in str(info.value)
