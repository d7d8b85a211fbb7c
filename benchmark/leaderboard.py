"""The leaderboard: results aggregated over seeds, as Markdown, CSV, LaTeX or HTML.

Rows are (task, dataset version, baseline); each metric is the mean over seeds with
the sample standard deviation (``±``) when there are several seeds, else the value
with its 95% bootstrap interval (``[lo, hi]``). The hard tier sits beside the full
list. The HTML page is self-contained (no scripts, images embedded as base64 PNG):
tables, ROC curves, confusion matrices, training cost and curves of baselines that
train (with their per-class accuracies next to the thesis' figures), and sample
drawing/point-cloud pairs with every baseline's score (pictures need the dataset;
``--data``).

(Over 600 lines: one output, the leaderboard, in four formats that share its rows and
sections; the HTML figures are the bulk.)
"""

from __future__ import annotations

import base64
import csv
import html
import io
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from benchmark.metrics import DIFFICULTY_TIERS, METRICS, aggregate
from benchmark.registry import get_task
from benchmark.results import atomic_write, task_kind
from builder import camera
from builder.errors import UnknownNameError

LABELS = {"auroc": "AUROC", "average_precision": "AP", "accuracy": "Acc.",
          "balanced_accuracy": "Bal. acc.", "f1": "F1"}
ALL_COLS = ("auroc", "average_precision", "accuracy", "balanced_accuracy", "f1")
HARD_COLS = ("auroc", "average_precision", "accuracy")
FORMATS = ("md", "csv", "latex", "html")
#: Assembly tasks (``task_kind = "assembly"``): their metrics, labels and columns.
ASSEMBLY_METRICS = ("success_rate", "correct_connection_rate", "episode_length", "return",
                    "dead_end_rate", "invalid_rate")
ASSEMBLY_LABELS = {"success_rate": "Success", "correct_connection_rate": "Correct conn.",
                   "episode_length": "Ep. length", "return": "Return",
                   "dead_end_rate": "Dead ends", "invalid_rate": "Invalid"}
ASSEMBLY_COLS = ("success_rate", "correct_connection_rate", "episode_length", "dead_end_rate",
                 "return")


def _metrics_of(kind: str) -> tuple[str, ...]:
    return ASSEMBLY_METRICS if kind == "assembly" else METRICS


# ---------------------------------------------------------------------- aggregation
def collect(records: list[dict]) -> list[dict]:
    """Group results by (task, dataset version, fingerprint, baseline), aggregate seeds.

    Returns
    -------
    rows : list of dict
        ``task, kind, split, dataset, baseline, seeds, n_pairs, n_hard_pairs, records``
        (sorted by seed) and ``tiers = {"all"|"hard": {metric: {mean, std, n, ci_low,
        ci_high}}}``; ordered by task, then AUROC (assembly: success rate) descending.
        Assembly rows have the ``all`` tier only, ``n_pairs`` counts episodes per seed.
    """
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in records:
        d = r["dataset"]
        groups[(r["task"], d["name"], d["version"], d["fingerprint"], r["baseline"])].append(r)
    rows = []
    for (task, _, _, _, baseline), recs in groups.items():
        recs = sorted(recs, key=lambda r: r["seed"])
        kind = task_kind(recs[0])
        tiers = {}
        names = ("all",) if kind == "assembly" else ("all", "hard") + tuple(
            t for t in DIFFICULTY_TIERS if all((r.get("tiers") or {}).get(t) for r in recs))
        for tier in names:
            ms = [_tier_metrics(r, tier) for r in recs]
            tiers[tier] = {}
            for m in _metrics_of(kind):
                agg = aggregate([x[m]["value"] for x in ms])
                cis = [x[m]["ci95"] for x in ms if x[m]["ci95"]]
                agg["ci_low"] = float(np.mean([c[0] for c in cis])) if cis else None
                agg["ci_high"] = float(np.mean([c[1] for c in cis])) if cis else None
                tiers[tier][m] = agg
        first = recs[0]["metrics"]
        rows.append({
            "task": task, "kind": kind, "split": recs[0]["split"],
            "dataset": recs[0]["dataset"], "baseline": baseline,
            "seeds": [r["seed"] for r in recs],
            "n_pairs": first["n_episodes"] if kind == "assembly" else first["n"],
            "n_hard_pairs": None if kind == "assembly" else recs[0]["hard"]["metrics"]["n"],
            "n_tier_pairs": {t: _tier_metrics(recs[0], t)["n"] for t in tiers
                             if t not in ("all", "hard")},
            "privileged": any(r.get("privileged") for r in recs),
            "breakdown": {} if kind == "assembly" else _breakdown(recs),
            "tiers": tiers, "records": recs,
        })

    def primary(r):
        return r["tiers"]["all"]["success_rate" if r["kind"] == "assembly" else "auroc"]["mean"]

    rows.sort(key=lambda r: (r["task"], r["dataset"]["version"], -(primary(r) or 0.0),
                             r["baseline"]))
    return rows


