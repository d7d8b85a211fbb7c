"""The AssembleRL-2D thesis model as benchmark baselines.

Registered variants (same network and training, see :mod:`baselines.models`):

``assemblerl2d``
    ResNet18 + PPFNet, one model **per class** trained on that class's training
    pairs, as in the thesis; a pair is scored by the model of its drawing's class.
``assemblerl2d-all``
    ResNet18 + PPFNet, **one model over all classes**.
``assemblerl2d-pointnet2``, ``assemblerl2d-pointnet2-all``
    The ablation: PointNet++ instead of PPFNet (per class / one model).

Training (the thesis): sigmoid focal loss (``torchvision.ops.sigmoid_focal_loss``,
alpha off, gamma 2); AdamW with learning rates 1e-4 (ResNet18), 1e-3 (point
encoder), 1e-4 (MLP); linear annealing per epoch ``lr = (1 - (epoch - 1) / E) * lr0``;
seed 8 (the harness's seed ``k`` trains with torch seed ``8 + k``: seed 0 is the
thesis' seed). The budget (:data:`SETTINGS`) sets the epochs, image size, points per
cloud, training pairs per epoch (drawn afresh each epoch without replacement from the
harness's capped training pairs) and validation pairs; per class, each class model
gets an equal share of the pairs per epoch, so both variants cost the same.

Determinism: weights are initialized under ``torch.random.fork_rng`` with a fixed
seed (the global RNG is left as it was); the data order comes from a seeded
``torch.Generator`` given to the DataLoader's sampler, the augmentation from another;
``torch.use_deterministic_algorithms(True)`` and a fixed thread count hold during
``fit``/``predict`` (and are restored after). Same seed, device and thread count give
the same scores.

Options (``python -m benchmark evaluate --checkpoint PATH --resnet-weights PATH
--point-weights PATH`` or ``--option name=value``): ``checkpoint`` loads a trained model
instead of training; ``resnet_weights`` a local torchvision ResNet18 state dict;
``point_weights`` a point encoder pretrained by :mod:`baselines.pretrain`.
After a run, :meth:`AssembleRL2D.save_artifacts` writes the checkpoint
(``<results>/models/<stem>/model.pt``) and its model card (``README.md`` beside it,
from ``cards/model_card.md``).
"""

from __future__ import annotations

import hashlib
import json
import os
import resource
import string
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from baselines.base import Baseline
from benchmark.data import PairSet
from benchmark.registry import get_task, register_baseline
from builder.errors import ConfigError, DatasetError
from builder.geometry import rng_for, stable_seed

THESIS_SEED = 8
LEARNING_RATES = {"resnet18": 1e-4, "points": 1e-3, "mlp": 1e-4}
FOCAL_ALPHA = -1.0  # torchvision: a negative alpha switches the class weighting off
FOCAL_GAMMA = 2.0
WEIGHT_DECAY = 0.01  # AdamW's default
CHECKPOINT_FORMAT = "assembly2d.assemblerl2d"
CHECKPOINT_VERSION = 1
CARD_TEMPLATE = Path(__file__).resolve().parents[1] / "cards" / "model_card.md"
#: The thesis' reported figures (per class), shown next to ours in cards and leaderboard.
THESIS_FIGURES = ("train accuracy > 95%, validation accuracy > 90%, "
                  "test ≈ 80% (bookcase and table)")


@dataclass(frozen=True)
class Settings:
    """What a budget means for this model (epochs come from the budget itself).

    Attributes
    ----------
    image_size : int
        Crop size (the thesis: 224, after a resize to 256); smaller is cheaper.
    n_points : int
        Points per cloud (a fixed subset per state; the dataset has 2048).
    pairs_per_epoch : int or None
        Training pairs drawn per epoch (``None``: all of them).
    batch_size : int
    val_pairs : int or None
        Validation pairs scored after each epoch (a fixed stratified sample).
    knn : int
        PPFNet neighbourhood size (the point itself included).
    pointnet2_ratios, pointnet2_k :
        PointNet++ centroid fractions and ball size.
    threads : int or None
        torch CPU threads (``None``: torch's default); ``ASSEMBLY2D_TORCH_THREADS``
        overrides. Results are reproducible for a fixed thread count.
    eval_batch : int
        Batch size of feature extraction at inference.
    """

    image_size: int
    n_points: int
    pairs_per_epoch: int | None
    batch_size: int
    val_pairs: int | None
    knn: int = 16
    pointnet2_ratios: tuple[float, float] = (0.5, 0.25)
    pointnet2_k: int = 64
    threads: int | None = 1
    eval_batch: int = 64

    def to_dict(self) -> dict:
        d = asdict(self)
        d["pointnet2_ratios"] = list(self.pointnet2_ratios)
        return d


