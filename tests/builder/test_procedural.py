"""The procedural furniture generator: validity, consistency, determinism, variety."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import trimesh

from builder import geometry, procedural
from builder.errors import ConfigError, UnknownNameError
from builder.furniture import CONNECTOR, LANDMARK

#: Every design of every class, twice (designs cycle with the index).
SAMPLE = [(cls, i) for cls, designs in procedural.DESIGNS.items() for i in range(2 * len(designs))]


@functools.cache
def _gen(cls: str, index: int, seed: int = 0):
    return procedural.generate(cls, index, seed)


def _find(cls: str, needle: str, limit: int = 60):
    """The first furniture of a class whose source spec contains ``needle``."""
    for i in range(limit):
        f = _gen(cls, i)
        if needle in f.source:
            return f
    raise AssertionError(f"no {cls} with {needle!r} in the first {limit}")


def _pairs(f):
    """Per weld pair, the connector pairs (site on i, site on j) that mate."""
    out = {}
    for i, j in f.welds:
        out[i, j] = [
            (a, b)
            for a in f.sites_of(i, CONNECTOR)
            for b in f.sites_of(j, CONNECTOR)
            if a.mates(b) and a.index == b.index
        ]
    return out


def test_classes_designs_and_ids():
    for cls in ("table", "chair", "bookcase", "stool", "bench", "desk", "cabinet"):
        assert cls in procedural.CLASSES
    assert {"4-leg", "pedestal", "trestle"} <= set(procedural.DESIGNS["table"])
    ids = procedural.procedural_ids("table", 3)
    assert ids == ["table_proc_0000", "table_proc_0001", "table_proc_0002"]
    f = _gen("table", 7)
    assert f.id == "table_proc_0007"
    # same class/family convention as the IKEA importer
    tokens = f.id.split("_")
    assert (f.cls, f.family) == (tokens[0], tokens[1]) == ("table", "proc")
    assert procedural.parse_id("chair_proc_0012") == ("chair", 12)
    assert procedural.parse_id("chair_ivar_0668") is None
    assert f.source.startswith("procedural:table/pedestal?") and "seed=0" in f.source
    assert f.license.startswith("CC0")


@pytest.mark.parametrize(("cls", "index"), SAMPLE)
def test_valid_watertight_and_not_interpenetrating(cls, index):
    f = _gen(cls, index)
    f.validate()
    assert f.n_parts >= 2
    for p in f.parts:
        mesh = trimesh.Trimesh(p.vertices, p.faces, process=False)
        assert mesh.is_watertight, (f.id, p.name)
        assert mesh.volume > 0, (f.id, p.name)  # outward normals
    depth, pair = procedural.max_penetration(f, 1024)
    assert depth <= 1e-3, (f.id, f.source, pair and [f.parts[k].name for k in pair], depth)


@pytest.mark.parametrize(("cls", "index"), SAMPLE)
def test_sites_coincide_and_reach_every_part(cls, index):
    f = _gen(cls, index)
    pairs = _pairs(f)
    used = set()
    for (i, j), found in pairs.items():
        assert len(found) == 1, (f.id, f.parts[i].name, f.parts[j].name, len(found))
        a, b = found[0]
        used |= {id(a), id(b)}
        wa, wb = f.parts[i].target @ a.frame, f.parts[j].target @ b.frame
        np.testing.assert_allclose(wa[:3, 3], wb[:3, 3], atol=1e-9)
        assert wa[:3, 2] @ wb[:3, 2] > 1 - 1e-9  # up axes point the same way
        assert a.angles == b.angles
        # attaching j to a placed i (and i to a placed j) reaches the target at one listed angle
        for (p, sp), (c, sc) in (((i, a), (j, b)), ((j, b), (i, a))):
            angles = sp.angles or (0.0, 90.0, 180.0, 270.0)
            hits = [
                t
                for t in angles
                if np.allclose(
                    f.parts[p].target @ sp.frame @ geometry.rot_z(t) @ geometry.invert(sc.frame),
                    f.parts[c].target,
                    atol=1e-9,
                )
            ]
            assert len(hits) == 1, (f.id, sp.name, sc.name, hits)
    # every connector backs a weld; label pairs are role-partner / partner-role
    assert all(id(s) in used for s in f.connectors), f.id
    # reachability through site-backed welds alone
    reach, grew = {f.seed}, True
    while grew:
        grew = False
        for (i, j), found in pairs.items():
            if found and (i in reach) != (j in reach):
                reach |= {i, j}
                grew = True
    assert reach == set(range(f.n_parts))


def test_landmarks_on_every_part():
    f = _gen("chair", 1)
    for p in f.parts:
        names = {s.landmark for s in f.sites_of(p.index, LANDMARK)}
        assert names == {"top", "bottom"} | {f"corner{k}" for k in range(1, 9)}
        top = next(s for s in f.sites_of(p.index, LANDMARK) if s.landmark == "top")
        assert top.frame[2, 3] == pytest.approx(p.vertices[:, 2].max())
        assert top.name == f"{p.name}_top_site"


def _arrays(f):
    out = [f.source.encode(), f.id.encode(), np.array(f.welds, dtype=np.int64).tobytes()]
    for p in f.parts:
        out += [p.name.encode(), p.vertices.tobytes(), p.faces.tobytes(), p.target.tobytes()]
    for s in f.sites:
        out += [s.name.encode(), s.frame.tobytes()]
    return out


def test_same_seed_same_bytes_other_seed_other_furniture():
    for cls in procedural.CLASSES:
        a = procedural.generate(cls, 3, seed=5)
        b = procedural.generate(cls, 3, seed=5)
        assert _arrays(a) == _arrays(b), cls
        c = procedural.generate(cls, 3, seed=6)
        assert _arrays(a) != _arrays(c), cls


def _fingerprint(f) -> tuple:
    """Geometry up to part order: each part's assembled bounding box and area, to 0.1 mm."""
    rows = []
    for p in f.parts:
        w = geometry.transform_points(p.target, p.vertices)
        rows.append(tuple(np.round(np.concatenate([w.min(0), w.max(0), [p.area]]), 4)))
    return tuple(sorted(rows))