def _tier_metrics(record: dict, tier: str) -> dict:
    if tier == "all":
        return record["metrics"]
    if tier == "hard":
        return record["hard"]["metrics"]
    return record["tiers"][tier]["metrics"]


#: Breakdown columns: negative kinds, error families, sources (AUROC, mean over seeds).
BREAKDOWN = (("per_kind", ("incomplete", "misassembled", "other_furniture")),
             ("per_family", ("wrong_angle", "wrong_site", "wrong_face", "wrong_end")),
             ("per_source", ("ikea", "procedural")))


def _breakdown(recs: list[dict]) -> dict:
    """``{key: {metric: agg}}`` AUROC by kind, error family and source (present ones)."""
    out = {}
    for field, keys in BREAKDOWN:
        for k in keys:
            ms = [(r.get(field) or {}).get(k) for r in recs]
            if not all(ms):
                continue
            agg = aggregate([m["auroc"]["value"] for m in ms])
            cis = [m["auroc"]["ci95"] for m in ms if m["auroc"]["ci95"]]
            agg["ci_low"] = float(np.mean([c[0] for c in cis])) if cis else None
            agg["ci_high"] = float(np.mean([c[1] for c in cis])) if cis else None
            out[k] = agg
    return out


def _by_task(rows: list[dict]) -> dict[tuple, list[dict]]:
    """Rows by (task, version, fingerprint), sections ordered by dataset and version."""
    out: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        out[(r["task"], r["dataset"]["version"], r["dataset"]["fingerprint"])].append(r)
    order = sorted(out, key=lambda k: (out[k][0]["dataset"]["name"], k[1], k[2], k[0]))
    return {k: out[k] for k in order}


def _dataset_heading(rs: list[dict]) -> str:
    d = rs[0]["dataset"]
    return f"{d['name']} {d['version']} (fingerprint {d['fingerprint'][:12]})"


def _split_privileged(rs: list[dict]) -> tuple[list[dict], list[dict]]:
    return [r for r in rs if not r["privileged"]], [r for r in rs if r["privileged"]]


def _cell(agg: dict, *, pm: str = " ± ", fmt: str = "{:.3f}") -> str:
    if agg["mean"] is None:
        return "–"
    s = fmt.format(agg["mean"])
    if agg["std"] is not None:
        return s + pm + fmt.format(agg["std"])
    if agg["ci_low"] is not None:
        return f"{s} [{fmt.format(agg['ci_low'])}, {fmt.format(agg['ci_high'])}]"
    return s


def _title(task: str, rows: list[dict]) -> str:
    d, r = rows[0]["dataset"], rows[0]
    if r["kind"] == "assembly":
        ids = d.get("furniture", [])
        return (f"{task} — {r['split']} split, {len(ids)} furniture "
                f"({', '.join(ids)}), {d['name']} {d['version']} "
                f"(fingerprint {d['fingerprint'][:12]}), {r['n_pairs']} episodes per seed")
    tiers = "".join(f", {t} tier {n}" for t, n in r.get("n_tier_pairs", {}).items())
    return (f"{task} — {r['split']} split, {d['name']} {d['version']} "
            f"(fingerprint {d['fingerprint'][:12]}), {r['n_pairs']} pairs, "
            f"hard tier {r['n_hard_pairs']}{tiers}")


