"""The model card of a trained AssembleRL-2D model (``README.md`` beside its checkpoint),
from the packaged template ``baselines/templates/model_card.md``."""

from __future__ import annotations

import hashlib
import json
import string
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from baselines.assemblerl2d.config import (
    THESIS_FIGURES,
    learning_rates,
)
from builder.store import atomic_write_text

if TYPE_CHECKING:
    from baselines.assemblerl2d.baseline import AssembleRL2D

#: Package data, read with importlib.resources (found in an installed package too).
CARD_TEMPLATE = "templates/model_card.md"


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
    """Fill ``baselines/templates/model_card.md`` for a trained (or loaded) model; atomically."""

    rep = model.report or {}
    cfg = record.get("baseline_config") or model.config()
    s = model.settings
    tp = rep.get("throughput") or {}
    trained = model.trained_on or {}
    ds = record["dataset"]
    budget = (model.checkpoint_meta or {}).get("budget") or record["budget"]
    curves = (model.report or {}).get("curves") or {}
    # the epochs trained (the ``epochs`` option may differ from the budget's)
    epochs = len(next(iter(curves.values()))["epoch"]) if curves else budget["epochs"]
    rates = learning_rates(s)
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
        "budget": budget["name"], "epochs": str(epochs),
        "image_size": str(s.image_size), "resize": str(round(s.image_size * 256 / 224)),
        "n_points": str(s.n_points),
        "pairs_per_epoch": "all" if s.pairs_per_epoch is None else str(s.pairs_per_epoch),
        "batch_size": str(s.batch_size),
        "mismatch": (f"{s.mismatch:g} of each batch's pairs take a drawing of another "
                     "furniture of the class, labelled 0 (option `mismatch`)" if s.mismatch
                     else "none (the dataset's pairs only, as the thesis)"),
        "fusion": ("the two features summed (the thesis)" if s.fusion == "sum" else
                   "the head fed the two features' sum and the product of their unit "
                   "vectors (option `fusion=compare`; the thesis sums)"),
        "crop": ("each drawing cropped to a square around its lines (option "
                 "`drawing_crop=content`), then " if s.drawing_crop == "content" else ""),
        "augmentation": ("RandomAffine(scale=(0.5, 1), shear=10, fill=white), training only"
                         if s.augment == "thesis" else
                         "none (option `augment=none`; the thesis: RandomAffine(scale=(0.5, "
                         "1), shear=10))"),
        "val_pairs": "all" if s.val_pairs is None else str(s.val_pairs),
        "lr_resnet": f"{rates['resnet18']:g}",
        "lr_points": f"{rates['points']:g}",
        "lr_mlp": f"{rates['mlp']:g}",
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
        "pretraining": _pretraining_line(rep.get("pretraining")),
        "checkpoint": str(checkpoint),
        "code_version": record["code_version"],
        "class_table": class_table(record),
        "curves_table": curves_table(rep),
        "thesis": THESIS_FIGURES,
        "model_index": "\n".join(_yaml({"model-index": model_index(model.name, record)})),
        "created": record["created"],
    }
    template = resources.files("baselines").joinpath(CARD_TEMPLATE).read_text(encoding="utf-8")
    text = string.Template(template).substitute(values)
    return atomic_write_text(path, text)


def _pretraining_line(pre: dict | None) -> str:
    """The card's account of where the encoders' weights came from."""
    pre = pre or {}
    if pre.get("source") == "own":
        d = pre.get("dataset") or {}
        return (f"own data, the train split of {d.get('name', '?')} {d.get('version', '?')} "
                f"(objective `{pre.get('objective', 'labels')}`; "
                "baselines/assemblerl2d/pretraining.py)")
    if pre.get("source") == "given":
        return "weights given to the run (`resnet_weights` / `point_weights`)"
    return "none"


# ----------------------------------------------------------------------- variants
