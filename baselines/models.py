"""The AssembleRL-2D conformity network and its image pipeline.

``ConformityNet``: torchvision ResNet18 (pooled 512-d features, no classifier) on the
drawing, a point encoder (:class:`baselines.ppfnet.PPFNet` or
:class:`baselines.pointnet2.PointNet2`, 512-d) on the cloud, the two features summed,
a 3-layer MLP (hidden 128) to one logit.

Image pipeline (the thesis' torchvision transforms, at a budget's image size ``s``;
``s = 224`` is the thesis): resize to ``round(s * 256 / 224)``, centre crop ``s``
(:func:`prepare_views`, once per drawing); while training, a random affine map with
scale in (0.5, 1) and x-shear in (-10, 10) degrees, white fill, nearest interpolation
(``RandomAffine(0, scale=(0.5, 1), shear=10, fill=255)``; :func:`augment`, its
parameters drawn from an explicit ``torch.Generator``, never the global RNG); the grey
drawing repeated to 3 channels and ImageNet-normalized (:func:`normalize`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch
import torchvision
from torch import nn
from torchvision.transforms import InterpolationMode
from torchvision.transforms.v2 import functional as TF

from baselines.choices import DRAWING_CROPS, FUSIONS
from baselines.pointnet2 import PointNet2
from baselines.ppfnet import PPFNet
from builder.errors import ConfigError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
AFFINE_SCALE = (0.5, 1.0)
AFFINE_SHEAR = 10.0
FEATURE_DIM = 512
HIDDEN = 128
POINT_ENCODERS = {"ppfnet": PPFNet, "pointnet2": PointNet2}
#: A pixel darker than this is ink (:func:`crop_to_content`); the background is 255.
INK_LEVEL = 250
#: White kept around the ink by :func:`crop_to_content`, as a share of its longer side.
CONTENT_MARGIN = 0.08
#: The thesis' resize before its centre crop: to ``size * 256 / 224`` for a ``size`` crop.
RESIZE_RATIO = 256 / 224
#: Drawings :func:`prepare_views` resizes at a time (bounds the float intermediate).
VIEW_CHUNK = 256


# ------------------------------------------------------------------------- images
def crop_to_content(images: np.ndarray, margin: float = CONTENT_MARGIN) -> np.ndarray:
    """Each drawing's ink in a square around it, scaled back to the drawing's size.

    The camera frames every furniture by the sphere that bounds any of them, so a
    drawing's lines fill about 150 of its 256 pixels (median over version 2's views). At a
    64 px crop that leaves a furniture about 38 px across; cropping to the ink first gives
    it the whole crop. The square is centred on the ink's bounding box, its side the box's
    longer side times ``(1 + margin) * 256 / 224`` (so that :func:`prepare_views`' centre
    crop keeps the margin), white beyond the drawing's border.

    Parameters
    ----------
    images : (v, h, w) uint8
        Grey drawings (white background); a drawing without ink is returned unchanged.

    Returns
    -------
    cropped : (v, h, w) uint8
    """
    # lazy: cv2 is only needed for this option
    import cv2

    out = np.array(images, dtype=np.uint8, copy=True)
    v, h, w = out.shape
    for i in range(v):
        ys, xs = np.nonzero(images[i] < INK_LEVEL)
        if not len(xs):
            continue
        side = max(xs.max() - xs.min(), ys.max() - ys.min()) + 1
        half = max(int(math.ceil(side * (1 + margin) * RESIZE_RATIO / 2)), 1)
        cx, cy = (int(xs.min()) + int(xs.max()) + 1) // 2, (int(ys.min()) + int(ys.max()) + 1) // 2
        pad = np.pad(images[i], half, constant_values=255)  # the square may pass the border
        box = pad[cy : cy + 2 * half, cx : cx + 2 * half]
        out[i] = cv2.resize(box, (w, h), interpolation=cv2.INTER_AREA)
    return out


def prepare_views(images: np.ndarray, size: int, crop: str = "frame") -> torch.Tensor:
    """Resize and centre-crop drawings (the deterministic part of the transforms).

    Parameters
    ----------
    images : (v, h, w) uint8
        Grey drawings (white background), any number: resized :data:`VIEW_CHUNK` at a
        time.
    size : int
        Crop size (224 in the thesis); the resize is to ``round(size * RESIZE_RATIO)``.
    crop : {"frame", "content"}
        ``"frame"``: the camera's frame as drawn (the thesis); ``"content"``:
        :func:`crop_to_content` first.

    Returns
    -------
    views : (v, 1, size, size) uint8
    """
    if crop not in DRAWING_CROPS:
        raise ConfigError(f"drawing crop {crop!r}: expected one of {', '.join(DRAWING_CROPS)}")
    if not len(images):
        return torch.empty((0, 1, size, size), dtype=torch.uint8)
    out = []
    for s in range(0, len(images), VIEW_CHUNK):
        chunk = images[s : s + VIEW_CHUNK]
        if crop == "content":
            chunk = crop_to_content(chunk)
        x = torch.from_numpy(np.ascontiguousarray(chunk))[:, None]
        x = TF.resize(x, [round(size * RESIZE_RATIO)], interpolation=InterpolationMode.BILINEAR,
                      antialias=True)
        out.append(TF.center_crop(x, [size, size]))
    return torch.cat(out)


def affine_params(n: int, generator: torch.Generator) -> torch.Tensor:
    """``(n, 2) float64`` (scale, x-shear in degrees) for :func:`augment`."""
    u = torch.rand(n, 2, generator=generator, dtype=torch.float64)
    lo, hi = AFFINE_SCALE
    return torch.stack([lo + (hi - lo) * u[:, 0], AFFINE_SHEAR * (2 * u[:, 1] - 1)], dim=1)


def _inverse_affine(scale: float, shear: float) -> list[float]:
    """torchvision's inverse affine matrix (``_get_inverse_affine_matrix``) for angle 0,
    no translation, the image centre as centre and an x-shear of ``shear`` degrees:
    the same float arithmetic, so the batched map below equals ``TF.affine``."""
    b = -math.tan(math.radians(shear))
    return [x / scale for x in (1.0, -b, 0.0, -0.0, 1.0, 0.0)]


def augment(views: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
    """The random affine map of each view, white fill, the whole batch at once.

    The same pixels as ``TF.affine(view, angle=0, translate=[0, 0], scale, shear=[shear,
    0], interpolation=NEAREST, fill=255)`` image by image (tested), as one
    ``grid_sample``: per-image calls cost more than the map itself at small sizes.

    Parameters
    ----------
    views : (b, 1, s, s) uint8
    params : (b, 2) float64
        From :func:`affine_params`.

    Returns
    -------
    out : (b, 1, s, s) uint8
    """
    b, c, h, w = views.shape
    if b == 0:
        return views.clone()
    theta = torch.tensor([_inverse_affine(sc, sh) for sc, sh in params.tolist()],
                         dtype=torch.float32, device=views.device).view(b, 2, 3)
    # torchvision's _affine_grid, with one theta per image
    base = torch.empty(1, h, w, 3, dtype=torch.float32, device=views.device)
    base[..., 0].copy_(torch.linspace((1.0 - w) * 0.5, (w - 1.0) * 0.5, steps=w,
                                      device=views.device))
    base[..., 1].copy_(torch.linspace((1.0 - h) * 0.5, (h - 1.0) * 0.5, steps=h,
                                      device=views.device).unsqueeze_(-1))
    base[..., 2].fill_(1)
    half = torch.tensor([0.5 * w, 0.5 * h], dtype=torch.float32, device=views.device)
    grid = base.view(1, h * w, 3).expand(b, -1, -1).bmm(theta.transpose(1, 2).div(half))
    # a ones channel marks the pixels that came from inside the image (torchvision's fill)
    x = torch.cat([views.to(torch.float32), torch.ones(b, 1, h, w, device=views.device)], 1)
    x = torch.nn.functional.grid_sample(x, grid.view(b, h, w, 2), mode="nearest",
                                        padding_mode="zeros", align_corners=False)
    img, mask = x[:, :c], x[:, c:].expand(-1, c, -1, -1)
    img = torch.where(mask < 0.5, torch.full_like(img, 255.0), img)
    return img.round_().to(views.dtype)


def normalize(views: torch.Tensor) -> torch.Tensor:
    """``(b, 1, s, s) uint8`` -> ``(b, 3, s, s) float32``, ImageNet-normalized."""
    x = views.to(torch.float32).div_(255.0).expand(-1, 3, -1, -1)
    mean = torch.tensor(IMAGENET_MEAN, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


# ------------------------------------------------------------------------ weights
def load_state_dict(path: str | Path, what: str) -> dict:
    """A state dict from a local file, with ``torch.load(weights_only=True)``.

    Raises :class:`builder.errors.ConfigError` naming the file if it is missing or
    holds something else than tensors.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {path}: no such file")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - pickle/zip errors of any kind: one line
        raise ConfigError(f"{what} {path}: not a torch state dict ({exc})") from None
    if not isinstance(state, dict):
        raise ConfigError(f"{what} {path}: holds a {type(state).__name__}, not a state dict")
    return state


