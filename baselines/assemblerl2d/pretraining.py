"""Pretraining stand-ins from the project's own training data (no internet, no test furniture).

ImageNet and ModelNet40 weights cannot be fetched on these machines, so the two
encoders of :class:`baselines.models.ConformityNet` are pretrained on a built
dataset's **train split only**, with labels the builder already wrote:

drawing encoder (ResNet18), on every view of every training furniture, three heads:
    ``class`` (the furniture class: what ImageNet pretraining mostly gives, semantic
    shape features), ``azimuth`` (12 bins of 30 degrees: the conformity check is at a
    given viewpoint, so the features must keep the pose) and ``parts`` (the
    furniture's part count in 4 quantile bins of the train furniture: counting parts
    needs the inner lines, which is what tells an incomplete state from a complete
    one when outlines agree).
point encoder (PPFNet, or PointNet++ for the ablation), on the states of training
furniture, two heads:
    ``class`` and ``placed`` (the fraction of the furniture's parts placed, 4 bins:
    a cloud feature that sees missing parts). The state's kind (incomplete /
    misassembled) is deliberately **not** a label: it is the downstream answer, and a
    point encoder taught it alone invites the cloud-only shortcut the shuffled-drawing
    ablation tests for.

Loss: the sum of the heads' cross-entropies; AdamW (lr 1e-3, :func:`baselines.assemblerl2d.training.
make_optimizer`), the thesis' linear annealing; drawings with the training's random
affine augmentation at the budget's image size; clouds with the baseline's fixed point
subset per state. Deterministic (seeded generators, :func:`baselines.assemblerl2d.training.
torch_context`). A checkpoint holds the encoder's state dict, its metadata and curves;
a model card (``README.md``) is written beside it. :func:`ensure_pretrained` caches
checkpoints by the dataset's fingerprint; the ``cpu`` budget of ``assemblerl2d`` uses
them by default.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from builder.errors import ConfigError, DatasetError
from builder.geometry import rng_for, stable_seed
from builder.store import atomic_write_text

DRAWING_FORMAT = "assembly2d.drawing-encoder"
POINT_FORMAT = "assembly2d.point-encoder"  # baselines.pretrain (ModelNet40) writes it too
AZIMUTH_BINS = 12
COUNT_BINS = 4
#: What each pretraining objective trains (``ensure_pretrained``'s ``objective``).
OBJECTIVES = {
    "labels": "each encoder alone, a cross-entropy head per label",
    "pairing": "both encoders together, from the label-pretrained ones: which drawing shows "
               "which complete cloud among training furniture of one class (contrastive; "
               "baselines/assemblerl2d/pairing.py)",
}
#: Pretraining work per budget: (epochs, drawings per epoch, clouds per epoch).
WORK = {"smoke": (1, 64, 64), "cpu": (3, 4_000, 4_000), "full": (10, None, None)}


def _quantile_bins(values: np.ndarray, bins: int, reference: np.ndarray) -> np.ndarray:
    """``(n,) int64`` bin of each value by the quantiles of ``reference``."""
    edges = np.unique(np.quantile(reference, np.linspace(0, 1, bins + 1)[1:-1]))
    return np.searchsorted(edges, values, side="right").astype(np.int64)


def drawing_labels(data) -> tuple[np.ndarray, dict, dict]:
    """View ids of the training furniture and their labels.

    Returns
    -------
    view_ids : (v,) object
    labels : dict
        ``class``, ``azimuth``, ``parts``: ``(v,) int64`` each.
    sizes : dict
        Number of classes of each label.
    """
    views = data.views
    views = views[views["split"] == "train"].sort_values("view_id").reset_index(drop=True)
    if views.empty:
        raise DatasetError(f"{data.root}: no training views to pretrain on")
    furn = data.furniture.set_index("furniture_id")
    classes = sorted(furn.loc[furn["split"] == "train", "class"].unique())
    parts = furn.loc[views["furniture_id"], "n_parts"].to_numpy()
    ref = furn.loc[furn["split"] == "train", "n_parts"].to_numpy()
    labels = {
        "class": np.searchsorted(classes, views["class"].to_numpy(str)).astype(np.int64),
        "azimuth": (views["azimuth"].to_numpy(np.int64) % 360) * AZIMUTH_BINS // 360,
        "parts": _quantile_bins(parts, COUNT_BINS, ref),
    }
    return views["view_id"].to_numpy(object), labels, {
        "class": len(classes), "azimuth": AZIMUTH_BINS, "parts": COUNT_BINS,
        "classes": classes}


def cloud_labels(data) -> tuple[np.ndarray, dict, dict]:
    """State ids of the training furniture and their labels (``class``, ``placed``)."""
    states = data.states
    states = states[states["split"] == "train"].sort_values("state_id").reset_index(drop=True)
    if states.empty:
        raise DatasetError(f"{data.root}: no training states to pretrain on")
    classes = sorted(states["class"].unique())
    frac = states["n_placed"].to_numpy(np.float64) / np.maximum(
        states["n_parts"].to_numpy(np.float64), 1)
    labels = {
        "class": np.searchsorted(classes, states["class"].to_numpy(str)).astype(np.int64),
        "placed": np.minimum((frac * COUNT_BINS).astype(np.int64), COUNT_BINS - 1),
    }
    return states["state_id"].to_numpy(object), labels, {
        "class": len(classes), "placed": COUNT_BINS, "classes": classes}


def _sample(ids: np.ndarray, n: int | None, key: str) -> np.ndarray:
    """Sorted positions of a fixed sample of ``n`` of ``ids`` (all of them if ``n`` is None)."""
    if n is None or n >= len(ids):
        return np.arange(len(ids))
    return np.sort(rng_for("selfpretrain", key).choice(len(ids), n, replace=False))


def _train(encode, heads, inputs, labels: dict, *, epochs: int, per_epoch: int | None,
           batch_size: int, lr: float, seed: int, what: str, augment=None) -> dict:
    """The shared loop: sum of cross-entropies of ``heads`` on ``encode(batch)``."""
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    # lazy: torch is heavy; only code that builds a model imports it
    from torch import nn

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import anneal, make_optimizer

    n = len(next(iter(labels.values())))
    ys = {k: torch.from_numpy(v) for k, v in labels.items()}
    params = [p for m in (encode, heads) for p in m.parameters()]
    opt = make_optimizer(params)
    order = torch.Generator().manual_seed(stable_seed("selfpretrain", what, seed) % (1 << 63))
    curves: dict = {"epoch": [], "loss": [], "seconds": [],
                    **{f"accuracy_{k}": [] for k in labels}}
    steps = per_epoch or n
    for epoch in range(1, epochs + 1):
        t0 = time.perf_counter()
        anneal(opt, epoch, epochs, lr)
        encode.train()
        heads.train()
        idx_all = torch.randperm(n, generator=order)
        idx_all = torch.cat([idx_all] * (-(-steps // n)))[:steps] if steps > n else idx_all[:steps]
        loss_sum, right, seen = 0.0, dict.fromkeys(labels, 0.0), 0
        for s in range(0, len(idx_all), batch_size):
            idx = idx_all[s : s + batch_size]
            feats = encode(*inputs(idx, augment))
            loss = 0.0
            for k, head in heads.items():
                logits = head(feats)
                loss = loss + nn.functional.cross_entropy(logits, ys[k][idx])
                right[k] += float((logits.argmax(1) == ys[k][idx]).sum())
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            loss_sum += float(loss.detach()) * len(idx)
            seen += len(idx)
        curves["epoch"].append(epoch)
        curves["loss"].append(loss_sum / max(seen, 1))
        curves["seconds"].append(round(time.perf_counter() - t0, 3))
        for k in labels:
            curves[f"accuracy_{k}"].append(right[k] / max(seen, 1))
        accs = ", ".join(f"{k} {curves[f'accuracy_{k}'][-1]:.3f}" for k in labels)
        print(f"pretrain {what}: epoch {epoch}/{epochs}: loss {curves['loss'][-1]:.4f}; "
              f"train accuracy {accs} ({curves['seconds'][-1]:.0f} s)", file=sys.stderr,
              flush=True)
    return curves


def pretrain_drawings(data, settings, *, epochs: int, per_epoch: int | None,
                      max_views: int | None = 8_000, batch_size: int = 16, lr: float = 1e-3,
                      seed: int = 8, threads: int = 1) -> dict:
    """ResNet18 on the training views (class, azimuth, parts heads); returns the checkpoint.

    ``max_views``: a fixed sample of the training views at most (reading every PNG of a
    version-2 build would take longer than the pretraining itself).
    """
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    # lazy: torch is heavy; only code that builds a model imports it
    from torch import nn

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines import models

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import torch_context

    view_ids, labels, sizes = drawing_labels(data)
    keep = _sample(view_ids, max_views, "views")
    view_ids, labels = view_ids[keep], {k: v[keep] for k, v in labels.items()}
    with torch_context("cpu", threads):
        images = np.stack([data.image(v) for v in view_ids])
        views = models.prepare_views(images, settings.image_size, settings.drawing_crop)
        with torch.random.fork_rng(devices=[]):
            torch.default_generator.manual_seed(seed)
            enc = models.resnet18()
            heads = nn.ModuleDict({k: nn.Linear(models.FEATURE_DIM, sizes[k]) for k in labels})
        aug = torch.Generator().manual_seed(stable_seed("selfpretrain-augment", seed) % (1 << 63))

        def inputs(idx, _):
            v = models.augment(views[idx], models.affine_params(len(idx), aug))
            return (models.normalize(v),)

        curves = _train(enc, heads, inputs, labels, epochs=epochs, per_epoch=per_epoch,
                        batch_size=batch_size, lr=lr, seed=seed, what="drawings")
    return {
        "format": DRAWING_FORMAT, "encoder": "resnet18",
        "state_dict": {k: v.detach().cpu() for k, v in enc.state_dict().items()},
        "labels": {k: sizes[k] for k in labels}, "classes": sizes["classes"],
        "image_size": settings.image_size, "drawing_crop": settings.drawing_crop,
        "n_examples": len(view_ids),
        **_common(data, epochs, per_epoch, batch_size, lr, seed, curves),
    }


def pretrain_points(data, settings, encoder: str, encoder_kwargs: dict, *, epochs: int,
                    per_epoch: int | None, max_states: int | None = 20_000,
                    batch_size: int = 16, lr: float = 1e-3, seed: int = 8,
                    threads: int = 1) -> dict:
    """A point encoder on training states (class, placed-fraction heads); the checkpoint."""
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    # lazy: torch is heavy; only code that builds a model imports it
    from torch import nn

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines import models

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import (
        batch_geometry,
        cloud_inputs,
        point_subset,
        torch_context,
    )

    state_ids, labels, sizes = cloud_labels(data)
    keep = _sample(state_ids, max_states, "states")
    state_ids = state_ids[keep]
    labels = {k: v[keep] for k, v in labels.items()}
    n = settings.n_points
    with torch_context("cpu", threads):
        pts = np.empty((len(state_ids), n, 3), np.float32)
        nrm = np.empty_like(pts)
        for s in range(0, len(state_ids), 2048):
            block = state_ids[s : s + 2048]
            p, q = data.clouds(block, normals=True, cache=False)
            for i, sid in enumerate(block):
                sub = point_subset(str(sid), p.shape[1], n)
                pts[s + i], nrm[s + i] = p[i, sub], q[i, sub]
        with torch.random.fork_rng(devices=[]):
            torch.default_generator.manual_seed(seed)
            enc = models.point_encoder(encoder, **encoder_kwargs)
            heads = nn.ModuleDict({k: nn.Linear(models.FEATURE_DIM, sizes[k]) for k in labels})
        held = cloud_inputs(torch.from_numpy(pts), torch.from_numpy(nrm), enc)

        def inputs(idx, _):
            return (held.points[idx], held.normals[idx], batch_geometry(held, idx, "cpu"))

        curves = _train(enc, heads, inputs, labels, epochs=epochs, per_epoch=per_epoch,
                        batch_size=batch_size, lr=lr, seed=seed, what=encoder)
    return {
        "format": POINT_FORMAT, "encoder": encoder, "encoder_config": enc.config(),
        "state_dict": {k: v.detach().cpu() for k, v in enc.state_dict().items()},
        "labels": {k: sizes[k] for k in labels}, "classes": sizes["classes"],
        "n_points": n, "n_examples": len(state_ids),
        **_common(data, epochs, per_epoch, batch_size, lr, seed, curves),
    }


def _provenance(data, curves: dict) -> dict:
    """What every own-data checkpoint records beside its stage's own run fields."""
    return {"source": "own", "dataset": data.describe(), "split": "train",
            "seconds": round(sum(curves["seconds"]), 3)}