# ------------------------------------------------------------------------- formats
def to_markdown(rows: list[dict]) -> str:
    out = ["# assembly2d leaderboard", "",
           "Mean ± std over seeds; with one seed, the value and its 95% bootstrap interval "
           "(furniture, then pairs). Sections by dataset and version; privileged baselines "
           "(which read more than the drawing and the cloud) are a ceiling, shown apart.", ""]
    heading = None
    for (task, _, _), rs in _by_task(rows).items():
        if _dataset_heading(rs) != heading:
            heading = _dataset_heading(rs)
            out += [f"## {heading}", ""]
        out += [f"### {_title(task, rs)}", ""]
        if rs[0]["kind"] == "assembly":
            head = ["baseline", "seeds"] + [ASSEMBLY_LABELS[m] for m in ASSEMBLY_COLS]
            out.append("| " + " | ".join(head) + " |")
            out.append("|" + "|".join(["---"] * 2 + ["---:"] * (len(head) - 2)) + "|")
            for r in rs:
                cells = [r["baseline"], str(len(r["seeds"]))]
                cells += [_cell(r["tiers"]["all"][m]) for m in ASSEMBLY_COLS]
                out.append("| " + " | ".join(cells) + " |")
            out.append("")
            continue
        extra = _extra_tiers(rs)
        head = (["baseline", "seeds"] + [LABELS[m] for m in ALL_COLS]
                + [f"hard {LABELS[m]}" for m in HARD_COLS] + [f"{t} AUROC" for t in extra])
        competitors, ceiling = _split_privileged(rs)
        for title, group in (("", competitors), ("Ceiling (privileged)", ceiling)):
            if not group:
                continue
            if title:
                out += [f"{title}:", ""]
            out.append("| " + " | ".join(head) + " |")
            out.append("|" + "|".join(["---"] * 2 + ["---:"] * (len(head) - 2)) + "|")
            for r in group:
                cells = [r["baseline"], str(len(r["seeds"]))]
                cells += [_cell(r["tiers"]["all"][m]) for m in ALL_COLS]
                cells += [_cell(r["tiers"]["hard"][m]) for m in HARD_COLS]
                cells += [_cell(r["tiers"][t]["auroc"]) if t in r["tiers"] else "–"
                          for t in extra]
                out.append("| " + " | ".join(cells) + " |")
            out.append("")
        keys = _breakdown_keys(rs)
        if keys:
            out += ["AUROC by negative kind, error family and source (positives vs those "
                    "negatives):", ""]
            out.append("| baseline | " + " | ".join(keys) + " |")
            out.append("|---|" + "|".join(["---:"] * len(keys)) + "|")
            for r in competitors + ceiling:
                name = r["baseline"] + (" (privileged)" if r["privileged"] else "")
                cells = [_cell(r["breakdown"][k]) if k in r["breakdown"] else "–" for k in keys]
                out.append(f"| {name} | " + " | ".join(cells) + " |")
            out.append("")
    return "\n".join(out)


def _extra_tiers(rs: list[dict]) -> list[str]:
    return [t for t in DIFFICULTY_TIERS if any(t in r["tiers"] for r in rs)]


def _breakdown_keys(rs: list[dict]) -> list[str]:
    present = {k for r in rs for k in r.get("breakdown", {})}
    return [k for _, keys in BREAKDOWN for k in keys if k in present]