SETTINGS: dict[str, Settings] = {
    # seconds: for tests
    "smoke": Settings(image_size=32, n_points=128, pairs_per_epoch=32, batch_size=16,
                      val_pairs=32, knn=8, pointnet2_ratios=(0.25, 0.25), pointnet2_k=16),
    # ~15 minutes on 2 shared cores, one torch thread (docs/benchmark.md): small inputs
    # and batches buy optimizer steps, which is what learning needs here
    "cpu": Settings(image_size=64, n_points=256, pairs_per_epoch=4_000, batch_size=16,
                    val_pairs=500, pointnet2_ratios=(0.25, 0.25), pointnet2_k=32),
    # the thesis: 224 px, every training pair each epoch, 2048 points
    "full": Settings(image_size=224, n_points=2048, pairs_per_epoch=None, batch_size=32,
                     val_pairs=None, threads=None),
}


def settings_for(budget_name: str) -> Settings:
    try:
        return SETTINGS[budget_name]
    except KeyError:
        from builder.errors import UnknownNameError

        raise UnknownNameError("budget", budget_name, SETTINGS) from None


def torch_seed_of(seed: int) -> int:
    """The torch seed of harness seed ``seed``: 8 + seed (seed 0 is the thesis' 8)."""
    return THESIS_SEED + int(seed)


def sub_seed(torch_seed: int, *purpose: object) -> int:
    """A seed for one purpose (data order, augmentation), stable across runs."""
    return stable_seed("assemblerl2d", torch_seed, *purpose) % (1 << 63)


