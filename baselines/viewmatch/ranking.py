"""Training :mod:`baselines.viewmatch` to rank a decision's successors (``loss=listwise``).

Greedy search with a learned reward wins a step only when a right successor of the state
outscores every wrong one. Binary cross-entropy scores each (drawing, state) pair on its
own, across furniture; the listwise loss compares the successors of one decision under
one drawing, which is what greedy asks (the pairs of ``conformity-ranking``, grouped by
:func:`benchmark.tasks.decision_of`). A softmax over a decision's many wrong successors
puts most of the gradient on the ones scored highest: the ones greedy would take.
"""

from __future__ import annotations

import numpy as np

from benchmark.data import group_order
from benchmark.tasks import decision_of
from builder.errors import ConfigError, DatasetError


def decisions_or_none(pair_ids) -> np.ndarray | None:
    """:func:`benchmark.tasks.decision_of`, or ``None`` for pairs of no decision (the
    validation pairs of a task other than conformity-ranking)."""
    try:
        return decision_of(pair_ids)
    except DatasetError:
        return None


def epoch_batches(n: int, per_epoch: int, batch_size: int, order, members=None) -> list:
    """One epoch's batches of pair indices, in a permutation from the torch generator
    ``order``.

    ``members`` ``None``: ``per_epoch`` of the ``n`` pairs in batches of ``batch_size``.
    Else ``(decisions, local)`` of :func:`decision_members`: whole decisions in a
    permutation, each batch the next decisions until it holds ``batch_size`` pairs or
    more, until ``per_epoch`` pairs are taken. Each batch is ``(m,) int64``.
    """
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    if members is None:
        perm = torch.randperm(n, generator=order)[:per_epoch].numpy()
        return [perm[b : b + batch_size] for b in range(0, per_epoch, batch_size)]
    decisions, local = members
    out, cur, size, taken = [], [], 0, 0
    for g in torch.randperm(len(decisions), generator=order).numpy():
        if taken >= per_epoch:
            break
        cur.append(decisions[g])
        size += len(decisions[g])
        taken += len(decisions[g])
        if size >= batch_size:
            out.append(np.concatenate(cur))
            cur, size = [], 0
    if cur:
        out.append(np.concatenate(cur))
    return out


def listwise_loss(logits, labels, decision):
    """Softmax cross-entropy of each decision's right pairs against all of its pairs.

    Parameters
    ----------
    logits : (m,) float32 torch tensor
    labels : (m,) float32 torch tensor
        1 for a right successor, 0 for a wrong one; every decision holds both.
    decision : (m,) int64 torch tensor
        The decision of each pair, numbered ``0 .. g-1`` (moved to the logits' device).

    Returns
    -------
    loss : scalar tensor
        Mean over decisions of ``-log(sum over right of softmax)``, the probability that
        a softmax over the decision's successors picks a right one.
    won : int
        Decisions whose best right logit is above every wrong one.
    g : int
        Decisions in the batch.
    """
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    g = int(decision.max()) + 1
    decision = decision.to(logits.device)
    like = {"dtype": logits.dtype, "device": logits.device}

    def per_decision(values, fill: float, how: str):
        return torch.full((g,), fill, **like).scatter_reduce(0, decision, values, how)

    top = per_decision(logits.detach(), -torch.inf, "amax")
    e = torch.exp(logits - top[decision])  # shifted by each decision's max: no overflow
    everyone = torch.zeros(g, **like).scatter_add(0, decision, e)
    right = torch.zeros(g, **like).scatter_add(0, decision, e * labels)
    loss = (torch.log(everyone) - torch.log(right)).mean()
    lg = logits.detach()
    best_right = per_decision(torch.where(labels > 0, lg, -torch.inf), -torch.inf, "amax")
    best_wrong = per_decision(torch.where(labels > 0, -torch.inf, lg), -torch.inf, "amax")
    return loss, int((best_right > best_wrong).sum()), g


def decision_members(frame, name: str = "viewmatch") -> tuple[list, np.ndarray]:
    """The decisions of a pair frame that hold a right and a wrong pair (a capped pair
    set may leave others).

    Returns
    -------
    decisions : list of (m_g,) int64
        Each decision's pair positions in the frame, in the frame's order.
    local : (n,) int64
        Each pair's decision among those kept (-1 for a pair of none).
    """
    keys, inverse = np.unique(decision_of(frame["pair_id"]), return_inverse=True)
    y = frame["label"].to_numpy(np.int64)
    pos = np.bincount(inverse, weights=y, minlength=len(keys))
    count = np.bincount(inverse, minlength=len(keys))
    keep = np.flatnonzero((pos > 0) & (pos < count))
    if not len(keep):
        raise ConfigError(f"{name}: loss=listwise: no decision with both a right and a "
                          "wrong pair among the training pairs")
    order, bounds = group_order(inverse, len(keys))
    decisions = [order[bounds[g] : bounds[g + 1]] for g in keep]
    local = np.full(len(frame), -1, np.int64)
    for j, idx in enumerate(decisions):
        local[idx] = j
    return decisions, local