def to_csv(rows: list[dict]) -> str:
    """One line per (task, baseline, tier); interval bounds are averaged over seeds.

    Conformity and assembly metrics have their own columns (empty for the other kind);
    assembly rows have the ``all`` tier only and count episodes in ``n_pairs``.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    head = ["task", "dataset", "dataset_version", "fingerprint", "split", "baseline", "tier",
            "n_seeds", "seeds", "n_pairs"]
    for m in METRICS + ASSEMBLY_METRICS:
        head += [f"{m}_mean", f"{m}_std", f"{m}_ci_low", f"{m}_ci_high"]
    w.writerow(head)
    for r in rows:
        for tier in r["tiers"]:
            d = r["dataset"]
            line = [r["task"], d["name"], d["version"], d["fingerprint"], r["split"],
                    r["baseline"], tier, len(r["seeds"]), " ".join(map(str, r["seeds"])),
                    r["n_pairs"] if tier == "all" else
                    r["n_hard_pairs"] if tier == "hard" else r["n_tier_pairs"][tier]]
            for m in METRICS + ASSEMBLY_METRICS:
                a = r["tiers"][tier].get(m)
                line += ["" if a is None or a[k] is None else repr(a[k])
                         for k in ("mean", "std", "ci_low", "ci_high")]
            w.writerow(line)
    return buf.getvalue()


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
        "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\^{}"}


def _tex(s: str) -> str:
    return "".join(_TEX.get(c, c) for c in str(s))


def _tex_cell(agg: dict) -> str:
    if agg["mean"] is None:
        return "--"
    if agg["std"] is not None:
        return f"${agg['mean']:.3f} \\pm {agg['std']:.3f}$"
    if agg["ci_low"] is not None:
        return f"${agg['mean']:.3f}$ {{\\scriptsize [{agg['ci_low']:.3f}, {agg['ci_high']:.3f}]}}"
    return f"${agg['mean']:.3f}$"


def to_latex(rows: list[dict]) -> str:
    """One booktabs ``table`` per task (needs ``\\usepackage{booktabs}``)."""
    out = ["% assembly2d leaderboard; requires \\usepackage{booktabs}"]
    na, nh = len(ALL_COLS), len(HARD_COLS)
    for (task, version, _), rs in _by_task(rows).items():
        d = rs[0]["dataset"]
        if rs[0]["kind"] == "assembly":
            out += _latex_assembly(task, version, rs)
            continue
        out += [
            r"\begin{table}[t]",
            r"\centering",
            rf"\caption{{{_tex(task)} on the {_tex(rs[0]['split'])} split of "
            rf"{_tex(d['name'])} {_tex(version)} ({rs[0]['n_pairs']} pairs; hard tier "
            rf"{rs[0]['n_hard_pairs']}). Mean $\pm$ std over seeds, or value and 95\% "
            r"bootstrap interval.}",
            rf"\label{{tab:{_tex(task)}}}",
            r"\begin{tabular}{l" + "r" * (na + nh) + "}",
            r"\toprule",
            rf" & \multicolumn{{{na}}}{{c}}{{all pairs}}"
            rf" & \multicolumn{{{nh}}}{{c}}{{hard tier}} \\",
            rf"\cmidrule(lr){{2-{na + 1}}}\cmidrule(lr){{{na + 2}-{na + nh + 1}}}",
            "Baseline & " + " & ".join(_tex(LABELS[m]) for m in ALL_COLS + HARD_COLS) + r" \\",
            r"\midrule",
        ]
        competitors, ceiling = _split_privileged(rs)
        for r in competitors + ceiling:
            if ceiling and r is ceiling[0]:
                out.append(r"\midrule")
                out.append(rf"\multicolumn{{{na + nh + 1}}}{{l}}"
                           r"{\emph{ceiling (privileged)}} \\")
            cells = [_tex(r["baseline"])]
            cells += [_tex_cell(r["tiers"]["all"][m]) for m in ALL_COLS]
            cells += [_tex_cell(r["tiers"]["hard"][m]) for m in HARD_COLS]
            out.append(" & ".join(cells) + r" \\")
        out += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(out)


def _latex_assembly(task: str, version: str, rs: list[dict]) -> list[str]:
    d, n = rs[0]["dataset"], len(ASSEMBLY_COLS)
    out = [
        r"\begin{table}[t]",
        r"\centering",
        rf"\caption{{{_tex(task)}: {len(d.get('furniture', []))} furniture of the "
        rf"{_tex(rs[0]['split'])} split ({_tex(', '.join(d.get('furniture', [])))}), "
        rf"{rs[0]['n_pairs']} episodes per seed, {_tex(d['name'])} {_tex(version)}. "
        r"Mean $\pm$ std over seeds, or value and 95\% bootstrap interval.}",
        rf"\label{{tab:{_tex(task)}}}",
        r"\begin{tabular}{l" + "r" * n + "}",
        r"\toprule",
        "Policy & " + " & ".join(_tex(ASSEMBLY_LABELS[m]) for m in ASSEMBLY_COLS) + r" \\",
        r"\midrule",
    ]
    for r in rs:
        cells = [_tex(r["baseline"])] + [_tex_cell(r["tiers"]["all"][m]) for m in ASSEMBLY_COLS]
        out.append(" & ".join(cells) + r" \\")
    return out + [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]


# ---------------------------------------------------------------------------- HTML
def _html_cell(agg: dict) -> str:
    """The value, with ± std or the interval on a second, smaller line."""
    text = _cell(agg)
    if " [" in text:
        v, ci = text.split(" [", 1)
        return f"{v}<br><small>[{html.escape(ci)}</small>"
    return html.escape(text)


def _png_b64(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def _fig_png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight", metadata={"Software": None})
    return buf.getvalue()


def roc_figure(rs: list[dict]) -> bytes:
    """ROC curves (full list and hard tier) of each baseline's lowest seed, as PNG."""
    # lazy: matplotlib is slow to import; only figures need it
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 4))
    axes = fig.subplots(1, 2)
    for ax, key, title in zip(axes, ("roc", "hard_roc"), ("all pairs", "hard tier"),
                              strict=True):
        for r in rs:
            c = r["records"][0].get("curves", {}).get(key, {})
            if c.get("fpr"):
                auc = r["tiers"]["all" if key == "roc" else "hard"]["auroc"]["mean"]
                label = f"{r['baseline']} ({auc:.3f})" if auc is not None else r["baseline"]
                ax.plot(c["fpr"], c["tpr"], label=label, linewidth=1.5)
        ax.plot([0, 1], [0, 1], color="0.7", linestyle=":", linewidth=1)
        ax.set(xlim=(0, 1), ylim=(0, 1), xlabel="false positive rate",
               ylabel="true positive rate", title=title, aspect="equal")
        ax.legend(loc="lower right", fontsize=8)
    return _fig_png(fig)


