"""Acquisition: record a three-legged walking trial from the rig's CAN sensors into a dataset.

The rig's sensors (profiles ``rig_knee_encoders``, ``rig_load_cell``, ``rig_imu_yaw``,
``rig_smart_shoe`` for P1 and P2, see ``docs/can-profiles.md``) broadcast on one bus. The
recorder reads them through the same :class:`exo_codmp.hw.SensorDriver` s the controller uses,
samples the latest value of every channel at ``sample_rate_hz`` on the runtime loop (sample
and hold; NaN while a sensor is silent for longer than ``stale_s``, flags a fault, or sends its
"not available" code) and appends the trial to a dataset in format v1 with the raw columns
``time_s, knee_p1_deg, knee_p2_deg, force_n, yaw_deg`` and the smart-shoe channels
``heel_pK_n, mtp1_pK_n, mtp4_pK_n, toe_pK_n`` (the dataset reader does the post-processing:
Eq. 1 projection, 10 Hz filter, heel strikes, cycles). ``time_s`` starts at 0 at the first
frame received. A sample counts (:attr:`RigRecorder.samples`) once a frame has arrived at or
after it: the samples taken while the rig has gone silent (until ``stop_after_silence_s``
ends the recording) are not part of the trial. ``exo-codmp record`` streams the samples to
the trial's CSV as they are taken (:mod:`exo_codmp.runtime.stream`).

Configuration (``rig.toml``)::

    sample_rate_hz = 500.0
    stale_s = 0.05
    stop_after_silence_s = 1.0     # end when every sensor has been silent this long
    yaw0_deg = 0.0                 # alpha_0 of Eq. 1, written to the trial entry
    [bus]                          # python-can arguments (as in exo-codmp run)
    interface = "socketcan"
    channel = "can0"
    [sensors]                      # profile names or paths ("" = not fitted)
    knee_encoders = "rig_knee_encoders"
    load_cell = "rig_load_cell"
    imu_yaw = "rig_imu_yaw"
    smart_shoe = "rig_smart_shoe"
    shoe_p2_id_offset = 1          # P2's shoe frame id = the profile's id + this
    [[participants]]               # used only to create the dataset if it does not exist
    id = "11"
    pair = 1
    role = "P1"
    tied_leg = "R"
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.errors import InputError
from exo_codmp.runtime.config import BusConfig
from exo_codmp.runtime.recorder import SessionRecorder
from exo_codmp.units import DEG_PER_RAD

__all__ = ["RIG_COLUMNS", "RigConfig", "RigRecorder", "RigSensorsConfig", "load_rig_config"]

_SHOE = ("heel", "mtp1", "mtp4", "toe")
RIG_COLUMNS = ("time_s", "knee_p1_deg", "knee_p2_deg", "force_n", "yaw_deg",
               *(f"{c}_p{k}_n" for k in (1, 2) for c in _SHOE))


@dataclass(frozen=True)
class RigSensorsConfig:
    knee_encoders: str = "rig_knee_encoders"
    load_cell: str = "rig_load_cell"
    imu_yaw: str = "rig_imu_yaw"
    smart_shoe: str = "rig_smart_shoe"
    shoe_p2_id_offset: int = 1

    def __post_init__(self) -> None:
        if not self.knee_encoders:
            raise InputError("the knee encoders are required", key="knee_encoders")
        if not 0 <= self.shoe_p2_id_offset <= 0x7FF:
            raise InputError("must be in [0, 2047]", key="shoe_p2_id_offset")


@dataclass(frozen=True)
class RigConfig:
    sample_rate_hz: float = 500.0
    stale_s: float = 0.05
    stop_after_silence_s: float = 1.0
    yaw0_deg: float = 0.0
    bus: BusConfig = field(default_factory=BusConfig)
    sensors: RigSensorsConfig = field(default_factory=RigSensorsConfig)
    participants: tuple[dict[str, Any], ...] = ()

    def __post_init__(self) -> None:
        for key, lo, hi in (("sample_rate_hz", 1.0, 10_000.0), ("stale_s", 1e-4, 10.0),
                            ("stop_after_silence_s", 1e-3, 3600.0), ("yaw0_deg", -360.0, 360.0)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and lo <= v <= hi):
                raise InputError(f"must be a number in [{lo:g}, {hi:g}], got {v!r}", key=key)
        for i, p in enumerate(self.participants):
            if not isinstance(p, dict):
                raise InputError("must be a table", key=f"participants[{i + 1}]")


def load_rig_config(path: str | PathLike[str]) -> RigConfig:
    """Load and validate a rig TOML (errors name the file and key)."""
    from exo_codmp.config import config_from_dict, load_toml

    p = Path(path)
    data = dict(load_toml(p))
    parts = data.pop("participants", [])
    if not isinstance(parts, list):
        raise InputError("must be an array of tables", source=p, key="participants")
    cfg = config_from_dict(RigConfig, data, source=p)
    return dataclasses.replace(cfg, participants=tuple(parts))


class RigRecorder:
    """The rig's sensor drivers on one node, sampled into a :class:`SessionRecorder`.

    Parameters
    ----------
    node:
        A :class:`exo_codmp.hw.CanNode` (non-threaded ``poll``).
    config:
        :class:`RigConfig`.
    """

    def __init__(self, node: Any, config: RigConfig) -> None:
        from exo_codmp.hw import SensorDriver, load_sensor_profile

        self.node = node
        self.config = config
        sc = config.sensors
        self.knee = SensorDriver(node, load_sensor_profile(sc.knee_encoders))
        self.load = SensorDriver(node, load_sensor_profile(sc.load_cell)) if sc.load_cell \
            else None
        self.yaw = SensorDriver(node, load_sensor_profile(sc.imu_yaw)) if sc.imu_yaw else None
        self.shoes: list[Any] = []
        if sc.smart_shoe:
            prof = load_sensor_profile(sc.smart_shoe)
            self.shoes.append(SensorDriver(node, prof))
            p2 = dataclasses.replace(prof, arbitration_id=prof.arbitration_id
                                     + sc.shoe_p2_id_offset, name=prof.name + "_p2")
            self.shoes.append(SensorDriver(node, p2))
        self.recorder = SessionRecorder(RIG_COLUMNS)
        self._row = self.recorder.row_buffer()
        self.t_first_s = math.nan
        self.t_last_frame_s = math.nan
        #: Rows of the recorder up to and including the sample at the last frame's arrival:
        #: the samples of the trial (rows after it are the rig's silence).
        self.samples = 0

    def stream_columns(self) -> tuple[str, ...]:
        """The columns of the configured sensors, in :data:`RIG_COLUMNS` order (what a
        streamed trial's CSV holds; the force needs both the load cell and the yaw)."""
        names = ["time_s", "knee_p1_deg", "knee_p2_deg"]
        if self.load is not None and self.yaw is not None:
            names += ["force_n", "yaw_deg"]
        for k in range(len(self.shoes)):
            names += [f"{c}_p{k + 1}_n" for c in _SHOE]
        return tuple(names)

    @property
    def duration_s(self) -> float:
        """Time of the last frame since the first (0 before the first)."""
        return 0.0 if math.isnan(self.t_first_s) else self.t_last_frame_s - self.t_first_s

    @property
    def drivers(self) -> list[Any]:
        return [d for d in (self.knee, self.load, self.yaw, *self.shoes) if d is not None]

    def _value(self, drv: Any, name: str, now_s: float, bad_flags: tuple[str, ...]) -> float:
        st = drv.state if drv is not None else None
        if st is None or now_s - st.rx_time_s > self.config.stale_s:
            return math.nan
        if any(f in st.flags for f in bad_flags):
            return math.nan
        v = st.values.get(name, math.nan)
        return float(v)

    def frames(self) -> int:
        return int(sum(d.counters.frames for d in self.drivers))

    def lost(self) -> int:
        return int(sum(d.counters.lost_frames for d in self.drivers))

    def tick(self, t_s: float, dt_s: float) -> None:
        """Poll the bus and append one sample (once the first frame has arrived)."""
        before = self.frames()
        self.node.poll(t_s)
        fresh = self.frames() > before
        if fresh:
            self.t_last_frame_s = t_s
            if math.isnan(self.t_first_s):
                # time 0 = the first frame's arrival (the time base of the recording)
                self.t_first_s = t_s
        if math.isnan(self.t_first_s):
            return
        r = self._row
        r[0] = t_s - self.t_first_s
        r[1] = self._value(self.knee, "knee_p1_rad", t_s, ("p1_fault",)) * DEG_PER_RAD
        r[2] = self._value(self.knee, "knee_p2_rad", t_s, ("p2_fault",)) * DEG_PER_RAD
        r[3] = self._value(self.load, "tension_n", t_s, ("sensor_fault",))
        r[4] = self._value(self.yaw, "yaw_rad", t_s, ("sensor_fault",)) * DEG_PER_RAD
        i = 5
        for k in range(2):
            drv = self.shoes[k] if k < len(self.shoes) else None
            for c in _SHOE:
                r[i] = self._value(drv, f"{c}_n", t_s, ("sensor_fault",))
                i += 1
        self.recorder.append(r)
        if fresh:
            self.samples = self.recorder.rows

    def silent_for(self, t_s: float) -> float:
        """Seconds since the last frame (inf before the first)."""
        return math.inf if math.isnan(self.t_last_frame_s) else t_s - self.t_last_frame_s

    def columns(self) -> dict[str, np.ndarray]:
        """The recorded columns, without channels that never carried a value, trimmed to the
        last frame received."""
        a = self.recorder.rows_between(0, self.samples)
        cols = {c: a[:, i].copy() for i, c in enumerate(self.recorder.columns)
                if c in self.stream_columns()}
        out = {}
        for k, v in cols.items():
            if k in ("time_s", "knee_p1_deg", "knee_p2_deg") or np.isfinite(v).any():
                out[k] = v
        if ("force_n" in out) != ("yaw_deg" in out):  # the format needs both or neither
            out.pop("force_n", None)
            out.pop("yaw_deg", None)
        for who in (1, 2):  # a shoe's four channels go together
            names = [f"{c}_p{who}_n" for c in _SHOE]
            if not all(n in out for n in names):
                for n in names:
                    out.pop(n, None)
        return out
