"""Training and inference machinery of the AssembleRL-2D baselines (torch).

Kept apart from :mod:`baselines.assemblerl2d` (which registers the baselines and
imports this module only when a model is built), so that listing or running the other
baselines does not import torch.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, RandomSampler, TensorDataset
from torchvision.ops import sigmoid_focal_loss

from baselines import models
from baselines.assemblerl2d.config import (
    FOCAL_ALPHA,
    FOCAL_GAMMA,
    WEIGHT_DECAY,
    Settings,
    learning_rates,
    sub_seed,
)
from benchmark.data import PairSet
from benchmark.progress import track
from builder.geometry import rng_for
from builder.store import atomic_path


@contextlib.contextmanager
def torch_context(device: str, threads: int):
    """Deterministic algorithms, a fixed thread count; everything restored on exit.

    Deterministic mode also fills every new tensor with NaN by default
    (``torch.utils.deterministic.fill_uninitialized_memory``), a guard against reading
    memory no op wrote; torch's ops write all they return, and the fills were an eighth
    of a CPU training step: switched off here.
    """
    det = getattr(torch.utils, "deterministic", None)  # torch >= 2.1
    old = (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled(),
           torch.is_deterministic_algorithms_warn_only_enabled(),
           torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark,
           det.fill_uninitialized_memory if det else None)
    if device == "cuda":  # cuBLAS needs this for deterministic matmuls
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = True, False
    if det:
        det.fill_uninitialized_memory = False
    try:
        yield
    finally:
        torch.set_num_threads(old[0])
        torch.use_deterministic_algorithms(old[1], warn_only=old[2])
        torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = old[3], old[4]
        if det:
            det.fill_uninitialized_memory = old[5]


def make_optimizer(params, weight_decay: float = WEIGHT_DECAY) -> torch.optim.AdamW:
    """AdamW, fused (one kernel over all parameters) where torch has it.

    The per-tensor loop of the default AdamW was a fifth of a CPU step (ResNet18's 62
    tensors, ~10 ops each); the fused kernel computes the same update. The bare
    ResNet18 bound of ``python -m baselines bench`` uses this same optimizer.
    """
    try:
        return torch.optim.AdamW(params, weight_decay=weight_decay, fused=True)
    except (RuntimeError, TypeError, ValueError):  # torch < 2.4 on CPU: no fused kernel
        if isinstance(params, list) and params and isinstance(params[0], dict):
            params = [dict(g) for g in params]
        return torch.optim.AdamW(params, weight_decay=weight_decay)


# ------------------------------------------------------------------------- inputs
@dataclass
class Inputs:
    """Model inputs of a list of pairs, each drawing and cloud held once.

    Attributes
    ----------
    view_index, state_index : (n,) int64 tensors
        Row of each pair's drawing in ``views`` and cloud in ``points``.
    labels : (n,) float32 tensor
    classes : (n,) object array
        The drawn furniture's class of each pair.
    views : (v, 1, s, s) uint8 tensor
        Resized and centre-cropped drawings.
    points, normals : (m, p, 3) float32 tensors
    geometry : dict of (m, ...) tensors, optional
        The point encoder's per-state inputs (:func:`attach_geometry`): neighbour
        indices and point pair features (PPFNet) or sampling and grouping indices
        (PointNet++), integer ones stored as int16/int32. ``None``: computed per batch.
    view_furniture : (v,) object array, optional
        The furniture each drawing shows (for :class:`Mismatcher`).
    state_furniture : (m,) object array, optional
        The furniture each cloud is a state of.
    """

    view_index: torch.Tensor
    state_index: torch.Tensor
    labels: torch.Tensor
    classes: np.ndarray
    views: torch.Tensor
    points: torch.Tensor
    normals: torch.Tensor
    geometry: dict[str, torch.Tensor] | None = None
    view_furniture: np.ndarray | None = None
    state_furniture: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.labels)

    def take(self, mask: np.ndarray) -> Inputs:
        """The pairs at a boolean mask (drawings and clouds shared, not copied)."""
        idx = torch.from_numpy(np.flatnonzero(mask))
        return replace(self, view_index=self.view_index[idx], state_index=self.state_index[idx],
                       labels=self.labels[idx], classes=self.classes[mask])


def anneal(opt, epoch: int, epochs: int, lr: float) -> float:
    """The thesis' linear annealing: every group's rate ``(1 - (epoch - 1) / epochs) * lr``
    for epoch ``epoch`` of ``epochs`` (from 1); returns the rate set."""
    rate = (1 - (epoch - 1) / epochs) * lr
    for g in opt.param_groups:
        g["lr"] = rate
    return rate


def cloud_inputs(points: torch.Tensor, normals: torch.Tensor, encoder) -> Inputs:
    """Clouds alone (no pairs, no drawings) as :class:`Inputs`, with the encoder's cached
    geometry (:func:`attach_geometry`): the pretraining stages' point inputs.

    Parameters
    ----------
    points, normals : (m, p, 3) float32 tensors
    """
    return attach_geometry(Inputs(
        view_index=torch.zeros(0, dtype=torch.long), state_index=torch.zeros(0),
        labels=torch.zeros(0), classes=np.empty(0, object), views=torch.zeros(0),
        points=points, normals=normals), encoder)


#: Per-state encoder inputs are cached up to this size (else computed per batch).
GEOMETRY_CACHE_BYTES = 3 << 30


@torch.no_grad()
def attach_geometry(inputs: Inputs, encoder, chunk: int = 256) -> Inputs:
    """``inputs`` with its states' point-encoder geometry computed once and cached.

    ``encoder.geometry(points, normals)`` depends on the clouds and the encoder's
    configuration only (not its weights), so one pass serves every epoch and every
    per-class model. Integer indices are stored in the smallest type that holds them.
    Past :data:`GEOMETRY_CACHE_BYTES` (estimated from the first chunk) nothing is
    cached and the encoder computes it per batch, with the same result.
    """
    m = len(inputs.points)
    if m == 0 or not hasattr(encoder, "geometry"):
        return inputs
    first = encoder.geometry(inputs.points[:chunk], inputs.normals[:chunk])
    itype = torch.int16 if inputs.points.shape[1] <= torch.iinfo(torch.int16).max else torch.int32
    compact = {k: v.to(itype) if not v.is_floating_point() else v for k, v in first.items()}
    per_state = sum(v[0].numel() * v.element_size() for v in compact.values())
    if per_state * m > GEOMETRY_CACHE_BYTES:
        return inputs
    out = {k: torch.empty((m, *v.shape[1:]), dtype=v.dtype) for k, v in compact.items()}
    for k, v in compact.items():
        out[k][: len(v)] = v
    for s in track(range(chunk, m, chunk), "point-encoder inputs", total=-(-(m - chunk) // chunk)):
        g = encoder.geometry(inputs.points[s : s + chunk], inputs.normals[s : s + chunk])
        for k, v in g.items():
            out[k][s : s + chunk] = v
    return replace(inputs, geometry=out)


def batch_geometry(inputs: Inputs, state_rows: torch.Tensor, device: str):
    """The cached geometry of some states (int64 indices on ``device``), or ``None``."""
    if inputs.geometry is None:
        return None
    return {k: (v[state_rows] if v.is_floating_point() else v[state_rows].long()).to(device)
            for k, v in inputs.geometry.items()}


def point_subset(state_id: str, n_total: int, n: int) -> np.ndarray:
    """``(n,) int64`` sorted indices of the points a state keeps (fixed per state)."""
    if n >= n_total:
        return np.arange(n_total)
    return np.sort(rng_for("assemblerl2d-points", state_id).choice(n_total, n, replace=False))


def load_inputs(pairs: PairSet, settings: Settings, *, cache: bool) -> Inputs:
    """Drawings and clouds of ``pairs``, prepared for the network.

    ``cache``: keep the clouds in the dataset's shared cache (the test split, which
    other baselines read too) or not (a one-off pass over the training split).
    """
    f = pairs.frame
    state_ids, state_index, state_first = _unique(f["state_id"].to_numpy(str))
    view_ids, view_index, view_first = _unique(f["view_id"].to_numpy(str))
    n = settings.n_points
    pts = np.empty((len(state_ids), n, 3), np.float32)
    nrm = np.empty((len(state_ids), n, 3), np.float32)
    chunk = 2048
    for s in track(range(0, len(state_ids), chunk), f"clouds ({pairs.split})",
                   total=-(-len(state_ids) // chunk)):
        block = state_ids[s : s + chunk]
        p, q = pairs.data.clouds(block, normals=True, cache=cache)
        for i, sid in enumerate(block):
            keep = point_subset(str(sid), p.shape[1], n)
            pts[s + i], nrm[s + i] = p[i, keep], q[i, keep]
    images = np.stack([pairs.data.image(v) for v in view_ids]) if len(view_ids) else np.empty(
        (0, 256, 256), np.uint8)
    views = models.prepare_views(images, settings.image_size, settings.drawing_crop)
    return Inputs(
        view_index=torch.from_numpy(view_index.astype(np.int64)),
        state_index=torch.from_numpy(state_index.astype(np.int64)),
        labels=torch.from_numpy(f["label"].to_numpy(np.float32)),
        classes=f["class"].to_numpy(object),
        views=views,
        points=torch.from_numpy(pts),
        normals=torch.from_numpy(nrm),
        view_furniture=f["furniture_id"].to_numpy(object)[view_first],
        state_furniture=f["state_furniture_id"].to_numpy(object)[state_first],
    )


def _unique(ids: np.ndarray):
    """Sorted unique ``ids``, each row's index into them, and each one's first row."""
    uniq, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    return uniq, inverse, first


class Mismatcher:
    """Swaps drawings among a training set's pairs: the ``mismatch`` negatives.

    A chosen pair keeps its cloud and takes the drawing of a random training pair of its
    class (drawn from ``generator``, never the global RNG); it becomes a negative unless
    that drawing shows the cloud's own furniture, in which case the pair is left as it
    was. The shuffled-drawing ablation scores exactly such pairs; these teach the model
    that a complete cloud of another furniture does not conform.
    """

    def __init__(self, train: Inputs, rate: float, generator: torch.Generator):
        if train.view_furniture is None or train.state_furniture is None:
            raise ValueError("mismatch needs the inputs' view_furniture and state_furniture")
        self.rate, self.gen = rate, generator
        self.view_furn, self.state_furn = train.view_furniture, train.state_furniture
        self.cls = train.classes
        # candidate drawings per class: the views this training set's pairs use
        self.views = {c: torch.unique(train.view_index[torch.from_numpy(train.classes == c)])
                      for c in sorted(set(train.classes.tolist()))}

    def __call__(self, idx: torch.Tensor, view_rows: torch.Tensor, state_rows: torch.Tensor,
                 labels: torch.Tensor):
        """``(view_rows, labels)`` of a batch with its chosen pairs' drawings swapped.

        Parameters
        ----------
        idx : (b,) int64 tensor
            The batch's pair indices into the training set.
        view_rows, state_rows : (b,) int64 tensors
        labels : (b,) float32 tensor
        """
        chosen = torch.rand(len(idx), generator=self.gen) < self.rate
        u = torch.rand(len(idx), generator=self.gen, dtype=torch.float64)
        view_rows, labels = view_rows.clone(), labels.clone()
        for i in chosen.nonzero().flatten().tolist():
            cands = self.views[self.cls[int(idx[i])]]
            v = cands[min(int(u[i] * len(cands)), len(cands) - 1)]
            if self.view_furn[int(v)] != self.state_furn[int(state_rows[i])]:
                view_rows[i], labels[i] = v, 0.0
        return view_rows, labels


# ----------------------------------------------------------------- train and score
@torch.no_grad()
def logits_of(net: models.ConformityNet, inputs: Inputs, settings: Settings, device: str):
    """Eval-mode logits ``(n,) float32`` (CPU), each drawing and cloud encoded once."""
    net.eval()
    vu, vinv = torch.unique(inputs.view_index, return_inverse=True)
    su, sinv = torch.unique(inputs.state_index, return_inverse=True)
    b = settings.eval_batch
    empty = torch.empty(0, models.FEATURE_DIM, device=device)
    img = torch.cat([empty] + [
        net.image(models.normalize(inputs.views[vu[s : s + b]]).to(device))
        for s in range(0, len(vu), b)])
    pts = torch.cat([empty] + [
        net.points(inputs.points[su[s : s + b]].to(device),
                   inputs.normals[su[s : s + b]].to(device),
                   batch_geometry(inputs, su[s : s + b], device))
        for s in range(0, len(su), b)])
    vinv, sinv = vinv.to(device), sinv.to(device)
    out = [net.classify(img[vinv[s : s + 4096]], pts[sinv[s : s + 4096]])
           for s in range(0, len(vinv), 4096)]
    return torch.cat(out).float().cpu() if out else torch.empty(0)


def loss_accuracy(logits: torch.Tensor, labels: torch.Tensor) -> tuple[float, float]:
    loss = sigmoid_focal_loss(logits, labels, alpha=FOCAL_ALPHA, gamma=FOCAL_GAMMA,
                              reduction="mean")
    return float(loss), float(((logits >= 0).float() == labels).float().mean())


def auroc_or_none(logits: torch.Tensor, labels: torch.Tensor) -> float | None:
    """ROC AUC of ``logits`` against 0/1 ``labels`` (``None`` unless both labels occur)."""
    y = labels.numpy()
    if len(np.unique(y)) < 2:
        return None
    # lazy: only the validation curve needs scikit-learn here
    from sklearn.metrics import roc_auc_score

    return float(roc_auc_score(y, logits.numpy()))


def per_class_accuracy(logits: torch.Tensor, inputs: Inputs) -> dict:
    right = ((logits >= 0).float() == inputs.labels).numpy()
    return {str(c): float(right[inputs.classes == c].mean())
            for c in sorted(set(inputs.classes.tolist()))}


def train_model(
    net: models.ConformityNet,
    train: Inputs,
    val: Inputs | None,
    *,
    epochs: int,
    pairs_per_epoch: int | None,
    settings: Settings,
    torch_seed: int,
    device: str,
    label: str,
    log: bool = True,
) -> dict:
    """Train ``net`` in place; returns its curves and timing.

    Returns
    -------
    history : dict
        ``epoch``, ``lr_factor``, ``train_loss``, ``train_accuracy`` (running, over
        the epoch's augmented batches), ``val_loss``, ``val_accuracy`` (eval mode; lists
        of ``None`` without validation pairs), ``val_auroc`` (eval mode; ``None`` without
        both labels among the validation pairs), ``train_pairs`` (per epoch),
        ``train_seconds`` (time in training steps), ``val_per_class``, ``train_per_class``.
    """
    rates = learning_rates(settings)
    opt = make_optimizer(net.param_groups(rates["resnet18"], rates["points"], rates["mlp"]))
    base_lrs = [g["lr"] for g in opt.param_groups]
    order = torch.Generator().manual_seed(sub_seed(torch_seed, label, "order"))
    aug = torch.Generator().manual_seed(sub_seed(torch_seed, label, "augment"))
    swap = (Mismatcher(train, settings.mismatch,
                       torch.Generator().manual_seed(sub_seed(torch_seed, label, "mismatch")))
            if settings.mismatch > 0 else None)
    n = len(train)
    sampler = RandomSampler(range(n), replacement=False, num_samples=pairs_per_epoch or n,
                            generator=order)
    # the loader draws a base seed per epoch: from ``order`` too, not the global RNG
    loader = DataLoader(TensorDataset(torch.arange(n)), batch_size=settings.batch_size,
                        sampler=sampler, num_workers=0, generator=order)
    h: dict = {k: [] for k in ("epoch", "lr_factor", "train_loss", "train_accuracy",
                               "val_loss", "val_accuracy", "val_auroc", "train_pairs",
                               "train_seconds", "train_per_class", "val_per_class")}
    for epoch in range(1, epochs + 1):
        factor = 1.0 - (epoch - 1) / epochs
        for g, lr0 in zip(opt.param_groups, base_lrs, strict=True):
            g["lr"] = factor * lr0
        net.train()
        loss_sum, right, seen, t_train = 0.0, [], 0, 0.0
        for (idx,) in track(loader, f"{label}: epoch {epoch}/{epochs}", total=len(loader)):
            t0 = time.perf_counter()
            si, vi, y = train.state_index[idx], train.view_index[idx], train.labels[idx]
            if swap is not None:
                vi, y = swap(idx, vi, si, y)
            views = (models.augment(train.views[vi], models.affine_params(len(idx), aug))
                     if settings.augment == "thesis" else train.views[vi])
            images = models.normalize(views).to(device)
            y = y.to(device)
            logits = net(images, train.points[si].to(device), train.normals[si].to(device),
                         batch_geometry(train, si, device))
            loss = sigmoid_focal_loss(logits, y, alpha=FOCAL_ALPHA, gamma=FOCAL_GAMMA,
                                      reduction="mean")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            t_train += time.perf_counter() - t0
            loss_sum += float(loss.detach()) * len(idx)
            right.append((idx, ((logits.detach() >= 0).float() == y).cpu()))
            seen += len(idx)
        idx_all = torch.cat([r[0] for r in right])
        ok = torch.cat([r[1] for r in right]).numpy()
        cls = train.classes[idx_all.numpy()]
        h["epoch"].append(epoch)
        h["lr_factor"].append(factor)
        h["train_loss"].append(loss_sum / max(seen, 1))
        h["train_accuracy"].append(float(ok.mean()) if seen else None)
        h["train_per_class"].append({str(c): float(ok[cls == c].mean())
                                     for c in sorted(set(cls.tolist()))})
        h["train_pairs"].append(seen)
        h["train_seconds"].append(t_train)
        if val is not None and len(val):
            lv = logits_of(net, val, settings, device)
            vl, va = loss_accuracy(lv, val.labels)
            h["val_loss"].append(vl)
            h["val_accuracy"].append(va)
            h["val_auroc"].append(auroc_or_none(lv, val.labels))
            h["val_per_class"].append(per_class_accuracy(lv, val))
        else:
            h["val_loss"].append(None)
            h["val_accuracy"].append(None)
            h["val_auroc"].append(None)
            h["val_per_class"].append({})
        if log:  # one line per epoch, also off a terminal: trainings take minutes
            va, vr = h["val_accuracy"][-1], h["val_auroc"][-1]
            print(f"{label}: epoch {epoch}/{epochs}: train loss {h['train_loss'][-1]:.4f}, "
                  f"acc {h['train_accuracy'][-1]:.3f}; val acc "
                  f"{'–' if va is None else f'{va:.3f}'}, AUROC "
                  f"{'–' if vr is None else f'{vr:.3f}'}; {seen / max(t_train, 1e-9):.1f} "
                  "pairs/s", file=sys.stderr, flush=True)
    return h


# -------------------------------------------------------------------- checkpoints
def save_blob(blob: dict, path: str | Path) -> Path:
    """``torch.save`` a checkpoint dict atomically; returns the path."""

    buf = io.BytesIO()
    torch.save(blob, buf)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(buf.getvalue())
    return Path(path)


def new_net(encoder: str, encoder_kwargs: dict, torch_seed: int,
            resnet_weights: str | None = None, fusion: str = "sum") -> models.ConformityNet:
    """A freshly initialized network: same seed, same weights; global RNG untouched."""
    with torch.random.fork_rng(devices=[]):
        torch.default_generator.manual_seed(torch_seed)
        enc = models.point_encoder(encoder, **encoder_kwargs)
        return models.ConformityNet(enc, resnet_weights, fusion)


def sigmoid(logits: torch.Tensor) -> np.ndarray:
    """``(n,) float64`` scores in [0, 1]."""
    return torch.sigmoid(logits.double()).numpy()
