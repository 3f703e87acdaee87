"""The PEP 517 backend: setuptools, plus mypyc when ``EXO_CODMP_COMPILE=1`` is set.

By default ``pip install .`` builds the pure-Python package and needs nothing beyond
setuptools. With ``EXO_CODMP_COMPILE=1`` in the environment, setup.py compiles the modules of
the 1 kHz path (its ``MYPYC_MODULES``) with mypyc; this backend then asks the front end for
mypy (which carries mypyc) as an extra build requirement, and only then, together with the
runtime packages whose type information mypyc must see (numpy's ``NDArray`` aliases above
all: without numpy in the isolated build environment, mypyc rejects ``FloatArray`` as a type).
"""

from __future__ import annotations

import os
from typing import Any

from setuptools import build_meta as _orig
from setuptools.build_meta import *  # noqa: F403  (the backend hooks setuptools provides)

#: The mypyc the compiled core is built and tested with (its C output depends on the release).
MYPYC_REQUIREMENT = "mypy>=2.4,<2.5"

#: Runtime dependencies the compiled modules take their types from. pip builds in an isolated
#: environment holding only the build requirements, so these must be asked for too; the
#: specifiers are the ones of ``[project].dependencies`` (tests/test_build.py checks they agree).
COMPILE_TYPE_REQUIREMENTS = ("numpy>=1.24", "python-can>=4.3")


def compile_requested() -> bool:
    """True if ``EXO_CODMP_COMPILE`` asks for the compiled core (1, true, yes, on)."""
    return os.environ.get("EXO_CODMP_COMPILE", "").strip().lower() in ("1", "true", "yes", "on")


def _extra() -> list[str]:
    return [MYPYC_REQUIREMENT, *COMPILE_TYPE_REQUIREMENTS] if compile_requested() else []


#: Set while setuptools runs setup.py only for the build requirements or the metadata: no
#: extension is built then (mypyc may not be installed yet, and would translate for nothing).
NO_EXTENSIONS = "_EXO_CODMP_NO_EXTENSIONS"


def _without_extensions(hook: Any, *args: Any) -> Any:
    os.environ[NO_EXTENSIONS] = "1"
    try:
        return hook(*args)
    finally:
        del os.environ[NO_EXTENSIONS]


def get_requires_for_build_wheel(config_settings: Any = None) -> list[str]:
    return [*_without_extensions(_orig.get_requires_for_build_wheel, config_settings),
            *_extra()]


def get_requires_for_build_editable(config_settings: Any = None) -> list[str]:
    return [*_without_extensions(_orig.get_requires_for_build_editable, config_settings),
            *_extra()]


def prepare_metadata_for_build_wheel(metadata_directory: str,
                                     config_settings: Any = None) -> str:
    return str(_without_extensions(_orig.prepare_metadata_for_build_wheel, metadata_directory,
                                   config_settings))


def build_editable(wheel_directory: str, config_settings: Any = None,
                   metadata_directory: str | None = None) -> str:
    # an editable install of compiled modules would run the stale .so, not the edited .py
    if compile_requested():
        raise SystemExit("EXO_CODMP_COMPILE=1 builds a compiled core, which an editable "
                         "install cannot follow; install without -e, or unset it")
    return str(_orig.build_editable(wheel_directory, config_settings, metadata_directory))
