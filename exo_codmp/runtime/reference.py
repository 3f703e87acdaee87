"""The plug-in API: a knee reference generator a host controller can run on its own.

A reference generator turns the measurements of one controller tick into the joint reference
the tracking controller follows. The runtime calls it once per tick; a host controller that
only wants the Co-DMP reference (its own loop, its own torque law) can do the same::

    from exo_codmp.runtime.reference import Measurements, load_reference_generator

    gen = load_reference_generator("codmp", model="model.json")   # or "fourier", or "pkg.mod:Cls"
    m = Measurements()
    gen.reset(t_s=0.0, measurements=m)
    while running:
        m.knee_rad, m.interaction_torque_nm, m.heel_force_n = ...   # from your sensors
        ref = gen.update(t_s, dt_s, m)   # ref.q_rad, ref.qd_rad_s, ref.qdd_rad_s2, ref.phase_rad

Generators are found by name in the entry-point group ``exo_codmp.reference_generators``
(each entry point names a factory ``factory(**options) -> ReferenceGenerator``); the
built-in ones are also found without installation metadata. ``docs/runtime.md`` describes the
contract; ``docs/examples/reference_plugin.py`` is a runnable example.

Contract
--------
- Units are SI: rad, rad/s, rad/s^2, N·m, N; ``phase_rad`` in [0, 2 pi), 0 at heel strike.
- ``update`` is called with strictly increasing ``t_s`` and ``dt_s > 0`` (s); it reads the
  :class:`Measurements` it is given and must not keep a reference to it (the runtime reuses one
  object every tick). It must return a finite reference, or one with ``valid=False`` when it
  has none (the runtime then commands zero torque); it must not raise for ordinary sensor
  trouble (NaN inputs mean "not available this tick").
- A generator reads no clock and does no I/O in ``update``.

Building blocks for generators are in :mod:`exo_codmp.signals.gait_phase` (phase from heel
strikes and from the thigh IMU); the built-in generators are
:mod:`exo_codmp.runtime.fourier_reference` and :mod:`exo_codmp.runtime.codmp_reference`.
"""

from __future__ import annotations

import dataclasses
import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, Protocol, runtime_checkable

from exo_codmp.errors import InputError

__all__ = [
    "ENTRY_POINT_GROUP",
    "GeneratorSource",
    "Measurements",
    "Reference",
    "ReferenceGenerator",
    "available_reference_generators",
    "build_reference_generator",
    "find_reference_generator",
    "load_reference_generator",
]

ENTRY_POINT_GROUP = "exo_codmp.reference_generators"


@dataclass(slots=True)
class Measurements:
    """What the sensors said this tick (SI units; NaN = not available or stale this tick).

    Attributes
    ----------
    knee_rad, knee_rad_s:
        Measured knee flexion angle (rad, positive in flexion) and rate (rad/s).
    hip_rad, hip_rad_s:
        Thigh (hip) angle and rate from the thigh IMU.
    interaction_torque_nm:
        Human-exoskeleton interaction torque from the cuff sensor (N·m), positive when the
        human pushes the exoskeleton towards flexion.
    heel_force_n, toe_force_n:
        Foot sensor forces (N) of the instrumented leg.
    """

    knee_rad: float = math.nan
    knee_rad_s: float = math.nan
    hip_rad: float = math.nan
    hip_rad_s: float = math.nan
    interaction_torque_nm: float = math.nan
    heel_force_n: float = math.nan
    toe_force_n: float = math.nan


@dataclass(frozen=True, slots=True)
class Reference:
    """One tick's joint reference (SI).

    Attributes
    ----------
    q_rad, qd_rad_s, qdd_rad_s2:
        Reference knee angle, rate and acceleration.
    phase_rad:
        Gait phase in [0, 2 pi), 0 at heel strike.
    valid:
        False when the generator has no reference (the runtime commands zero torque).
    heel_strike:
        True on the tick a heel strike was confirmed (a gait cycle ended).
    """

    q_rad: float
    qd_rad_s: float
    qdd_rad_s2: float
    phase_rad: float
    valid: bool = True
    heel_strike: bool = False

    @property
    def finite(self) -> bool:
        return math.isfinite(self.q_rad + self.qd_rad_s + self.qdd_rad_s2 + self.phase_rad)


INVALID_REFERENCE = Reference(0.0, 0.0, 0.0, 0.0, valid=False)


def _reference_maker() -> Callable[[float, float, float, float, bool, bool], Reference]:
    """``Reference(q, qd, qdd, phase, valid, heel_strike)`` for a generator's hot path: the
    same object (equal, frozen afterwards), its slots filled through their descriptors
    instead of the frozen dataclass's ``object.__setattr__`` per field (half the cost)."""
    new = object.__new__
    cls = Reference
    s_q, s_qd, s_qdd, s_ph, s_ok, s_hs = (
        getattr(cls, f.name).__set__ for f in dataclasses.fields(cls))

    def make(q_rad: float, qd_rad_s: float, qdd_rad_s2: float, phase_rad: float,
             valid: bool, heel_strike: bool) -> Reference:
        r = new(cls)
        s_q(r, q_rad)
        s_qd(r, qd_rad_s)
        s_qdd(r, qdd_rad_s2)
        s_ph(r, phase_rad)
        s_ok(r, valid)
        s_hs(r, heel_strike)
        return r

    return make


#: ``make_reference(q, qd, qdd, phase, valid, heel_strike)``: a :class:`Reference`, faster
make_reference = _reference_maker()