def save_artifacts(baseline, out_dir: str | Path, stem: str, record: dict,
                   write_card) -> list[Path]:
    """``models/<stem>/model.pt`` (unless ``baseline`` was loaded from one) and its model
    card, ``write_card(path, baseline, record, checkpoint)``: a trained baseline's
    :meth:`~benchmark.interfaces.Baseline.save_artifacts`."""
    folder = Path(out_dir) / "models" / stem
    written = []
    if baseline.checkpoint_meta is None:
        ckpt = baseline.save_checkpoint(folder / "model.pt")
        written.append(ckpt)
    else:
        ckpt = Path(baseline.checkpoint_meta["path"])
    written.append(write_card(folder / "README.md", baseline, record, ckpt))
    return written


def load_checkpoint(path: str | Path, fmt: str, version: int, key: str, what: str) -> dict:
    """A baseline's checkpoint (``--checkpoint``): format name and version checked.

    ``key`` must be in it (the weights' entry); ``what`` names the baseline in errors.
    """
    blob = load_state_dict(path, "--checkpoint")
    if blob.get("format") != fmt or key not in blob:
        raise ConfigError(f"--checkpoint {path}: not {what} checkpoint")
    if blob.get("format_version") != version:
        raise ConfigError(f"--checkpoint {path}: format version {blob.get('format_version')}"
                          f", this code reads {version}")
    return blob


