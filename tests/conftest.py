"""Shared test configuration.

Hypothesis runs derandomized (seeded from the test) so every run, here and in CI, is the
same; ``REPO`` and ``SHARED`` locate the checkout and the read-only ``../shared`` folder.
"""

from __future__ import annotations

import os
from pathlib import Path

from hypothesis import HealthCheck, settings

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
MOORE2015 = SHARED / "data" / "moore2015"

settings.register_profile(
    "repo",
    derandomize=True,
    deadline=None,
    max_examples=100,
    suppress_health_check=[HealthCheck.too_slow],
    print_blob=True,
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repo"))


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The checkout's top folder."""
    return REPO


@pytest.fixture(scope="session")
def moore2015_dir() -> Path:
    """``../shared/data/moore2015``: real treadmill walking (knee angles, GRF, heel strikes)."""
    if not (MOORE2015 / "UnpertPre_data.csv").exists():
        pytest.fail(f"real data missing: {MOORE2015} (shared/ must sit beside the checkout)")
    return MOORE2015


def pytest_terminal_summary(terminalreporter, exitstatus, config):  # type: ignore[no-untyped-def]
    """The fuzz targets' input counts (``tests/fuzz_counts.py``), when any ran."""
    from fuzz_counts import FUZZ

    if not FUZZ:
        return
    terminalreporter.section("fuzz counts (inputs tried)")
    for name in sorted(FUZZ):
        terminalreporter.write_line(f"{name}: {FUZZ[name]:,}")
