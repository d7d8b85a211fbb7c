"""The dataset card: ``builder/templates/dataset_card.md`` filled from ``dataset_info``.

The card is Hugging Face's ``README.md`` format (YAML front matter: license, task
categories, tags, size category, ``configs`` pointing at the Parquet files) with the
sections of *Datasheets for Datasets* (Gebru et al.). The template uses
:class:`string.Template` placeholders (``${name}``); everything it shows comes from
``dataset_info``, so the card always carries the real counts.

``dataset_info`` keys read here (others are ignored):

- ``name``, ``version``, ``release_date`` (frozen per version, ``YYYY-MM-DD``),
  ``release_notes`` (str), ``license`` (SPDX-like id, e.g. ``"mit"``);
- ``splits``: ``{split: {"furniture": n, "states": n, "views": n, "pairs": n, ...}}``;
- ``counts``: ``{"kind": {kind: n}, "error_family": {family: n}}``;
- ``furniture``: list of ``{"furniture_id", "class", "split", "n_parts", "n_states"}``;
- ``sources``: list of ``{"name", "url", "license"}`` (optional ``"commit"``);
- optional: ``pretty_name``, ``summary``, ``config`` (``n_points``, ``cap``),
  ``notes`` (list of str), ``fingerprint``, ``code_version``, ``environment``, ``camera_protocol``
  (default: :mod:`builder.camera`'s docstring), ``has_views`` (bool), ``tags``.
"""

from __future__ import annotations

import json
import os
import re
import string
import textwrap
from importlib import resources
from pathlib import Path

from builder import camera, schema
from builder.errors import DatasetError
from builder.store import atomic_write_text

#: Package data (read with importlib.resources, so an installed package finds it too).
TEMPLATE = "templates/dataset_card.md"
REQUIRED = (
    "name",
    "version",
    "release_date",
    "release_notes",
    "license",
    "splits",
    "counts",
    "furniture",
    "sources",
)
LICENSE_NAMES = {"mit": "MIT", "apache-2.0": "Apache-2.0", "cc-by-4.0": "CC BY 4.0"}
TASK_CATEGORIES = ("robotics", "image-to-3d", "reinforcement-learning")
TAGS = ("3d", "point-cloud", "furniture-assembly", "ikea", "openusd", "synthetic", "mcap")
LAYOUT = textwrap.dedent(schema.__doc__.split("::", 1)[1].split("\n\n")[1])


# ------------------------------------------------------------------------ YAML
def _scalar(value) -> str:
    if isinstance(value, bool | dict | list) or value is None:
        return json.dumps(value, ensure_ascii=False)  # JSON flow style is valid YAML
    if isinstance(value, int | float):
        return repr(value)
    return json.dumps(str(value), ensure_ascii=False)  # a JSON string is a YAML string


def to_yaml(value, indent: int = 0) -> str:
    """Block-style YAML of dicts, lists and scalars (enough for the front matter).

    Dict keys keep their insertion order; strings are double-quoted, so no value
    can be misread as another YAML type.
    """
    pad = " " * indent
    lines: list[str] = []
    if isinstance(value, dict):
        for key, item in value.items():
            if isinstance(item, dict | list) and item:
                lines.append(f"{pad}{key}:")
                lines.append(to_yaml(item, indent + 2).rstrip("\n"))
            else:
                lines.append(f"{pad}{key}: {_scalar(item)}")
    elif isinstance(value, list):
        for item in value:
            if isinstance(item, dict) and item:
                body = to_yaml(item, indent + 2).lstrip(" ")
                lines.append(f"{pad}- {body.rstrip(chr(10))}")
            else:
                lines.append(f"{pad}- {_scalar(item)}")
    else:
        lines.append(f"{pad}{_scalar(value)}")
    return "\n".join(lines) + "\n"