def test_a_hundred_distinct_per_class():
    for cls in procedural.CLASSES:
        batch = procedural.generate_many(cls, 100, seed=0)
        assert [f.id for f in batch] == procedural.procedural_ids(cls, 100)
        prints = {_fingerprint(f) for f in batch}
        assert len(prints) == 100, cls
        designs = {f.source.split("?")[0] for f in batch}
        assert len(designs) == len(procedural.DESIGNS[cls])


def test_dimensions_are_real_world():
    ranges = {  # overall height, metres
        "table": (0.39, 1.07),
        "chair": (0.75, 1.0),
        "bookcase": (0.8, 2.21),
        "stool": (0.42, 0.79),
        "bench": (0.41, 0.49),
        "desk": (0.71, 0.77),
        "cabinet": (0.59, 1.81),
    }
    for cls, (lo, hi) in ranges.items():
        for i in range(12):
            f = _gen(cls, i)
            low, high = f.bounds
            assert low[2] == pytest.approx(0.0, abs=1e-9), f.id  # stands on the floor
            assert lo <= high[2] <= hi, (f.id, high[2])


def test_interchangeable_legs_and_mirror_frames():
    table = _find("table", "legs=tapered")
    legs = [p.index for p in table.parts if p.name.endswith("_leg")]
    assert len(legs) == 4
    assert tuple(legs) in table.groups  # identical legs, turned to face the centre
    chair = _find("chair", "side-frame")
    frames = [p.index for p in chair.parts if p.name.endswith("_frame")]
    assert len(frames) == 2
    a, b = (chair.parts[k] for k in frames)
    assert a.area == pytest.approx(b.area)  # mirror images: same area and moments ...
    np.testing.assert_allclose(a.moments[1], b.moments[1], rtol=1e-9, atol=1e-12)
    assert chair.group_of[frames[0]] != chair.group_of[frames[1]]  # ... but not interchangeable
    # a pair of cabinet doors: the right one is the left one mirrored (handle side)
    cabinet = _find("cabinet", "doors=2")
    left, right = (cabinet.parts[p.index] for p in cabinet.parts if p.name.endswith("_door"))
    np.testing.assert_allclose(right.vertices, left.vertices * [-1.0, 1.0, 1.0])


def test_wrong_angles_change_geometry():
    """Mistakes are possible: some connector turned to another allowed angle moves a part."""
    for cls, index in SAMPLE:
        f = _gen(cls, index)
        moved = 0.0
        for (i, j), found in _pairs(f).items():
            a, b = found[0]
            c = f.parts[j]
            pts = c.samples
            target = geometry.transform_points(c.target, pts)
            for t in a.angles or (0.0, 90.0, 180.0, 270.0):
                pose = f.parts[i].target @ a.frame @ geometry.rot_z(t) @ geometry.invert(b.frame)
                d = np.abs(geometry.transform_points(pose, pts) - target).max()
                moved = max(moved, d)
        assert moved > 0.01, f.id


