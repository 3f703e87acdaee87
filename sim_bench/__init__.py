"""sim_bench: the virtual CAN bench for exo_codmp.

Emulated actuator firmware and sensors speaking the real CAN protocol, a simulated
human-exoskeleton leg (Pinocchio forward dynamics), fault injection and scenarios; it uses
exo_codmp, which never imports it. Start with ``exo-codmp bench nominal`` or
``Bench(load_scenario("nominal")).run()``; ``docs/bench.md`` has the scenarios, faults and
scores.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["Bench", "BenchTruth", "Scenario", "ScenarioError", "list_scenarios",
           "load_scenario"]

if TYPE_CHECKING:
    from sim_bench.bench import Bench, BenchTruth
    from sim_bench.scenario import Scenario, ScenarioError, list_scenarios, load_scenario


def __getattr__(name: str) -> Any:  # lazy: importing sim_bench stays cheap (the CLI shell)
    if name in ("Bench", "BenchTruth"):
        from sim_bench import bench

        return getattr(bench, name)
    if name in ("Scenario", "ScenarioError", "list_scenarios", "load_scenario"):
        from sim_bench import scenario

        return getattr(scenario, name)
    raise AttributeError(f"module 'sim_bench' has no attribute {name!r}")