@runtime_checkable
class ReferenceGenerator(Protocol):
    """What the runtime needs from a knee reference generator (see the module contract)."""

    name: str

    def reset(self, t_s: float, measurements: Measurements) -> None:
        """Start a session at time ``t_s`` (s) from the current measurements."""
        ...

    def update(self, t_s: float, dt_s: float, measurements: Measurements) -> Reference:
        """Advance by ``dt_s`` (s) to ``t_s`` and return the reference for this tick."""
        ...

    def summary(self) -> dict[str, Any]:
        """JSON-able figures for the session record (cycles seen, period estimate, ...)."""
        ...




# Built-ins, found even when the package metadata (entry points) is not installed.
_BUILTIN: dict[str, str] = {
    "fourier": "exo_codmp.runtime.fourier_reference:fourier_factory",
    "codmp": "exo_codmp.runtime.codmp_reference:codmp_factory",
}


def _resolve(target: str, key: str) -> Callable[..., Any]:
    mod_name, _, attr = target.partition(":")
    if not mod_name or not attr:
        raise InputError(f"expected 'module:attribute', got {target!r}", key=key)
    try:
        obj: Any = importlib.import_module(mod_name)
    except ImportError as err:
        raise InputError(f"cannot import {mod_name!r}: {err}", key=key) from err
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError as err:
            raise InputError(f"{mod_name!r} has no attribute {attr!r}", key=key) from err
    if not callable(obj):
        raise InputError(f"{target!r} is not callable", key=key)
    return obj  # type: ignore[no-any-return]


def available_reference_generators() -> dict[str, str]:
    """Names -> ``module:attr`` of every generator: entry points first, then built-ins."""
    found = {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}
    for name, target in _BUILTIN.items():
        found.setdefault(name, target)
    return dict(sorted(found.items()))


@dataclass(frozen=True)
class GeneratorSource:
    """Which code a generator name stands for (what ``run --check`` prints).

    Attributes
    ----------
    name:
        The name as given (``"codmp"``, or ``"package.module:factory"``).
    target:
        The ``module:object`` that will be called.
    kind:
        ``"entry point"`` (installed plug-in), ``"built-in"`` (this package, found without
        installation metadata) or ``"import path"`` (a ``module:factory`` path, opt-in).
    factory:
        The callable ``factory(**options) -> ReferenceGenerator``.
    """

    name: str
    target: str
    kind: str
    factory: Callable[..., Any]

    def describe(self) -> str:
        return f"{self.name} -> {self.target} ({self.kind})"


def find_reference_generator(name: str, *, allow_import_path: bool = False,
                             key: str = "reference.generator") -> GeneratorSource:
    """Resolve a generator name to its factory without building it.

    Parameters
    ----------
    name:
        An entry-point name of group ``exo_codmp.reference_generators`` (``"codmp"``,
        ``"fourier"``, or one another installed package registers) or, only with
        ``allow_import_path``, a ``"module:factory"`` path.
    allow_import_path:
        Accept a ``module:factory`` path (which imports and calls any importable object).
        Off by default: a configuration file names installed plug-ins only; a config opts
        in with ``[reference] allow_import_path = true`` (``docs/runtime.md``).

    Raises
    ------
    InputError
        A path without the opt-in, an unknown name, or a factory that cannot be imported
        (``key`` names the config key).
    """
    if not isinstance(name, str) or not name:
        raise InputError("must name a generator", key=key)
    if ":" in name:
        if not allow_import_path:
            raise InputError(f"{name!r} is a code path, not a registered generator name "
                             "(set allow_import_path = true to load code by path)", key=key)
        return GeneratorSource(name, name, "import path", _resolve(name, key))
    eps = {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}
    if name in eps:
        try:
            factory = eps[name].load()
        except (ImportError, AttributeError) as err:
            raise InputError(f"cannot load generator {name!r}: {err}", key=key) from err
        return GeneratorSource(name, eps[name].value, "entry point", factory)
    if name in _BUILTIN:
        return GeneratorSource(name, _BUILTIN[name], "built-in", _resolve(_BUILTIN[name], key))
    known = ", ".join(available_reference_generators())
    raise InputError(f"unknown reference generator {name!r} (known: {known})", key=key)


def build_reference_generator(source: GeneratorSource, options: Mapping[str, Any] | None = None
                              ) -> ReferenceGenerator:
    """Call the factory of ``source`` with ``options``; check it built a generator."""
    gen = source.factory(**dict(options or {}))
    if not isinstance(gen, ReferenceGenerator):
        raise InputError(f"{source.name!r} did not build a ReferenceGenerator "
                         "(reset/update/summary)", key="reference.generator")
    return gen


def load_reference_generator(
    name: str, options: Mapping[str, Any] | None = None, /, **kwargs: Any
) -> ReferenceGenerator:
    """Build the generator ``name`` with ``options`` (and keyword arguments).

    The Python API for a host controller: ``name`` is an entry-point name of group
    ``exo_codmp.reference_generators`` (``"codmp"``, ``"fourier"``, or one another package
    installs) or a ``"module:factory"`` path (code calling code). A runtime config accepts a
    path only with ``allow_import_path = true`` (:func:`find_reference_generator`).

    Raises
    ------
    InputError
        Unknown name, a factory that cannot be imported, or an object that does not implement
        :class:`ReferenceGenerator`.
    """
    source = find_reference_generator(name, allow_import_path=True)
    return build_reference_generator(source, {**(options or {}), **kwargs})


def __getattr__(name: str) -> Any:
    """``fourier_factory`` and ``FourierReference`` as they were named before they moved to
    :mod:`exo_codmp.runtime.fourier_reference`: an installation's entry-point metadata and a
    config's import path (``exo_codmp.runtime.reference:fourier_factory``) still resolve."""
    if name in ("fourier_factory", "FourierReference"):
        from exo_codmp.runtime import fourier_reference

        return getattr(fourier_reference, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
