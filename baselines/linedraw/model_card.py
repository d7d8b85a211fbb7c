"""The model card of a trained ``linedraw`` model (``README.md`` beside its checkpoint)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from baselines.cards import curves_table, evaluation_section, header
from builder.store import atomic_write_text

if TYPE_CHECKING:
    from baselines.linedraw.baseline import LineDraw


def write_model_card(path: str | Path, model: LineDraw, record: dict,
                     checkpoint: Path) -> Path:
    """Write the card of a trained (or loaded) model atomically; returns the path."""
    rep = model.report or {}
    s = model.settings
    trained = model.trained_on or {}
    tds = trained.get("dataset") or {}
    lines = [
        *header(model),
        f"- LineNet, width {s.width}: surfel splats (radius {s.radius} px, 6 channels) in, "
        f"line logits out; a line where the logit exceeds {s.threshold}",
        f"- score: sigmoid of the best, over the split's azimuths at multiples of "
        f"{s.azimuth_deg} degrees, "
        f"of {s.recall_weight} x recall - distance (px) against the drawing's lines",
        f"- trained {s.epochs} epochs on {s.crop} px crops, batch {s.batch_size}, AdamW lr "
        f"{s.lr} (one cycle), weight decay {s.weight_decay}, line-pixel weight {s.pos_weight}",
        f"- seed {model.seed} (torch seed {model.torch_seed}); checkpoint: `{checkpoint}`",
        "",
        "## Training data",
        "",
        f"- task `{trained.get('task')}`, split `{trained.get('split')}`: "
        f"{trained.get('n_states')} states of {trained.get('n_furniture')} furniture, each "
        f"redrawn from its USD meshes at one random azimuth of the split; dataset "
        f"{tds.get('name')} {tds.get('version')} (fingerprint {tds.get('fingerprint')})",
        f"- budget: {record.get('budget')}",
        "",
        *evaluation_section(record),
        "## Training curves",
        "",
        "Line-pixel precision and recall (exact pixels, no tolerance) on a fixed sample of "
        "validation states.",
        "",
        *curves_table(rep.get("curves") or {}, [
            ("train loss", "train_loss", 4), ("val precision", "val_precision", 3),
            ("val recall", "val_recall", 3)]),
    ]
    lines += [
        "",
        "## Limitations",
        "",
        "- Relies on the benchmark's camera protocol and on the dataset renderer's line "
        "style: drawings of another camera or style are out of distribution.",
        "- A sparse cloud (2048 points) leaves thin parts and small gaps between parts "
        "under the disks' radius; lines there are guesses.",
        "- States whose drawing equals the goal's (a part turned onto a symmetric pose, or "
        "hidden) score as the goal does: no drawing can tell them apart.",
        "",
    ]
    return atomic_write_text(path, "\n".join(lines))
