"""PPO with a graph policy (the AssembleRL setup): ``ppo-oracle3d``, ``ppo-learned2d`` and
``ppo-redraw2d``.

sb3-contrib's :class:`~sb3_contrib.MaskablePPO` (invalid actions masked out of the
policy's distribution) with :class:`GraphExtractor`, a message-passing network over
the environment's part graph: per-part features are embedded, then ``layers`` rounds
of mean aggregation over the connections made (``adjacency``), each followed by a
linear layer on [own, aggregated] with a residual; the features are every part's
embedding (so the action head can tell parts apart) and their masked mean. The
environment observes the graph only (``observe=("graph",)``): within one furniture
the drawing is constant, and the graph holds every placed part's pose.

Like AssembleRL it trains on the furniture it is evaluated on (the action list is the
furniture's own). Training steps per budget: :data:`TIMESTEPS` (option ``timesteps``
overrides it, option ``ent_coef`` the entropy bonus, option ``gamma`` the discount);
evaluation is deterministic (the most likely valid action). Training shows SB3's
progress bar (tqdm + rich) on a terminal, and logs a line at every tenth of the steps
when standard error is not one (a log file: the bar draws nothing there); the trained
policy is saved with ``model.save`` (:meth:`_PPO.save`, the harness
writes ``<results>/models/<task>__<policy>__seed<k>/<furniture>.zip``) and reloaded
instead of training with ``--checkpoint`` (:meth:`_PPO.load`, ``MaskablePPO.load``).
"""

from __future__ import annotations

import logging
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from benchmark.interfaces import Policy
from benchmark.registry import register_baseline
from builder.errors import ConfigError, MissingDependencyError

log = logging.getLogger(__name__)

#: Environment steps of training per budget.
TIMESTEPS = {"smoke": 1_024, "cpu": 30_000, "full": 300_000}
GRAPH_KEYS = ("nodes", "adjacency", "node_mask")


def _sb3():
    try:
        # lazy: optional dependency: a missing one gets a clear message
        import sb3_contrib

        # lazy: optional dependency: a missing one gets a clear message
        import stable_baselines3
    except ImportError:
        raise MissingDependencyError("sb3-contrib", "rl") from None
    return sb3_contrib, stable_baselines3