def test_bad_input_is_a_clear_error():
    with pytest.raises(UnknownNameError, match="did you mean 'table'"):
        procedural.generate("tabel", 0)
    with pytest.raises(ConfigError, match=">= 0"):
        procedural.generate("table", -1)
    with pytest.raises(ConfigError, match="not a procedural furniture id"):
        procedural.load("table_lack_0825")
    assert procedural.load("stool_proc_0003").id == "stool_proc_0003"


def test_cli_lists_procedural_furniture(capsys):
    from builder import cli
    from builder.loading import load_furniture

    assert cli.main(["procedural", "--class", "desk", "-n", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == procedural.procedural_ids("desk", 3)
    assert "desk/pedestal" in lines[2]
    assert cli.main(["procedural", "--class", "tabel"]) == 2
    assert "did you mean 'table'" in capsys.readouterr().err
    assert load_furniture("bench_proc_0002").source == _gen("bench", 2).source


def test_design_registry_order_is_the_dataset_contract():
    # ids name (class, index) and design_of cycles in this order: a reorder changes datasets
    assert procedural.CLASSES == ("table", "chair", "bookcase", "stool", "bench", "desk", "cabinet")
    assert dict(procedural.DESIGNS) == {
        "table": ("4-leg", "pedestal", "trestle"),
        "chair": ("4-leg", "side-frame"),
        "bookcase": ("carcass",),
        "stool": ("4-leg", "splayed"),
        "bench": ("4-leg", "slab", "trestle"),
        "desk": ("panel", "4-leg", "pedestal"),
        "cabinet": ("door", "drawer"),
    }
    assert [procedural.design_of("desk", i) for i in range(4)] == [
        "panel",
        "4-leg",
        "pedestal",
        "panel",
    ]
    with pytest.raises(TypeError):
        procedural.DESIGNS["table"] = ()  # a read-only view of the registry


def test_design_decorator_rejects_unknown_class_and_duplicates():
    from builder.procedural import registry

    with pytest.raises(ValueError, match="unknown class"):
        registry.design("sofa", "3-seat")(lambda b, r: None)
    with pytest.raises(ValueError, match="registered twice"):
        registry.design("table", "4-leg")(lambda b, r: None)
    assert procedural.DESIGNS["table"] == ("4-leg", "pedestal", "trestle")


def test_site_names_parse_like_ikea_sites():
    from builder import ikea

    for cls, index in SAMPLE[::3]:
        f = _gen(cls, index)
        for s in f.sites:
            parsed = ikea.parse_site(s.name, s.part, s.frame)
            assert parsed is not None, s.name
            got = (parsed.kind, parsed.role, parsed.partner, parsed.angles, parsed.index)
            assert got == (s.kind, s.role, s.partner, s.angles, s.index), s.name
            assert parsed.landmark == s.landmark


def _smallest_per_design(limit: int = 24):
    """Per (class, design), the index with the fewest parts among the first ``limit``."""
    best = {}
    for cls in procedural.CLASSES:
        for i in range(limit):
            key = (cls, procedural.design_of(cls, i))
            n = _gen(cls, i).n_parts
            if key not in best or n < best[key][1]:
                best[key] = (i, n)
    return sorted((cls, i) for (cls, _), (i, _) in best.items())


@pytest.mark.parametrize(("cls", "index"), _smallest_per_design())
def test_enumeration_finds_one_complete_and_mistakes(cls, index):
    from builder.states import COMPLETE, MISASSEMBLED, EnumerationConfig, enumerate_states

    f = _gen(cls, index)
    # a small budget keeps the test quick; mistakes show up in the first layers already
    cfg = EnumerationConfig(cap=50, expand_cap=4, expand_cap_correct=4, option_budget=1500)
    result = enumerate_states(f, cfg)
    kinds = [s.kind for s in result.states]
    assert kinds.count(COMPLETE) == 1, (f.id, result.counts)
    assert MISASSEMBLED in kinds, (f.id, f.source, result.counts)


def test_sheet_per_class_cli(tmp_path):
    import subprocess
    import sys

    import cv2

    out = tmp_path / "bench.png"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "builder",
            "sheet",
            "--class",
            "bench",
            "-n",
            "6",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 0, res.stderr
    img = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert img is not None and (img < 128).mean() > 0.005  # lines were drawn
