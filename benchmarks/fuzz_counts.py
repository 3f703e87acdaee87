"""Run the suite's fuzz targets on N seeded inputs each and count failures by kind.

The targets of ``tests/fuzz`` (the same mutations, the same checks), driven by
``random.Random(seed)`` for seeds 0..N-1 instead of hypothesis, and not stopping at the first
failure, so that a whole population can be counted, e.g. on an older checkout::

    PYTHONPATH=/path/to/checkout python benchmarks/fuzz_counts.py 200

prints per target "N inputs, F failures" and the most common kinds (a foreign exception's
type, or the first line of a message that broke the one-line rule). docs/input-files.md quotes
the counts.
"""

from __future__ import annotations

import collections
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "fuzz"))

import test_fuzz_dataset as dataset_targets  # noqa: E402
import test_fuzz_loaders as loader_targets  # noqa: E402


def main(n: int) -> None:
    targets = {
        "model file (run --check)": loader_targets._model_target,
        "runtime config (run --check)": loader_targets._config_target,
        **{f"{k} (loader)": v for k, v in loader_targets.LIBRARY_TARGETS.items()},
        "dataset.toml (inspect)": dataset_targets._toml_target,
        "trial CSV (inspect)": dataset_targets._csv_target,
    }
    total = 0
    for name, fn in targets.items():
        fails: collections.Counter[str] = collections.Counter()
        for seed in range(n):
            try:
                fn(random.Random(seed))
            except AssertionError as err:
                lines = str(err).split("\n")
                fails[next((ln for ln in lines if "Error" in ln or "Warning" in ln),
                           lines[0])[:100]] += 1
            except Exception as err:  # a foreign exception escaped the loader
                fails[type(err).__name__] += 1
        total += sum(fails.values())
        print(f"{name}: {n} inputs, {sum(fails.values())} failures", flush=True)
        for kind, count in fails.most_common(8):
            print(f"    {count:4d}  {kind}", flush=True)
    print(f"total: {n * len(targets)} inputs, {total} failures")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200)
