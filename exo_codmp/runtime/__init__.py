"""The runtime: the fixed-rate loop that runs a reference generator, the controller and the
hardware at 1 kHz, and records the session.

The only part of exo_codmp that reads the wall clock (:mod:`.clock`). Start with
:func:`~exo_codmp.runtime.config.load_runtime_config` and
:class:`~exo_codmp.runtime.controller.ExoController` (what ``exo-codmp run`` does), or with
:mod:`.reference` to run a knee reference generator in your own loop. ``docs/runtime.md``
(the loop, the tick, the plug-in API, recording) and ``docs/deploying.md``.
"""
