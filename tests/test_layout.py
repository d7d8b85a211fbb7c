"""The package layout's contract, as import-linter checks it (``lint-imports``)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = [sys.executable, "-c", "from importlinter.cli import lint_imports_command as m; m()"]


def _lint(cwd: Path) -> subprocess.CompletedProcess:
    # the copied packages, not the installed ones, are analyzed: cwd comes first on sys.path
    return subprocess.run([*LINT, "--no-cache"], cwd=cwd, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def tree(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("layout")
    for pkg in ("builder", "benchmark", "baselines"):
        shutil.copytree(ROOT / pkg, out / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", out / "pyproject.toml")
    return out


def test_contracts_hold(tree):
    out = _lint(tree)
    assert out.returncode == 0, out.stdout[-3000:]
    assert "BROKEN" not in out.stdout and out.stdout.count("KEPT") == 2


def test_benchmark_importing_baselines_breaks_the_layers(tree):
    target = tree / "benchmark" / "metrics.py"
    text = target.read_text()
    target.write_text(text + "\nimport baselines  # noqa: E402,F401 - deliberately wrong\n")
    try:
        out = _lint(tree)
    finally:
        target.write_text(text)
    assert out.returncode != 0
    assert "Layers: builder <- benchmark <- baselines BROKEN" in out.stdout
    assert "benchmark.metrics -> baselines" in out.stdout


def test_a_cycle_inside_a_package_is_refused(tree):
    target = tree / "builder" / "geometry.py"
    text = target.read_text()
    target.write_text(text + "\nfrom builder import render  # noqa: E402,F401\n")
    try:
        out = _lint(tree)
    finally:
        target.write_text(text)
    assert out.returncode != 0 and "No import cycles inside a package BROKEN" in out.stdout
