"""The safety layer: a pure state machine of limits, staleness checks and latched faults.

No I/O, no clock: every call takes ``now_s`` and every input its own timestamp. Every fault
has a named :class:`FaultReason` and a defined reaction. Start with :class:`SafetyMonitor`;
``docs/controller.md`` has the state diagram and the fault table.
"""

from __future__ import annotations

from exo_codmp.safety.monitor import (
    FAULT_REACTIONS,
    FaultReason,
    Reaction,
    SafetyInputs,
    SafetyMonitor,
    SafetyState,
    SafetyVerdict,
)

__all__ = ["FAULT_REACTIONS", "FaultReason", "Reaction", "SafetyInputs", "SafetyMonitor",
           "SafetyState", "SafetyVerdict"]
