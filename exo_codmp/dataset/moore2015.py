"""Import the treadmill-walking export of Moore, Hnat & van den Bogert (2015) as a dataset.

The export (PeerJ 3:e918; the files ``*_data.csv``, ``*_event.csv`` and ``SubjectInfo.csv``
of one unperturbed block, see ``docs/dataset-format.md``, "Importing real gait data") holds
ONE person on a split-belt treadmill, time stamps nominally 100 Hz but irregular, joint
angles in radians, each belt's ground reaction force, and the authors' labelled heel
strikes and toe-offs. :func:`import_moore2015` writes it as a format 1.2 dataset of
``kind = "single-walker"``: one "pair" that is one person, P1 the left leg and P2 the right
leg, so that the pair-based tools (``inspect``, ``fit``) run on it unchanged. There is no
interaction force: the Co-DMP runs uncoupled on it.

Columns written (every sample on a uniform grid, see :func:`resample_moore`):

=================  ==========================  ============================================
column             from                        note
=================  ==========================  ============================================
``time_s``         ``time``                    ``t_first + i / fs_hz`` (original time axis)
``knee_p1_deg``    ``LeftKneeFlexionAngle``    rad -> deg, flexion positive
``knee_p2_deg``    ``RightKneeFlexionAngle``
``thigh_p1_deg``   ``LeftHipFlexionAngle``     thigh relative to the trunk (``trunk``)
``thigh_p2_deg``   ``RightHipFlexionAngle``
``grf_p1_n``       ``LeftGRF_y``               the left belt's vertical force [N]
``grf_p2_n``       ``RightGRF_y``              the right belt's
=================  ==========================  ============================================

and the labelled events ``lhs``, ``lto``, ``rhs``, ``rto`` as the trial's
``heel_strikes_p1_s``, ``toe_offs_p1_s``, ``heel_strikes_p2_s``, ``toe_offs_p2_s``.
Every problem with an input file is a :class:`~exo_codmp.dataset.errors.DatasetError`
naming the file and its line or column (exit status 2 at the command line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from exo_codmp.dataset.csvio import CsvTable, read_csv
from exo_codmp.dataset.errors import (
    EmptyFileError,
    FormatError,
    MissingColumnError,
    MissingFileError,
    NonNumericError,
    TimeOrderError,
)
from exo_codmp.dataset.model import KIND_SINGLE, NewTrial
from exo_codmp.dataset.writer import write_dataset
from exo_codmp.errors import InputError
from exo_codmp.output_contract import OutputClaim, file_sha256
from exo_codmp.signals import resample_uniform
from exo_codmp.units import DEG_PER_RAD

__all__ = ["DEFAULT_FS_HZ", "EVENT_COLUMNS", "SIGNAL_COLUMNS", "MooreImport", "import_moore2015",
           "read_events", "read_moore_data", "read_subject_info", "resample_moore"]

FloatArray = NDArray[np.float64]

#: The grid the recording is resampled onto [Hz] (the export's nominal rate).
DEFAULT_FS_HZ = 100.0
#: dataset column <- export column, and the factor applied.
SIGNAL_COLUMNS: dict[str, tuple[str, float]] = {
    "knee_p1_deg": ("LeftKneeFlexionAngle", DEG_PER_RAD),
    "knee_p2_deg": ("RightKneeFlexionAngle", DEG_PER_RAD),
    "thigh_p1_deg": ("LeftHipFlexionAngle", DEG_PER_RAD),
    "thigh_p2_deg": ("RightHipFlexionAngle", DEG_PER_RAD),
    "grf_p1_n": ("LeftGRF_y", 1.0),
    "grf_p2_n": ("RightGRF_y", 1.0),
}
#: dataset event key <- column of the event file.
EVENT_COLUMNS: dict[str, str] = {
    "heel_strikes_p1_s": "lhs",
    "toe_offs_p1_s": "lto",
    "heel_strikes_p2_s": "rhs",
    "toe_offs_p2_s": "rto",
}
TIME_COLUMN = "time"
#: A joint angle beyond half a turn [rad] is not a walking angle: a corrupt or unit-mixed file.
ANGLE_LIMIT_RAD = math.pi
#: Bound of a ground reaction force cell [N] (the dataset format's bound of ``*_n``).
FORCE_LIMIT_N = 1.0e6
#: Plausible body mass [kg] and height [m] (those of :func:`exo_codmp.model.winter_segments`).
MASS_RANGE_KG = (10.0, 300.0)
HEIGHT_RANGE_M = (0.5, 2.5)
SUBJECT_INFO = "SubjectInfo.csv"


@dataclass(frozen=True)
class MooreImport:
    """What :func:`import_moore2015` wrote and what it found."""

    out: Path
    samples_in: int
    recorded_t0_s: float
    recorded_t1_s: float
    samples_out: int
    fs_hz: float
    t0_s: float
    t1_s: float
    largest_gap_s: float
    events: dict[str, int]
    events_in_file: dict[str, int]
    mass_kg: float
    height_m: float
    walker: str


# ----------------------------------------------------------------------------- reading
def _column(table: CsvTable, name: str, source: str, what: str) -> FloatArray:
    if name not in table.names:
        raise MissingColumnError(f"missing column of the {what}", source=source,
                                 line=table.header_line, column=name)
    return np.ascontiguousarray(table.data[:, table.names.index(name)])


def read_moore_data(path: Path, display: str | None = None
                    ) -> tuple[FloatArray, dict[str, FloatArray]]:
    """Read the data export: (time [s], dataset column -> values in the dataset's units).

    Checks: the columns of :data:`SIGNAL_COLUMNS` and ``time`` present; ``time`` with no
    empty cell, strictly increasing; angles within +-pi rad; forces within +-1e6 N.
    NaN cells of the signals are kept (missing values, as in the dataset format).
    """
    src = display if display is not None else str(path)
    table = read_csv(path, src)
    what = "Moore 2015 data export"
    t = _column(table, TIME_COLUMN, src, what)
    out: dict[str, FloatArray] = {}
    for col, (name, _) in SIGNAL_COLUMNS.items():
        out[col] = _column(table, name, src, what)
    nan_t = np.flatnonzero(np.isnan(t))
    if nan_t.size:
        raise NonNumericError("time must not be empty or NaN", source=src,
                              line=int(table.line_numbers[nan_t[0]]), column=TIME_COLUMN)
    if t.size < 2:
        raise EmptyFileError("needs at least 2 samples", source=src,
                             line=int(table.line_numbers[0]))
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise TimeOrderError(f"time is not strictly increasing ({t[k]:.9g} after "
                             f"{t[k - 1]:.9g})", source=src,
                             line=int(table.line_numbers[k]), column=TIME_COLUMN)
    for col, (name, factor) in SIGNAL_COLUMNS.items():
        x = out[col]
        limit = ANGLE_LIMIT_RAD if factor != 1.0 else FORCE_LIMIT_N
        with np.errstate(invalid="ignore"):
            badv = np.flatnonzero(np.abs(x) > limit)
        if badv.size:
            r = int(badv[0])
            unit = "rad (an angle in degrees?)" if factor != 1.0 else "N"
            raise NonNumericError(f"value {x[r]:.6g} is beyond +-{limit:.6g} {unit}",
                                  source=src, line=int(table.line_numbers[r]), column=name)
        out[col] = x * factor
    return t, out


def read_events(path: Path, t0_s: float, t1_s: float, display: str | None = None
                ) -> dict[str, FloatArray]:
    """Read the event file: dataset event key -> times [s].

    Each of ``lhs``, ``lto``, ``rhs``, ``rto`` must be present; a column is its times,
    strictly increasing, then only NaN (the padding of a shorter column). Every time must
    lie within the data's recording ``[t0_s, t1_s]``: an event file of another recording
    is refused, naming the line and column.
    """
    src = display if display is not None else str(path)
    table = read_csv(path, src)
    out: dict[str, FloatArray] = {}
    for key, name in EVENT_COLUMNS.items():
        x = _column(table, name, src, "Moore 2015 event file")
        nan = np.isnan(x)
        n = int(np.argmax(nan)) if nan.any() else x.size
        after = np.flatnonzero(~nan[n:])
        if after.size:
            r = n + int(after[0])
            raise NonNumericError(f"an event time after the column's padding (empty or NaN "
                                  f"at line {int(table.line_numbers[n])})", source=src,
                                  line=int(table.line_numbers[r]), column=name)
        v = x[:n]
        bad = np.flatnonzero(np.diff(v) <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise TimeOrderError(f"event times are not strictly increasing ({v[k]:.9g} after "
                                 f"{v[k - 1]:.9g})", source=src,
                                 line=int(table.line_numbers[k]), column=name)
        outside = np.flatnonzero((v < t0_s) | (v > t1_s))
        if outside.size:
            k = int(outside[0])
            raise FormatError(f"event at {v[k]:.9g} s is outside the data's recording "
                              f"({t0_s:.9g} to {t1_s:.9g} s): not the event file of this "
                              "recording?", source=src, line=int(table.line_numbers[k]),
                              column=name)
        out[key] = np.ascontiguousarray(v)
    return out


def read_subject_info(path: Path) -> tuple[str, float | None, float | None, float | None]:
    """``SubjectInfo.csv`` (columns ``id``, ``age``, ``mass`` [kg], ``height`` [m], one
    row): (id, age, mass_kg, height_m); a missing column gives None for it."""
    src = str(path)
    table = read_csv(path, src)
    if table.data.shape[0] != 1:
        raise FormatError(f"expected one subject row, found {table.data.shape[0]}", source=src,
                          line=int(table.line_numbers[1]))
    row = {n: float(table.data[0, j]) for j, n in enumerate(table.names)}
    line = int(table.line_numbers[0])

    def get(name: str) -> float | None:
        v = row.get(name)
        return None if v is None or math.isnan(v) else v

    sid = get("id")
    walker = (str(int(sid)) if sid is not None and sid == int(sid) else
              (f"{sid:g}" if sid is not None else path.parent.name or "walker"))
    for name, rng in (("mass", MASS_RANGE_KG), ("height", HEIGHT_RANGE_M)):
        v = get(name)
        if v is not None and not rng[0] <= v <= rng[1]:
            raise NonNumericError(f"{name} {v:g} is outside the plausible {rng[0]:g}-{rng[1]:g}",
                                  source=src, line=line, column=name)
    return walker, get("age"), get("mass"), get("height")


# ----------------------------------------------------------------------------- converting
def resample_moore(t: FloatArray, columns: dict[str, FloatArray], fs_hz: float,
                   start_s: float | None = None, end_s: float | None = None
                   ) -> tuple[FloatArray, dict[str, FloatArray], FloatArray]:
    """The recorded samples with ``start_s <= time <= end_s``, linearly interpolated onto
    ``t_first + i / fs_hz`` (``t_first`` the first of them; the last grid point at or before
    the last of them): :func:`exo_codmp.signals.resample_uniform`, the rule of the
    dataset's own processing, so processing the written trial changes nothing. Returns
    (grid, dataset column -> values on it, the recorded time stamps used)."""
    a = float(t[0]) if start_s is None else float(start_s)
    b = float(t[-1]) if end_s is None else float(end_s)
    keep = (t >= a) & (t <= b)
    if int(keep.sum()) < 2:
        raise InputError(f"the window {a:g} to {b:g} s holds {int(keep.sum())} recorded "
                         f"sample(s) (the recording: {t[0]:g} to {t[-1]:g} s); at least 2 "
                         "are needed", key="--start-s")
    tw = t[keep]
    out: dict[str, FloatArray] = {}
    tu = tw
    for col, x in columns.items():
        tu, out[col] = resample_uniform(tw, x[keep], fs_hz)
    return tu, out, tw


def _person(value: object, key: str, rng: tuple[float, float], unit: str) -> float:
    v = float(value)  # type: ignore[arg-type]
    if not (math.isfinite(v) and rng[0] <= v <= rng[1]):
        raise InputError(f"must be within {rng[0]:g}-{rng[1]:g} {unit}, got {value!r}", key=key)
    return v


def import_moore2015(
    data_csv: str | Path,
    events_csv: str | Path,
    out: str | Path | OutputClaim,
    *,
    mass_kg: float | None = None,
    height_m: float | None = None,
    fs_hz: float = DEFAULT_FS_HZ,
    start_s: float | None = None,
    end_s: float | None = None,
) -> MooreImport:
    """Convert one block of the Moore 2015 export into a single-walker dataset at ``out``.

    ``mass_kg`` / ``height_m`` default to ``SubjectInfo.csv`` beside ``data_csv`` (and are
    required without it). ``start_s``/``end_s`` cut a window of the recording (default:
    all of it); events outside the written recording are left out. ``out`` is written with
    :func:`exo_codmp.dataset.write_dataset` (a claim from the command, or a path).
    """
    data_path, events_path = Path(data_csv), Path(events_csv)
    if not (math.isfinite(fs_hz) and 20.0 <= fs_hz <= 1000.0):
        raise InputError(f"must be within 20-1000 Hz, got {fs_hz!r}", key="--fs-hz")
    t, cols = read_moore_data(data_path, str(data_csv))
    events_all = read_events(events_path, float(t[0]), float(t[-1]), str(events_csv))
    info = data_path.parent / SUBJECT_INFO
    walker, age, info_mass, info_height = (read_subject_info(info) if info.is_file() else
                                           (data_path.stem, None, None, None))
    for opt, given, found, col in (("--mass-kg", mass_kg, info_mass, "mass"),
                                   ("--height-m", height_m, info_height, "height")):
        if given is None and found is None:
            why = (f"has no {col} column" if info.is_file() else
                   f"not found beside {data_path.name}")
            raise MissingFileError(f"{why}: give {opt}", source=str(info))
    mass_kg = info_mass if mass_kg is None else mass_kg
    height_m = info_height if height_m is None else height_m
    mass = _person(mass_kg, "--mass-kg", MASS_RANGE_KG, "kg")
    height = _person(height_m, "--height-m", HEIGHT_RANGE_M, "m")
    if start_s is not None and end_s is not None and not end_s > start_s:
        raise InputError(f"must be after --start-s {start_s:g} s, got {end_s:g}", key="--end-s")
    tu, uni, used = resample_moore(t, cols, fs_hz, start_s, end_s)
    t0, t1 = float(tu[0]), float(tu[-1])
    events = {k: v[(v >= t0) & (v <= t1)] for k, v in events_all.items()}
    person: dict[str, object] = {"walker": walker, "mass_kg": mass,
                                 "height_cm": round(height * 100.0, 6)}
    if age is not None and age > 0:
        person["age"] = age
    parts = [{"id": f"{walker}-L", "pair": 1, "role": "P1", "tied_leg": "L", **person,
              "notes": "left leg (single walker: P1 and P2 are one person's legs)"},
             {"id": f"{walker}-R", "pair": 1, "role": "P2", "tied_leg": "R", **person,
              "notes": "right leg (single walker: P1 and P2 are one person's legs)"}]
    gap = float(np.diff(used).max())
    meta = {
        "source": "Moore, Hnat & van den Bogert (2015), PeerJ 3:e918, doi 10.7717/peerj.918",
        "converted_by": "exo-codmp import moore2015",
        "data_file": data_path.name, "data_sha256": file_sha256(data_path),
        "events_file": events_path.name, "events_sha256": file_sha256(events_path),
        "resampling": (f"linear interpolation of the recorded samples from {t0:.6g} to "
                       f"{float(tu[-1]):.6g} s onto t0 + i / {fs_hz:g} Hz"),
        "samples_recorded": int(used.size),
        "largest_gap_s": gap,
        "mapping": "P1 = left leg, P2 = right leg of one walker; thigh = hip flexion "
                   "(thigh relative to the trunk); grf = each belt's vertical force (y)",
    }
    trial = NewTrial(
        pair=1, trial=1, file="walk.csv",
        columns={"time_s": tu, **{c: uni[c] for c in SIGNAL_COLUMNS}},
        events=events,
        notes=f"treadmill walking, {data_path.name}, resampled to {fs_hz:g} Hz",
        comments=(f"Moore et al. 2015, {data_path.name}: walker {walker}, left leg = P1, "
                  f"right leg = P2; resampled to {fs_hz:g} Hz",))
    root = write_dataset(
        out, name=f"moore2015 walker {walker} ({data_path.stem})", kind=KIND_SINGLE,
        thigh_reference="trunk", participants=parts, trials=[trial], metadata=meta,
        description="One person walking on a split-belt treadmill (no partner, no interaction "
                    "force): P1 is the left leg, P2 the right leg.")
    return MooreImport(
        out=root, samples_in=int(used.size), recorded_t0_s=float(used[0]),
        recorded_t1_s=float(used[-1]), samples_out=int(tu.size), fs_hz=float(fs_hz),
        t0_s=t0, t1_s=t1, largest_gap_s=gap,
        events={k: int(v.size) for k, v in events.items()},
        events_in_file={k: int(v.size) for k, v in events_all.items()},
        mass_kg=mass, height_m=height, walker=walker)