def threads_of(settings: Settings) -> int:
    """torch CPU threads: ``ASSEMBLY2D_TORCH_THREADS``, else the settings' count."""
    env = os.environ.get("ASSEMBLY2D_TORCH_THREADS")
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ConfigError(f"ASSEMBLY2D_TORCH_THREADS={env!r}: expected an integer") from None
        if n < 1:
            raise ConfigError(f"ASSEMBLY2D_TORCH_THREADS={env!r}: expected >= 1")
        return n
    return settings.threads or (os.cpu_count() or 1)


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MiB; ``ru_maxrss``)."""
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024 / (1024 if sys.platform == "darwin" else 1)


# ---------------------------------------------------------------------- baselines
class AssembleRL2D(Baseline):
    """ResNet18 + PPFNet + MLP (the AssembleRL-2D thesis model), one model per class.

    torch is imported when a model is built (:mod:`baselines.training`), not when the
    registry imports this module.
    """

    trains = True
    description = "AssembleRL-2D: ResNet18 + PPFNet, summed, MLP; one model per class"
    encoder = "ppfnet"
    per_class = True
    options = {
        "checkpoint": "load this trained model (model.pt of an earlier run) instead of training",
        "resnet_weights": "local torchvision ResNet18 state dict to start from",
        "point_weights": "point encoder pretrained by 'python -m baselines.pretrain'",
    }

    def __init__(self, *, seed=0, budget=None, device="cpu", options=None):
        super().__init__(seed=seed, budget=budget, device=device, options=options)
        self.settings = settings_for(self.budget.name)
        self.torch_seed = torch_seed_of(self.seed)
        self.nets: dict = {}  # model key (class or "all") -> models.ConformityNet
        self.report: dict | None = None
        self.trained_on: dict | None = None
        self.checkpoint_meta: dict | None = None
        self.point_meta: dict | None = None
        if self.opts.get("checkpoint") and (
            self.opts.get("resnet_weights") or self.opts.get("point_weights")
        ):
            raise ConfigError(
                f"{self.name}: --checkpoint holds trained weights; "
                "drop --resnet-weights/--point-weights")

    # ------------------------------------------------------------------ building
    def encoder_kwargs(self, settings: Settings) -> dict:
        if self.encoder == "ppfnet":
            return {"k": settings.knn}
        return {"ratios": settings.pointnet2_ratios, "k": settings.pointnet2_k}

    def _new_net(self, settings: Settings):
        from baselines import models, training

        net = training.new_net(self.encoder, self.encoder_kwargs(settings), self.torch_seed,
                               self.opts.get("resnet_weights"))
        if self.opts.get("point_weights"):
            self.point_meta = models.load_point_weights(net.points, self.opts["point_weights"])
        return net.to(self.device)

    def _model_keys(self, classes: np.ndarray) -> list[str]:
        return sorted(set(classes.tolist())) if self.per_class else ["all"]

    @staticmethod
    def _mask(key: str, classes: np.ndarray) -> np.ndarray:
        return np.ones(len(classes), bool) if key == "all" else classes == key

    # ------------------------------------------------------------------- fitting
    def fit(self, pairs: PairSet) -> None:
        from baselines import training as T

        if self.opts.get("checkpoint"):
            self._load_checkpoint(self.opts["checkpoint"])
            return
        s = self.settings
        with T.torch_context(self.device, threads_of(s)):
            t0 = time.perf_counter()
            train = T.load_inputs(pairs, s, cache=False)
            val = self._val_inputs(pairs)
            train_eval = self._train_eval_inputs(pairs)
            load_s = time.perf_counter() - t0
            keys = self._model_keys(train.classes)
            share = None if s.pairs_per_epoch is None else -(-s.pairs_per_epoch // len(keys))
            curves, summary = {}, {}
            for key in keys:
                net = self._new_net(s)
                tr = train.take(self._mask(key, train.classes))
                va = val.take(self._mask(key, val.classes)) if val is not None else None
                c = T.train_model(
                    net, tr, va, epochs=self.budget.epochs, pairs_per_epoch=share,
                    settings=s, torch_seed=self.torch_seed, device=self.device,
                    label=f"{self.name} [{key}]")
                te = train_eval.take(self._mask(key, train_eval.classes))
                lt = T.logits_of(net, te, s, self.device)
                c["train_eval_accuracy"] = T.loss_accuracy(lt, te.labels)[1] if len(te) else None
                c["train_eval_per_class"] = T.per_class_accuracy(lt, te) if len(te) else {}
                curves[key] = c
                self.nets[key] = net.cpu()
                summary.update(self._summary(c))
            n_pairs = sum(sum(c["train_pairs"]) for c in curves.values())
            seconds = sum(sum(c["train_seconds"]) for c in curves.values())
        self.trained_on = {"task": pairs.task, "split": pairs.split, "n_pairs": len(pairs),
                           "dataset": pairs.data.describe()}
        self.report = {
            "curves": curves,
            "per_class": summary,
            "throughput": {"train_pairs": n_pairs, "train_seconds": round(seconds, 3),
                           "pairs_per_s": round(n_pairs / seconds, 3) if seconds else None},
            "load_s": round(load_s, 3),
            "peak_rss_mb": round(peak_rss_mb(), 1),
            "device": self.device,
            "threads": threads_of(s),
            "thesis": THESIS_FIGURES,
            "checkpoint": None,
        }

    @staticmethod
    def _summary(c: dict) -> dict:
        """Final-epoch accuracies per class of one model's curves."""
        out = {}
        classes = set(c["train_per_class"][-1]) | set(c["val_per_class"][-1])
        for cls in sorted(classes):
            out[cls] = {
                "train_accuracy": c["train_per_class"][-1].get(cls),
                "train_eval_accuracy": c.get("train_eval_per_class", {}).get(cls),
                "val_accuracy": c["val_per_class"][-1].get(cls),
            }
        return out

    def _val_inputs(self, pairs: PairSet):
        from baselines.training import load_inputs
        from benchmark.runner import cap_pairs

        try:
            val = get_task(pairs.task).pairs(pairs.data, "val")
        except DatasetError:
            return None  # no validation furniture (or one label only): no val curve
        val = cap_pairs(val, self.settings.val_pairs, rng_for("assemblerl2d-val", pairs.task))
        return load_inputs(val, self.settings, cache=False)

    def _train_eval_inputs(self, pairs: PairSet):
        """A fixed sample of training pairs, scored in eval mode after training."""
        from baselines.training import load_inputs
        from benchmark.runner import cap_pairs

        sub = cap_pairs(pairs, self.settings.val_pairs,
                        rng_for("assemblerl2d-train-eval", pairs.task, self.seed))
        return load_inputs(sub, self.settings, cache=False)

    # ---------------------------------------------------------------- predicting
    def predict(self, pairs: PairSet) -> np.ndarray:
        from baselines import training as T

        if not self.nets:
            raise RuntimeError(f"{self.name}: predict() before fit()")
        s = self.settings
        classes = pairs.frame["class"].to_numpy(object)
        if self.per_class:
            missing = sorted(set(classes.tolist()) - set(self.nets))
            if missing:
                raise DatasetError(
                    f"{self.name}: no model for class(es) {', '.join(missing)} "
                    f"(trained: {', '.join(sorted(self.nets))})")
        out = np.empty(len(pairs), np.float64)
        with T.torch_context(self.device, threads_of(s)):
            inputs = T.load_inputs(pairs, s, cache=True)
            for key, net in self.nets.items():
                m = self._mask(key, classes)
                if m.any():
                    net.to(self.device)
                    out[m] = T.sigmoid(T.logits_of(net, inputs.take(m), s, self.device))
                    net.cpu()
        return out

    # --------------------------------------------------------------- reporting
    def training_report(self) -> dict | None:
        return self.report

    def config(self) -> dict:
        from baselines import models

        s = self.settings
        enc = models.POINT_ENCODERS[self.encoder]
        return {
            "model": "ResNet18 (torchvision, pooled 512-d) + "
                     f"{'PPFNet' if self.encoder == 'ppfnet' else 'PointNet++'} (512-d), "
                     f"summed, MLP 512-{models.HIDDEN}-{models.HIDDEN}-1",
            "point_encoder": {"kind": enc.kind, **self.encoder_kwargs(s),
                              "out_dim": models.FEATURE_DIM},
            "per_class": self.per_class,
            "models": sorted(self.nets),
            "loss": f"sigmoid_focal_loss(alpha={FOCAL_ALPHA:g}, gamma={FOCAL_GAMMA:g})",
            "optimizer": "AdamW", "learning_rates": dict(LEARNING_RATES),
            "weight_decay": WEIGHT_DECAY,
            "schedule": "lr = (1 - (epoch - 1) / epochs) * lr0, per epoch",
            "epochs": self.budget.epochs,
            "torch_seed": self.torch_seed,
            "transforms": (f"resize {round(s.image_size * 256 / 224)}, centre crop "
                           f"{s.image_size}, RandomAffine(scale=(0.5, 1), shear=10, fill=white, "
                           "nearest) while training, ImageNet normalization"),
            "settings": s.to_dict(),
            "threads": threads_of(s),
            "deterministic": True,
            "resnet_weights": _file_id(self.opts.get("resnet_weights")),
            "point_weights": _file_id(self.opts.get("point_weights")),
            "point_weights_meta": self.point_meta,
            "checkpoint": _file_id(self.opts.get("checkpoint")),
            "trained_on": self.trained_on,
        }

    # -------------------------------------------------------------- checkpoints
    def checkpoint_blob(self) -> dict:
        """Everything needed to reuse the trained model(s) (tensors, str, numbers only)."""
        return {
            "format": CHECKPOINT_FORMAT,
            "format_version": CHECKPOINT_VERSION,
            "baseline": self.name,
            "encoder": self.encoder,
            "per_class": self.per_class,
            "seed": self.seed,
            "torch_seed": self.torch_seed,
            "budget": self.budget.to_dict(),
            "settings": self.settings.to_dict(),
            "trained_on": self.trained_on,
            "training": self.report,
            "options": {k: v for k, v in self.opts.items() if k != "checkpoint"},
            "models": {k: net.state_dict() for k, net in self.nets.items()},
        }

    def save_checkpoint(self, path: str | Path) -> Path:
        """Write the trained model(s) atomically; returns the path."""
        from baselines.training import save_blob

        return save_blob(self.checkpoint_blob(), path)

    def load(self, path: str | Path) -> None:
        """Load a checkpoint of :meth:`save_checkpoint` instead of training.

        The hook of the ``learned2d`` reward (:mod:`benchmark.rewards`); unlike
        ``--checkpoint`` in a benchmark run, the checkpoint's seed is adopted.
        """
        self._load_checkpoint(path, check_seed=False)

    def _load_checkpoint(self, path: str | Path, *, check_seed: bool = True) -> None:
        from baselines import models, training

        blob = models.load_state_dict(path, "--checkpoint")
        if blob.get("format") != CHECKPOINT_FORMAT or "models" not in blob:
            raise ConfigError(f"--checkpoint {path}: not an assemblerl2d checkpoint")
        if blob.get("format_version") != CHECKPOINT_VERSION:
            raise ConfigError(f"--checkpoint {path}: format version {blob.get('format_version')}"
                              f", this code reads {CHECKPOINT_VERSION}")
        if blob.get("baseline") != self.name:
            raise ConfigError(
                f"--checkpoint {path}: trained as {blob.get('baseline')!r}, not {self.name!r} "
                f"(pass --baselines {blob.get('baseline')})")
        if check_seed and blob.get("seed") != self.seed:
            raise ConfigError(f"--checkpoint {path}: trained with seed {blob.get('seed')}; "
                              f"run with --seeds {blob.get('seed')}")
        self.seed, self.torch_seed = int(blob["seed"]), int(blob["torch_seed"])
        st = dict(blob["settings"])
        st["pointnet2_ratios"] = tuple(st["pointnet2_ratios"])
        self.settings = Settings(**st)  # the trained model's inputs (image size, points)
        for key, state in blob["models"].items():
            net = training.new_net(self.encoder, self.encoder_kwargs(self.settings),
                                   self.torch_seed)
            try:
                net.load_state_dict(state)
            except RuntimeError as exc:
                raise ConfigError(f"--checkpoint {path}: model {key!r} does not fit "
                                  f"({str(exc).splitlines()[0]})") from None
            self.nets[key] = net
        self.trained_on = blob.get("trained_on")
        self.report = dict(blob.get("training") or {}, checkpoint=str(path))
        self.checkpoint_meta = {"path": str(path), "budget": blob.get("budget"),
                                "options": blob.get("options")}

    def save_artifacts(self, out_dir: str | Path, stem: str, record: dict) -> list[Path]:
        """``models/<stem>/model.pt`` (unless loaded from one) and its model card."""
        folder = Path(out_dir) / "models" / stem
        written = []
        if self.checkpoint_meta is None:
            ckpt = self.save_checkpoint(folder / "model.pt")
            written.append(ckpt)
        else:
            ckpt = Path(self.checkpoint_meta["path"])
        written.append(write_model_card(folder / "README.md", self, record, ckpt))
        return written


