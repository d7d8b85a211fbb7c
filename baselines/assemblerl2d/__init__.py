"""The AssembleRL-2D thesis model as benchmark baselines.

Modules: :mod:`~.config` (hyper-parameters, budgets, seeds), :mod:`~.training`
(training and inference, torch), :mod:`~.model_card`, :mod:`~.baseline` (the registered
baselines); they import each other one way only: baseline -> training, model_card ->
config.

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
from ``baselines/templates/model_card.md``).
"""

from baselines.assemblerl2d.baseline import (
    AssembleRL2D,
    AssembleRL2DAll,
    AssembleRL2DPerClass,
    AssembleRL2DPointNet2,
    AssembleRL2DPointNet2All,
)
from baselines.assemblerl2d.config import (
    SETTINGS,
    THESIS_SEED,
    Settings,
    encoder_kwargs,
    settings_for,
    threads_of,
    torch_seed_of,
)
from baselines.assemblerl2d.model_card import write_model_card

__all__ = [
    "SETTINGS", "THESIS_SEED", "AssembleRL2D", "AssembleRL2DAll", "AssembleRL2DPerClass",
    "AssembleRL2DPointNet2", "AssembleRL2DPointNet2All", "Settings", "encoder_kwargs",
    "settings_for", "threads_of", "torch_seed_of", "write_model_card",
]
