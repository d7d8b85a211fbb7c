"""The assembly task as a Gymnasium environment: ``assembly2d/Assemble-v1``.

::

    import gymnasium, benchmark
    env = gymnasium.make("assembly2d/Assemble-v1", furniture="chair_ivar_0668",
                         assets="../shared/assets/ikea-furniture", reward="oracle3d")

The attach semantics are the dataset's (:class:`builder.space.MemoizedSpace`): the
same attach options, snapping to target slots, interchangeable parts, interpenetration
test and state identity, so an episode's states are dataset states (``info["state_id"]``
is the dataset's state id for the same geometry).

Modules: :mod:`~benchmark.envs.registration` (the Gymnasium id),
:mod:`~benchmark.envs.env` (:class:`AssembleEnv`, with its Version History),
:mod:`~benchmark.envs.actions` (the action list), :mod:`~benchmark.envs.goals` (goal
drawings), :mod:`~benchmark.envs.recording` (episodes as MCAP).
"""

import importlib

from benchmark.envs.registration import ENV_ID, register_envs

#: Public name -> submodule; imported on first use, so that importing the package to
#: register the environment does not import the environment (and the builder) itself.
_LAZY = {
    "ActionSpec": "actions", "InvalidActionError": "actions",
    "AssembleEnv": "env", "NODE_FEATURES": "env", "OBSERVE_ALL": "env", "load": "env",
    "make_env": "env", "goal_drawing": "goals",
    "EPISODE_STEP_SCHEMA": "recording", "RecordEpisodes": "recording",
    "episode_path": "recording",
}
__all__ = ["ENV_ID", "register_envs", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(f"benchmark.envs.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'benchmark.envs' has no attribute {name!r}")
