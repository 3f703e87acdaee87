"""Fuzzing of the files users hand us: counts of inputs tried, reported at the end of the run.

Each fuzz target records, per input, what happened (``valid``, ``input error``); anything else
fails the test. The totals are printed in pytest's terminal summary ("fuzz counts") and are
what ``docs/input-files.md`` quotes.
"""

from __future__ import annotations

import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fuzz_helpers import COUNTS


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if not COUNTS:
        return
    terminalreporter.section("fuzz counts (inputs tried per target)")
    totals: defaultdict[str, Counter[str]] = defaultdict(Counter)
    for (target, outcome), n in COUNTS.items():
        totals[target][outcome] += n
    for target in sorted(totals):
        c = totals[target]
        detail = ", ".join(f"{k} {v}" for k, v in sorted(c.items()))
        terminalreporter.write_line(f"{target}: {sum(c.values())} inputs ({detail})")