def size_category(n: int) -> str:
    """Hugging Face size bin of ``n`` rows."""
    bins = [
        (1_000, "n<1K"),
        (10_000, "1K<n<10K"),
        (100_000, "10K<n<100K"),
        (1_000_000, "100K<n<1M"),
        (10_000_000, "1M<n<10M"),
    ]
    return next((label for bound, label in bins if n < bound), "10M<n<100M")


def front_matter(info: dict) -> dict:
    """The card's YAML metadata: one ``datasets`` config per table, each with its splits."""
    splits = [s for s in schema.SPLITS if s in info["splits"]]
    configs = [
        {
            "config_name": "pointclouds",
            "default": True,
            "data_files": [{"split": s, "path": f"pointclouds/{s}-*.parquet"} for s in splits],
        }
    ]
    for table in ("states", "pairs", "views", "furniture"):
        if table == "views" and not info.get("has_views", True):
            continue
        configs.append(
            {
                "config_name": table,
                "data_files": [{"split": s, "path": schema.table_path(table, s)} for s in splits],
            }
        )
    return {
        "license": info["license"],
        "pretty_name": info.get("pretty_name", info["name"]),
        "task_categories": list(TASK_CATEGORIES),
        "tags": sorted(set(TAGS) | set(info.get("tags", ()))),
        "size_categories": [size_category(_n_states(info))],
        "annotations_creators": ["machine-generated"],
        "source_datasets": ["original"],
        "configs": configs,
    }


