"""``python -m baselines.pretrain --modelnet40 DIR``: pretrain a point encoder on ModelNet40.

(``python -m baselines.pretrain --data DATASET`` pretrains both encoders on a built
assembly2d dataset's train split instead: :mod:`baselines.assemblerl2d.pretraining`.)

The user provides the ModelNet40 folder (``DIR/<class>/{train,test}/*.off``, the
Princeton layout; nothing is downloaded). Each mesh is loaded with trimesh, normalized
like the assembly2d clouds (bounding-box centre at the origin, longest side 0.5 m) and
sampled area-weighted (``trimesh.sample.sample_surface``, seeded per file) to points
with their face normals. The encoder (PPFNet or PointNet++, the same class as in the
baseline) and a small classifier head are trained with cross-entropy (AdamW, lr 1e-3,
the thesis' linear annealing); the encoder's state dict is saved with its metadata::

    python -m baselines.pretrain --modelnet40 ~/data/ModelNet40 --encoder ppfnet \\
        --epochs 10 --out pretrained/ppfnet-modelnet40.pt
    python -m benchmark evaluate --baselines assemblerl2d \\
        --point-weights pretrained/ppfnet-modelnet40.pt

``--cache FILE.npz`` keeps the sampled clouds (sampling 12k meshes takes a while);
``--limit-per-class N`` takes the first N files of each class and split.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

import numpy as np

from baselines.assemblerl2d.pretraining import POINT_FORMAT
from builder.errors import Assembly2DError, ConfigError, DatasetError
from builder.geometry import rng_for, stable_seed

log = logging.getLogger(__name__)

#: One point-encoder checkpoint format, whichever data pretrained it.
FORMAT = POINT_FORMAT
SPLITS = ("train", "test")


def find_meshes(root: str | Path, limit_per_class: int | None = None) -> dict:
    """The ``.off`` files of a ModelNet-layout folder.

    Returns
    -------
    found : dict
        ``{"classes": [names, sorted], "train"|"test": [(path, class index), ...]}``.
    """
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(f"--modelnet40 {root}: no such folder")
    classes = sorted(d.name for d in root.iterdir()
                     if d.is_dir() and any((d / s).is_dir() for s in SPLITS))
    if not classes:
        raise DatasetError(
            f"--modelnet40 {root}: no <class>/train or <class>/test folders (ModelNet40 layout)")
    out: dict = {"classes": classes}
    for split in SPLITS:
        files = []
        for ci, c in enumerate(classes):
            paths = sorted((root / c / split).glob("*.off"))
            files += [(p, ci) for p in paths[:limit_per_class]]
        out[split] = files
    if not out["train"]:
        raise DatasetError(f"--modelnet40 {root}: no .off files in any <class>/train/")
    return out


def sample_mesh(path: Path, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Normalized, area-weighted surface samples of one mesh file.

    Returns
    -------
    points, normals : (n, 3) float32
    """
    # lazy: trimesh is slow to import; only mesh work needs it
    import trimesh

    try:
        mesh = trimesh.load(path, file_type="off", force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - trimesh raises many types on bad files
        raise DatasetError(f"{path}: unreadable OFF mesh ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or mesh.area <= 0:
        raise DatasetError(f"{path}: no surface to sample (empty or degenerate mesh)")
    lo, hi = mesh.bounds
    if not np.all(np.isfinite(mesh.vertices)):
        raise DatasetError(f"{path}: non-finite vertex coordinates")
    scale = 0.5 / float(max((hi - lo).max(), 1e-12))
    mesh.apply_translation(-(lo + hi) / 2)
    mesh.apply_scale(scale)
    rng = rng_for("modelnet40-sample", path.parent.parent.name, path.parent.name, path.name)
    pts, face = trimesh.sample.sample_surface(mesh, n, seed=rng)
    return pts.astype(np.float32), mesh.face_normals[face].astype(np.float32)


def sample_all(found: dict, n: int, cache: Path | None = None) -> dict:
    """Points, normals and labels of every split (read from / written to ``cache``)."""
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.progress import track

    key = np.array([str(n), *[f"{s}:{p}" for s in SPLITS for p, _ in found[s]]])
    if cache is not None and cache.is_file():
        with np.load(cache, allow_pickle=False) as z:
            if np.array_equal(z["key"], key):
                return {k: z[k] for k in z.files if k != "key"}
        log.warning("%s: made for other files or point counts; resampling", cache)
    out = {}
    for split in SPLITS:
        files = found[split]
        pts = np.zeros((len(files), n, 3), np.float32)
        nrm = np.zeros((len(files), n, 3), np.float32)
        for i, (path, _) in enumerate(track(files, f"sampling {split}", total=len(files))):
            pts[i], nrm[i] = sample_mesh(path, n)
        out[f"{split}_points"], out[f"{split}_normals"] = pts, nrm
        out[f"{split}_labels"] = np.array([c for _, c in files], np.int64)
    if cache is not None:
        # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
        from builder.store import atomic_path

        with atomic_path(cache) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, key=key, **out)
    return out


def pretrain(
    data: dict,
    classes: list[str],
    *,
    encoder: str = "ppfnet",
    epochs: int = 10,
    batch_size: int = 32,
    lr: float = 1e-3,
    seed: int = 8,
    device: str = "cpu",
    threads: int = 1,
) -> dict:
    """Train ``encoder`` + a classifier head on sampled clouds; returns the checkpoint dict.

    Returns
    -------
    blob : dict
        ``format``, ``encoder``, ``encoder_config``, ``state_dict`` (the encoder's, CPU
        tensors), ``classes``, ``n_points``, ``epochs``, ``seed``, ``curves`` (per epoch:
        ``train_loss``, ``train_accuracy``, ``test_accuracy``), ``n_train``, ``n_test``.
    """
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    # lazy: torch is heavy; only code that builds a model imports it
    from torch import nn

    # lazy: torch is heavy; only code that builds a model imports it
    from torch.utils.data import DataLoader, RandomSampler, TensorDataset

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines import models

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d.training import anneal, torch_context

    with torch_context(device, threads):
        with torch.random.fork_rng(devices=[]):
            torch.default_generator.manual_seed(seed)
            enc = models.point_encoder(encoder)
            head = nn.Sequential(nn.Linear(models.FEATURE_DIM, 256), nn.ReLU(),
                                 nn.Linear(256, len(classes)))
        net = nn.ModuleDict({"encoder": enc, "head": head}).to(device)
        opt = torch.optim.AdamW(net.parameters(), lr=lr)
        x = {s: (torch.from_numpy(data[f"{s}_points"]), torch.from_numpy(data[f"{s}_normals"]),
                 torch.from_numpy(data[f"{s}_labels"])) for s in SPLITS}
        n = len(x["train"][2])
        order = torch.Generator().manual_seed(stable_seed("pretrain", seed) % (1 << 63))
        loader = DataLoader(TensorDataset(torch.arange(n)), batch_size=batch_size,
                            sampler=RandomSampler(range(n), generator=order), generator=order)
        curves: dict = {"epoch": [], "train_loss": [], "train_accuracy": [],
                        "test_accuracy": [], "seconds": []}
        for epoch in range(1, epochs + 1):
            t0 = time.perf_counter()
            anneal(opt, epoch, epochs, lr)
            net.train()
            loss_sum = right = 0.0
            for (idx,) in loader:
                p, q, y = (t[idx].to(device) for t in x["train"])
                logits = head(enc(p, q))
                loss = nn.functional.cross_entropy(logits, y)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                loss_sum += float(loss.detach()) * len(idx)
                right += float((logits.argmax(1) == y).sum())
            test_acc = _accuracy(enc, head, *x["test"], batch_size, device)
            curves["epoch"].append(epoch)
            curves["train_loss"].append(loss_sum / n)
            curves["train_accuracy"].append(right / n)
            curves["test_accuracy"].append(test_acc)
            curves["seconds"].append(time.perf_counter() - t0)
            print(f"epoch {epoch}/{epochs}: train loss {loss_sum / n:.4f}, train acc "
                  f"{right / n:.3f}, test acc "
                  f"{'–' if test_acc is None else f'{test_acc:.3f}'} "
                  f"({curves['seconds'][-1]:.1f} s)", file=sys.stderr)
    return {
        "format": FORMAT,
        "encoder": encoder,
        "encoder_config": enc.config(),
        "state_dict": {k: v.detach().cpu() for k, v in enc.state_dict().items()},
        "classes": list(classes),
        "n_points": int(data["train_points"].shape[1]),
        "epochs": epochs,
        "seed": seed,
        "curves": curves,
        "n_train": n,
        "n_test": int(len(x["test"][2])),
    }


def _accuracy(enc, head, points, normals, labels, batch_size: int, device: str):
    # lazy: torch is heavy; only code that builds a model imports it
    import torch

    if not len(labels):
        return None
    enc.eval()
    head.eval()
    right = 0
    with torch.no_grad():
        for s in range(0, len(labels), batch_size):
            p, q = points[s : s + batch_size].to(device), normals[s : s + batch_size].to(device)
            right += int((head(enc(p, q)).argmax(1).cpu() == labels[s : s + batch_size]).sum())
    return right / len(labels)


def parser() -> argparse.ArgumentParser:
    # lazy: importing the assemblerl2d package loads its baseline (~2.5 s), which users
    # of this module's mesh functions need not pay
    from baselines.assemblerl2d.pretraining import OBJECTIVES

    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.models import POINT_ENCODERS

    ap = argparse.ArgumentParser(prog="python -m baselines.pretrain",
                                 description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--modelnet40", metavar="DIR",
                     help="ModelNet40 folder: DIR/<class>/{train,test}/*.off")
    src.add_argument("--data", metavar="DATASET",
                     help="a built assembly2d dataset: pretrain ResNet18 and the point "
                          "encoder on its train split (assemblerl2d/pretraining.py); --out is "
                          "then a folder (default: the cache, keyed by fingerprint)")
    ap.add_argument("--budget", default="cpu",
                    help="with --data: the budget whose image size, points and work to use")
    ap.add_argument("--encoder", choices=sorted(POINT_ENCODERS), default="ppfnet")
    ap.add_argument("--objective", choices=list(OBJECTIVES), default="labels",
                    help="with --data: 'labels' (each encoder on its labels) or 'pairing' "
                         "(then both together: which drawing shows which complete cloud)")
    ap.add_argument("--out", metavar="FILE", default=None,
                    help="default: pretrained/<encoder>-modelnet40.pt")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--points", type=int, default=1024, help="points per mesh")
    ap.add_argument("--batch-size", type=int, default=32)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=8)
    ap.add_argument("--limit-per-class", type=int, default=None, metavar="N")
    ap.add_argument("--cache", metavar="FILE.npz", default=None,
                    help="keep the sampled clouds here and reuse them")
    ap.add_argument("--device", choices=["auto", "cpu", "cuda"], default="auto")
    ap.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        # lazy: optional dependency: a missing one gets a clear message
        from benchmark.budget import resolve_device

        # lazy: optional dependency: a missing one gets a clear message
        from benchmark.results import atomic_write

        for name in ("epochs", "points", "batch_size", "threads"):
            if getattr(args, name) < 1:
                raise ConfigError(f"--{name.replace('_', '-')} must be >= 1")
        if args.data:
            return _own(args)
        if args.objective != "labels":
            raise ConfigError("--objective pairing pairs a built dataset's drawings with its "
                              "clouds: it needs --data")
        device = resolve_device(args.device)
        found = find_meshes(args.modelnet40, args.limit_per_class)
        print(f"{args.modelnet40}: {len(found['classes'])} classes, {len(found['train'])} "
              f"train and {len(found['test'])} test meshes", file=sys.stderr)
        data = sample_all(found, args.points, Path(args.cache) if args.cache else None)
        blob = pretrain(data, found["classes"], encoder=args.encoder, epochs=args.epochs,
                        batch_size=args.batch_size, lr=args.lr, seed=args.seed, device=device,
                        threads=args.threads)
        blob["source"] = str(Path(args.modelnet40))
        out = Path(args.out or f"pretrained/{args.encoder}-modelnet40.pt")
        # lazy: optional dependency: a missing one gets a clear message
        import io

        # lazy: optional dependency: a missing one gets a clear message
        import torch

        buf = io.BytesIO()
        torch.save(blob, buf)
        atomic_write(out, buf.getvalue())
        print(f"wrote {out}", file=sys.stderr)
        return 0
    except Assembly2DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code


def _own(args) -> int:
    """``--data``: both own-data checkpoints, in the cache or under ``--out``."""
    # lazy: torch is heavy; only code that builds a model imports it
    from baselines.assemblerl2d import encoder_kwargs, pretraining, settings_for

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from benchmark.data import BenchmarkData

    data = BenchmarkData(args.data)
    s = settings_for(args.budget)
    info = pretraining.ensure_pretrained(data, s, args.budget, args.encoder,
                                          encoder_kwargs(args.encoder, s), threads=args.threads,
                                          seed=args.seed, root=args.out,
                                          objective=args.objective)
    for key in ("resnet_weights", "point_weights"):
        print(f"{'cached' if info['cached'][key] else 'wrote'} {info[key]}", file=sys.stderr)
    print(f"pretraining took {info['seconds']:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
