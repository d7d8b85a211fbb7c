"""How a reward ranks right attaches among wrong ones (``python -m benchmark rank-decisions``).

An episode's success needs the reward to put a right attach first at *every* step: one
step of greedy among ``k`` valid attaches is won only if no wrong one scores above the
best right one. Success and correct connections say that it went wrong, not where nor by
how much. This walks correct assemblies (teacher forcing) and, at each state, ranks all
valid attaches by the reward greedy uses (:meth:`benchmark.envs.AssembleEnv.peek`):

* ``win``: the probability that greedy (ties within its tolerance drawn at random) picks
  a right attach here; 1 when the best right one is strictly above every wrong one.
* ``rank``: 1 + the number of wrong attaches scored above the best right one.
* ``margin``: the best right attach's reward minus the best wrong one's (> 0: won).

The walk then takes the best-rewarded right attach (greedy's choice if it were told which
attaches are right; ties drawn with ``rng_for("rank-decisions", furniture, episode)``),
so an episode whose every decision is won is an episode greedy completes, and the
product of an episode's ``win`` is greedy's chance of completing it along that path.
Episodes differ by the environment's seed (which draws the observed and the reward's
clouds) and the draws among ties.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from builder.geometry import rng_for

#: Rewards within this of the best count as ties (the greedy policies' ``tie``).
TIE = 1e-9


def rank_step(rewards: np.ndarray, right: np.ndarray, tie: float = TIE) -> dict:
    """One decision: greedy's odds of a right attach among all valid ones.

    Parameters
    ----------
    rewards : (k,) float64
        Reward of each valid attach.
    right : (k,) bool
        Which attaches keep the assembly correct (at least one).

    Returns
    -------
    decision : dict
        ``win`` (float in [0, 1]), ``rank`` (int >= 1), ``margin`` (float; ``inf``
        without a wrong attach), ``n_valid``, ``n_right``.
    """
    rewards = np.asarray(rewards, np.float64)
    right = np.asarray(right, bool)
    if rewards.shape != right.shape or not right.any():
        raise ValueError("rank_step: one reward and one flag per attach, at least one right")
    best = float(rewards.max())
    top = rewards >= best - tie
    best_right = float(rewards[right].max())
    wrong = rewards[~right]
    return {
        "win": float(top[right].sum() / top.sum()),
        "rank": int(1 + (wrong > best_right + tie).sum()),
        "margin": float(best_right - wrong.max()) if len(wrong) else float("inf"),
        "n_valid": int(len(rewards)),
        "n_right": int(right.sum()),
    }


def win_rate(decisions: np.ndarray, labels: np.ndarray, scores: np.ndarray,
             tie: float = TIE) -> float | None:
    """Mean :func:`rank_step` ``win`` over the decisions that hold a right and a wrong pair.

    Parameters
    ----------
    decisions : (n,) str
        Each pair's decision (e.g. :func:`benchmark.tasks.decision_of`).
    labels : (n,) int
        1 for a right successor.
    scores : (n,) float64

    Returns
    -------
    win_rate : float or None
        ``None`` when no decision holds both.
    """
    decisions = np.asarray(decisions)
    labels = np.asarray(labels).astype(bool)
    scores = np.asarray(scores, np.float64)
    wins = []
    for g in np.unique(decisions):
        m = decisions == g
        if labels[m].any() and not labels[m].all():
            wins.append(rank_step(scores[m], labels[m], tie)["win"])
    return round(float(np.mean(wins)), 4) if wins else None


def summarize(decisions: list[dict], episodes: list[tuple[list[dict], bool]]) -> dict:
    """Figures over ``decisions``; ``episodes``: each walk's decisions and whether it
    completed the furniture (a walk that met a dead end counts as lost)."""
    win = np.array([d["win"] for d in decisions], np.float64)
    rank = np.array([d["rank"] for d in decisions], np.float64)
    margin = np.array([d["margin"] for d in decisions], np.float64)
    finite = margin[np.isfinite(margin)]
    ep_win = [float(np.prod([d["win"] for d in e])) if done else 0.0 for e, done in episodes]
    return {
        "decisions": len(decisions),
        "win_rate": round(float(win.mean()), 4) if len(win) else None,
        "mean_reciprocal_rank": round(float((1.0 / rank).mean()), 4) if len(rank) else None,
        "median_rank": float(np.median(rank)) if len(rank) else None,
        "median_margin": round(float(np.median(finite)), 4) if len(finite) else None,
        "median_valid": float(np.median([d["n_valid"] for d in decisions])) if decisions
        else None,
        "episodes_won": round(float(np.mean([p == 1.0 for p in ep_win])), 4) if ep_win
        else None,
        "greedy_success_expected": round(float(np.mean(ep_win)), 4) if ep_win else None,
    }


def rank_decisions(
    furniture: Sequence,
    *,
    episodes: int = 5,
    reward: str = "oracle3d",
    n_points: int = 2048,
    reward_kwargs: dict | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Rank every decision of ``episodes`` correct assemblies per furniture.

    Parameters
    ----------
    furniture : sequence of Furniture
    episodes : int
        Correct assemblies walked per furniture (environment seeds ``0 .. episodes-1``).
    reward : str
        The environment's reward (``oracle3d``, ``learned2d`` or ``redraw2d``).
    n_points : int
        Observed cloud size (the reward's own cloud is set by ``reward_kwargs``).
    reward_kwargs : dict, optional
        Options of the reward provider, as :class:`benchmark.envs.AssembleEnv` takes them.

    Returns
    -------
    figures : dict
        :func:`summarize`'s figures over every decision (``all``), per furniture
        (``per_furniture``: id -> the same, plus ``by_step``: ``{"placed",
        "win_rate"}`` per number of parts placed before the decision, in order, and
        ``dead_ends``: walks that met a state without a right attach), and the settings.
    """
    # lazy: the environment (renderer, physics) only when an assembly task runs
    from benchmark.envs import AssembleEnv

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    every: list[dict] = []
    every_ep: list[tuple[list[dict], bool]] = []
    per: dict[str, dict] = {}
    for f in furniture:
        env = AssembleEnv(f, reward=reward, n_points=n_points, reward_kwargs=reward_kwargs)
        eps: list[tuple[list[dict], bool]] = []
        dead = 0
        for ep in range(episodes):
            rng = rng_for("rank-decisions", f.id, ep)
            env.reset(seed=ep)
            walk: list[dict] = []
            done = True
            while len(env.state.placed) < f.n_parts:
                valid = env.valid_actions()
                right = np.isin(valid, env.correct_actions())
                if not right.any():  # no right attach left: greedy cannot complete it either
                    dead += 1
                    done = False
                    break
                rewards = env.peek(valid)
                d = rank_step(rewards, right)
                d["placed"] = len(env.state.placed)
                walk.append(d)
                r = rewards[right]
                pick = valid[right][r >= r.max() - TIE]
                env.step(int(pick[0] if len(pick) == 1 else rng.choice(pick)))
            eps.append((walk, done))
        env.close()
        flat = [d for e, _ in eps for d in e]
        steps = sorted({d["placed"] for d in flat})
        per[f.id] = {
            **summarize(flat, eps),
            "parts": f.n_parts,
            "dead_ends": dead,
            "by_step": [{"placed": s, "win_rate": round(float(np.mean(
                [d["win"] for d in flat if d["placed"] == s])), 4)} for s in steps],
        }
        every += flat
        every_ep += eps
        if progress is not None:
            progress(f.id)
    return {
        "all": summarize(every, every_ep),
        "per_furniture": per,
        "episodes": episodes,
        "reward": reward,
        "reward_kwargs": dict(reward_kwargs or {}),
        "n_points": n_points,
        "tie": TIE,
    }


