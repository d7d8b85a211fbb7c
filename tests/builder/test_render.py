"""The line-art renderer: hidden-line removal, framing, determinism, degenerate input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh

from builder import render
from builder.bench import V1_FURNITURE
from builder.camera import Camera
from builder.errors import ConfigError, FurnitureError
from builder.furniture import Furniture, Part

REPO = Path(__file__).resolve().parents[2]
V1 = list(V1_FURNITURE)


def _assets() -> Path | None:
    for p in (os.environ.get("ASSEMBLY2D_ASSETS"), REPO.parent / "shared/assets/ikea-furniture"):
        if p and Path(p).is_dir() and any(Path(p).glob("*.xml")):
            return Path(p)
    return None


needs_assets = pytest.mark.skipif(
    _assets() is None,
    reason="IKEA assets not found: set ASSEMBLY2D_ASSETS or add ../shared/assets/ikea-furniture",
)


def box(center, extents):
    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices) + np.asarray(center, dtype=np.float64), np.asarray(m.faces)


def ink_at(img: np.ndarray, uv: np.ndarray, radius: int = 1) -> np.ndarray:
    """``(n,) uint8``: darkest pixel within ``radius`` of each pixel coordinate."""
    out = []
    for u, v in np.atleast_2d(uv):
        x, y = int(np.floor(u)), int(np.floor(v))
        out.append(img[y - radius : y + radius + 1, x - radius : x + radius + 1].min())
    return np.array(out)


def edge_points(a, b, n=5):
    t = np.linspace(0.2, 0.8, n)[:, None]
    return np.asarray(a, float) + t * (np.asarray(b, float) - np.asarray(a, float))


# -------------------------------------------------------------- hidden lines
FRONT = ((0.15, 0.0, 0.0), (0.1, 0.3, 0.3))  # nearer the camera at azimuth 0 (+x)
REAR = ((-0.15, 0.0, 0.0), (0.1, 0.2, 0.2))  # behind it; its top peeks over the front box


def test_box_behind_box_hides_rear_edges():
    cam = Camera(0.0)
    both = render.LineRenderer([box(*FRONT), box(*REAR)]).render(cam)
    rear_only = render.LineRenderer([box(*REAR)]).render(cam)
    # the rear box's vertical edges at its front face, low down: behind the front box
    hidden = np.concatenate([edge_points((-0.1, y, -0.1), (-0.1, y, 0.0)) for y in (-0.1, 0.1)])
    uv, _ = cam.project(hidden)
    assert (ink_at(rear_only, uv) < 128).all(), "the rear box alone must draw these edges"
    assert (ink_at(both, uv) > 250).all(), "edges behind the front box must not be drawn"
    # the rear box's top back edge is above the front box's outline: still drawn
    uv, _ = cam.project(edge_points((-0.2, -0.1, 0.1), (-0.2, 0.1, 0.1)))
    assert (ink_at(both, uv) < 128).all()
    # the front box's own outline and its visible creases are drawn
    for a, b in [((0.2, -0.15, 0.15), (0.2, 0.15, 0.15)), ((0.2, 0.15, -0.15), (0.2, 0.15, 0.15))]:
        uv, _ = cam.project(edge_points(a, b))
        assert (ink_at(both, uv) < 128).all()
    # and none of its hidden back-bottom edge
    uv, _ = cam.project(edge_points((0.1, -0.1, -0.15), (0.1, 0.1, -0.15)))
    assert (ink_at(both, uv) > 250).all()


def test_hidden_line_transition_is_exact():
    """A line passing behind a box ends at the box's outline, not a sample step away."""
    cam = Camera(0.0, size=512)
    rod = box((-0.1, 0.0, 0.0), (0.02, 0.6, 0.02))  # long thin bar along y, behind
    wall = box((0.1, 0.0, 0.0), (0.05, 0.2, 0.6))  # tall slab in front of its middle
    # coarse samples: only the bisection of the transition can end the line at the wall
    img = render.LineRenderer([rod, wall], contour_px=1, step_px=6).render(cam)
    alone = render.LineRenderer([wall], contour_px=1, step_px=6).render(cam)
    diff = (img < 128) & (alone > 250)  # ink of the rod only
    rows = np.flatnonzero(diff.any(axis=1))
    assert 0 < len(rows) < 40
    cols = np.flatnonzero(diff[rows].any(axis=0))
    wall_cols = np.flatnonzero((alone[rows] < 200).any(axis=0))  # the wall's sides there
    # rod ink on both sides of the wall, none within it, and no gap beside it
    assert cols.min() < wall_cols.min() and cols.max() > wall_cols.max()
    inside = cols[(cols > wall_cols.min() + 1) & (cols < wall_cols.max() - 1)]
    assert len(inside) == 0
    left_gap = wall_cols.min() - cols[cols < wall_cols.min()].max()
    right_gap = cols[cols > wall_cols.max()].min() - wall_cols.max()
    assert left_gap <= 1 and right_gap <= 1