def _common(data, epochs, per_epoch, batch_size, lr, seed, curves) -> dict:
    return {**_provenance(data, curves), "epochs": epochs, "per_epoch": per_epoch,
            "batch_size": batch_size, "lr": lr, "seed": seed, "curves": curves}


# ------------------------------------------------------------------------ files
CARD = """# Pretrained {what} ({encoder}), assembly2d own-data stand-in

- Source: `{dataset}` version {version}, fingerprint `{fingerprint}`, **train split only**
  ({n_examples} examples; no validation or test furniture).
- Objective: {objective}.
- Labels (free, from the builder's tables): {labels}.
- Training: {epochs} epochs of {per_epoch} examples, batch {batch_size}, AdamW lr {lr:g},
  linear annealing, seed {seed}; {seconds:.0f} s.
- Final train accuracy per head: {accuracies}.
- Use: `python -m benchmark evaluate --baselines assemblerl2d {flag} {path}`
  (the `cpu` budget finds it by the dataset fingerprint without the flag).
- Why: ImageNet/ModelNet40 weights cannot be downloaded here
  (baselines/assemblerl2d/pretraining.py).
"""


def save(blob: dict, path: str | Path) -> Path:
    """Write the checkpoint and its model card (``README.md`` beside it), atomically."""
    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import save_blob

    path = save_blob(blob, path)
    c = blob["curves"]
    accs = ", ".join(f"{k[len('accuracy_'):]} {v[-1]:.3f}" for k, v in c.items()
                     if k.startswith("accuracy_"))
    drawing = blob["format"] == DRAWING_FORMAT
    text = CARD.format(
        what="drawing encoder" if drawing else "point encoder", encoder=blob["encoder"],
        objective=OBJECTIVES[blob.get("objective", "labels")],
        dataset=blob["dataset"]["name"], version=blob["dataset"]["version"],
        fingerprint=blob["dataset"]["fingerprint"], n_examples=blob["n_examples"],
        labels=", ".join(f"{k} ({n} classes)" for k, n in blob["labels"].items()),
        epochs=blob["epochs"], per_epoch=blob["per_epoch"] or "all",
        batch_size=blob["batch_size"], lr=blob["lr"], seed=blob["seed"],
        seconds=blob["seconds"], accuracies=accs,
        flag="--resnet-weights" if drawing else "--point-weights", path=path)
    atomic_write_text(path.with_name(path.stem + ".README.md"), text)
    return path


