"""The AssembleRL-2D baselines: :class:`AssembleRL2D` and its registered variants.

torch is imported when a model is built (:mod:`baselines.assemblerl2d.training`), not
when the registry imports this module.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from baselines.assemblerl2d.config import (
    AUGMENTS,
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    FOCAL_ALPHA,
    FOCAL_GAMMA,
    THESIS_FIGURES,
    WEIGHT_DECAY,
    Settings,
    encoder_kwargs,
    learning_rates,
    peak_rss_mb,
    settings_for,
    threads_of,
    torch_seed_of,
)
from baselines.assemblerl2d.model_card import (
    _file_id,
    write_model_card,
)
from baselines.assemblerl2d.pretraining import OBJECTIVES as PRETRAIN_OBJECTIVES
from baselines.choices import DRAWING_CROPS, FUSIONS
from benchmark.data import BenchmarkData, PairSet
from benchmark.interfaces import Baseline
from benchmark.registry import get_task, register_baseline
from benchmark.runner import cap_pairs
from builder.errors import ConfigError, DatasetError, SeedMismatchError
from builder.geometry import rng_for


class AssembleRL2D(Baseline):
    """ResNet18 + PPFNet + MLP (the AssembleRL-2D thesis model), one model per class.

    torch is imported when a model is built (:mod:`baselines.assemblerl2d.training`), not when the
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
        "pretrained": "own-data pretraining of both encoders (assemblerl2d/pretraining.py): "
                      "'auto' (the cpu budget's default: on this dataset's train split, "
                      "cached by fingerprint), 'none', or a built dataset folder to "
                      "pretrain on (its train furniture must not be evaluated here)",
        "pretrain_objective": "what the own-data pretraining trains: 'labels' (default: each "
                              "encoder on its labels) or 'pairing' (then both together on "
                              "which drawing shows which complete cloud; "
                              "assemblerl2d/pairing.py)",
        "epochs": "training epochs (default: the budget's)",
        "pairs_per_epoch": "training pairs per epoch over all class models (default: the "
                           "budget's settings; at most the training pairs)",
        "val_pairs": "validation pairs scored after each epoch (default: the budget's "
                     "settings)",
        "train_pool": "'budget': the budget caps the training pairs; 'all': epochs draw "
                      "from every training pair (default: the budget's settings)",
        "lr_scale": "factor on every learning rate (default 1: the thesis' 1e-4 / 1e-3 / 1e-4)",
        "mismatch": "share in [0, 1) of each training batch's pairs whose drawing is swapped "
                    "for one of another furniture of the class, labelled 0 (default 0)",
        "fusion": "how the head sees the two features: 'sum' (default: the thesis) or "
                  "'compare' (the sum and the product of the unit-length features)",
        "augment": "the drawings' augmentation while training: 'thesis' (default: "
                   "RandomAffine(scale=(0.5, 1), shear=10)) or 'none'",
        "drawing_crop": "what a drawing is cropped to before the resize: 'frame' (default: "
                        "the camera's frame, the thesis) or 'content' (a square around its "
                        "lines; the own-data pretraining uses the same crop)",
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
        self.pretraining: dict | None = None
        objective = self.opts.get("pretrain_objective")
        if objective is not None and objective not in PRETRAIN_OBJECTIVES:
            raise ConfigError(f"--option pretrain_objective={objective}: expected one of "
                              f"{', '.join(PRETRAIN_OBJECTIVES)}")
        if self.opts.get("checkpoint") and (
            self.opts.get("resnet_weights") or self.opts.get("point_weights")
        ):
            raise ConfigError(
                f"{self.name}: --checkpoint holds trained weights; "
                "drop --resnet-weights/--point-weights")
        self.check_int_options("epochs", "pairs_per_epoch", "val_pairs")
        self.check_choice_option("train_pool", ("budget", "all"))
        self.check_choice_option("fusion", FUSIONS)
        self.check_choice_option("augment", AUGMENTS)
        self.check_choice_option("drawing_crop", DRAWING_CROPS)
        self.check_float_option("lr_scale", 0.0, strict=True)
        self.check_float_option("mismatch", 0.0, below=1.0)
        self.settings = _with_options(self.settings, self.opts)

    def train_pairs_cap(self) -> int | None:
        return None if self.settings.train_pool == "all" else self.budget.max_train_pairs

    # ------------------------------------------------------------------ building
    def encoder_kwargs(self, settings: Settings) -> dict:
        return encoder_kwargs(self.encoder, settings)

    def _new_net(self, settings: Settings):
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines import models

        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d import training

        net = training.new_net(self.encoder, self.encoder_kwargs(settings), self.torch_seed,
                               self.opts.get("resnet_weights"), settings.fusion)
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
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d import training as T

        if self.opts.get("checkpoint"):
            self._load_checkpoint(self.opts["checkpoint"])
            return
        s = self.settings
        self.pretraining = self._pretrain(pairs)
        with T.torch_context(self.device, threads_of(s)):
            t0 = time.perf_counter()
            train = T.load_inputs(pairs, s, cache=False)
            val = self._val_inputs(pairs)
            train_eval = self._train_eval_inputs(pairs)
            keys = self._model_keys(train.classes)
            nets = {key: self._new_net(s) for key in keys}
            # per-state encoder inputs, once for every epoch and every class model
            enc = nets[keys[0]].points
            train = T.attach_geometry(train, enc)
            val = T.attach_geometry(val, enc) if val is not None else None
            train_eval = T.attach_geometry(train_eval, enc)
            load_s = time.perf_counter() - t0
            share = None if s.pairs_per_epoch is None else -(-s.pairs_per_epoch // len(keys))
            curves, summary = {}, {}
            for key in keys:
                net = nets[key]
                tr = train.take(self._mask(key, train.classes))
                va = val.take(self._mask(key, val.classes)) if val is not None else None
                c = T.train_model(
                    net, tr, va, epochs=self.epochs, pairs_per_epoch=share,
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
            "pretraining": self.pretraining,
        }

    def _pretrain(self, pairs: PairSet) -> dict:
        """Own-data encoder checkpoints for this run (option ``pretrained``); what was used.

        Sets the ``resnet_weights``/``point_weights`` options to the cached checkpoints
        unless weights were given; returns the record's ``pretraining`` entry.
        """
        if self.opts.get("resnet_weights") or self.opts.get("point_weights"):
            return {"source": "given", "resnet_weights": self.opts.get("resnet_weights"),
                    "point_weights": self.opts.get("point_weights")}
        mode = self.opts.get("pretrained") or ("auto" if self.budget.name == "cpu" else "none")
        objective = self.opts.get("pretrain_objective")
        if mode == "none":
            if objective is not None:
                raise ConfigError("--option pretrain_objective applies to own-data "
                                  "pretraining, which this run does not use (pretrained=none)")
            return {"source": "none"}
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d import pretraining

        data = pairs.data if mode == "auto" else BenchmarkData(mode)
        if mode != "auto":  # never pretrain on furniture this run validates or tests on
            furn = data.furniture
            mine = pairs.data.furniture
            held_out = set(mine.loc[mine["split"] != "train", "furniture_id"])
            leak = sorted(held_out & set(furn.loc[furn["split"] == "train", "furniture_id"]))
            if leak:
                raise ConfigError(
                    f"--option pretrained={mode}: its training furniture include "
                    f"{', '.join(leak[:3])}{' ...' if len(leak) > 3 else ''}, held out here")
        info = pretraining.ensure_pretrained(
            data, self.settings, self.budget.name, self.encoder,
            self.encoder_kwargs(self.settings), threads=threads_of(self.settings),
            objective=objective or "labels")
        self.opts["resnet_weights"] = info["resnet_weights"]
        self.opts["point_weights"] = info["point_weights"]
        return {"source": "own", "dataset": data.describe(), **info}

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
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d.training import load_inputs

        try:
            val = get_task(pairs.task).pairs(pairs.data, "validation")
        except DatasetError:
            return None  # no validation furniture (or one label only): no val curve
        val = cap_pairs(val, self.settings.val_pairs, rng_for("assemblerl2d-val", pairs.task))
        return load_inputs(val, self.settings, cache=False)

    def _train_eval_inputs(self, pairs: PairSet):
        """A fixed sample of training pairs, scored in eval mode after training."""
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d.training import load_inputs

        sub = cap_pairs(pairs, self.settings.val_pairs,
                        rng_for("assemblerl2d-train-eval", pairs.task, self.seed))
        return load_inputs(sub, self.settings, cache=False)

    # ---------------------------------------------------------------- predicting
    def predict(self, pairs: PairSet) -> np.ndarray:
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d import training as T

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
            inputs = T.attach_geometry(inputs, next(iter(self.nets.values())).points)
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
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines import models

        s = self.settings
        enc = models.POINT_ENCODERS[self.encoder]
        return {
            "model": "ResNet18 (torchvision, pooled 512-d) + "
                     f"{'PPFNet' if self.encoder == 'ppfnet' else 'PointNet++'} (512-d), "
                     + ("summed, MLP 512" if s.fusion == "sum" else
                        "sum and product of the unit features, MLP 1024")
                     + f"-{models.HIDDEN}-{models.HIDDEN}-1",
            "point_encoder": {"kind": enc.kind, **self.encoder_kwargs(s),
                              "out_dim": models.FEATURE_DIM},
            "per_class": self.per_class,
            "models": sorted(self.nets),
            "loss": f"sigmoid_focal_loss(alpha={FOCAL_ALPHA:g}, gamma={FOCAL_GAMMA:g})",
            "optimizer": "AdamW", "learning_rates": learning_rates(s),
            "weight_decay": WEIGHT_DECAY,
            "schedule": "lr = (1 - (epoch - 1) / epochs) * lr0, per epoch",
            "epochs": self.epochs,
            "torch_seed": self.torch_seed,
            "transforms": (("crop to the drawing's lines (a square, models.crop_to_content), "
                            if s.drawing_crop == "content" else "")
                           + f"resize {round(s.image_size * 256 / 224)}, centre crop "
                           f"{s.image_size}, "
                           + ("RandomAffine(scale=(0.5, 1), shear=10, fill=white, nearest) "
                              "while training, " if s.augment == "thesis" else
                              "no augmentation, ")
                           + "ImageNet normalization"),
            "settings": s.to_dict(),
            "threads": threads_of(s),
            "deterministic": True,
            "resnet_weights": _file_id(self.opts.get("resnet_weights")),
            "point_weights": _file_id(self.opts.get("point_weights")),
            "point_weights_meta": self.point_meta,
            "checkpoint": _file_id(self.opts.get("checkpoint")),
            "pretraining": self.pretraining,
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
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d.training import save_blob

        return save_blob(self.checkpoint_blob(), path)

    def load(self, path: str | Path) -> None:
        """Load a checkpoint of :meth:`save_checkpoint` instead of training.

        The hook of the ``learned2d`` reward (:mod:`benchmark.rewards`); unlike
        ``--checkpoint`` in a benchmark run, the checkpoint's seed is adopted.
        """
        self._load_checkpoint(path, check_seed=False)

    def _load_checkpoint(self, path: str | Path, *, check_seed: bool = True) -> None:
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines import models

        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d import training

        blob = models.load_checkpoint(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "models",
                                      "an assemblerl2d")
        if blob.get("baseline") != self.name:
            raise ConfigError(
                f"--checkpoint {path}: trained as {blob.get('baseline')!r}, not {self.name!r} "
                f"(pass --baselines {blob.get('baseline')})")
        if check_seed and blob.get("seed") != self.seed:
            raise SeedMismatchError(path, blob.get("seed"))
        self.seed, self.torch_seed = int(blob["seed"]), int(blob["torch_seed"])
        st = dict(blob["settings"])
        st["pointnet2_ratios"] = tuple(st["pointnet2_ratios"])
        self.settings = Settings(**st)  # the trained model's inputs (image size, points)
        for key, state in blob["models"].items():
            net = training.new_net(self.encoder, self.encoder_kwargs(self.settings),
                                   self.torch_seed, fusion=self.settings.fusion)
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
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines import models

        return models.save_artifacts(self, out_dir, stem, record, write_model_card)


def _with_options(settings: Settings, opts: dict) -> Settings:
    """``settings`` with the options that override them (``pairs_per_epoch``,
    ``val_pairs``, ``train_pool``, ``lr_scale``, ``mismatch``, ``fusion``, ``augment``,
    ``drawing_crop``)."""
    over = {k: int(opts[k]) for k in ("pairs_per_epoch", "val_pairs") if opts.get(k)}
    for k in ("train_pool", "fusion", "augment", "drawing_crop"):
        if opts.get(k):
            over[k] = opts[k]
    if opts.get("lr_scale"):
        over["lr_scale"] = float(opts["lr_scale"])
    if opts.get("mismatch") is not None:
        over["mismatch"] = float(opts["mismatch"])
    return replace(settings, **over) if over else settings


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
