"""Task functions of the campaign tests (top-level, so local and Dask workers import them).

``work(inputs, settings, seed)`` returns floats drawn from the seed (so identity checks compare
real bits) and, on request, misbehaves:

* ``inputs["gated"]``: waits for the file ``settings["gate"]`` (polled, with a deadline);
* ``inputs["die_once"]``: the first attempt creates the marker file named there and kills its
  own worker process with SIGKILL (a worker dying mid-task); the next attempt succeeds;
* ``inputs["always_die"]``: kills its worker process every time;
* ``inputs["raise"]``: raises ``ValueError`` naming the task.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np

GATE_DEADLINE_S = 30.0


def work(inputs: dict[str, Any], settings: dict[str, Any], seed: int) -> dict[str, Any]:
    if inputs.get("gated"):
        gate = Path(settings["gate"])
        deadline = time.monotonic() + GATE_DEADLINE_S
        while not gate.exists():
            if time.monotonic() > deadline:
                raise TimeoutError(f"gate {gate} never opened")
            time.sleep(0.01)  # a task waiting for its input, not a test's synchronisation
    marker = inputs.get("die_once")
    if marker and not os.path.exists(marker):
        Path(marker).write_text("died once\n")
        os.kill(os.getpid(), signal.SIGKILL)
    if inputs.get("always_die"):
        os.kill(os.getpid(), signal.SIGKILL)
    if inputs.get("raise"):
        raise ValueError(f"task {inputs['i']} refuses its input")
    rng = np.random.default_rng(seed)
    x = float(inputs["i"])
    return {"i": inputs["i"], "y": x * float(settings["scale"]) + rng.random(3),
            "third": x / 3.0}
