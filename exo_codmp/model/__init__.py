"""The leg model: Winter's anthropometric segments and a planar Pinocchio hip-knee leg.

SI units. Start with :func:`winter_segments` and :meth:`LegModel.from_anthropometrics`
(or :meth:`LegModel.from_config`); ``docs/controller.md`` describes the model.
"""

from __future__ import annotations

from exo_codmp.model.anthropometry import WINTER_TABLE, LegSegments, Segment, winter_segments
from exo_codmp.model.leg import LegModel, rod_inertia

__all__ = ["WINTER_TABLE", "LegModel", "LegSegments", "Segment", "rod_inertia",
           "winter_segments"]