def confusion_figure(rs: list[dict]) -> bytes:
    """Confusion matrices at threshold 0.5 (lowest seed of each baseline), as PNG."""
    # lazy: matplotlib is slow to import; only figures need it
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2.6 * len(rs), 2.8))
    axes = np.atleast_1d(fig.subplots(1, len(rs)))
    for ax, r in zip(axes, rs, strict=True):
        cm = np.array(r["records"][0]["metrics"]["confusion_matrix"], dtype=float)
        ax.imshow(cm / max(cm.sum(), 1), cmap="Blues", vmin=0, vmax=0.5)
        for (i, j), v in np.ndenumerate(cm):
            ax.text(j, i, f"{int(v)}", ha="center", va="center", fontsize=9)
        ax.set(xticks=[0, 1], yticks=[0, 1], xticklabels=["0", "1"], yticklabels=["0", "1"],
               xlabel="predicted", ylabel="label", title=r["baseline"])
    fig.tight_layout()
    return _fig_png(fig)


def cloud_picture(points: np.ndarray, azimuth: float, size: int = 256) -> bytes:
    """A point cloud seen by the view camera at ``azimuth``: dots shaded by depth, PNG.

    Parameters
    ----------
    points : (m, 3) float32
    """
    cam = camera.Camera(float(azimuth))
    uv, z = cam.project(np.asarray(points, dtype=np.float64))
    img = np.full((cam.size, cam.size, 3), 255, np.uint8)
    near, far = z.min(), z.max()
    shade = (40 + 170 * (z - near) / max(far - near, 1e-9)).astype(int)
    for k in np.argsort(-z):  # far first, near points on top
        u, v = int(uv[k, 0]), int(uv[k, 1])
        g = int(shade[k])
        cv2.circle(img, (u, v), 1, (g, int(g * 0.8), 40), -1, cv2.LINE_AA)
    if size != cam.size:
        img = cv2.resize(img, (size, size), interpolation=cv2.INTER_AREA)
    ok, png = cv2.imencode(".png", img)
    return png.tobytes()


