"""assembly2d benchmark: conformity tasks, metrics with intervals, results and leaderboard,
the interfaces baselines implement (:mod:`benchmark.interfaces`), and the assembly task's
Gymnasium environment (``assembly2d/Assemble-v1``, :mod:`benchmark.envs`)."""

from benchmark.envs.registration import register_envs

__version__ = "0.1.0"

register_envs()  # Gymnasium 1.x loads no plugins: importing the benchmark registers the env