def _file_id(path) -> dict | None:
    """Path and sha256 of an input file (recorded so a result names its weights)."""
    if not path:
        return None
    p = Path(path)
    h = hashlib.sha256()
    with open(p, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return {"path": str(p), "sha256": h.hexdigest()}


# ---------------------------------------------------------------------- model card
def _fmt(m: dict | None) -> str:
    if not m or m.get("value") is None:
        return "–"
    ci = m.get("ci95")
    return f"{m['value']:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else f"{m['value']:.3f}"


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f}%"


def class_table(record: dict) -> str:
    """Per class: our train/val accuracy, test accuracy and AUROC [95% CI]; the thesis'."""
    per = (record.get("training") or {}).get("per_class", {})
    rows = ["| class | train acc. (running) | train acc. (eval) | val acc. | test acc. | "
            "test AUROC [95% CI] | hard-tier AUROC |", "|---|---:|---:|---:|---:|---:|---:|"]
    for cls in sorted(set(per) | set(record["per_class"])):
        t = per.get(cls, {})
        test = record["per_class"].get(cls, {})
        hard = record["hard"]["per_class"].get(cls, {})
        rows.append(
            f"| {cls} | {_pct(t.get('train_accuracy'))} | {_pct(t.get('train_eval_accuracy'))} "
            f"| {_pct(t.get('val_accuracy'))} | {_fmt(test.get('accuracy'))} | "
            f"{_fmt(test.get('auroc'))} | {_fmt(hard.get('auroc'))} |")
    m = record["metrics"]
    rows.append(f"| **all** | | | | {_fmt(m['accuracy'])} | {_fmt(m['auroc'])} | "
                f"{_fmt(record['hard']['metrics']['auroc'])} |")
    return "\n".join(rows)


