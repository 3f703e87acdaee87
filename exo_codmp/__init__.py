"""exo_codmp: Co-DMP reference generation and torque-limited control for knee exoskeletons.

Fits Co-DMP models offline from three-legged walking datasets (``dataset``, ``signals``,
``dmp``, ``evaluation``), and runs them on a powered knee exoskeleton at 1 kHz (``runtime``
wiring ``model``, ``control``, ``safety`` and the CAN layer ``hw``); ``cli`` is the
``exo-codmp`` command. Lower layers never import higher ones: math and signals know nothing
of CAN, ``hw`` nothing of DMPs, only ``runtime`` reads the wall clock. Start with README.md
and docs/README.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"
__all__ = ["PeriodicDMP", "__version__"]

if TYPE_CHECKING:  # pragma: no cover
    from exo_codmp.dmp import PeriodicDMP


def __getattr__(name: str) -> Any:
    # Lazy so that ``import exo_codmp.hw`` does not pull in the math layer.
    if name == "PeriodicDMP":
        from exo_codmp.dmp import PeriodicDMP

        return PeriodicDMP
    raise AttributeError(f"module 'exo_codmp' has no attribute {name!r}")
