"""Pairing pretraining: which drawing shows which finished furniture (train split only).

The label pretraining of :mod:`baselines.assemblerl2d.pretraining` trains each encoder
alone (class, azimuth, part count; class, parts placed). Nothing in it relates the two
encoders' features, and the thesis network compares a drawing with a cloud only
through the sum of those features: trained on version 2 it barely reads the drawing
(shuffled-drawing drop 0.038; a complete other furniture of the drawing's class passes at
0.574, docs/benchmark.md). This second stage starts from the label-pretrained encoders
and trains them together on the one label that ties a drawing to a cloud, the **design**
(the furniture id the builder writes on both), contrastively as CLIP (Radford et al.
2021) and, for point clouds, ULIP (Xue et al. 2023) do:

- a batch holds ``B`` training furniture of **one class** (the hardest negatives of the
  downstream task are complete other furniture of the drawing's class), each as one of
  its drawings (a fixed sample of its views, the training's random affine map) and its
  complete state's cloud (one of ``K`` fixed point subsets, the first the downstream
  training's own);
- logits ``exp(t) * cos(d_i, c_j)`` over the batch, ``t`` learned (from ``log 1/0.07``,
  at most ``log 100``), the symmetric cross-entropy of the matching;
- the curve: train in-batch top-1 and, on the **validation** furniture, within-class
  retrieval top-1 of each drawing among the class's complete clouds beside its chance.

Only complete states are used (an incomplete state of F is not "the cloud of F's
drawing"), and no validation or test furniture is trained on. The encoders keep their
checkpoint formats (:func:`baselines.assemblerl2d.pretraining.ensure_pretrained` writes
them), so ``resnet_weights`` / ``point_weights`` load them unchanged.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from builder.errors import DatasetError
from builder.geometry import rng_for, stable_seed

#: Pairing work per budget: (epochs, pairs per epoch).
WORK = {"smoke": (1, 32), "cpu": (4, 4_000), "full": (10, 20_000)}
VIEWS_PER_FURNITURE = 12
SUBSETS = 8
BATCH = 32
LR = 3e-4
INIT_TEMPERATURE = 0.07
MAX_LOGIT_SCALE = math.log(100.0)


def recipe() -> dict:
    """This stage's constants, for the cache key of its checkpoints (its work, epochs and
    pairs, is in the file name)."""
    return {"views_per_furniture": VIEWS_PER_FURNITURE, "subsets": SUBSETS,
            "batch": BATCH, "lr": LR, "init_temperature": INIT_TEMPERATURE,
            "max_logit_scale": MAX_LOGIT_SCALE}


def pairing_examples(data, split: str, views_per_furniture: int = VIEWS_PER_FURNITURE):
    """The furniture of ``split`` with a complete state, and a fixed sample of their views.

    Returns
    -------
    furniture : (f,) object
        Furniture ids, sorted.
    classes : (f,) object
    state_ids : (f,) object
        Each furniture's complete state.
    view_ids : (f, v) object
        ``v = min(views_per_furniture, fewest views of a furniture)`` views of each,
        sorted by view id (``rng_for("pairing-views", furniture)``).
    """
    st = data.states
    st = st[(st["split"] == split) & (st["kind"] == "complete")]
    st = st.sort_values("state_id").drop_duplicates("furniture_id").sort_values("furniture_id")
    if st.empty:
        raise DatasetError(f"{data.root}: no complete {split} states to pair drawings with")
    views = data.views
    views = views[views["split"] == split]
    by = {f: np.sort(g["view_id"].to_numpy(str)) for f, g in views.groupby("furniture_id")}
    st = st[st["furniture_id"].isin(list(by))]
    if st.empty:
        raise DatasetError(f"{data.root}: no {split} furniture with views and a complete state")
    fids = st["furniture_id"].to_numpy(object)
    v = min(views_per_furniture, min(len(by[f]) for f in fids))
    picks = np.array([np.sort(rng_for("pairing-views", f).choice(by[f], v, replace=False))
                      for f in fids], dtype=object)
    return fids, st["class"].to_numpy(object), st["state_id"].to_numpy(object), picks


def _load(data, settings, state_ids, view_ids, subsets: int):
    """Prepared drawings ``(f, v, 1, s, s) uint8`` and clouds ``(f * subsets, n, 3)``."""
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines import models

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import point_subset

    n = settings.n_points
    flat = view_ids.reshape(-1)
    images = np.stack([data.image(str(v)) for v in flat])
    views = models.prepare_views(images, settings.image_size, settings.drawing_crop)
    views = views.view(*view_ids.shape, *views.shape[1:])
    p, q = data.clouds(list(state_ids), normals=True, cache=False)
    pts = np.empty((len(state_ids) * subsets, n, 3), np.float32)
    nrm = np.empty_like(pts)
    for i, sid in enumerate(state_ids):
        for k in range(subsets):
            # subset 0 is the downstream training's own points of the state
            keep = point_subset(str(sid) if k == 0 else f"{sid}#pairing{k}", p.shape[1], n)
            pts[i * subsets + k], nrm[i * subsets + k] = p[i, keep], q[i, keep]
    return views, torch.from_numpy(pts), torch.from_numpy(nrm)


def retrieval(image_enc, point_enc, views, held, classes) -> dict:
    """Within-class top-1 retrieval of each furniture's first drawing among its class's
    complete clouds (``held``: one cloud a furniture, in ``classes``' order), eval mode.

    Returns
    -------
    figures : dict
        ``top1`` (mean over furniture), ``chance`` (mean of ``1 / class size``), ``n``.
    """
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines import models

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import batch_geometry

    image_enc.eval()
    point_enc.eval()
    rows = torch.arange(len(classes))
    with torch.no_grad():
        d = torch.cat([image_enc(models.normalize(views[s : s + 64, 0]))
                       for s in range(0, len(classes), 64)])
        c = torch.cat([point_enc(held.points[rows[s : s + 64]], held.normals[rows[s : s + 64]],
                                 batch_geometry(held, rows[s : s + 64], "cpu"))
                       for s in range(0, len(classes), 64)])
    d = torch.nn.functional.normalize(d, dim=1)
    c = torch.nn.functional.normalize(c, dim=1)
    hits, chance = [], []
    for cls in sorted(set(classes.tolist())):
        m = torch.from_numpy(np.flatnonzero(classes == cls))
        sim = d[m] @ c[m].T
        hits += (sim.argmax(1) == torch.arange(len(m))).tolist()
        chance += [1.0 / len(m)] * len(m)
    return {"top1": round(float(np.mean(hits)), 4), "chance": round(float(np.mean(chance)), 4),
            "n": len(hits)}


def contrastive_loss(d, c, logit_scale):
    """The symmetric cross-entropy of matching row ``i`` of ``d`` with row ``i`` of ``c``.

    Parameters
    ----------
    d, c : (b, k) float tensors
        Drawing and cloud features (normalized here).
    logit_scale : () float tensor
        ``t``: the logits are ``exp(t) * cos``.

    Returns
    -------
    loss : () float tensor
    logits : (b, b) float tensor
    """
    # lazy: torch is heavy; only code that builds a model imports it
    import torch
    from torch.nn import functional as F

    logits = logit_scale.exp() * F.normalize(d, dim=1) @ F.normalize(c, dim=1).T
    target = torch.arange(len(d), device=d.device)
    return (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target)) / 2, logits


def pretrain_pairing(data, settings, encoder: str, encoder_kwargs: dict, *,
                     resnet_weights: str | None, point_weights: str | None, epochs: int,
                     per_epoch: int, batch_size: int = BATCH, lr: float = LR, seed: int = 8,
                     threads: int = 1, subsets: int = SUBSETS) -> tuple[dict, dict]:
    """Both encoders trained to pair drawings with complete clouds.

    ``resnet_weights`` / ``point_weights``: where the encoders start (the label
    pretraining's checkpoints; ``None``: random initialization).

    Returns
    -------
    drawing, point : dict
        Each encoder's ``state_dict`` and metadata (``objective: "pairing"``, ``curves``,
        ``labels``, ...); :func:`baselines.assemblerl2d.pretraining.ensure_pretrained`
        adds the checkpoint format and the provenance (dataset, split, seconds; kept
        there, so that this module does not import it back).
    """
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines import models

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import (
        anneal,
        batch_geometry,
        cloud_inputs,
        make_optimizer,
        torch_context,
    )

    fids, classes, state_ids, view_ids = pairing_examples(data, "train")
    try:
        val = pairing_examples(data, "validation")
    except DatasetError:
        val = None  # no validation furniture: no retrieval curve
    with torch_context("cpu", threads):
        views, pts, nrm = _load(data, settings, state_ids, view_ids, subsets)
        with torch.random.fork_rng(devices=[]):
            torch.default_generator.manual_seed(seed)
            img_enc = models.resnet18(resnet_weights)
            pt_enc = models.point_encoder(encoder, **encoder_kwargs)
        if point_weights is not None:
            models.load_point_weights(pt_enc, point_weights)
        held = cloud_inputs(pts, nrm, pt_enc)
        if val is not None:
            v_views, v_pts, v_nrm = _load(data, settings, val[2], val[3][:, :1], 1)
            v_held, v_classes = cloud_inputs(v_pts, v_nrm, pt_enc), val[1]
        scale = torch.nn.Parameter(torch.tensor(math.log(1 / INIT_TEMPERATURE)))
        opt = make_optimizer([*img_enc.parameters(), *pt_enc.parameters(), scale])
        gen = torch.Generator().manual_seed(stable_seed("pairing", seed) % (1 << 63))
        aug = torch.Generator().manual_seed(stable_seed("pairing-augment", seed) % (1 << 63))
        # a class of one furniture has nothing to tell apart
        by_class = {c: np.flatnonzero(classes == c) for c in sorted(set(classes.tolist()))
                    if (classes == c).sum() > 1}
        if not by_class:
            raise DatasetError(f"{data.root}: no class with two training furniture to pair")
        names = list(by_class)
        weight = torch.tensor([len(by_class[c]) for c in names], dtype=torch.float64)
        curves: dict = {"epoch": [], "loss": [], "seconds": [], "accuracy_design": [],
                        "logit_scale": [], "val_top1": [], "val_chance": []}
        for epoch in range(1, epochs + 1):
            t0 = time.perf_counter()
            anneal(opt, epoch, epochs, lr)
            img_enc.train()
            pt_enc.train()
            loss_sum, right, seen = 0.0, 0.0, 0
            while seen < per_epoch:
                members = by_class[names[int(torch.multinomial(weight, 1, generator=gen))]]
                take = torch.randperm(len(members), generator=gen)[:batch_size].numpy()
                f = torch.from_numpy(members[take])
                v = torch.randint(view_ids.shape[1], (len(f),), generator=gen)
                k = torch.randint(subsets, (len(f),), generator=gen)
                rows = f * subsets + k
                x = models.augment(views[f, v], models.affine_params(len(f), aug))
                d = img_enc(models.normalize(x))
                c = pt_enc(held.points[rows], held.normals[rows],
                           batch_geometry(held, rows, "cpu"))
                loss, logits = contrastive_loss(d, c, scale)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                with torch.no_grad():
                    scale.clamp_(max=MAX_LOGIT_SCALE)
                loss_sum += float(loss.detach()) * len(f)
                right += float((logits.argmax(1) == torch.arange(len(f))).sum())
                seen += len(f)
            curves["epoch"].append(epoch)
            curves["loss"].append(loss_sum / seen)
            curves["accuracy_design"].append(right / seen)
            curves["logit_scale"].append(round(float(scale.detach()), 4))
            r = retrieval(img_enc, pt_enc, v_views, v_held, v_classes) if val is not None \
                else {"top1": None, "chance": None}
            curves["val_top1"].append(r["top1"])
            curves["val_chance"].append(r["chance"])
            curves["seconds"].append(round(time.perf_counter() - t0, 3))
            print(f"pretrain pairing: epoch {epoch}/{epochs}: loss {curves['loss'][-1]:.4f}; "
                  f"in-batch top-1 {curves['accuracy_design'][-1]:.3f}; validation "
                  f"retrieval top-1 {r['top1']} (chance {r['chance']}) "
                  f"({curves['seconds'][-1]:.0f} s)", file=sys.stderr, flush=True)
    common = {
        "objective": "pairing", "labels": {"design": len(fids)},
        "classes": names, "n_examples": len(fids), "views_per_furniture": view_ids.shape[1],
        "subsets": subsets, "start": {"resnet_weights": resnet_weights,
                                      "point_weights": point_weights},
        "epochs": epochs, "per_epoch": per_epoch, "batch_size": batch_size, "lr": lr,
        "seed": seed, "curves": curves,
    }
    drawing = {"encoder": "resnet18",
               "state_dict": {k: v.detach().cpu() for k, v in img_enc.state_dict().items()},
               "image_size": settings.image_size, "drawing_crop": settings.drawing_crop,
               **common}
    point = {"encoder": encoder, "encoder_config": pt_enc.config(),
             "state_dict": {k: v.detach().cpu() for k, v in pt_enc.state_dict().items()},
             "n_points": settings.n_points, **common}
    return drawing, point