def resnet18(weights: str | Path | None = None) -> nn.Module:
    """torchvision ResNet18 without its classifier: ``(b, 3, s, s)`` -> ``(b, 512)``.

    Parameters
    ----------
    weights : path, optional
        A torchvision-format ResNet18 state dict (e.g. ``resnet18-f37072fd.pth``), or a
        drawing encoder of :mod:`baselines.assemblerl2d.pretraining` (no classifier);
        ``None``: random initialization (the default, no download).
    """
    net = torchvision.models.resnet18(weights=None)
    if weights is not None:
        state = load_state_dict(weights, "--resnet-weights")
        if state.get("format") == "assembly2d.drawing-encoder":
            net.fc = nn.Identity()  # saved without a classifier
            state = state.get("state_dict") or {}
        try:
            net.load_state_dict(state)
        except RuntimeError as exc:
            first = str(exc).strip().splitlines()
            raise ConfigError(
                f"--resnet-weights {weights}: not a torchvision ResNet18 state dict "
                f"({first[1].strip() if len(first) > 1 else first[0]})"
            ) from None
    net.fc = nn.Identity()
    return net


def point_encoder(kind: str, **kwargs) -> nn.Module:
    """A 512-d point encoder by name (``ppfnet`` or ``pointnet2``)."""
    try:
        cls = POINT_ENCODERS[kind]
    except KeyError:
        # lazy: optional dependency: a missing one gets a clear message
        from builder.errors import UnknownNameError

        raise UnknownNameError("point encoder", kind, POINT_ENCODERS) from None
    return cls(out_dim=FEATURE_DIM, **kwargs)


