"""Timing of the assembly environment (``python -m benchmark bench-env``).

Per furniture, ``episodes`` episodes of a policy on a fresh :class:`AssembleEnv`;
every ``env.step`` is timed (wall clock and process CPU time; the policy's own work,
e.g. greedy's look-ahead, is not). The first episode runs with cold caches (attach
options, placements, collision and reward memos fill as states are met), so its
steps are reported apart. Figures are medians and 90th percentiles, in ms.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from builder.geometry import rng_for


def _ms(values: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=np.float64) * 1e3
    return (round(float(np.median(a)), 3), round(float(np.percentile(a, 90)), 3)) if len(a) \
        else (float("nan"), float("nan"))


def bench_env(
    furniture: Sequence,
    *,
    episodes: int = 10,
    policy: str = "random",
    reward: str = "oracle3d",
    n_points: int = 2048,
    reward_kwargs: dict | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Step times of :class:`benchmark.envs.AssembleEnv`.

    Parameters
    ----------
    furniture : sequence of Furniture
    episodes : int
        Per furniture (the first one cold).
    policy : ``"random"`` or ``"greedy"``
        Masked random actions (new states all the time: the costly case) or one-step
        greedy on the reward (mostly correct states).
    reward : str
    n_points : int
        Observed cloud size (the observation includes graph, cloud and drawing).
    reward_kwargs : dict, optional
        Options of the reward provider (``learned2d``: ``model``, ``checkpoint``,
        ``options``).

    Returns
    -------
    figures : dict
        ``env_step_ms_median``, ``env_step_ms_p90``, ``env_step_cpu_ms_median`` (all
        steps after the first episode, every furniture), ``env_step_cold_ms_median``
        (first episodes), ``env_reset_ms_median``, ``env_setup_ms_median``,
        ``env_steps`` and ``env_per_furniture`` (id -> the same per furniture, with
        parts and actions).
    """
    # lazy: the environment (renderer, physics) only when an assembly task runs
    from benchmark.envs import AssembleEnv

    if policy not in ("random", "greedy"):
        raise ValueError(f"policy must be 'random' or 'greedy', got {policy!r}")
    warm, warm_cpu, cold, resets, setups = [], [], [], [], []
    per: dict[str, dict] = {}
    for f in furniture:
        t0 = time.perf_counter()
        env = AssembleEnv(f, reward=reward, n_points=n_points, reward_kwargs=reward_kwargs)
        setup = time.perf_counter() - t0
        w, wc, c, rs = [], [], [], []
        for ep in range(episodes):
            rng = rng_for("bench-env", f.id, ep)
            t0 = time.perf_counter()
            obs, info = env.reset(seed=ep)
            rs.append(time.perf_counter() - t0)
            while True:
                valid = env.valid_actions()
                if policy == "random":
                    a = int(rng.choice(valid))
                else:
                    r = env.peek(valid)
                    a = int(valid[int(np.argmax(r))])
                t0, c0 = time.perf_counter(), time.process_time()
                obs, reward_, term, trunc, info = env.step(a)
                dt, dc = time.perf_counter() - t0, time.process_time() - c0
                (c if ep == 0 else w).append(dt)
                if ep:
                    wc.append(dc)
                if term or trunc:
                    break
        med, p90 = _ms(w)
        per[f.id] = {
            "parts": f.n_parts, "actions": int(env.action_space.n), "steps": len(w) + len(c),
            "step_ms_median": med, "step_ms_p90": p90, "step_cpu_ms_median": _ms(wc)[0],
            "step_cold_ms_median": _ms(c)[0], "reset_ms_median": _ms(rs)[0],
            "setup_ms": round(setup * 1e3, 1),
        }
        warm += w
        warm_cpu += wc
        cold += c
        resets += rs
        setups.append(setup)
        if progress:
            progress(f.id)
    med, p90 = _ms(warm)
    return {
        "env_policy": policy, "env_reward": reward, "env_episodes": episodes,
        "env_reward_kwargs": dict(reward_kwargs or {}),
        "env_n_points": n_points,
        "env_step_ms_median": med, "env_step_ms_p90": p90,
        "env_step_cpu_ms_median": _ms(warm_cpu)[0],
        "env_step_cold_ms_median": _ms(cold)[0],
        "env_reset_ms_median": _ms(resets)[0],
        "env_setup_ms_median": _ms(setups)[0],
        "env_steps": len(warm) + len(cold),
        "env_per_furniture": per,
    }
