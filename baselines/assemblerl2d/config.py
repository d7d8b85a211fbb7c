"""Settings of the AssembleRL-2D baselines: the thesis' hyper-parameters, the budgets'
sizes (:data:`SETTINGS`), seeds and thread counts."""

from __future__ import annotations

import resource
import sys
from dataclasses import asdict, dataclass

from baselines.threads import torch_threads
from builder.geometry import stable_seed

THESIS_SEED = 8
LEARNING_RATES = {"resnet18": 1e-4, "points": 1e-3, "mlp": 1e-4}
FOCAL_ALPHA = -1.0  # torchvision: a negative alpha switches the class weighting off
FOCAL_GAMMA = 2.0
WEIGHT_DECAY = 0.01  # AdamW's default
CHECKPOINT_FORMAT = "assembly2d.assemblerl2d"
CHECKPOINT_VERSION = 1
#: The thesis' reported figures (per class), shown next to ours in cards and leaderboard.
THESIS_FIGURES = ("train accuracy > 95%, validation accuracy > 90%, "
                  "test ≈ 80% (bookcase and table)")
#: The drawings' training augmentation (``Settings.augment``): ``"thesis"`` (the random
#: affine map of :func:`baselines.models.augment`) or ``"none"`` (the drawing as scored).
AUGMENTS = ("thesis", "none")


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
        torch CPU threads (``None``: the cores, :func:`cpu_cores`); ``ASSEMBLY2D_TORCH_THREADS``
        overrides. Results are reproducible for a fixed thread count.
    eval_batch : int
        Batch size of feature extraction at inference.
    lr_scale : float
        Factor on every learning rate of :data:`LEARNING_RATES` (1: the thesis').
    mismatch : float
        Share of each training batch's pairs whose drawing is swapped for a drawing of
        another furniture of the same class, labelled 0 (0: the dataset's pairs only,
        the thesis). Negatives only a reader of the drawing can score.
    fusion : str
        How the head sees the two features (:data:`baselines.choices.FUSIONS`): ``"sum"``
        (the thesis) or ``"compare"`` (the sum and the product of the unit features).
    augment : str
        The drawings' augmentation while training (:data:`AUGMENTS`): ``"thesis"``
        (``RandomAffine(scale=(0.5, 1), shear=10)``) or ``"none"``. At 64 px the thesis'
        map shrinks a drawing to as little as 32 px with nearest sampling, and thin
        lines drop out (docs/benchmark.md, "Drawings as the network sees them").
    drawing_crop : str
        What the drawings are cropped to before the resize
        (:data:`baselines.choices.DRAWING_CROPS`): ``"frame"``, the camera's frame (the
        thesis), or ``"content"``, a square around the drawing's lines. Part of the
        own-data pretraining's cache key, since the drawing encoder learns on the same crops.
    train_pool : str
        ``"budget"``: the budget caps the training pairs (``max_train_pairs``) and the
        epochs draw from those; ``"all"``: the epochs draw from every training pair.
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
    train_pool: str = "budget"
    lr_scale: float = 1.0
    mismatch: float = 0.0
    fusion: str = "sum"
    augment: str = "thesis"
    drawing_crop: str = "frame"

    def to_dict(self) -> dict:
        d = asdict(self)
        d["pointnet2_ratios"] = list(self.pointnet2_ratios)
        return d


SETTINGS: dict[str, Settings] = {
    # seconds: for tests
    "smoke": Settings(image_size=32, n_points=128, pairs_per_epoch=32, batch_size=16,
                      val_pairs=32, knn=8, pointnet2_ratios=(0.25, 0.25), pointnet2_k=16),
    # ~15 minutes on 2 shared cores, torch threads = the cores (docs/benchmark.md): small
    # inputs and batches buy optimizer steps, which is what learning needs here
    "cpu": Settings(image_size=64, n_points=256, pairs_per_epoch=4_000, batch_size=16,
                    val_pairs=500, pointnet2_ratios=(0.25, 0.25), pointnet2_k=32,
                    threads=None),
    # the thesis: 224 px, every training pair each epoch, 2048 points
    "full": Settings(image_size=224, n_points=2048, pairs_per_epoch=None, batch_size=32,
                     val_pairs=None, threads=None),
}


def learning_rates(settings: Settings) -> dict[str, float]:
    """The learning rate of each module under ``settings`` (the thesis' times ``lr_scale``)."""
    return {k: v * settings.lr_scale for k, v in LEARNING_RATES.items()}


def settings_for(budget_name: str) -> Settings:
    try:
        return SETTINGS[budget_name]
    except KeyError:
        # lazy: optional dependency: a missing one gets a clear message
        from builder.errors import UnknownNameError

        raise UnknownNameError("budget", budget_name, SETTINGS) from None


def torch_seed_of(seed: int) -> int:
    """The torch seed of harness seed ``seed``: 8 + seed (seed 0 is the thesis' 8)."""
    return THESIS_SEED + int(seed)


def sub_seed(torch_seed: int, *purpose: object) -> int:
    """A seed for one purpose (data order, augmentation), stable across runs."""
    return stable_seed("assemblerl2d", torch_seed, *purpose) % (1 << 63)


def threads_of(settings: Settings) -> int:
    """torch CPU threads (:func:`baselines.threads.torch_threads` of the settings' count)."""
    return torch_threads(settings.threads)


def encoder_kwargs(encoder: str, settings: Settings) -> dict:
    """The point encoder's constructor arguments under ``settings``."""
    if encoder == "ppfnet":
        return {"k": settings.knn}
    return {"ratios": settings.pointnet2_ratios, "k": settings.pointnet2_k}


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far (MiB; ``ru_maxrss``)."""
    kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kb / 1024 / (1024 if sys.platform == "darwin" else 1)


# ---------------------------------------------------------------------- baselines
