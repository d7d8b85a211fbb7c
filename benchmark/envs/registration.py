"""Registration of the assembly environment with Gymnasium.

:func:`register_envs` is this project's ``gymnasium.envs`` entry point (declared in
``pyproject.toml``): Gymnasium releases that load environment plugins call it at
``import gymnasium``. Gymnasium 1.x no longer loads plugins, so :mod:`benchmark`
also calls it on import; either way the entry point is a string, so the environment
module (and the builder behind it) is imported by ``gymnasium.make`` only.
"""

from __future__ import annotations

import gymnasium

ENV_ID = "assembly2d/Assemble-v0"


def register_envs() -> None:
    """Register :data:`ENV_ID` (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point="benchmark.envs.env:AssembleEnv")
