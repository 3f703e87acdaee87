"""How many inputs each fuzz target tried in this pytest run (printed in the terminal summary
by ``tests/conftest.py``: issue 13 asks for the counts)."""

from __future__ import annotations

from collections import Counter

#: target name -> inputs tried (and ``<target>: <outcome>`` -> how many ended that way)
FUZZ: Counter[str] = Counter()
