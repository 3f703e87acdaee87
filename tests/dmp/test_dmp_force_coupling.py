"""The learned, gated force coupling (improved): no harm on a control, helps when informative."""

from __future__ import annotations

import numpy as np

from exo_codmp.dmp import CoDMPLearner, LearnerConfig
from sim_bench.synth import SynthConfig, synthesize
from sim_bench.synth.generate import COUPLING_PRESETS


def _means(coupling: str, seed: int) -> tuple[float, float]:
    """Mean RMSE (first 5 predicted cycles, true heel strikes) of coupled and uncoupled."""
    ds = synthesize(SynthConfig(pairs=2, trials=2, seed=seed, fs_hz=100.0, duration_s=10.0,
                                **COUPLING_PRESETS[coupling]))
    lr = CoDMPLearner(LearnerConfig.improved())
    cpl, unc = [], []
    for sim in ds.sims.values():
        t = np.arange(sim.time_s.size) * 0.01  # resample onto a uniform grid
        ys = [np.interp(t, sim.time_s, sim.knee_deg[r]) for r in ("P1", "P2")]
        f = np.interp(t, sim.time_s, sim.force_sagittal_true_n)
        cyc = []
        for r in ("P1", "P2"):
            hs = np.round(sim.heel_strikes_s[r] / 0.01).astype(int)
            hs = hs[hs < t.size]
            cyc.append([(int(a), int(b)) for a, b in zip(hs[:-1], hs[1:], strict=True)])
        res = lr.run(t, ys[0], ys[1], f, cyc[0], cyc[1])
        for yh, yu, y, cy in ((res.y1_hat, res.y1_dmp, ys[0], cyc[0]),
                              (res.y2_hat, res.y2_dmp, ys[1], cyc[1])):
            m = np.zeros(t.size, bool)
            for a, b in cy[1:6]:
                m[a:b] = True
            cpl.append(np.sqrt(np.mean((yh[m] - y[m]) ** 2)))
            unc.append(np.sqrt(np.mean((yu[m] - y[m]) ** 2)))
    return float(np.mean(cpl)), float(np.mean(unc))


def test_force_coupling_does_no_harm_on_the_control() -> None:
    for seed in (0, 1):
        c, u = _means("control", seed)
        assert c <= 1.01 * u, (seed, c, u)


def test_force_coupling_helps_when_the_force_is_informative() -> None:
    gains = [1.0 - c / u for c, u in (_means("informative", s) for s in (0, 1))]
    assert min(gains) > 0.0 and float(np.mean(gains)) > 0.01, gains
