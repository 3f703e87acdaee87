"""Which build of the package is running: the pure-Python one, or the compiled core.

``EXO_CODMP_COMPILE=1 pip install .`` compiles the modules of the 1 kHz path with mypyc
(setup.py, ``MYPYC_MODULES``); the same sources run interpreted otherwise. Timing figures
(the bench's ``realtime_factor``, tick latencies) depend on which one ran, so the bench and
the benchmarks report it.
"""

from __future__ import annotations

import importlib.machinery
import sys

__all__ = ["compiled_core", "compiled_modules"]

_EXTENSION_SUFFIXES = tuple(importlib.machinery.EXTENSION_SUFFIXES)


def _is_extension(module: object) -> bool:
    return (getattr(module, "__file__", None) or "").endswith(_EXTENSION_SUFFIXES)


def compiled_modules(prefixes: tuple[str, ...] = ("exo_codmp",)) -> list[str]:
    """Names of the imported modules under ``prefixes`` that were loaded from a C extension,
    sorted."""
    out = []
    for name, mod in list(sys.modules.items()):
        if not any(name == p or name.startswith(p + ".") for p in prefixes):
            continue
        if name.endswith("__mypyc"):  # mypyc's runtime support library of one module
            continue
        if _is_extension(mod):
            out.append(name)
    return sorted(out)


def compiled_core() -> bool:
    """True if the controller's tick runs compiled (``exo_codmp.runtime.controller``)."""
    import exo_codmp.runtime.controller as controller

    return _is_extension(controller)