class _PPO(Policy):
    trains = True
    observe = ("graph",)
    hidden = 64
    layers = 3
    n_steps = 512
    batch_size = 128
    n_epochs = 8
    learning_rate = 3e-4
    gamma = 0.99
    ent_coef = 0.01
    #: SB3's training progress bar (tqdm.rich, on standard error)
    progress_bar = True
    options = {"checkpoint": "a saved policy (.zip), or a folder of <furniture>.zip: "
                             "load instead of training",
               "timesteps": "environment steps of training (default: the budget's, "
                            "TIMESTEPS)",
               "ent_coef": "entropy bonus coefficient (default 0.01)",
               "gamma": "discount factor in [0, 1] (default 0.99; 0: each step's reward "
                        "alone, as greedy ranks attaches)"}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.check_int_options("timesteps")
        ent = self.check_float_option("ent_coef")
        if ent is not None:
            self.ent_coef = ent  # the instance's, over the class default
        gamma = self.check_float_option("gamma", at_most=1.0)
        if gamma is not None:
            self.gamma = gamma

    @property
    def timesteps(self) -> int:
        """Environment steps of training: the ``timesteps`` option, else the budget's."""
        if "timesteps" in self.opts:
            return int(self.opts["timesteps"])
        return TIMESTEPS.get(self.budget.name, TIMESTEPS["cpu"])

    def fit(self, make_env) -> None:
        # lazy: torch is heavy; only code that builds a model imports it
        import torch

        sb3c, sb3 = _sb3()
        # lazy: optional extra 'rl'
        from stable_baselines3.common.callbacks import BaseCallback

        # lazy: optional extra 'rl'
        from stable_baselines3.common.logger import Logger

        # lazy: optional extra 'rl'
        from stable_baselines3.common.monitor import Monitor

        # lazy: optional extra 'rl'
        from stable_baselines3.common.vec_env import DummyVecEnv

        # lazy: optional extra 'rl'
        from baselines._graph import GraphExtractor

        steps = self.timesteps
        env = make_env()
        vec = DummyVecEnv([lambda: Monitor(env)])
        outcomes: list[tuple[bool, int]] = []
        name, fid = self.name, getattr(env.unwrapped, "furniture", None)
        fid = getattr(fid, "id", "?")
        # the bar draws nothing off a terminal: a log file gets a line a tenth of the steps
        log_lines = not (self.progress_bar and sys.stderr.isatty())
        t0 = time.perf_counter()

        class Outcomes(BaseCallback):
            next_tenth = 1

            def _on_step(self) -> bool:
                for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                    if done:
                        outcomes.append((bool(info.get("success")),
                                         int(info.get("correct_connections", 0))))
                return True

            def _on_rollout_end(self) -> None:
                if not log_lines or self.num_timesteps < self.next_tenth * steps / 10:
                    return
                while self.next_tenth * steps / 10 <= self.num_timesteps:
                    self.next_tenth += 1
                last = outcomes[-100:]
                rate = f"{np.mean([s for s, _ in last]):.2f}" if last else "-"
                log.info("  %s on %s: %d/%d steps, %d episodes, success over the last 100 "
                         "%s, %.0f s", name, fid, self.num_timesteps, steps, len(outcomes),
                         rate, time.perf_counter() - t0)

        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # tiny networks: more threads only contend (2 shared cores)
        try:
            self.model = sb3c.MaskablePPO(
                "MultiInputPolicy", vec, seed=self.seed, device=self.device, verbose=0,
                n_steps=self.n_steps, batch_size=self.batch_size, n_epochs=self.n_epochs,
                learning_rate=self.learning_rate, gamma=self.gamma, ent_coef=self.ent_coef,
                policy_kwargs={
                    "features_extractor_class": GraphExtractor,
                    "features_extractor_kwargs": {"hidden": self.hidden, "layers": self.layers},
                    "net_arch": {"pi": [128], "vf": [128]},
                },
            )
            # a logger of our own: SB3's default makes an empty SB3-<date> folder in the
            # system temp dir on every learn(), outside any output folder
            self.model.set_logger(Logger(None, []))
            with warnings.catch_warnings():
                # tqdm.rich, which SB3's bar uses, calls itself experimental
                warnings.filterwarnings("ignore", message=".*rich is experimental.*")
                self.model.learn(total_timesteps=steps, callback=Outcomes(),
                                 progress_bar=self.progress_bar)
        finally:
            torch.set_num_threads(threads)
        last = outcomes[-100:]
        self.training = {
            "timesteps": int(steps),
            "episodes": len(outcomes),
            "train_s": round(time.perf_counter() - t0, 2),
            "success_last100": float(np.mean([s for s, _ in last])) if last else None,
            "success_first100": (float(np.mean([s for s, _ in outcomes[:100]]))
                                 if outcomes else None),
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the trained policy (``MaskablePPO.save``, a zip) atomically; returns the path."""
        if not hasattr(self, "model"):
            raise RuntimeError(f"{self.name}: save() before fit()")
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".zip", dir=path.parent)
        os.close(fd)
        try:
            self.model.save(tmp)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    def load(self, path: str | os.PathLike, make_env) -> None:
        """Load a saved policy for the furniture of ``make_env()`` instead of training."""
        sb3c, _ = _sb3()
        # lazy: optional extra 'rl'
        from stable_baselines3.common.monitor import Monitor

        # lazy: optional extra 'rl'
        from stable_baselines3.common.vec_env import DummyVecEnv

        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"{self.name}: checkpoint {path}: no such file")
        env = make_env()
        vec = DummyVecEnv([lambda: Monitor(env)])
        try:
            self.model = sb3c.MaskablePPO.load(path, env=vec, device=self.device)
        except (ValueError, KeyError, OSError) as exc:  # other spaces, not an SB3 zip
            msg = " ".join(str(exc).split())[:200]
            raise ConfigError(f"{self.name}: checkpoint {path}: {msg}") from None
        self.training = {"checkpoint": str(path)}

    def act(self, env, obs, info) -> int:
        if not hasattr(self, "model"):
            raise RuntimeError(f"{self.name}: act() before fit()")
        graph = {k: obs[k] for k in GRAPH_KEYS}
        action, _ = self.model.predict(graph, action_masks=info["action_mask"],
                                       deterministic=True)
        return int(np.asarray(action).reshape(()))

    def config(self) -> dict:
        return {
            **super().config(),
            "algorithm": "sb3-contrib MaskablePPO",
            "extractor": {"kind": "message passing", "hidden": self.hidden,
                          "layers": self.layers},
            "net_arch": {"pi": [128], "vf": [128]},
            "n_steps": self.n_steps, "batch_size": self.batch_size, "n_epochs": self.n_epochs,
            "learning_rate": self.learning_rate, "gamma": self.gamma, "ent_coef": self.ent_coef,
            "timesteps": self.timesteps,
            "training": getattr(self, "training", None),
        }


@register_baseline("ppo-oracle3d")
class PPOOracle3D(_PPO):
    """MaskablePPO with the graph policy, trained on the oracle3d reward."""

    description = "MaskablePPO, graph policy, oracle3d reward (trained per furniture)"
    reward = "oracle3d"


@register_baseline("ppo-learned2d")
class PPOLearned2D(_PPO):
    """MaskablePPO with the graph policy, trained on the learned2d reward."""

    description = "MaskablePPO, graph policy, learned2d reward (trained per furniture)"
    reward = "learned2d"


@register_baseline("ppo-redraw2d")
class PPORedraw2D(_PPO):
    """MaskablePPO with the graph policy, trained on the redraw2d reward."""

    description = ("MaskablePPO, graph policy, redraw2d reward (a privileged 2D reference; "
                   "trained per furniture)")
    reward = "redraw2d"
