import base64
import csv
import io
import re
import shutil
import subprocess
from html.parser import HTMLParser

import cv2
import numpy as np
import pytest

from benchmark import leaderboard
from benchmark.cli import main
from benchmark.results import load_results

BASELINES = ["constant", "random", "silhouette"]


@pytest.fixture(scope="module")
def results_dir(synthetic_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("lb-results")
    # one task with difficulty tiers and one without
    code = main(["evaluate", "--data", str(synthetic_root), "--baselines", ",".join(BASELINES),
                 "--tasks", "conformity,conformity-thesis",
                 "--seeds", "0,1", "--budget", "smoke", "--device", "cpu",
                 "--results", str(out)])
    assert code == 0
    return out


def _render(results_dir, fmt, tmp_path, data=None):
    out = tmp_path / f"lb.{fmt}"
    argv = ["leaderboard", "--format", fmt, "--results", str(results_dir), "--out", str(out)]
    if data is not None:
        argv += ["--data", str(data)]
    assert main(argv) == 0
    return out.read_text()


def test_markdown(results_dir, tmp_path):
    md = _render(results_dir, "md", tmp_path)
    assert len(re.findall(r"^## assembly2d ", md, re.M)) == 1  # one dataset section
    for task in ("conformity", "conformity-thesis"):
        assert re.search(rf"^### {task} — test split", md, re.M)
    conf, thesis = md.split("### conformity-thesis")
    for section, n_cols in ((conf, 12), (thesis, 10)):  # the builder's pairs have tiers
        rows = [line for line in section.splitlines()
                if line.startswith("| ") and line.count("|") == n_cols + 1
                and "baseline" not in line]
        assert len(rows) == len(BASELINES)
    assert "| subtle AUROC | ambiguous AUROC |" in conf
    assert "AUROC by negative kind, error family" in conf and "wrong_site" in conf
    assert "| random | 2 | 0." in md and " ± " in md


def test_csv_parses(results_dir, tmp_path):
    rows = list(csv.DictReader(io.StringIO(_render(results_dir, "csv", tmp_path))))
    assert len(rows) == len(BASELINES) * (4 + 2)
    assert {(r["task"], r["baseline"], r["tier"]) for r in rows} == {
        (t, b, tier) for t in ("conformity", "conformity-thesis") for b in BASELINES
        for tier in ("all", "hard") + (("subtle", "ambiguous") if t == "conformity" else ())}
    for r in rows:
        assert r["n_seeds"] == "2" and r["seeds"] == "0 1"
        assert 0 <= float(r["auroc_mean"]) <= 1 and float(r["auroc_std"]) >= 0
        assert float(r["auroc_ci_low"]) <= float(r["auroc_ci_high"])
    const = next(r for r in rows if r["baseline"] == "constant" and r["tier"] == "all")
    assert float(const["auroc_mean"]) == 0.5 and float(const["auroc_std"]) == 0.0


def test_latex_booktabs(results_dir, tmp_path):
    tex = _render(results_dir, "latex", tmp_path)
    assert tex.count(r"\begin{tabular}") == tex.count(r"\end{tabular}") == 2
    assert tex.count(r"\begin{table}") == tex.count(r"\end{table}") == 2
    for rule in (r"\toprule", r"\midrule", r"\bottomrule"):
        assert tex.count(rule) == 2
    for body in re.findall(r"\\midrule\n(.*?)\\bottomrule", tex, re.S):
        lines = body.strip().splitlines()
        assert len(lines) == len(BASELINES)
        assert all(line.count("&") == 8 and line.endswith(r"\\") for line in lines)
    assert "conformity-thesis" in tex and "_" not in tex.replace(r"\_", "")
    assert tex.count("$") % 2 == 0 and r"$\pm$" in tex


class _Collector(HTMLParser):
    VOID = {"meta", "img", "br", "link", "hr", "input"}

    def __init__(self):
        super().__init__()
        self.stack, self.imgs, self.errors = [], [], []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.imgs.append(dict(attrs))
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"unexpected </{tag}> (open: {self.stack[-3:]})")
        else:
            self.stack.pop()


def test_html_parses_with_pictures(results_dir, synthetic_root, tmp_path):
    page = _render(results_dir, "html", tmp_path, data=synthetic_root)
    p = _Collector()
    p.feed(page)
    p.close()
    assert not p.errors and not p.stack
    assert page.startswith("<!DOCTYPE html>") and "<script" not in page
    kinds = [img["alt"] for img in p.imgs]
    assert kinds.count("drawing") >= 4 and kinds.count("point cloud") >= 4
    assert any(a.startswith("ROC curves") for a in kinds)
    assert any(a.startswith("confusion matrices") for a in kinds)
    for img in p.imgs:
        assert img["src"].startswith("data:image/png;base64,")
        raw = base64.b64decode(img["src"].split(",", 1)[1])
        assert cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED) is not None


def test_html_without_dataset_says_so(results_dir, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no data/ here
    page = _render(results_dir, "html", tmp_path)
    assert "Sample pictures omitted" in page and 'alt="drawing"' not in page


@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium is not installed")
def test_html_opens_in_headless_chromium(results_dir, synthetic_root, tmp_path):
    page = tmp_path / "lb.html"
    page.write_text(leaderboard.render("html", load_results(results_dir),
                                       _data(synthetic_root)))
    proc = subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--enable-logging=stderr",
         "--v=0", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "<table" in proc.stdout and "assembly2d leaderboard" in proc.stdout
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line]
    assert not console, console


def _data(root):
    from benchmark.data import BenchmarkData

    return BenchmarkData(root)


def test_privileged_baselines_are_a_ceiling_apart(results_dir):
    recs = load_results(results_dir)
    for r in recs:
        r["privileged"] = r["baseline"] == "silhouette"
    md = leaderboard.render("md", recs)
    conf = md.split("### conformity-thesis")[0]
    head, ceiling = conf.split("Ceiling (privileged):")
    assert "| silhouette |" not in head.split("AUROC by negative kind")[0]
    assert "| silhouette |" in ceiling and "silhouette (privileged)" in ceiling
    assert "ceiling (privileged" in leaderboard.render("html", recs)