def curves_table(report: dict) -> str:
    rows = ["| model | epoch | lr factor | train loss | train acc. | val loss | val acc. |",
            "|---|---:|---:|---:|---:|---:|---:|"]
    for key, c in sorted((report.get("curves") or {}).items()):
        for i, e in enumerate(c["epoch"]):
            vl, va = c["val_loss"][i], c["val_accuracy"][i]
            rows.append(
                f"| {key} | {e} | {c['lr_factor'][i]:.2f} | {c['train_loss'][i]:.4f} | "
                f"{_pct(c['train_accuracy'][i])} | {'–' if vl is None else f'{vl:.4f}'} | "
                f"{_pct(va)} |")
    return "\n".join(rows)


#: Record metric -> Hugging Face metric id (https://hf.co/metrics) for ``model-index``.
HF_METRICS = {"auroc": "roc_auc", "average_precision": "average_precision",
              "accuracy": "accuracy", "balanced_accuracy": "balanced_accuracy", "f1": "f1"}


def model_index(name: str, record: dict) -> list[dict]:
    """The Hugging Face ``model-index`` of a result: the task's test metrics and hard tier.

    One entry per tier (all pairs, hard tier); metric values are the point values
    (undefined ones are left out), the 95% interval goes to the metric's ``args``.
    """
    ds = record["dataset"]
    dataset = {"type": ds["name"], "name": f"{ds['name']} {ds['version']}",
               "config": record["task"], "split": record["split"],
               "args": {"version": ds["version"], "fingerprint": ds["fingerprint"]}}
    results = []
    for tier, metrics in (("all pairs", record["metrics"]),
                          ("hard tier", (record.get("hard") or {}).get("metrics"))):
        if not metrics:
            continue
        rows = []
        for key, hf in HF_METRICS.items():
            m = metrics.get(key) or {}
            if m.get("value") is None:
                continue
            row = {"type": hf, "value": round(float(m["value"]), 4),
                   "name": f"{key.replace('_', ' ')} ({tier})"}
            if m.get("ci95"):
                row["args"] = {"ci95": [round(float(v), 4) for v in m["ci95"]]}
            rows.append(row)
        results.append({
            "task": {"type": "other",  # no Hub task id for drawing-cloud conformity
                     "name": f"2D-3D conformity, {tier} (assembly2d task {record['task']})"},
            "dataset": dataset, "metrics": rows})
    return [{"name": name, "results": results}]


