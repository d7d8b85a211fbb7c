"""Training-free assembly policies: ``random-policy`` and one-step greedy search.

``random-policy``
    A uniformly random *valid* action (the action mask), from
    ``rng_for("random-policy", seed, episode seed)``: the floor every learned policy
    must beat; its success rate falls fast with the number of parts.

``greedy-oracle3d``, ``greedy-learned2d``, ``greedy-redraw2d``
    Evaluates every valid action's reward without taking it
    (:meth:`benchmark.envs.AssembleEnv.peek`, side-effect free) and takes the best;
    ties are broken at random (same generator as above). With ``oracle3d``, whose
    reward ranks every correct attach above every wrong one, this assembles every
    furniture: a check of the task and the reward rather than a contender. With
    ``redraw2d`` (the state redrawn against the goal drawing, privileged) it measures
    what the drawing itself can tell an agent.
"""

from __future__ import annotations

import numpy as np

from benchmark.decision_ranks import TIE
from benchmark.interfaces import Policy
from benchmark.registry import register_baseline
from builder.geometry import rng_for


@register_baseline("random-policy")
class RandomPolicy(Policy):
    """A uniformly random valid action."""

    description = "uniformly random valid (masked) action"
    observe = ("graph",)

    def reset(self, episode_seed: int) -> None:
        self.rng = rng_for("random-policy", self.seed, episode_seed)

    def act(self, env, obs, info) -> int:
        valid = np.flatnonzero(info["action_mask"])
        if not len(valid):  # the environment ends the episode first; be safe anyway
            return 0
        return int(self.rng.choice(valid))


class _Greedy(Policy):
    """The valid action with the highest one-step reward (random among ties)."""

    #: Rewards within this of the best count as ties (the one rank-decisions assumes).
    tie = TIE
    observe = ("graph",)

    def reset(self, episode_seed: int) -> None:
        self.rng = rng_for("greedy", self.seed, episode_seed)

    def act(self, env, obs, info) -> int:
        valid = env.valid_actions()
        if not len(valid):
            return 0
        rewards = env.peek(valid)
        best = valid[rewards >= np.nanmax(rewards) - self.tie]
        return int(best[0] if len(best) == 1 else self.rng.choice(best))

    def config(self) -> dict:
        return {**super().config(), "search": "one step, every valid action", "tie": self.tie}


@register_baseline("greedy-oracle3d")
class GreedyOracle3D(_Greedy):
    """One-step greedy on the oracle3d reward (sees the target cloud)."""

    description = "one-step greedy on the oracle3d reward (an upper reference)"
    reward = "oracle3d"


@register_baseline("greedy-learned2d")
class GreedyLearned2D(_Greedy):
    """One-step greedy on the learned2d reward (the drawing only)."""

    description = "one-step greedy on the learned2d reward (conformity to the drawing)"
    reward = "learned2d"


@register_baseline("greedy-redraw2d")
class GreedyRedraw2D(_Greedy):
    """One-step greedy on the redraw2d reward (the state redrawn against the drawing)."""

    description = ("one-step greedy on the redraw2d reward (a privileged 2D reference: "
                   "reads the state's meshes)")
    reward = "redraw2d"