# ---------------------------------------------------------------------- tables
def _table(header: list[str], rows: list[list]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def _n_states(info: dict) -> int:
    return int(sum(info["counts"].get("kind", {}).values()))


def split_table(info: dict) -> str:
    splits = [s for s in schema.SPLITS if s in info["splits"]] + sorted(
        set(info["splits"]) - set(schema.SPLITS)
    )
    cols = sorted(
        {k for s in splits for k in info["splits"][s]},
        # known columns first, the others by name (a set's order varies between processes)
        key=lambda k: ((["furniture", "states", "views", "pairs"] + [k]).index(k), k),
    )
    rows = [[s] + [info["splits"][s].get(c, 0) for c in cols] for s in splits]
    total = ["**total**"] + [sum(info["splits"][s].get(c, 0) for s in splits) for c in cols]
    return _table(["split"] + cols, rows + [total])


def _count_table(counts: dict, order: tuple[str, ...], what: str) -> str:
    keys = [k for k in order if k in counts] + sorted(set(counts) - set(order))
    return _table([what, "states"], [[k.replace("_", " "), counts[k]] for k in keys])


def furniture_table(info: dict) -> str:
    rank = {s: i for i, s in enumerate(schema.SPLITS)}
    items = sorted(
        info["furniture"], key=lambda f: (rank.get(f["split"], 9), f["class"], f["furniture_id"])
    )
    rows = [
        [
            f"`{f['furniture_id']}`",
            f["class"],
            f["split"],
            f.get("n_parts", ""),
            f.get("n_states", ""),
        ]
        for f in items
    ]
    return _table(["furniture", "class", "split", "parts", "states"], rows)


def _sources(info: dict) -> str:
    lines = []
    for s in info["sources"]:
        commit = f", commit `{s['commit']}`" if s.get("commit") else ""
        lines.append(f"- **{s['name']}** ({s['url']}{commit}); license: {s['license']}")
    return "\n".join(lines)


def camera_text(info: dict) -> str:
    """The camera protocol as Markdown (reST literals become code spans)."""
    text = info.get("camera_protocol") or camera.__doc__.split("\n\n", 1)[1]
    text = re.sub(r":\w+:`([^`]+)`", r"`\1`", text)
    return text.replace("``", "`").strip()


# ---------------------------------------------------------------------- render
def load_template(template: str | os.PathLike | None = None):
    """``(path, text)`` of the card template (default: the package's own).

    Raises
    ------
    DatasetError
        The template cannot be read.
    """
    path = Path(template) if template is not None else resources.files("builder") / TEMPLATE
    try:
        return path, path.read_text(encoding="utf-8")
    except OSError as exc:
        raise DatasetError(
            f"{path}: cannot read the dataset card template ({exc.strerror})"
        ) from exc


def render(info: dict, template: str | os.PathLike | None = None) -> str:
    """The card's Markdown for ``info`` (see the module docstring for the keys).

    Raises
    ------
    DatasetError
        ``info`` lacks a required key, or the template names an unknown placeholder.
    """
    missing = [k for k in REQUIRED if k not in info]
    if missing:
        raise DatasetError(f"dataset_info lacks {', '.join(missing)} (needed by the dataset card)")
    path, text = load_template(template)
    kinds = info["counts"].get("kind", {})
    config = info.get("config", {})
    version = str(info["version"])
    values = {
        "front_matter": to_yaml(front_matter(info)),
        "pretty_name": info.get("pretty_name", info["name"]),
        "summary": info.get(
            "summary",
            "Furniture assembly states, point clouds and manual-like "
            "drawings for learning assembly from 2D instructions.",
        ),
        "version": version,
        "major": version.split(".")[0],
        "release_date": info["release_date"],
        "release_notes": str(info["release_notes"]).strip(),
        "license": LICENSE_NAMES.get(str(info["license"]).lower(), info["license"]),
        "n_states": _n_states(info),
        "n_positive": kinds.get("complete", 0),
        "n_negative": _n_states(info) - kinds.get("complete", 0),
        "n_furniture": len(info["furniture"]),
        "n_points": config.get("n_points", schema.N_POINTS),
        "cap": config.get("cap", "the version's cap of"),
        "split_table": split_table(info),
        "kind_table": _count_table(kinds, schema.KINDS, "kind"),
        "error_table": _count_table(
            info["counts"].get("error_family", {}), schema.ERROR_FAMILIES, "error family"
        ),
        "furniture_table": furniture_table(info),
        "notes": "\n\n".join(f"**Note.** {n}" for n in info.get("notes", ())),
        "sources": _sources(info),
        "views_text": (
            "PNG, 256 x 256, white background, black antialiased lines (silhouettes, creases, "
            "open boundaries, part contacts) with exact hidden-line removal, in a "
            "`torchvision.datasets.ImageFolder` tree `views/<split>/<class>/<furniture>/`."
            if info.get("has_views", True)
            else "Not in this build (the `views` table is empty)."
        ),
        "camera_protocol": camera_text(info),
        "layout": LAYOUT.rstrip(),
        "fingerprint": info.get("fingerprint", "n/a"),
        "code_version": info.get("code_version", "n/a"),
        "environment": _environment(info),
    }
    try:
        return string.Template(text).substitute(values)
    except (KeyError, ValueError) as exc:
        raise DatasetError(f"{path}: bad placeholder {exc} in the dataset card template") from exc


def _environment(info: dict) -> str:
    """The libraries that decide the bytes, in words (``dataset_info["environment"]``)."""
    env = info.get("environment")
    if not isinstance(env, dict) or not isinstance(env.get("packages"), dict):
        return "libraries not recorded"
    pkgs = ", ".join(f"{k} {v}" for k, v in sorted(env["packages"].items()))
    return f"Python {env.get('python', '?')} on {env.get('machine', '?')} ({pkgs})"


_RAI_BLOCK = re.compile(r"<!-- rai:(\w+) -->\n(.*?)\n<!-- /rai -->", re.S)


def datasheet_fields(card_text: str) -> dict[str, str]:
    """The card's Datasheets passages marked ``<!-- rai:<field> -->``: field -> Markdown text.

    The template marks which passages answer which Croissant RAI field
    (``dataCollection``, ``dataBiases``...), so ``croissant.json`` says what the card says.
    """
    return {key: text.strip() for key, text in _RAI_BLOCK.findall(card_text)}


def write_card(
    info: dict, path: str | os.PathLike, template: str | os.PathLike | None = None
) -> Path:
    """Render the card and write it atomically (the dataset's ``README.md``)."""
    return atomic_write_text(path, render(info, template))
