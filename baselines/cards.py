"""Pieces of the trained baselines' model cards (``README.md`` beside a checkpoint)."""

from __future__ import annotations


def fmt_metric(m: dict | None) -> str:
    """``value [lo, hi]`` of a result metric (``–`` when it has none)."""
    if not m or m.get("value") is None:
        return "–"
    ci = m.get("ci95")
    return f"{m['value']:.3f} [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else f"{m['value']:.3f}"


def fmt_num(x, digits: int = 4) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def evaluation_section(record: dict) -> list[str]:
    """The card's "Evaluation" lines: the task, the dataset and the headline metrics of
    a result record."""
    ds = record.get("dataset", {})
    m = record.get("metrics", {})
    hard = (record.get("hard") or {}).get("metrics", {})
    abl = (record.get("ablation") or {}).get("shuffled_drawing") or {}
    return [
        "## Evaluation",
        "",
        f"Task `{record.get('task')}` on {ds.get('name')} {ds.get('version')} "
        f"(fingerprint {ds.get('fingerprint')}):",
        "",
        "| metric | value [95% CI] |",
        "|---|---:|",
        f"| AUROC | {fmt_metric(m.get('auroc'))} |",
        f"| accuracy | {fmt_metric(m.get('accuracy'))} |",
        f"| hard-tier AUROC | {fmt_metric(hard.get('auroc'))} |",
        f"| shuffled-drawing AUROC | {fmt_metric(abl.get('auroc'))} |",
        "",
    ]


def curves_table(curves: dict, columns: list[tuple[str, str, int]]) -> list[str]:
    """Markdown rows of a training report's per-epoch ``curves`` (``{model: {"epoch":
    [...], key: [...]}}``): a header of ``epoch`` and each column's title, then one row
    per epoch of every model; ``columns`` are ``(title, key, digits)``."""
    out = ["| epoch | " + " | ".join(t for t, _, _ in columns) + " |",
           "|---:|" + "---:|" * len(columns)]
    for c in curves.values():
        for i, e in enumerate(c["epoch"]):
            out.append(f"| {e} | " + " | ".join(fmt_num(c[k][i], d) for _, k, d in columns)
                       + " |")
    return out


def header(model) -> list[str]:
    """The card's title, the baseline's one-line description and the "Model" heading."""
    return [f"# Model card: {model.name}", "", model.description, "", "## Model", ""]