def _yaml(value, indent: int = 0) -> list[str]:
    """Block YAML of dicts, lists and JSON scalars (a JSON scalar is a YAML scalar)."""
    pad = " " * indent
    lines: list[str] = []
    if isinstance(value, dict):
        for k, v in value.items():
            if isinstance(v, dict | list) and v:
                lines.append(f"{pad}{k}:")
                lines += _yaml(v, indent + 2)
            else:
                lines.append(f"{pad}{k}: {json.dumps(v)}")
    else:
        for item in value:
            if isinstance(item, dict | list) and item:
                first, *rest = _yaml(item, indent + 2)
                lines.append(f"{pad}- {first.lstrip()}")
                lines += rest
            else:
                lines.append(f"{pad}- {json.dumps(item)}")
    return lines


def write_model_card(path: str | Path, model: AssembleRL2D, record: dict,
                     checkpoint: Path) -> Path:
    """Fill ``cards/model_card.md`` for a trained (or loaded) model; written atomically."""
    from builder.store import atomic_write_text

    rep = model.report or {}
    cfg = record.get("baseline_config") or model.config()
    s = model.settings
    tp = rep.get("throughput") or {}
    trained = model.trained_on or {}
    ds = record["dataset"]
    budget = (model.checkpoint_meta or {}).get("budget") or record["budget"]
    values = {
        "name": model.name,
        "description": model.description,
        "encoder": "PPFNet" if model.encoder == "ppfnet" else "PointNet++",
        "variant": "one model per class (the thesis)" if model.per_class
                   else "one model over all classes",
        "models": ", ".join(sorted(model.nets)),
        "dataset": ds["name"], "dataset_version": ds["version"],
        "fingerprint": ds["fingerprint"],
        "train_task": trained.get("task", record["task"]),
        "train_split": trained.get("split", "train"),
        "n_train_pairs": str(trained.get("n_pairs", record.get("n_train_pairs"))),
        "train_dataset": (trained.get("dataset") or {}).get("version", ds["version"]),
        "task": record["task"], "split": record["split"],
        "n_test_pairs": str(record["metrics"]["n"]),
        "budget": budget["name"], "epochs": str(budget["epochs"]),
        "image_size": str(s.image_size), "resize": str(round(s.image_size * 256 / 224)),
        "n_points": str(s.n_points),
        "pairs_per_epoch": "all" if s.pairs_per_epoch is None else str(s.pairs_per_epoch),
        "batch_size": str(s.batch_size),
        "val_pairs": "all" if s.val_pairs is None else str(s.val_pairs),
        "lr_resnet": f"{LEARNING_RATES['resnet18']:g}",
        "lr_points": f"{LEARNING_RATES['points']:g}",
        "lr_mlp": f"{LEARNING_RATES['mlp']:g}",
        "torch_seed": str(model.torch_seed), "seed": str(model.seed),
        "device": rep.get("device", record["budget"]["device"]),
        "threads": str(rep.get("threads", "–")),
        "hardware": f"{record['hardware']['cpu']} ({record['hardware']['cpu_count']} cores)"
                    + (f", {record['hardware']['gpu']}" if record["hardware"].get("gpu") else ""),
        "pairs_per_s": "–" if tp.get("pairs_per_s") is None else f"{tp['pairs_per_s']:.1f}",
        "train_pairs": str(tp.get("train_pairs", "–")),
        "train_seconds": "–" if tp.get("train_seconds") is None else f"{tp['train_seconds']:.0f}",
        "peak_rss_mb": "–" if rep.get("peak_rss_mb") is None else f"{rep['peak_rss_mb']:.0f}",
        "resnet_weights": (cfg.get("resnet_weights") or {}).get("path", "none (random init)"),
        "point_weights": (cfg.get("point_weights") or {}).get("path", "none (random init)"),
        "checkpoint": str(checkpoint),
        "code_version": record["code_version"],
        "class_table": class_table(record),
        "curves_table": curves_table(rep),
        "thesis": THESIS_FIGURES,
        "created": record["created"],
        "model_index": "\n".join(_yaml({"model-index": model_index(model.name, record)})),
    }
    text = string.Template(CARD_TEMPLATE.read_text()).substitute(values)
    return atomic_write_text(path, text)


# ----------------------------------------------------------------------- variants
@register_baseline("assemblerl2d")
class AssembleRL2DPerClass(AssembleRL2D):
    __doc__ = AssembleRL2D.__doc__


@register_baseline("assemblerl2d-all")
class AssembleRL2DAll(AssembleRL2D):
    """ResNet18 + PPFNet + MLP, one model over all classes."""

    description = "AssembleRL-2D: ResNet18 + PPFNet, summed, MLP; one model for all classes"
    per_class = False


@register_baseline("assemblerl2d-pointnet2")
class AssembleRL2DPointNet2(AssembleRL2D):
    """The ablation: PointNet++ instead of PPFNet, one model per class."""

    description = "AssembleRL-2D ablation: ResNet18 + PointNet++; one model per class"
    encoder = "pointnet2"


@register_baseline("assemblerl2d-pointnet2-all")
class AssembleRL2DPointNet2All(AssembleRL2D):
    """The ablation: PointNet++ instead of PPFNet, one model over all classes."""

    description = "AssembleRL-2D ablation: ResNet18 + PointNet++; one model for all classes"
    encoder = "pointnet2"
    per_class = False