def _replay(env, prefix: list[int]) -> None:
    """``env`` reset (seed 0) and stepped through ``prefix``."""
    env.reset(seed=0)
    for a in prefix:
        env.step(a)


def _right_walk(env, info: dict) -> tuple[list[int], dict] | None:
    """Step ``env`` by the first right attach to the complete state: the attaches and
    the last step's info (``info`` if none was needed); ``None`` if a state on the way
    has no right attach."""
    path: list[int] = []
    while len(env.state.placed) < env.furniture.n_parts:
        right = env.correct_actions()
        if not len(right):
            return None
        path.append(int(right[0]))
        info = env.step(path[-1])[4]
    return path, info


def rank_finals(
    furniture: Sequence,
    *,
    wrong_per_step: int = 12,
    reward: str = "oracle3d",
    n_points: int = 2048,
    reward_kwargs: dict | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """How a reward ranks the right complete state among complete states gone wrong once.

    :func:`rank_decisions` asks what greedy asks (is a right attach first among one
    state's successors?). This asks what a return-maximizing policy asks: the
    environment's reward is potential-based, so an episode's return telescopes to
    ``(1 + bonus) phi(final) - phi(start)``, and with a discount near 1 the best
    episode is the one that ends in the complete state of highest ``phi``. Per
    furniture: one correct walk (the first right attach at each step); at each step up
    to ``wrong_per_step`` of the wrong valid attaches (a seeded choice,
    ``rng_for("rank-finals", furniture)``), each followed by the first right attach at
    every later step to a complete state (a walk that meets a state with no right
    attach is dropped); the distinct complete states reached are ranked by ``phi``
    against the right one's.

    Parameters
    ----------
    furniture : sequence of Furniture
    wrong_per_step : int
        Wrong attaches tried per step of the correct walk (>= 1).
    reward, n_points, reward_kwargs
        As :func:`rank_decisions` takes them.

    Returns
    -------
    figures : dict
        ``per_furniture``: id -> ``parts``, ``finals`` (distinct complete states with a
        wrong connection reached), ``above`` (their share with ``phi`` at or above the
        right complete state's; ``None`` without any), ``rank`` (1 + how many are
        strictly above), ``margin`` (the right state's ``phi`` minus the best wrong
        one's; > 0: first), ``median_wrong`` (wrong connections of a final); ``all``:
        ``furniture`` (with finals), ``first`` (share of them whose right state is
        first), ``mean_above``, ``median_margin``; and the settings.
    """
    # lazy: the environment (renderer, physics) only when an assembly task runs
    from benchmark.envs import AssembleEnv
    from benchmark.own_states import walker_env

    if wrong_per_step < 1:
        raise ValueError(f"wrong_per_step must be >= 1, got {wrong_per_step}")
    per: dict[str, dict] = {}
    for f in furniture:
        # walks take the states walker (oracle3d, unread); only complete states are scored
        walker = walker_env(f)
        rng = rng_for("rank-finals", f.id)
        _, info = walker.reset(seed=0)
        walked = _right_walk(walker, info)
        if walked is None:  # no right attach somewhere along the way: nothing to rank
            per[f.id] = {"parts": f.n_parts, "finals": 0, "above": None, "rank": None,
                         "margin": None, "median_wrong": None}
            walker.close()
            continue
        path, target = walked[0], walker.state
        finals: dict = {}
        for t in range(len(path)):
            _replay(walker, path[:t])
            wrong = np.setdiff1d(walker.valid_actions(), walker.correct_actions())
            pick = rng.choice(wrong, size=min(wrong_per_step, len(wrong)), replace=False) \
                if len(wrong) else []
            for w in pick:
                _replay(walker, path[:t])
                walked = _right_walk(walker, walker.step(int(w))[4])
                if walked is not None and walker.state.key not in finals:
                    finals[walker.state.key] = (walker.state, walked[1]["wrong_connections"])
        walker.close()
        scorer = AssembleEnv(f, reward=reward, n_points=n_points, reward_kwargs=reward_kwargs,
                             observe=("graph",), max_parts=walker.max_parts)
        scorer.reset(seed=0)
        states = [target] + [s for s, _ in finals.values()]
        phi = np.array([p for p, _ in scorer.rewarder.scores(states)], np.float64)
        scorer.close()
        wrong_phi = phi[1:]
        per[f.id] = {
            "parts": f.n_parts,
            "finals": len(wrong_phi),
            "above": round(float((wrong_phi >= phi[0]).mean()), 4) if len(wrong_phi) else None,
            "rank": int(1 + (wrong_phi > phi[0]).sum()),
            "margin": round(float(phi[0] - wrong_phi.max()), 4) if len(wrong_phi) else None,
            "median_wrong": float(np.median([w for _, w in finals.values()])) if finals
            else None,
        }
        if progress is not None:
            progress(f.id)
    ranked = [r for r in per.values() if r["finals"]]
    return {
        "all": {
            "furniture": len(ranked),
            "first": round(float(np.mean([r["margin"] > 0 for r in ranked])), 4) if ranked
            else None,
            "mean_above": round(float(np.mean([r["above"] for r in ranked])), 4) if ranked
            else None,
            "median_margin": round(float(np.median([r["margin"] for r in ranked])), 4)
            if ranked else None,
        },
        "per_furniture": per,
        "wrong_per_step": wrong_per_step,
        "reward": reward,
        "reward_kwargs": dict(reward_kwargs or {}),
        "n_points": n_points,
    }
