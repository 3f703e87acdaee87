"""The Co-DMP reference generator on its own: coupling direction, ILC, spikes, NaN, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_codmp.dmp import PhaseILC
from exo_codmp.dmp.ilc import bin_interp, phase_bin
from exo_codmp.errors import InputError
from exo_codmp.runtime.codmp_reference import CoDMPReference
from exo_codmp.runtime.reference import Measurements, ReferenceGenerator, load_reference_generator
from sim_bench.bench_config import default_model_path
from sim_bench.walker import hip_shape

DEFAULT_MODEL = default_model_path()


def _drive(gen: CoDMPReference, torque, seconds: float = 4.0, stride: float = 1.1):  # type: ignore[no-untyped-def]
    m = Measurements(knee_rad=0.2)
    gen.reset(0.0, m)
    q = []
    for k in range(1, int(seconds * 1000) + 1):
        t = k / 1000
        m.heel_force_n = 500.0 if (t % stride) < 0.6 * stride else 0.0
        m.interaction_torque_nm = torque(t)
        ref = gen.update(t, 1e-3, m)
        assert ref.valid and ref.finite
        q.append(ref.q_rad)
    return np.array(q)


def test_loads_the_fitted_model_through_the_entry_point_name() -> None:
    gen = load_reference_generator("codmp", model=str(DEFAULT_MODEL), lever_arm_m=0.12)
    assert isinstance(gen, ReferenceGenerator) and isinstance(gen, CoDMPReference)
    assert gen.lever_arm_m == 0.12 and gen.dmp.fitted


def test_the_reference_yields_to_a_push_and_the_ilc_learns_it() -> None:
    free = _drive(CoDMPReference.from_model_file(DEFAULT_MODEL), lambda t: 0.0)
    gen = CoDMPReference.from_model_file(DEFAULT_MODEL)
    pushed = _drive(gen, lambda t: 3.0)  # the exo pushes the knee into flexion: +3 N m
    assert np.mean(pushed[2000:] - free[2000:]) < -math.radians(1.0)  # it yields (extension)
    assert gen.cycles == 3 and gen.summary()["ilc_feedforward_max_abs"] > 0.0
    # e = -F = -(3 / 0.15) N: the learned feedforward is negative
    assert np.all(gen.ilc.feedforward <= 1e-12)


def test_a_one_sample_spike_barely_moves_the_reference() -> None:
    base = _drive(CoDMPReference.from_model_file(DEFAULT_MODEL), lambda t: 1.0)
    gen = CoDMPReference.from_model_file(DEFAULT_MODEL)
    spiked = _drive(gen, lambda t: 41.0 if 2.0 <= t < 2.005 else 1.0)
    assert gen.spikes_rejected == 5
    assert np.max(np.abs(spiked - base)) < math.radians(0.05)


def test_nan_torque_keeps_the_reference_finite() -> None:
    q = _drive(CoDMPReference.from_model_file(DEFAULT_MODEL),
               lambda t: math.nan if 1.0 < t < 1.5 else 0.5)
    assert np.all(np.isfinite(q))


def test_the_ilc_override_and_its_bound() -> None:
    gen = CoDMPReference.from_model_file(DEFAULT_MODEL, ilc_Q=0.95, ilc_L=0.5, ilc_bound=2.0)
    assert (gen.ilc.Q, gen.ilc.L, gen.ilc.bound) == (0.95, 0.5, 2.0)
    _drive(gen, lambda t: 10.0)
    assert np.max(np.abs(gen.ilc.feedforward)) <= 2.0


@pytest.mark.parametrize(
    ("options", "key"),
    [({"lever_arm_m": 0.0}, "reference.lever_arm_m"), ({"ilc_Q": 1.5}, "reference.ilc_Q"),
     ({"interaction_sign": 2}, "reference.interaction_sign"),
     ({"participant": "nobody"}, "reference.participant"), ({"pair": 42}, "reference.pair"),
     ({"colour": "red"}, "reference"), ({"thigh_phase": 1}, "reference.thigh_phase"),
     ({"thigh_phase_gain": -1.0}, "reference.thigh_phase_gain"),
     ({"thigh_phase_max_dev": 0.0}, "reference.thigh_phase_max_dev"),
     ({"thigh_options": {"n_bins": 2}}, "reference.thigh_options.n_bins"),
     ({"thigh_options": {"colour": 1}}, "reference.thigh_options"),
     ({"forcing_table": 8}, "reference.forcing_table"),
     ({"forcing_table": "yes"}, "reference.forcing_table"),
     ({"ilc_transient_change": 0.0}, "reference.ilc_transient_change"),
     ({"ilc_cadence_scaled": 1}, "reference.ilc_cadence_scaled"),
     ({"ilc_cadence_power": 4.0}, "reference.ilc_cadence_power")],
)
def test_bad_options_name_the_key(options: dict, key: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(InputError) as info:
        load_reference_generator("codmp", model=str(DEFAULT_MODEL), **options)
    assert key in str(info.value)


def test_a_missing_model_is_an_input_error(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError, match="model"):
        load_reference_generator("codmp")
    with pytest.raises(InputError):
        load_reference_generator("codmp", model=str(tmp_path / "none.json"))


def test_the_bundled_model_loads() -> None:
    # if the model format changed: python3 -m sim_bench.bench_config --make-default-model
    from exo_codmp.evaluation import load_model
    from sim_bench.bench_config import DEFAULT_MODEL as BUNDLED

    assert load_model(BUNDLED).pairs


# ------------------------------------------------------------------ the thigh phase, speed paths
def _walk(gen: CoDMPReference, seconds: float, stride=lambda t: 1.1, hip=True,  # type: ignore[no-untyped-def]
          torque=lambda t: 0.0):
    """Heel force and thigh angle of a walker whose stride is ``stride(t)`` (s); rows
    (t, q_ref, dmp phase, true phase)."""
    m = Measurements(knee_rad=0.2)
    gen.reset(0.0, m)
    phi, rows = 0.0, []
    for k in range(1, round(seconds * 1000) + 1):
        t = k / 1000
        phi += 2 * math.pi / stride(t) * 1e-3
        frac = (phi / (2 * math.pi)) % 1.0
        m.heel_force_n = 500.0 if frac < 0.4 else 0.0
        m.hip_rad = hip_shape(phi % (2 * math.pi))[0] if hip else math.nan
        m.hip_rad_s = math.nan
        m.interaction_torque_nm = torque(t)
        ref = gen.update(t, 1e-3, m)
        assert ref.valid and ref.finite
        rows.append((t, ref.q_rad, gen.dmp.phase, phi % (2 * math.pi)))
    return np.array(rows)


def _phase_err(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((a - b + math.pi) % (2 * math.pi) - math.pi) / (2 * math.pi)


def test_the_thigh_phase_drives_the_dmp_once_learned() -> None:
    step = lambda t: 1.1 if t < 10.0 else 1.1 / 1.2  # noqa: E731
    gen = CoDMPReference.from_model_file(DEFAULT_MODEL)
    r = _walk(gen, 12.0, stride=step)
    s = gen.summary()
    assert s["thigh_phase"] and s["thigh_phase_ready"] and s["thigh_phase_ticks"] > 4000
    hs = CoDMPReference.from_model_file(DEFAULT_MODEL, thigh_phase=False)
    r_hs = _walk(hs, 12.0, stride=step)
    assert hs.summary()["thigh_phase_ticks"] == 0
    first = (r[:, 0] >= 10.0) & (r[:, 0] < 10.0 + 1.1 / 1.2)  # the first faster stride
    # the heel-strike phase ends that stride 1/6 of a cycle behind; the thigh phase keeps up
    # (the DMP phase also carries the heel-strike detector's few ms and the lock's lag)
    assert _phase_err(r_hs[first, 2], r_hs[first, 3]).max() > 0.1
    assert _phase_err(r[first, 2], r[first, 3]).max() < 0.03
    assert gen.dmp.period_s == pytest.approx(1.1 / 1.2, rel=0.02)  # tau follows the rate


def test_without_a_thigh_signal_the_heel_strikes_drive_the_phase() -> None:
    a = _walk(CoDMPReference.from_model_file(DEFAULT_MODEL), 6.0, hip=False)
    b = _walk(CoDMPReference.from_model_file(DEFAULT_MODEL, thigh_phase=False), 6.0)
    np.testing.assert_array_equal(a, b)  # NaN thigh: exactly the heel-strike generator


def test_the_lock_never_runs_the_phase_backwards() -> None:
    # strides of 1.1 s, then one of 1.5 s: the heel-strike phase is far behind the thigh's
    gen = CoDMPReference.from_model_file(DEFAULT_MODEL)
    r = _walk(gen, 12.0, stride=lambda t: 1.1 if not 7.0 <= t < 8.5 else 1.5)
    d = np.diff(r[:, 2]) % (2 * math.pi)
    assert np.all(d < 0.1)  # an advance of at most a few % of a cycle per ms, never negative


def test_the_forcing_table_matches_the_exact_sum() -> None:
    exact = CoDMPReference.from_model_file(DEFAULT_MODEL, forcing_table=None)
    fast = CoDMPReference.from_model_file(DEFAULT_MODEL)
    assert exact.dmp._ftab is None and fast.dmp._ftab is not None
    # with the online regression the weights change at every heel strike: no table to rebuild
    rls = CoDMPReference.from_model_file(DEFAULT_MODEL, online_regression=True)
    assert rls.dmp._ftab is None
    a, b = _walk(exact, 5.0), _walk(fast, 5.0)
    assert np.max(np.abs(a[:, 1] - b[:, 1])) < math.radians(1e-4)
    ph = np.random.default_rng(3).uniform(0.0, 2 * math.pi, 200)
    f_exact = fast.dmp.forcing(ph)  # forcing() always sums the kernels
    f_tab = np.array([fast.dmp._forcing_float(float(p)) for p in ph])
    assert np.max(np.abs(f_tab - f_exact)) < 1e-6 * np.ptp(f_exact)


def test_the_ilc_plain_float_path_is_the_array_arithmetic() -> None:
    ilc = PhaseILC(n_bins=50)
    rng = np.random.default_rng(7)
    ilc.feedforward = rng.normal(size=50)
    for ph in [*rng.uniform(0.0, 2 * math.pi, 300), 0.0, math.nextafter(2 * math.pi, 0.0)]:
        j0, j1, a = bin_interp(ph, 50)
        ff = ilc.feedforward
        assert ilc.feedforward_at(ph) == float((1.0 - a) * ff[j0] + a * ff[j1])
        j = int(phase_bin(ph, 50))
        before = ilc.to_dict()["sums"][j]
        ilc.record(ph, 1.5)
        assert ilc.to_dict()["sums"][j] == before + 1.5
    with pytest.raises(InputError, match="shape"):
        ilc.feedforward = np.zeros(3)
    with pytest.raises(ValueError, match="read-only"):  # would bypass the plain-float copy
        ilc.feedforward[0] = 1.0


def test_the_ilc_weight_blends_eq16_with_keeping_the_feedforward() -> None:
    def run(weight: float) -> np.ndarray:
        ilc = PhaseILC(n_bins=8, Q=0.9, L=0.5)
        ilc.feedforward = np.arange(8.0)
        for j in range(8):
            ilc.record((j + 0.5) * 2 * math.pi / 8, 2.0)
        ilc.end_cycle(weight)
        return ilc.feedforward

    full = 0.9 * (np.arange(8.0) + 0.5 * 2.0)  # Eq. 16
    np.testing.assert_allclose(run(1.0), full)
    np.testing.assert_allclose(run(0.0), np.arange(8.0))
    np.testing.assert_allclose(run(0.25), np.arange(8.0) + 0.25 * (full - np.arange(8.0)))
    with pytest.raises(InputError):
        run(1.5)


def test_a_stride_change_de_weights_the_ilc_update() -> None:
    gen = CoDMPReference.from_model_file(DEFAULT_MODEL, ilc_transient_change=0.01)
    _walk(gen, 6.6, stride=lambda t: 1.1 if t < 5.5 else 1.0, torque=lambda t: 1.0)
    # the 1.0 s stride after 1.1 s ones: a change of 9 %, weight 1 / (1 + 9.1^2)
    assert gen.ilc_weight_last == pytest.approx(1.0 / (1.0 + (1.0 / 1.1 - 1.0) ** 2 / 1e-4),
                                                rel=0.05)
    steady = CoDMPReference.from_model_file(DEFAULT_MODEL, ilc_transient_change=0.01)
    _walk(steady, 6.6, torque=lambda t: 1.0)
    assert steady.ilc_weight_last > 0.98  # strides within a sample (0.1 %) of each other


def test_the_cycle_error_and_removing_part_of_it() -> None:
    ilc = PhaseILC(n_bins=4, Q=1.0, L=1.0)
    assert ilc.cycle_error() is None
    for j, e in enumerate([1.0, 2.0, 3.0, 4.0]):
        ilc.record((j + 0.5) * math.pi / 2, e)
        ilc.record((j + 0.5) * math.pi / 2, e)
    np.testing.assert_allclose(ilc.cycle_error(), [1.0, 2.0, 3.0, 4.0])
    ilc.remove_from_cycle([1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(ilc.cycle_error(), [0.0, 1.0, 2.0, 3.0])
    ilc.end_cycle()
    np.testing.assert_allclose(ilc.feedforward, [0.0, 1.0, 2.0, 3.0])
    with pytest.raises(InputError):
        ilc.remove_from_cycle([1.0, math.nan, 1.0, 1.0])


def test_the_cadence_scaled_channel_learns_the_curvature_part_and_scales_with_cadence() -> None:
    gen = CoDMPReference.from_model_file(DEFAULT_MODEL, ilc_cadence_scaled=True)
    shape = np.array(gen._shape)
    assert shape.size == gen.ilc.n_bins and np.sqrt(np.mean(shape ** 2)) == pytest.approx(1.0)
    # an error exactly along the shape (at the model's cadence) goes to the channel, not the
    # phase table
    for j in range(gen.ilc.n_bins):
        gen.ilc.record((j + 0.5) * 2 * math.pi / gen.ilc.n_bins, 3.0 * shape[j])
    ff0 = gen.ilc.feedforward.copy()  # the model's, learned on the dyad
    gen.gait._strides = [gen.model_period_s]
    gen._cadence_update(1.0)
    gen.ilc.end_cycle()
    assert gen.cadence_coef == pytest.approx(gen.ilc.Q * gen.ilc.L * 3.0)
    np.testing.assert_allclose(gen.ilc.feedforward, gen.ilc.Q * ff0, atol=1e-12)  # Q only
    # read back: the channel's coupling is k (omega / omega_model)^p y''(phi): 20 % faster,
    # 20 % more (p = 1)
    m = Measurements(knee_rad=0.2, interaction_torque_nm=0.0)
    gen.reset(0.0, m)
    gen.ilc.c = 0.0
    gen.ilc.feedforward = np.zeros(gen.ilc.n_bins)  # the channel alone
    j = int(np.argmax(np.abs(shape)))
    ph = (j + 0.5) * 2 * math.pi / gen.ilc.n_bins
    gen.dmp.phase = ph
    gen.update(1e-3, 1e-3, m)
    c_model = gen.last_C
    gen.dmp.period_s = gen.model_period_s / 1.2
    gen.dmp.phase = ph
    gen.update(2e-3, 1e-3, m)
    assert gen.last_C == pytest.approx(1.2 * c_model, rel=1e-6)
    assert abs(c_model) == pytest.approx(gen.cadence_coef * abs(shape[j]), rel=1e-6)
    assert gen.summary()["ilc_cadence_coef"] == gen.cadence_coef
