"""Fixtures of the campaign tests (helpers: campaign_helpers.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


@pytest.fixture(autouse=True)
def _tasks_importable(monkeypatch: pytest.MonkeyPatch) -> None:
    # local pool workers are forked and see sys.path; spawned ones (Dask nannies) read it too
    monkeypatch.syspath_prepend(str(HERE))


@pytest.fixture(scope="session")
def two_datasets(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two small synthetic datasets (1 pair, 2 trials of 8 s; seeds 3 and 4)."""
    from sim_bench.synth import SynthConfig, write_synth

    root = tmp_path_factory.mktemp("campaign-data")
    a, b = root / "a", root / "b"
    write_synth(a, SynthConfig(pairs=1, trials=2, seed=3, duration_s=8.0))
    write_synth(b, SynthConfig(pairs=1, trials=2, seed=4, duration_s=8.0))
    return a, b