def cache_dir() -> Path:
    """Where :func:`ensure_pretrained` keeps checkpoints: ``ASSEMBLY2D_PRETRAINED`` or
    ``~/.cache/assembly2d/pretrained``."""

    env = os.environ.get("ASSEMBLY2D_PRETRAINED")
    return Path(env) if env else Path.home() / ".cache" / "assembly2d" / "pretrained"


def _defaults(fn) -> dict:
    """The keyword defaults of a stage's function (its batch, rate, sample sizes)."""
    return {k: p.default for k, p in inspect.signature(fn).parameters.items()
            if p.default is not inspect.Parameter.empty}


def recipe_tag(**recipe) -> str:
    """``r`` and 8 hex digits of a stage's recipe: the cache key's part that changes when a
    constant of the stage does (its work, bins, batch, rate...), so a checkpoint made
    with other constants is never reused."""
    text = json.dumps(recipe, sort_keys=True, default=str)
    return "r" + hashlib.sha256(text.encode()).hexdigest()[:8]


def ensure_pretrained(data, settings, budget_name: str, encoder: str, encoder_kwargs: dict,
                      *, threads: int, seed: int = 8, root: Path | None = None,
                      objective: str = "labels") -> dict:
    """Paths of the own-data checkpoints of ``data``, pretrained now if not cached.

    Keyed by the dataset fingerprint, the encoder, its configuration, the inputs' sizes
    and each stage's recipe (:func:`recipe_tag`), so a cached file is only reused for the
    same data, shapes and constants. ``root``:
    instead of :func:`cache_dir`. ``objective``: ``labels``, or ``pairing`` (the label
    checkpoints, then :func:`baselines.assemblerl2d.pairing.pretrain_pairing` from them).

    Returns
    -------
    info : dict
        ``resnet_weights``, ``point_weights`` (paths), ``seconds`` (pretraining time
        spent in this call; 0 when both were cached), ``cached`` (bools),
        ``objective``.
    """
    if objective not in OBJECTIVES:
        raise ConfigError(f"pretraining objective {objective!r}: expected one of "
                          f"{', '.join(OBJECTIVES)}")
    epochs, n_views, n_clouds = WORK.get(budget_name, WORK["cpu"])
    kw = "-".join(f"{k}{v}" for k, v in sorted(encoder_kwargs.items())).replace(
        " ", "").replace("(", "").replace(")", "").replace(",", "_")
    folder = Path(root or cache_dir()) / data.fingerprint[:16]
    tag = recipe_tag(work=[epochs, n_views, n_clouds], azimuth_bins=AZIMUTH_BINS,
                     count_bins=COUNT_BINS, drawings=_defaults(pretrain_drawings),
                     points=_defaults(pretrain_points))
    # a crop other than the thesis' frame is its own drawing stage (and pairing, below)
    crop = ""
    if settings.drawing_crop != "frame":
        # lazy: torch is heavy; the crop's constants live with the image pipeline
        from baselines import models

        crop = f"-crop{settings.drawing_crop}-" + recipe_tag(
            ink=models.INK_LEVEL, margin=models.CONTENT_MARGIN)
    draw = folder / f"resnet18-s{settings.image_size}{crop}-e{epochs}-seed{seed}-{tag}.pt"
    pts = folder / f"{encoder}-{kw}-n{settings.n_points}-e{epochs}-seed{seed}-{tag}.pt"
    t0, cached = time.perf_counter(), {"resnet_weights": draw.is_file(),
                                       "point_weights": pts.is_file()}
    if not draw.is_file():
        save(pretrain_drawings(data, settings, epochs=epochs, per_epoch=n_views, seed=seed,
                               threads=threads), draw)
    if not pts.is_file():
        save(pretrain_points(data, settings, encoder, encoder_kwargs, epochs=epochs,
                             per_epoch=n_clouds, seed=seed, threads=threads), pts)
    if objective == "pairing":
        # lazy: the second stage's module, only when it runs
        from baselines.assemblerl2d import pairing

        p_epochs, p_pairs = pairing.WORK.get(budget_name, pairing.WORK["cpu"])
        p_tag = recipe_tag(constants=pairing.recipe(), run=_defaults(pairing.pretrain_pairing))
        tag = f"-pairing-e{p_epochs}-n{p_pairs}-{p_tag}"
        p_draw = draw.with_name(draw.stem + tag + ".pt")  # draw's name holds the crop
        # the point encoder is paired with the crop's drawings: its name needs the crop too
        p_pts = pts.with_name(pts.stem + tag + crop + ".pt")
        for key, path in (("resnet_weights", p_draw), ("point_weights", p_pts)):
            cached[key] = cached[key] and path.is_file()
        if not (p_draw.is_file() and p_pts.is_file()):
            got = pairing.pretrain_pairing(
                data, settings, encoder, encoder_kwargs, resnet_weights=str(draw),
                point_weights=str(pts), epochs=p_epochs, per_epoch=p_pairs, seed=seed,
                threads=threads)
            for blob, fmt, path in zip(got, (DRAWING_FORMAT, POINT_FORMAT), (p_draw, p_pts),
                                       strict=True):
                save({"format": fmt, **blob, **_provenance(data, blob["curves"])}, path)
        draw, pts = p_draw, p_pts
    return {"resnet_weights": str(draw), "point_weights": str(pts),
            "seconds": round(time.perf_counter() - t0, 3), "cached": cached,
            "objective": objective}