def _samples_html(rs: list[dict], data) -> str:
    first = rs[0]["records"][0]
    samples = first.get("samples") or []
    if not samples:
        return "<p>No sample pairs recorded.</p>"
    if data is None:
        return "<p>Sample pictures omitted: no dataset (pass <code>--data DIR</code>).</p>"
    if data.fingerprint != first["dataset"]["fingerprint"]:
        return ("<p>Sample pictures omitted: the dataset given has another fingerprint "
                "than these results.</p>")

    pairs = get_task(first["task"]).pairs(data, first["split"]).frame.set_index("pair_id")
    scores = {r["baseline"]: {s["pair_id"]: s["score"] for s in r["records"][0]["samples"]}
              for r in rs}
    head = "".join(f"<th>{html.escape(r['baseline'])}</th>" for r in rs)
    out = ['<table class="samples"><thead><tr><th>drawing</th><th>point cloud</th>'
           f"<th>pair</th>{head}</tr></thead><tbody>"]
    views = data.views.set_index("view_id")
    for s in samples:
        if s["pair_id"] not in pairs.index:
            continue
        p = pairs.loc[s["pair_id"]]
        ok, drawing = cv2.imencode(".png", data.image(p["view_id"]))
        pts, _ = data.clouds([p["state_id"]])
        az = float(views.loc[p["view_id"], "azimuth"])
        kind = "positive" if s["label"] == 1 else f"negative: {s['negative_kind']}"
        desc = (f"{html.escape(kind)}{' (hard)' if s['hard'] else ''}<br><small>"
                f"drawn {html.escape(p['furniture_id'])} @ {az:.0f}°<br>cloud "
                f"{html.escape(p['state_id'])}</small>")
        cells = "".join(
            f"<td>{scores[r['baseline']].get(s['pair_id'], float('nan')):.3f}</td>" for r in rs)
        out.append(
            f'<tr><td><img alt="drawing" width="160" height="160" '
            f'src="{_png_b64(drawing.tobytes())}"></td>'
            f'<td><img alt="point cloud" width="160" height="160" '
            f'src="{_png_b64(cloud_picture(pts[0], az))}"></td>'
            f"<td>{desc}</td>{cells}</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def training_figure(rec: dict) -> bytes | None:
    """Loss and accuracy per epoch (train solid, validation dashed) of one result, as PNG.

    One line pair per trained model (``all``, or one per class); ``None`` when the
    record has no curves.
    """
    curves = (rec.get("training") or {}).get("curves") or {}
    if not curves:
        return None
    # lazy: matplotlib is slow to import; only figures need it
    from matplotlib.figure import Figure

    # lazy: matplotlib is slow to import; only figures need it
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(9, 3.2))
    axes = fig.subplots(1, 2)
    colors = {}
    for key, c in sorted(curves.items()):
        color = colors.setdefault(key, f"C{len(colors)}")
        epochs = c.get("epoch") or []
        for ax, what in zip(axes, ("loss", "accuracy"), strict=True):
            for split, style in (("train", "-"), ("val", "--")):
                ys = c.get(f"{split}_{what}") or []
                pts = [(e, y) for e, y in zip(epochs, ys, strict=False) if y is not None]
                if pts:
                    ax.plot(*zip(*pts, strict=True), style, color=color, marker="o",
                            markersize=3, linewidth=1.3, label=f"{key} {split}")
    for ax, what in zip(axes, ("focal loss", "accuracy"), strict=True):
        ax.set(xlabel="epoch", ylabel=what, title=f"{rec['baseline']}: {what}")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
    axes[1].set_ylim(0, 1)
    axes[1].legend(loc="lower right", fontsize=7, ncol=2)
    fig.tight_layout()
    return _fig_png(fig)


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f}%"


def _value_ci(m: dict | None) -> str:
    if not m or m.get("value") is None:
        return "–"
    ci = m.get("ci95")
    return (f"{m['value']:.3f}<br><small>[{ci[0]:.3f}, {ci[1]:.3f}]</small>" if ci
            else f"{m['value']:.3f}")


def _ablation_html(rs: list[dict]) -> str:
    """AUROC with the drawings shuffled within each class (benchmark/ablation.py)."""
    rows = []
    for r in rs:
        rec = r["records"][0]
        entry = (rec.get("ablation") or {}).get("shuffled_drawing")
        if not entry:
            continue
        drop = entry.get("drop")
        bound = (entry.get("perfect_reader") or {}).get("drop")
        cells = [html.escape(r["baseline"]), _value_ci(rec["metrics"]["auroc"]),
                 _value_ci(entry["auroc"]), "–" if drop is None else f"{drop:+.3f}",
                 "–" if bound is None else f"{bound:+.3f}"]
        rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    if not rows:
        return ""
    return "\n".join(["<h3>Shuffled-drawing ablation</h3>",
                      "<p>Lowest seed of each trained baseline, scored again with each pair's "
                      "drawing replaced by another pair's of the same class: a model that "
                      "ignores the drawing shows no drop. A perfect reader of the drawing "
                      "would drop as much as the last column (less where a class has few "
                      "furniture: their shuffled drawings are mostly views of the same "
                      "one).</p>",
                      "<table><thead><tr><th>baseline</th><th>AUROC</th><th>AUROC, shuffled "
                      "drawings</th><th>drop</th><th>perfect reader's drop</th></tr></thead>"
                      "<tbody>", *rows,
                      "</tbody></table>"])


