"""Unit conversions used at the edges (SI inside: radians, seconds, newtons).

Degrees appear only where a person reads or writes a value (reports, CSV columns named
``*_deg``); multiply by these constants, never by an unnamed ``180 / pi``.
"""

from __future__ import annotations

import math

__all__ = ["DEG_PER_RAD", "RAD_PER_DEG"]

#: degrees in one radian: ``angle_deg = angle_rad * DEG_PER_RAD``
DEG_PER_RAD = 180.0 / math.pi
#: radians in one degree: ``angle_rad = angle_deg * RAD_PER_DEG``
RAD_PER_DEG = math.pi / 180.0