def load_point_weights(encoder: nn.Module, path: str | Path) -> dict:
    """Load a :mod:`baselines.pretrain` checkpoint into ``encoder``; returns its metadata."""
    blob = load_state_dict(path, "--point-weights")
    state = blob.get("state_dict")
    kind = blob.get("encoder")
    if not isinstance(state, dict) or not isinstance(kind, str):
        raise ConfigError(
            f"--point-weights {path}: not a 'python -m baselines.pretrain' checkpoint "
            "(expected keys 'encoder' and 'state_dict')"
        )
    if kind != encoder.kind:
        raise ConfigError(
            f"--point-weights {path}: a {kind} encoder, this baseline uses {encoder.kind}"
        )
    try:
        encoder.load_state_dict(state)
    except RuntimeError as exc:
        raise ConfigError(
            f"--point-weights {path}: does not fit this {kind} ({str(exc).splitlines()[0]})"
        ) from None
    return {k: v for k, v in blob.items() if k != "state_dict"}


# -------------------------------------------------------------------------- model
class ConformityNet(nn.Module):
    """(drawing, cloud) -> one logit: ResNet18 + point encoder, fused, 3-layer MLP.

    Parameters
    ----------
    points : nn.Module
        A point encoder with 512-d output.
    resnet_weights : path, optional
        Local torchvision ResNet18 state dict (default: random initialization).
    fusion : {"sum", "compare"}
        ``"sum"``: the head sees ``d + c`` (the thesis). ``"compare"``: it sees
        ``[d + c, sqrt(512) * (d / |d|) * (c / |c|)]`` (1024-d). A sum leaves the head to
        find agreement between the two vectors; the product's entries add up to their
        cosine, which is what the pairing pretraining (``pairing.py``) aligns, and they
        say which features agree (the matching features of Mou et al. 2016, "Natural
        Language Inference by Tree-Based Convolution and Heuristic Matching").
    """

    def __init__(self, points: nn.Module, resnet_weights: str | Path | None = None,
                 fusion: str = "sum"):
        super().__init__()
        if fusion not in FUSIONS:
            raise ConfigError(f"fusion={fusion!r}: expected one of {', '.join(FUSIONS)}")
        self.fusion = fusion
        self.image = resnet18(resnet_weights)
        self.points = points
        width = FEATURE_DIM * (2 if fusion == "compare" else 1)
        self.head = nn.Sequential(
            nn.Linear(width, HIDDEN), nn.ReLU(),
            nn.Linear(HIDDEN, HIDDEN), nn.ReLU(),
            nn.Linear(HIDDEN, 1),
        )

    def forward(self, images: torch.Tensor, points: torch.Tensor, normals: torch.Tensor,
                geometry: dict[str, torch.Tensor] | None = None):
        """``images`` (b, 3, s, s), ``points``/``normals`` (b, n, 3) -> logits (b,).

        ``geometry``: the point encoder's cached ``geometry(points, normals)``, if any.
        """
        return self.classify(self.image(images), self.points(points, normals, geometry))

    def classify(self, image_features: torch.Tensor, point_features: torch.Tensor):
        """Logits ``(b,)`` from features ``(b, 512)`` each (features cached at inference)."""
        fused = image_features + point_features
        if self.fusion == "compare":
            # unit length first: the product's scale is then the cosine's, not the
            # features' (ReLU-pooled ResNet features grow with training)
            agree = (nn.functional.normalize(image_features, dim=-1)
                     * nn.functional.normalize(point_features, dim=-1))
            fused = torch.cat([fused, math.sqrt(FEATURE_DIM) * agree], dim=-1)
        return self.head(fused).squeeze(-1)

    def param_groups(self, lr_image: float, lr_points: float, lr_head: float) -> list[dict]:
        """AdamW parameter groups with the thesis' per-module learning rates."""
        return [
            {"params": list(self.image.parameters()), "lr": lr_image, "name": "resnet18"},
            {"params": list(self.points.parameters()), "lr": lr_points, "name": "points"},
            {"params": list(self.head.parameters()), "lr": lr_head, "name": "mlp"},
        ]