def _training_html(rs: list[dict]) -> str:
    """Training cost, curves and the per-class comparison with the thesis' figures."""
    trained = [r for r in rs if r["records"][0].get("training")]
    if not trained:
        return ""
    out = ["<h3>Training</h3>",
           "<p>Lowest seed of each trained baseline. Throughput: training pairs per second "
           "of training steps (forward, backward, update; data loading and validation "
           "excluded).</p>",
           "<table><thead><tr><th>baseline</th><th>budget</th><th>device</th><th>epochs</th>"
           "<th>pairs/epoch</th><th>image</th><th>points</th><th>train pairs/s</th>"
           "<th>fit s</th><th>peak RSS MiB</th></tr></thead><tbody>"]
    for r in trained:
        rec = r["records"][0]
        tr, st = rec["training"], (rec.get("baseline_config") or {}).get("settings", {})
        rate = (tr.get("throughput") or {}).get("pairs_per_s")
        cells = [r["baseline"], rec["budget"]["name"], tr.get("device", rec["budget"]["device"]),
                 rec["budget"]["epochs"], st.get("pairs_per_epoch", "–") or "all",
                 st.get("image_size", "–"), st.get("n_points", "–"),
                 "–" if rate is None else f"{rate:.1f}", f"{rec['timings']['fit_s']:.0f}",
                 "–" if tr.get("peak_rss_mb") is None else f"{tr['peak_rss_mb']:.0f}"]
        out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in cells) + "</tr>")
    out.append("</tbody></table>")
    for r in trained:
        png = training_figure(r["records"][0])
        if png is not None:
            out.append(f'<img alt="training curves of {html.escape(r["baseline"])}" '
                       f'src="{_png_b64(png)}">')
    rows = []
    for r in trained:
        rec = r["records"][0]
        per = rec["training"].get("per_class") or {}
        thesis = rec["training"].get("thesis")
        for cls in sorted(set(per) | set(rec["per_class"])):
            t = per.get(cls, {})
            test = rec["per_class"].get(cls, {})
            cells = [html.escape(r["baseline"]), html.escape(cls),
                     _pct(t.get("train_accuracy")), _pct(t.get("train_eval_accuracy")),
                     _pct(t.get("val_accuracy")), _value_ci(test.get("accuracy")),
                     _value_ci(test.get("auroc")),
                     _value_ci(rec["hard"]["per_class"].get(cls, {}).get("auroc")),
                     html.escape(thesis or "–")]
            rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    if rows:
        out += ["<h4>Per class, next to the thesis</h4>",
                "<p>Train accuracy: running mean over the last epoch's augmented batches, and "
                "the final model on a fixed sample of training pairs (eval mode); validation: "
                "last epoch; test: this task's test split with 95% intervals.</p>",
                "<table><thead><tr><th>baseline</th><th>class</th><th>train acc.</th>"
                "<th>train acc. (eval)</th><th>val acc.</th><th>test acc.</th>"
                "<th>test AUROC</th><th>hard AUROC</th><th>thesis</th></tr></thead><tbody>",
                *rows, "</tbody></table>"]
    return "\n".join(out)


_CSS = """
body { font-family: system-ui, sans-serif; margin: 2rem auto; max-width: 1200px; color: #222; }
table { border-collapse: collapse; margin: 1rem 0; }
th, td { border-bottom: 1px solid #ddd; padding: 0.3rem 0.6rem; text-align: right;
         white-space: nowrap; }
th:first-child, td:first-child { text-align: left; }
table.samples td { text-align: center; vertical-align: middle; }
img { image-rendering: auto; }
"""


def _html_assembly(rs: list[dict]) -> list[str]:
    """The policies' table, then success per furniture (mean over seeds)."""
    out = ["<table><thead><tr><th>policy</th><th>seeds</th>"]
    out += [f"<th>{html.escape(ASSEMBLY_LABELS[m])}</th>" for m in ASSEMBLY_COLS]
    out.append("</tr></thead><tbody>")
    for r in rs:
        cells = [html.escape(r["baseline"]), str(len(r["seeds"]))]
        cells += [_html_cell(r["tiers"]["all"][m]) for m in ASSEMBLY_COLS]
        out.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    out.append("</tbody></table>")
    ids = rs[0]["dataset"].get("furniture", [])
    out.append("<h3>Success rate per furniture (mean over seeds)</h3>")
    out.append("<table><thead><tr><th>policy</th>"
               + "".join(f"<th>{html.escape(f)}</th>" for f in ids) + "</tr></thead><tbody>")
    for r in rs:
        cells = [html.escape(r["baseline"])]
        for f in ids:
            v = aggregate([rec["per_furniture"].get(f, {}).get("success_rate", {}).get("value")
                           for rec in r["records"]])
            cells.append("–" if v["mean"] is None else f"{v['mean']:.3f}")
        out.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    out += ["</tbody></table>", "</section>"]
    return out


