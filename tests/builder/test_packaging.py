"""The installed package (not the repository) builds and evaluates: templates are package data."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _run(args, cwd, env, timeout=900):
    res = subprocess.run(
        [sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert res.returncode == 0, f"{args}: {res.stderr[-3000:]}"
    return res


@pytest.mark.slow
def test_installed_package_builds_and_evaluates_from_another_folder(tmp_path):
    # the sources as a user gets them (no caches, no data), installed non-editable
    src = tmp_path / "src"
    src.mkdir()
    for name in ("builder", "benchmark", "baselines"):
        shutil.copytree(REPO / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, src / name)
    site = tmp_path / "site"
    pip = [
        "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index",
        "--quiet", "--target", str(site), str(src),
    ]  # fmt: skip
    _run(pip, tmp_path, dict(os.environ, PIP_NO_INPUT="1"))
    assert (site / "builder" / "templates" / "dataset_card.md").is_file()
    assert (site / "baselines" / "templates" / "model_card.md").is_file()

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "ASSEMBLY2D_ASSETS")}
    env |= {"PYTHONPATH": str(site), "XDG_CACHE_HOME": str(tmp_path / "cache")}
    where = _run(["-c", "import builder, baselines; print(builder.__file__)"], elsewhere, env)
    assert where.stdout.strip() == str(site / "builder" / "__init__.py")  # not the repository

    out = tmp_path / "data"
    build = ["-m", "builder", "build", "--version", "2", "--profile", "smoke", "--out", str(out)]
    # one generated table per split: the packaged code end to end, not a whole smoke build
    subset = ["--furniture", "table_proc_0000", "table_proc_0008", "table_proc_0009"]
    _run([*build, *subset, "--quiet", "--workers", "2"], elsewhere, env)
    (root,) = out.glob("assembly2d/*")
    assert (root / "MANIFEST").is_file() and not (root / ".build").exists()
    assert "## Motivation" in (root / "README.md").read_text()  # the packaged template
    mlc = pytest.importorskip("mlcroissant")
    meta = mlc.Dataset(jsonld=str(root / "croissant.json")).metadata
    assert not meta.ctx.issues.errors and not meta.ctx.issues.warnings

    results = tmp_path / "results"
    evaluate = [
        "-m", "benchmark", "evaluate", "--data", str(root), "--tasks", "conformity",
        "--baselines", "random,silhouette", "--budget", "smoke", "--results", str(results),
    ]  # fmt: skip
    _run(evaluate, elsewhere, env)
    scored = sorted(p.name for p in results.rglob("*.json"))
    assert any("random" in n for n in scored) and any("silhouette" in n for n in scored), scored
    rec = json.loads(next(p for p in results.rglob("*.json") if "silhouette" in p.name).read_text())
    assert rec["task"] == "conformity"
    assert not any(elsewhere.iterdir())  # nothing written to the working folder


def test_missing_card_template_fails_before_writing(tmp_path, monkeypatch):
    """A template that cannot be read stops the build at once: no half-built tree."""
    from builder import card, pipeline, versions
    from builder.errors import DatasetError

    monkeypatch.setattr(card, "TEMPLATE", "templates/no_such_card.md")
    cfg = versions.resolve(2, "smoke")
    with pytest.raises(DatasetError, match="no_such_card.md: cannot read the dataset card"):
        pipeline.build(cfg, out=tmp_path / "out", workers=1, progress=False)
    assert not (tmp_path / "out").exists()
