"""The model card of a trained ``viewmatch`` model (``README.md`` beside its checkpoint)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from baselines.cards import curves_table, evaluation_section, fmt_num, header
from builder.store import atomic_write_text

if TYPE_CHECKING:
    from baselines.viewmatch.baseline import ViewMatch


def write_model_card(path: str | Path, model: ViewMatch, record: dict,
                     checkpoint: Path) -> Path:
    """Write the card of a trained (or loaded) model atomically; returns the path."""

    rep = model.report or {}
    cfg = record.get("baseline_config") or model.config()
    trained = model.trained_on or {}
    lines = [
        *header(model),
        f"- {cfg.get('model')}",
        f"- loss: {cfg.get('loss')}; {cfg.get('optimizer')}, lr {cfg.get('lr')}, "
        f"weight decay {cfg.get('weight_decay')}; {cfg.get('schedule')}",
        f"- azimuths: {cfg.get('azimuths')}",
        f"- seed {model.seed} (torch seed {model.torch_seed}); deterministic algorithms, "
        f"{cfg.get('threads')} threads",
        f"- checkpoint: `{checkpoint}`",
        *([f"- initialized from `{rep['initialized_from']['path']}` (trained on task "
           f"`{(rep['initialized_from'].get('trained_on') or {}).get('task')}`)"]
          if rep.get("initialized_from") else []),
        "",
        "## Training data",
        "",
        f"- task `{trained.get('task')}`, split `{trained.get('split')}`, "
        f"{trained.get('n_pairs')} pairs; dataset "
        f"{(trained.get('dataset') or {}).get('name')} "
        f"{(trained.get('dataset') or {}).get('version')} "
        f"(fingerprint {(trained.get('dataset') or {}).get('fingerprint')})",
        f"- budget: {record.get('budget')}",
        "",
        *evaluation_section(record),
        "## Training curves",
        "",
        *curves_table(rep.get("curves") or {}, [
            ("train loss", "train_loss", 4), ("train acc.", "train_accuracy", 3),
            ("val loss", "val_loss", 4), ("val acc.", "val_accuracy", 3),
            ("val AUROC", "val_auroc", 3)]),
    ]
    for c in (rep.get("curves") or {}).values():
        if "val_decision_win_rate" in c:  # loss=listwise: train acc. is decisions won
            lines += ["", "Decisions won on validation (listwise loss; train acc. above is "
                      "the share of training decisions won): " + ", ".join(
                          fmt_num(v, 3) for v in c["val_decision_win_rate"])]
    lines += [
        "",
        "Validation curves score a fixed sample of validation pairs with a coarser azimuth "
        "search (every `val_azimuth_step`-th azimuth) than the evaluation.",
        "",
        "## Limitations",
        "",
        "- Relies on the benchmark's fixed camera protocol (elevation, distance, framing): "
        "drawings from another camera are out of distribution.",
        "- A 64x64 splat of 2048 points; details thinner than ~4 px of the 256 px drawing "
        "are at the edge of what it sees.",
        "",
    ]
    return atomic_write_text(path, "\n".join(lines))