def to_html(rows: list[dict], data=None) -> str:
    """A self-contained page (no scripts); ``data`` (a BenchmarkData) enables sample pictures."""
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           "<title>assembly2d leaderboard</title>", f"<style>{_CSS}</style>", "</head>",
           "<body>", "<h1>assembly2d leaderboard</h1>",
           "<p>Mean ± std over seeds; with one seed, the value and its 95% bootstrap interval "
           "(furniture, then pairs, resampled). Threshold 0.5 for accuracy and F1.</p>"]
    for (task, _, _), rs in _by_task(rows).items():
        out.append(f"<section><h2>{html.escape(_title(task, rs))}</h2>")
        if rs[0]["kind"] == "assembly":
            out += _html_assembly(rs)
            continue
        extra = _extra_tiers(rs)
        out.append("<table><thead><tr><th>baseline</th><th>seeds</th>")
        out += [f"<th>{html.escape(LABELS[m])}</th>" for m in ALL_COLS]
        out += [f"<th>hard {html.escape(LABELS[m])}</th>" for m in HARD_COLS]
        out += [f"<th>{html.escape(t)} AUROC</th>" for t in extra]
        out.append("</tr></thead><tbody>")
        competitors, ceiling = _split_privileged(rs)
        for r in competitors + ceiling:
            if ceiling and r is ceiling[0]:
                n_cols = 2 + len(ALL_COLS) + len(HARD_COLS) + len(extra)
                out.append(f'<tr><td colspan="{n_cols}"><em>ceiling (privileged: reads '
                           "more than the drawing and the cloud)</em></td></tr>")
            cells = [html.escape(r["baseline"]), str(len(r["seeds"]))]
            cells += [_html_cell(r["tiers"]["all"][m]) for m in ALL_COLS]
            cells += [_html_cell(r["tiers"]["hard"][m]) for m in HARD_COLS]
            cells += [_html_cell(r["tiers"][t]["auroc"]) if t in r["tiers"] else "–"
                      for t in extra]
            out.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
        out.append("</tbody></table>")
        keys = _breakdown_keys(rs)
        if keys:
            out.append("<h3>AUROC by negative kind, error family and source</h3>")
            out.append("<table><thead><tr><th>baseline</th>"
                       + "".join(f"<th>{html.escape(k)}</th>" for k in keys)
                       + "</tr></thead><tbody>")
            for r in competitors + ceiling:
                name = html.escape(r["baseline"] + (" (privileged)" if r["privileged"] else ""))
                out.append(f"<tr><td>{name}</td>" + "".join(
                    f"<td>{_html_cell(r['breakdown'][k]) if k in r['breakdown'] else '–'}</td>"
                    for k in keys) + "</tr>")
            out.append("</tbody></table>")
        out.append("<h3>ROC curves</h3>")
        out.append(f'<img alt="ROC curves of {html.escape(task)}" '
                   f'src="{_png_b64(roc_figure(rs))}">')
        out.append("<h3>Confusion matrices (threshold 0.5)</h3>")
        out.append(f'<img alt="confusion matrices of {html.escape(task)}" '
                   f'src="{_png_b64(confusion_figure(rs))}">')
        out.append(_training_html(rs))
        out.append(_ablation_html(rs))
        out.append("<h3>Sample pairs</h3>")
        out.append(_samples_html(rs, data))
        out.append("</section>")
    out += ["</body>", "</html>", ""]
    return "\n".join(out)


def render(fmt: str, records: list[dict], data=None) -> str:
    rows = collect(records)
    if fmt == "md":
        return to_markdown(rows)
    if fmt == "csv":
        return to_csv(rows)
    if fmt == "latex":
        return to_latex(rows)
    if fmt == "html":
        return to_html(rows, data)

    raise UnknownNameError("format", fmt, FORMATS)


def write(fmt: str, records: list[dict], out: str | Path | None, data=None) -> str:
    """Render and, with ``out``, write atomically; returns the text."""
    text = render(fmt, records, data)
    if out is not None:

        atomic_write(out, text)
    return text
