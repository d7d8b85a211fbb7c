"""Episodes of an assembly environment recorded as MCAP files (Foxglove schemas)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from benchmark.envs.registration import ENV_ID
from builder import geometry
from builder.pointcloud import sample_state
from builder.render import encode_png
from builder.sequence import EpisodeWriter


def episode_path(root: str | Path, furniture_id: str, episode: int) -> Path:
    return Path(root) / f"{furniture_id}__ep{episode:03d}.mcap"


#: JSON schema of the step channel of recorded episodes.
EPISODE_STEP_SCHEMA = {
    "title": "assembly2d.AssembleStep",
    "description": "One step of an assembly episode: the action taken, its reward and outcome",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object"},
        "step": {"type": "integer", "minimum": 0},
        "action": {"type": ["integer", "null"]},
        "attach": {"type": ["object", "null"]},
        "reward": {"type": ["number", "null"]},
        "terminated": {"type": "boolean"},
        "truncated": {"type": "boolean"},
        "invalid_action": {"type": "boolean"},
        "success": {"type": "boolean"},
        "correct_connections": {"type": "integer"},
        "wrong_connections": {"type": "integer"},
        "n_placed": {"type": "integer"},
        "state_id": {"type": "string"},
        "kind": {"type": "string"},
        "family": {"type": ["string", "null"]},
        "potential": {"type": "number"},
        "reward_terms": {"type": "object"},
    },
    "required": ["timestamp", "step"],
}


class RecordEpisodes(gym.Wrapper):
    """Write episodes of an :class:`AssembleEnv` as MCAP files, openable in Foxglove.

    One file per episode, ``folder/<furniture>__ep<k>.mcap`` (``k`` counts resets from
    0), written atomically when the episode ends (or on :meth:`close`). Channels under
    ``/episode``: ``drawing`` (the goal, ``foxglove.CompressedImage``, at 0 s),
    ``pointcloud`` (the state's cloud after each step, ``foxglove.PointCloud``; the
    observed one, or sampled from ``rng_for("record", ...)`` if the environment does
    not observe points) and ``step`` (:data:`EPISODE_STEP_SCHEMA`: action, the attach
    it names, reward, outcome); step ``i`` is at ``i`` seconds (0: after reset).

    Parameters
    ----------
    env : AssembleEnv (possibly wrapped)
    folder : path
    episodes : collection of int, optional
        Reset indices to record (default: every episode).
    metadata : dict, optional
        Extra MCAP metadata (strings).
    """

    def __init__(self, env, folder, episodes=None, metadata: dict | None = None):
        super().__init__(env)
        self.folder = Path(folder)
        self.episodes = None if episodes is None else set(int(e) for e in episodes)
        self.metadata = {str(k): str(v) for k, v in (metadata or {}).items()}
        self._index = -1
        self._frames: list | None = None
        self.written: list[Path] = []

    def reset(self, **kwargs):
        self._flush()
        obs, info = self.env.reset(**kwargs)
        self._index += 1
        self._seed = kwargs.get("seed")
        if self.episodes is None or self._index in self.episodes:
            self._frames = []
            self._add(obs, info, action=None, reward=None, terminated=False, truncated=False)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self._frames is not None:
            index = self.env.unwrapped._index(action)
            self._add(obs, info, action=index, reward=float(reward),
                      terminated=bool(terminated), truncated=bool(truncated))
            if terminated or truncated:
                self._flush()
        return obs, reward, terminated, truncated, info

    def close(self):
        self._flush()
        return super().close()

    def _add(self, obs, info, **fields) -> None:
        env = self.env.unwrapped
        if "points" in obs:
            pts, nrm = obs["points"][:, :3], obs["points"][:, 3:]
        else:
            rng = geometry.rng_for("record", env.furniture.id, self._index, len(self._frames))
            pts, nrm = sample_state(env.furniture, env.state, 2048, rng)
        action = fields["action"]
        attach = None
        if action is not None and not info["invalid_action"]:
            attach = env.describe_action(action)
            # an interchangeable sibling may be the part placed (see AssemblySpace.place)
            attach["placed_part"] = info["placed_part"]
            attach["placed_part_name"] = env.furniture.parts[info["placed_part"]].name
        self._frames.append((np.array(pts), np.array(nrm), {
            **fields,
            "attach": attach,
            **{k: info[k] for k in ("invalid_action", "success", "correct_connections",
                                    "wrong_connections", "n_placed", "state_id", "kind",
                                    "potential", "reward_terms")},
            "family": info.get("family"),
        }))

    def _flush(self) -> None:
        if not self._frames:
            self._frames = None
            return
        env = self.env.unwrapped
        f = env.furniture
        path = episode_path(self.folder, f.id, self._index)
        meta = {
            "furniture": f.id, "class": f.cls, "license": f.license, "env": ENV_ID,
            "reward": env.reward_name, "reset_seed": str(self._seed),
            "n_actions": str(env.action_space.n),
            "frame": "normalized frame of the complete furniture (longest side 0.5 m, +z up)",
            **self.metadata,
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        with EpisodeWriter(path, "/episode", EPISODE_STEP_SCHEMA, meta) as out:
            out.drawing(encode_png(np.ascontiguousarray(env.goal)), 0.0)
            for i, (pts, nrm, fields) in enumerate(self._frames):
                out.pointcloud(pts, nrm, float(i))
                out.step(i, **fields)
        self.written.append(path)
        self._frames = None