def test_part_in_front_of_part_shows_its_outline():
    """Lines where parts meet: a small box on a large one's face draws its own outline."""
    cam = Camera(0.0)
    big = box((0.0, 0.0, 0.0), (0.1, 0.4, 0.4))
    small = box((0.075, 0.0, 0.0), (0.05, 0.1, 0.1))  # sits on big's +x face
    img = render.LineRenderer([big, small]).render(cam)
    plain = render.LineRenderer([big]).render(cam)
    uv, _ = cam.project(edge_points((0.1, -0.05, 0.05), (0.1, 0.05, 0.05)))
    assert (ink_at(img, uv) < 128).all()
    assert (ink_at(plain, uv) > 250).all()


def test_tessellated_cylinder_has_no_facet_lines():
    cam = Camera(20.0)
    cyl = trimesh.creation.cylinder(radius=0.15, height=0.4, sections=64)
    img = render.LineRenderer([(cyl.vertices, cyl.faces)]).render(cam)
    # a column through the cylinder's middle crosses only its top ellipse and bottom rim
    col = img[:, 128] < 128
    runs = np.count_nonzero(np.diff(col.astype(np.int8)) == 1)
    assert 2 <= runs <= 3
    # the facet edges of the side face would add ink all over the side
    uv, _ = cam.project(
        np.array([[0.15 * np.cos(np.radians(20)), 0.15 * np.sin(np.radians(20)), 0]])
    )
    side = img[int(uv[0, 1]) - 20 : int(uv[0, 1]) + 20, 100:156]
    assert (side > 250).mean() > 0.97


def test_outer_contour_is_heavier():
    cam = Camera(0.0)
    scene = render.LineRenderer([box((0, 0, 0), (0.3, 0.3, 0.3))])
    heavy = scene.render(cam)
    uniform = render.LineRenderer([box((0, 0, 0), (0.3, 0.3, 0.3))], contour_px=1).render(cam)
    assert (heavy < 128).sum() > 1.2 * (uniform < 128).sum()
    # inner crease (top-front edge, between two visible faces) is the same in both
    uv, _ = cam.project(edge_points((0.15, -0.15, 0.15), (0.15, 0.15, 0.15)))
    u, v = np.floor(uv[2]).astype(int)
    assert np.array_equal(heavy[v - 2 : v + 3, u], uniform[v - 2 : v + 3, u])


# ---------------------------------------------------------- real furniture
@pytest.fixture(scope="module")
def v1_furniture():
    from builder import ikea

    root = _assets()
    return {fid: ikea.load(root / f"{fid}.xml", fid) for fid in V1}


@needs_assets
def test_every_v1_view_is_framed(v1_furniture):
    for fid, f in v1_furniture.items():
        scene = render.LineRenderer.from_furniture(f)
        for az in (0, 137, 263):
            img = scene.render(Camera(float(az)))
            assert img.shape == (256, 256) and img.dtype == np.uint8
            ink = img < 128
            assert ink.sum() > 300, f"{fid} at {az}: almost no ink"
            border = np.concatenate(
                [img[:3].ravel(), img[-3:].ravel(), img[:, :3].ravel(), img[:, -3:].ravel()]
            )
            assert border.min() == 255, f"{fid} at {az}: ink touches the border"


