"""Registration of the assembly environment with Gymnasium.

:func:`register_envs` is this project's ``gymnasium.envs`` entry point (declared in
``pyproject.toml``): Gymnasium releases that load environment plugins call it at
``import gymnasium``. Gymnasium 1.x no longer loads plugins, so :mod:`benchmark`
also calls it on import; either way the entry point is a string, so the environment
module (and the builder behind it) is imported by ``gymnasium.make`` only.
"""

from __future__ import annotations

import gymnasium

#: The current version (see the Version History of :class:`benchmark.envs.env.AssembleEnv`).
ENV_ID = "assembly2d/Assemble-v1"
#: Earlier versions, still registered so old results can be reproduced: id -> kwargs.
OLD_VERSIONS = {"assembly2d/Assemble-v0": {"goal_channel": False}}


def register_envs() -> None:
    """Register :data:`ENV_ID` and :data:`OLD_VERSIONS` (idempotent)."""
    for env_id, kwargs in {ENV_ID: {}, **OLD_VERSIONS}.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point="benchmark.envs.env:AssembleEnv",
                               kwargs=kwargs)
