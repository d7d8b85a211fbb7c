"""``python -m builder browse``: the static dataset browser, built from a real smoke build.

The site is made from a version-2 smoke build (procedural furniture, so no
assets are needed), checked file by file, and opened in headless Chromium.
Screenshots go to ``$A2D_SCREENSHOTS`` when set (else the test's tmp folder).
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from builder import browse, schema
from builder.cli import main
from tests.builder.chromium import Browser, chromium_binary

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def dataset(smoke2_dataset) -> Path:
    return smoke2_dataset


@pytest.fixture(scope="module")
def site(dataset, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site") / "site"
    assert main(["browse", str(dataset), "--out", str(out), "--per-group", "2", "--quiet"]) == 0
    return out


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.links: list[str] = []
        self.json: dict[str, str] = {}
        self._json_id = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("href", "src"):
            if a.get(key):
                self.links.append(a[key])
        if tag == "script" and a.get("type") == "application/json":
            self._json_id = a["id"]

    def handle_data(self, data):
        if self._json_id:
            self.json[self._json_id] = self.json.get(self._json_id, "") + data

    def handle_endtag(self, tag):
        if tag == "script":
            self._json_id = None


def _parse(page: Path) -> _Links:
    p = _Links()
    p.feed(page.read_text())
    return p


def _hashes(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _cloud(path: Path) -> np.ndarray:
    m = re.fullmatch(r'A2D\.cloud\("([^"]+)","([A-Za-z0-9+/=]+)"\);\n', path.read_text())
    assert m, path
    return np.frombuffer(base64.b64decode(m.group(2)), dtype="<f4").reshape(-1, 3)


# --------------------------------------------------------------------- the files
def test_every_link_resolves_and_every_furniture_has_a_page(site, dataset):
    furniture = schema.read_table(dataset, "furniture").to_pandas()
    pages = [site / "index.html"] + [
        site / "f" / fid / "index.html" for fid in furniture["furniture_id"]
    ]
    index_links = set(_parse(site / "index.html").links)
    for fid in furniture["furniture_id"]:
        assert f"f/{fid}/index.html" in index_links
    for page in pages:
        links = _parse(page).links
        assert links, page
        for link in links:
            assert not re.match(r"^[a-z]+://", link), f"{page}: fetches {link}"
            target = (page.parent / link.split("#")[0]).resolve()
            assert target.is_file(), f"{page}: {link} does not exist"
    assert (site / "static" / "three-points.min.js").stat().st_size > 100_000
    assert "MIT" in (site / "static" / "three-LICENSE.txt").read_text()


def test_drawn_states_have_a_drawing_and_their_own_cloud(site, dataset):
    states = schema.read_table(dataset, "states").to_pandas()
    fid = sorted(states["furniture_id"])[0]
    page = _parse(site / "f" / fid / "index.html")
    records = json.loads(page.json["states-data"])
    assert [r["id"] for r in records] == sorted(states.loc[states.furniture_id == fid, "state_id"])
    drawn = [r for r in records if r["drawn"]]
    kinds = {r["kind"] for r in drawn}
    assert "complete" in kinds and len(drawn) < len(records) or len(records) <= 3
    row = states.set_index("state_id").loc[drawn[-1]["id"]]
    shard = pd.read_parquet(dataset / row["pointcloud_path"]).set_index("state_id")
    expected = np.stack(shard.loc[drawn[-1]["id"], "points"]).astype(np.float32)
    for r in drawn:
        assert (site / "f" / fid / "states" / f"{r['id']}.png").stat().st_size > 200
    got = _cloud(site / "f" / fid / "clouds" / f"{drawn[-1]['id']}.js")
    np.testing.assert_array_equal(got, expected)


def test_assembly_order_is_the_mcap_sequence(site, dataset):
    fid = sorted(schema.read_table(dataset, "furniture").to_pandas()["furniture_id"])[0]
    steps = browse.assembly_order(dataset, fid)
    n_parts = int(
        schema.read_table(dataset, "furniture").to_pandas()
        .set_index("furniture_id")
        .loc[fid, "n_parts"]
    )
    assert len(steps) == n_parts
    assert sorted(s["part"] for s in steps) == list(range(n_parts))
    html = (site / "f" / fid / "index.html").read_text()
    for s in steps:
        assert f'data-state="{s["state_id"]}"' in html
        assert (site / "f" / fid / "states" / f"{s['state_id']}.png").is_file()


def test_sample_is_deterministic_and_covers_every_family():
    rows = []
    for i in range(40):
        fam = [browse.FAMILIES[i % 4]] + ([browse.FAMILIES[(i + 1) % 4]] if i % 3 == 0 else [])
        rows.append((f"s-m{i:03d}", "misassembled", 5, fam))
    rows += [(f"s-i{i:03d}", "incomplete", 1 + i % 4, []) for i in range(20)]
    rows.append(("s-c", "complete", 5, []))
    df = pd.DataFrame(rows, columns=["state_id", "kind", "n_placed", "error_families"])
    a = browse.sample_states(df, 3, always=("s-i019", "unknown"))
    assert a == browse.sample_states(df.sample(frac=1.0, random_state=1), 3, ("s-i019",))
    assert "s-c" in a and "s-i019" in a and "unknown" not in a
    chosen = df[df.state_id.isin(a)]
    for fam in browse.FAMILIES:
        assert sum(fam in f for f in chosen.error_families) >= 3
    assert len(chosen[chosen.kind == "incomplete"]) in (3, 4)  # 3 spread + the "always" one
    assert browse.sample_states(df, 0) == ["s-c"]


def test_same_bytes_with_any_worker_count_and_over_an_earlier_site(site, dataset, tmp_path):
    other = tmp_path / "site"
    browse.write_site(dataset, other, per_group=2, workers=1, progress=False)
    assert _hashes(other) == _hashes(site)
    # rewriting a site made with a bigger sample leaves nothing of it behind
    again = tmp_path / "again"
    browse.write_site(dataset, again, per_group=5, workers=2, progress=False)
    assert len(_hashes(again)) > len(_hashes(site))
    browse.write_site(dataset, again, per_group=2, workers=2, progress=False)
    assert _hashes(again) == _hashes(site)


# ------------------------------------------------------------------- bad input
def test_bad_input_is_one_line_and_exit_2(dataset, tmp_path, capsys):
    assert main(["browse", str(tmp_path), "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "dataset_info.json" in err
    assert not (tmp_path / "s").exists()

    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main(["browse", str(dataset), "--out", str(foreign)]) == 2
    assert "not a browser site" in capsys.readouterr().err
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]

    assert main(["browse", str(dataset), "--out", str(dataset / "site")]) == 2
    assert "inside the dataset" in capsys.readouterr().err
    assert not (dataset / "site").exists()


# ------------------------------------------------------------- in a browser
@pytest.fixture(scope="module")
def browser():
    if chromium_binary() is None:
        pytest.skip("chromium not installed")
    with Browser(1400, 1000) as b:
        yield b


def _shots(tmp_path: Path) -> Path:
    d = Path(os.environ.get("A2D_SCREENSHOTS") or tmp_path)
    d.mkdir(parents=True, exist_ok=True)
    return d


def test_index_page_in_chromium(site, browser, tmp_path):
    errors = browser.open((site / "index.html").as_uri())
    assert errors == []
    n = browser.evaluate("document.querySelectorAll('#grid .card').length")
    assert n == len(list((site / "f").iterdir()))
    browser.evaluate(
        "const s = document.getElementById('f-class'); s.value = 'chair';"
        "s.dispatchEvent(new Event('change')); 1"
    )
    shown = browser.evaluate(
        "Array.from(document.querySelectorAll('#grid .card')).filter(c => !c.hidden)"
        ".map(c => c.dataset.class)"
    )
    assert shown and set(shown) == {"chair"}
    browser.screenshot(_shots(tmp_path) / "index.png")


_COLOURED = """(() => {
  const c = document.querySelector('#viewer canvas');
  if (!c) return -1;
  const t = document.createElement('canvas'); t.width = c.width; t.height = c.height;
  const x = t.getContext('2d'); x.drawImage(c, 0, 0);
  const d = x.getImageData(0, 0, t.width, t.height).data;
  let n = 0;
  for (let i = 0; i < d.length; i += 4) if (Math.abs(d[i] - d[i + 2]) > 60) n++;
  return n;
})()"""


def test_furniture_page_in_chromium(site, browser, tmp_path):
    fid = sorted(p.name for p in (site / "f").iterdir())[0]
    errors = browser.open((site / "f" / fid / "index.html").as_uri())
    assert errors == []
    webgl = browser.evaluate("!!document.createElement('canvas').getContext('webgl')")
    if webgl:  # the cloud of the default (complete) state is drawn in colour
        assert browser.evaluate(_COLOURED) > 200
    else:
        assert "WebGL is not available" in browser.evaluate("viewer.textContent")
    browser.screenshot(_shots(tmp_path) / "furniture.png")

    # filters: only misassembled states with a wrong-angle error
    browser.evaluate(
        "for (const i of document.querySelectorAll('#filters input[type=checkbox]'))"
        " if ((i.name === 'kind' && i.value !== 'misassembled') ||"
        " (i.name === 'family' && i.value !== 'wrong_angle') || i.id === 'drawn-only')"
        " i.click(); 1"
    )
    cards = browser.evaluate(
        "Array.from(document.querySelectorAll('#states .card')).map(c => c.className)"
    )
    records = json.loads(_parse(site / "f" / fid / "index.html").json["states-data"])
    expected = [
        r for r in records if r["kind"] == "misassembled" and "wrong_angle" in r["families"]
    ]
    assert len(cards) == min(len(expected), 60)
    assert all("k-misassembled" in c for c in cards)

    # a state named in the URL fragment is selected and its cloud drawn, without errors
    other = next(r["id"] for r in records if r["drawn"] and r["kind"] == "misassembled")
    browser.open("about:blank", ready="true")
    errors = browser.open((site / "f" / fid / "index.html").as_uri() + "#" + other)
    assert errors == []
    assert other in browser.evaluate("document.getElementById('viewer-info').textContent")
    if webgl:
        assert browser.evaluate(_COLOURED) > 100
    browser.screenshot(_shots(tmp_path) / "furniture-state.png")