@needs_assets
def test_incomplete_state_keeps_complete_scale(v1_furniture):
    f = v1_furniture["table_lack_0825"]
    full = render.render_furniture(f, 30)
    leg = next(p for p in f.parts if p.index != f.seed)
    lone = render.render_furniture(f, 30, poses={leg.index: leg.target})
    ys, xs = np.nonzero(lone < 128)
    fy, fx = np.nonzero(full < 128)
    assert 0 < len(ys) < 0.5 * len(fy)
    assert xs.min() >= fx.min() - 2 and xs.max() <= fx.max() + 2
    assert ys.min() >= fy.min() - 2 and ys.max() <= fy.max() + 2


@needs_assets
def test_png_is_deterministic(v1_furniture):
    f = v1_furniture["chair_agne_0010"]
    a = render.encode_png(render.render_furniture(f, 42))
    b = render.encode_png(render.LineRenderer.from_furniture(f).render(Camera(42.0)))
    assert a == b
    img = cv2.imdecode(np.frombuffer(a, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img.shape == (256, 256) and img.dtype == np.uint8


# ---------------------------------------------------------- degenerate input
def test_zero_area_and_repeated_faces_change_nothing():
    v, f = box((0, 0, 0), (0.3, 0.2, 0.1))
    # vertex 8 lies half way along edge 0-1: (0, 8, 1) has three distinct corners, no area
    v2 = np.vstack([v, (v[0] + v[1]) / 2])
    extra = np.array([[0, 0, 1], [2, 2, 2], [0, 8, 1]])
    f2 = np.vstack([f, extra, f[:2]])  # and two faces repeated
    cam = Camera(33.0)
    plain = render.LineRenderer([(v, f)]).render(cam)
    messy = render.LineRenderer([(v2, f2)]).render(cam)
    assert np.array_equal(plain, messy)


def test_open_mesh_shows_its_inside():
    cam = Camera(0.0)
    m = trimesh.creation.box(extents=(0.4, 0.4, 0.1))  # a tray once its top is gone
    top = m.face_normals[:, 2] > 0.5
    closed = render.LineRenderer([(m.vertices, m.faces)]).render(cam)
    opened = render.LineRenderer([(m.vertices, m.faces[~top])]).render(cam)
    # the inner bottom edge at the back is seen through the missing top
    uv, _ = cam.project(edge_points((-0.2, -0.15, -0.05), (-0.2, 0.15, -0.05)))
    assert (ink_at(closed, uv) > 250).all()
    assert (ink_at(opened, uv) < 128).all()


def test_non_manifold_mesh_renders():
    v, f = box((0, 0, 0), (0.2, 0.2, 0.2))
    # a fin on one of the box's edges makes that edge shared by three faces
    e = f[0][:2]
    v2 = np.vstack([v, [[0.3, 0.3, 0.3]]])
    f2 = np.vstack([f, [[e[0], e[1], len(v)]]])
    img = render.LineRenderer([(v2, f2)]).render(Camera(10.0))
    assert (img < 128).sum() > 100


def _toy(scale: float) -> Furniture:
    parts = []
    for i, (c, ext) in enumerate(
        [((0, 0, 0.7), (1.2, 0.8, 0.05)), ((0.5, 0.3, 0.35), (0.05, 0.05, 0.7))]
    ):
        v, f = box((0, 0, 0), ext)
        target = np.eye(4)
        target[:3, 3] = np.asarray(c) * scale
        parts.append(Part(i, f"p{i}", v * scale, f, target))
    return Furniture("toy", "toy", "table", parts, [], ((0, 1),), 0)


def test_tiny_and_huge_furniture_render_alike():
    ref = render.render_furniture(_toy(1.0), 30)
    assert (ref < 128).sum() > 300
    for s in (1e-6, 1e6):
        img = render.render_furniture(_toy(s), 30)
        assert np.abs(img.astype(int) - ref.astype(int)).mean() < 0.5, s


def test_bad_input_fails_clearly():
    f = _toy(1.0)
    flat = _toy(1.0)
    for p in flat.parts:
        p.vertices[:] = 0.0
        p.target[:3, 3] = 0.0
    with pytest.raises(FurnitureError, match="no extent"):
        render.render_furniture(flat, 0)
    with pytest.raises(FurnitureError, match="unknown part index 7"):
        render.render_furniture(f, 0, poses={7: np.eye(4)})
    with pytest.raises(FurnitureError, match="not a finite 4x4"):
        render.render_furniture(f, 0, poses={0: np.full((4, 4), np.nan)})
    v, faces = box((0, 0, 0), (0.1, 0.1, 0.1))
    with pytest.raises(FurnitureError, match="NaN"):
        render.LineRenderer([(v * np.nan, faces)], name="nan-scene")
    with pytest.raises(FurnitureError, match="out of range"):
        render.LineRenderer([(v, faces + 100)])
    with pytest.raises(ConfigError, match="unknown style option"):
        render.LineRenderer([(v, faces)], colour="red")
    with pytest.raises(ConfigError, match="crease_deg"):
        render.LineRenderer([(v, faces)], crease_deg=0)
    with pytest.raises(ConfigError, match="image size"):
        render.render_furniture(f, 0, size=3)
    # nothing placed: a blank page, not an error
    assert render.render_furniture(f, 0, poses={}).min() == 255


# ------------------------------------------------------------------- CLI
def _cli(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "builder", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=300,
    )


@needs_assets
def test_cli_render_sheet_and_unknown_state(tmp_path):
    from builder.cli import main

    out = tmp_path / "v.png"
    assets = str(_assets())
    assert (
        main(
            ["render", "chair_ivar_0668", "--azimuth", "15", "--assets", assets, "--out", str(out)]
        )
        == 0
    )
    img = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    assert img.shape == (256, 256) and (img < 128).sum() > 300
    assert (
        main(
            [
                "render",
                "chair_ivar_0668",
                "--azimuth",
                "15",
                "--assets",
                assets,
                "--state",
                "no-such-state",
                "--out",
                str(tmp_path / "x.png"),
            ]
        )
        == 2
    )
    assert not (tmp_path / "x.png").exists()
    sheet = tmp_path / "s.png"
    assert (
        main(
            [
                "sheet",
                "chair_ivar_0668",
                "--assets",
                assets,
                "--azimuths",
                "0",
                "90",
                "--out",
                str(sheet),
            ]
        )
        == 0
    )
    s = cv2.imread(str(sheet), cv2.IMREAD_UNCHANGED)
    assert s.shape[1] >= 512 and s.shape[0] > 256


@needs_assets
def test_cli_bench_json():
    r = _cli(
        "bench",
        "--json",
        "--assets",
        str(_assets()),
        "--views",
        "4",
        "--furniture",
        "chair_ivar_0668",
        "table_benno_0141",
    )
    assert r.returncode == 0, r.stderr
    figures = json.loads(r.stdout.strip().splitlines()[-1])
    assert figures["render_views"] == 8
    assert 0 < figures["render_ms_median"] <= figures["render_ms_p90"]
    assert set(figures["render_per_furniture"]) == {"chair_ivar_0668", "table_benno_0141"}


_FAKE_BUILDER = """
import pathlib, sys, time
out = pathlib.Path(sys.argv[sys.argv.index("--out") + 1])
(out / "assembly2d" / "0.0.0").mkdir(parents=True)
(out / "assembly2d" / "0.0.0" / "MANIFEST").write_text("reference " + sys.argv[1] + "\\n")
t = time.process_time()
while time.process_time() - t < 0.3:  # CPU the bench must count
    pass
"""


def test_cli_bench_build_keeps_the_dataset_and_names_its_manifest(tmp_path):
    """``--build-keep``: the build stage's dataset stays, and its figures give the sha256 of
    its MANIFEST (two runs' builds can be compared) and the CPU seconds. ``--build-reference``:
    another checkout's build in the same run (here a stand-in that only writes a MANIFEST),
    and the ratio of the wall times."""
    import hashlib

    ref = tmp_path / "reference"
    (ref / "builder").mkdir(parents=True)
    (ref / "builder" / "__init__.py").write_text("")
    (ref / "builder" / "__main__.py").write_text(_FAKE_BUILDER)
    keep = tmp_path / "kept"
    r = _cli("bench", "--json", "--stages", "build", "--build-version", "2",
             "--build-profile", "smoke", "--workers", "1", "--build-keep", str(keep),
             "--build-reference", str(ref))
    assert r.returncode == 0, r.stderr
    figures = json.loads(r.stdout.strip().splitlines()[-1])
    manifest = keep / "assembly2d" / "2.3.0+smoke" / "MANIFEST"
    assert figures["build_manifest_sha256"] == hashlib.sha256(manifest.read_bytes()).hexdigest()
    assert figures["build_cpu_s"] > 0 and figures["build_wall_s"] > 0
    # the reference ran its own code (its MANIFEST), once, in the same run
    want = hashlib.sha256(b"reference build\n").hexdigest()
    assert figures["build_reference_manifest_sha256"] == want
    assert figures["build_reference_cpu_s"] >= 0.2
    rounds = figures["build_rounds"]
    assert [x["code"] for x in rounds] == ["this", "reference"]
    assert figures["build_ratio"] == round(rounds[0]["wall_s"] / rounds[1]["wall_s"], 3)
    assert figures["build_ratio"] > 1  # a real build against one that only writes a file
    assert figures["build_manifests_agree"] is True

    bad = _cli("bench", "--stages", "build", "--build-reference", str(tmp_path / "nowhere"))
    assert bad.returncode == 2 and "not a checkout of this project" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


@needs_assets
def test_cli_state_and_sheet_use_the_enumeration(tmp_path, monkeypatch):
    """``--state`` and the sheet's states row, with a stand-in for the enumeration."""
    from types import SimpleNamespace

    import builder.states
    from builder import ikea
    from builder.cli import main
    from builder.states import COMPLETE, INCOMPLETE, MISASSEMBLED, AssemblyState

    assets = str(_assets())
    f = ikea.load(Path(assets) / "chair_ivar_0668.xml", "chair_ivar_0668")
    all_parts = tuple(range(f.n_parts))
    shifted = np.array([p.target for p in f.parts])
    shifted[1, :3, 3] += [0.0, 0.0, 0.3]

    def state(placed, poses, kind, key):
        return AssemblyState(f.id, placed, np.asarray(poses), kind, key=key)

    states = [
        state(all_parts, [p.target for p in f.parts], COMPLETE, "c"),
        state((f.seed,), [f.parts[f.seed].target], INCOMPLETE, "i"),
        state(all_parts, shifted, MISASSEMBLED, "m"),
    ]
    monkeypatch.setattr(
        builder.states,
        "enumerate_states",
        lambda furniture, *config: SimpleNamespace(states=states),
    )
    out = tmp_path / "seed.png"
    args = ["render", f.id, "--azimuth", "40", "--assets", assets, "--out", str(out)]
    assert main([*args, "--state", states[1].id]) == 0
    got = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    want = render.render_furniture(f, 40, poses={f.seed: f.parts[f.seed].target})
    assert np.array_equal(got, want)
    assert main([*args, "--state", f.id + "-x"]) == 2  # unknown state id

    sheet = tmp_path / "s.png"
    assert main(["sheet", f.id, "--assets", assets, "--azimuths", "0", "--out", str(sheet)]) == 0
    s = cv2.imread(str(sheet), cv2.IMREAD_UNCHANGED)
    # one row of azimuths and one of the three states, four tiles wide at most
    assert s.shape[1] == 3 * 256 and s.shape[0] > 2 * 256


def test_camera_refuses_non_finite_angles():
    import pytest

    from builder.camera import Camera
    from builder.errors import ConfigError

    for bad in (float("nan"), float("inf")):
        with pytest.raises(ConfigError, match="azimuth"):
            Camera(bad)
