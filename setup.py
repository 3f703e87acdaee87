"""Package discovery that pyproject.toml alone cannot express.

The actuator and sensor profiles are kept at the repository's top level in
``hw/can_profiles/`` (where a lab looks for them); they are installed as the data-only
package ``exo_codmp_profiles`` so a non-editable ``pip install .`` ships them too.
``exo_codmp.hw`` finds them there or, in a checkout, in ``hw/can_profiles/`` directly.

With ``EXO_CODMP_COMPILE=1`` set, the modules of the 1 kHz lockstep path (``MYPYC_MODULES``)
are compiled with mypyc into C extensions; the same .py files stay the source and the
pure-Python build is the default (docs/runtime.md, "The compiled core").
"""

import os
import sys

from setuptools import find_packages, setup

#: What the compiled core compiles: the controller tick and the bench step, and what they call
#: per period. Kept interpreted: modules defining a runtime-checkable Protocol (runtime/clock.py,
#: runtime/reference.py; mypyc cannot compile those) and everything off the per-tick path.
MYPYC_MODULES = [
    "exo_codmp/control/qp.py",
    "exo_codmp/control/safe.py",
    "exo_codmp/dmp/ilc.py",
    "exo_codmp/dmp/periodic.py",
    "exo_codmp/hw/bus.py",
    "exo_codmp/hw/codec.py",
    "exo_codmp/hw/drivers.py",
    "exo_codmp/runtime/codmp_reference.py",
    "exo_codmp/runtime/controller.py",
    "exo_codmp/runtime/loop.py",
    "exo_codmp/runtime/recorder.py",
    "exo_codmp/safety/monitor.py",
    "exo_codmp/signals/heelstrike.py",
    "sim_bench/bench.py",
    "sim_bench/faults.py",
    "sim_bench/firmware.py",
    "sim_bench/plant.py",
    "sim_bench/sensors.py",
    "sim_bench/transports.py",
    "sim_bench/walker.py",
]


def _ext_modules() -> list:
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "_build"))
    from exo_codmp_backend import MYPYC_REQUIREMENT, NO_EXTENSIONS, compile_requested

    if not compile_requested() or os.environ.get(NO_EXTENSIONS):
        return []
    try:
        from mypyc.build import mypycify
    except ImportError:
        raise SystemExit(f"EXO_CODMP_COMPILE=1 needs mypyc: pip install '{MYPYC_REQUIREMENT}'"
                         ) from None

    return mypycify(MYPYC_MODULES, opt_level="3", separate=True)


setup(
    packages=[
        *find_packages(include=["exo_codmp", "exo_codmp.*", "sim_bench", "sim_bench.*"]),
        "exo_codmp_profiles",
    ],
    package_dir={"exo_codmp_profiles": "hw/can_profiles"},
    package_data={
        "exo_codmp": ["py.typed"],
        "sim_bench": ["py.typed", "*.json", "scenarios/*.toml"],
        "exo_codmp_profiles": ["*.toml", "*.dbc", "*.md"],
    },
    include_package_data=False,
    ext_modules=_ext_modules(),
    options={"build_ext": {"parallel": os.cpu_count() or 1}},
)
