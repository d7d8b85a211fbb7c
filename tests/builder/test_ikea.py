"""The IKEA-env importer on the 25 shared models, and its errors on broken ones."""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from builder import ikea
from builder.errors import FurnitureError
from builder.states import EnumerationConfig, enumerate_states
from tests.builder.assets_path import ikea_assets, ikea_ids

IDS = ikea_ids()


def _mesh_bodies(xml_path) -> list[ET.Element]:
    root = ET.parse(xml_path).getroot()
    return [
        b
        for b in root.find("worldbody").iter("body")
        if any(g.get("type") == "mesh" for g in b.findall("geom"))
    ]


@pytest.mark.parametrize("fid", IDS)
def test_loads_every_model(fid):
    xml = ikea_assets() / f"{fid}.xml"
    f = ikea.load(xml)
    bodies = _mesh_bodies(xml)
    assert f.n_parts == len(bodies)
    assert [p.name for p in f.parts] == [b.get("name") for b in bodies]
    n_conn = sum(1 for s in ET.parse(xml).getroot().iter("site") if "conn_site" in s.get("name"))
    assert len(f.connectors) == n_conn
    for s in f.connectors:
        assert s.role and s.partner
        assert s.angles is None or all(0 <= a < 360 for a in s.angles)
    assert f.welds and all(i < j for i, j in f.welds)
    for p, b in zip(f.parts, bodies, strict=True):
        np.testing.assert_allclose(p.target[:3, 3], [float(v) for v in b.get("pos").split()])


def test_site_parsing_details():
    f = ikea.load(ikea_assets() / "table_lack_0825.xml")
    leg_site = next(s for s in f.connectors if s.role == "leg")
    assert leg_site.partner == "table" and leg_site.angles == (0.0, 90.0, 180.0, 270.0)
    assert {s.landmark for s in f.sites if s.kind == "landmark"} >= {"top", "bottom", "corner1"}
    agam = ikea.load(ikea_assets() / "chair_agam_0005.xml")
    assert any(s.angles is None for s in agam.connectors)  # "A-B,conn_site" = any angle
    billy = ikea.load(ikea_assets() / "bookcase_billy_0191.xml")
    assert any(s.name.endswith("conn_site10l") for s in billy.connectors)


def test_identical_parts_in_different_tessellations_are_interchangeable():
    f = ikea.load(ikea_assets() / "chair_ivar_0668.xml")
    rails = [p.index for p in f.parts if p.name in ("2_part2", "3_part3")]
    assert len(f.parts[rails[0]].faces) != len(f.parts[rails[1]].faces)
    assert f.group_of[rails[0]] == f.group_of[rails[1]]


V1_FAST = ["table_lack_0825", "chair_ivar_0668", "chair_bernhard_0146", "bookcase_besta_0165"]


@pytest.mark.parametrize("fid", V1_FAST)
def test_complete_state_reproduces_xml(fid):
    f = ikea.load(ikea_assets() / f"{fid}.xml")
    e = enumerate_states(f, EnumerationConfig(cap=50))
    c = e.complete
    for p in f.parts:
        np.testing.assert_array_equal(c.pose_of(p.index), p.target)


def _check_inspect_report(r: dict, fid: str) -> None:
    assert r["id"] == fid and r["n_parts"] == len(_mesh_bodies(ikea_assets() / f"{fid}.xml"))
    c = r["counts"]
    assert c["complete"] == 1 and c["incomplete"] >= 1 and c["misassembled"] >= 1
    assert set(c["misassembled_by_family"]) == {
        "wrong_angle",
        "wrong_site",
        "wrong_face",
        "wrong_end",
    }
    assert c["total_after_cap"] == c["complete"] + c["incomplete"] + c["misassembled"]
    assert c["total_before_cap"] >= c["total_after_cap"]


def test_inspect_command_line():
    """``python -m builder inspect --json`` in a process of its own, once."""
    fid = "table_lack_0825"
    out = subprocess.run(
        [sys.executable, "-m", "builder", "inspect", fid, "--assets", str(ikea_assets()), "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    _check_inspect_report(json.loads(out.stdout), fid)


@pytest.mark.slow
@pytest.mark.parametrize("fid", IDS)
def test_inspect_every_model(fid, capsys):
    # in this process (the command line is tested above): 25 interpreter start-ups
    # cost about a minute of the suite
    from builder.cli import main

    assert main(["inspect", fid, "--assets", str(ikea_assets()), "--json"]) == 0
    _check_inspect_report(json.loads(capsys.readouterr().out), fid)


# ------------------------------------------------------------------ bad input
@pytest.fixture
def lack(tmp_path):
    src = ikea_assets()
    shutil.copy(src / "table_lack_0825.xml", tmp_path)
    shutil.copytree(src / "table_lack_0825", tmp_path / "table_lack_0825")
    return tmp_path


def _edit_xml(path, fn):
    text = path.read_text()
    path.write_text(fn(text))


def _expect(lack, match):
    with pytest.raises(FurnitureError, match=match) as info:
        ikea.load(lack / "table_lack_0825.xml")
    assert "table_lack_0825" in str(info.value)
    return info.value


def test_missing_stl(lack):
    (lack / "table_lack_0825" / "leg1.stl").unlink()
    err = _expect(lack, "mesh file is missing")
    assert err.path.endswith("leg1.stl")


def test_broken_xml(lack):
    _edit_xml(lack / "table_lack_0825.xml", lambda t: t[: len(t) // 2])
    err = _expect(lack, "cannot parse XML")
    assert err.path.endswith("table_lack_0825.xml")


def test_nan_vertices(lack):
    stl = lack / "table_lack_0825" / "leg1.stl"
    data = bytearray(stl.read_bytes())
    struct.pack_into("<f", data, 84 + 12, float("nan"))  # first vertex of the first triangle
    stl.write_bytes(bytes(data))
    _expect(lack, "NaN")


def test_site_without_partner(lack):
    _edit_xml(lack / "table_lack_0825.xml", lambda t: t.replace('"table-leg,', '"tabel-leg,'))
    _expect(lack, "has no partner site")


def test_one_part_furniture(lack):
    root = ET.parse(lack / "table_lack_0825.xml").getroot()
    wb = root.find("worldbody")
    for b in wb.findall("body")[1:]:
        wb.remove(b)
    eq = root.find("equality")
    root.remove(eq)
    ET.ElementTree(root).write(lack / "table_lack_0825.xml")
    _expect(lack, "at least 2 parts")


def test_weld_to_unknown_body(lack):
    _edit_xml(
        lack / "table_lack_0825.xml", lambda t: t.replace('body2="4_part4"', 'body2="ghost"', 1)
    )
    _expect(lack, "ghost")


def test_cli_bad_input_is_one_line(lack):
    (lack / "table_lack_0825" / "leg2.stl").unlink()
    out = subprocess.run(
        [sys.executable, "-m", "builder", "inspect", "table_lack_0825", "--assets", str(lack)],
        capture_output=True,
        text=True,
    )
    assert out.returncode != 0
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "table_lack_0825" in lines[0] and "leg2.stl" in lines[0]


# ------------------------------------------------ MJCF primitive geoms (toy blocks)
TOY_BLOCKS = """<mujoco model="toy_blocks">
  <compiler angle="degree"/>
  <equality>
    <weld body1="1_base" body2="2_peg"/>
    <weld body1="1_base" body2="3_rod"/>
  </equality>
  <worldbody>
    <body name="1_base" pos="0 0 0.03" quat="1 0 0 0">
      <geom name="base_geom" type="box" pos="0 0 0" size="0.1 0.05 0.03"/>
      <geom name="base_knob" type="sphere" pos="0.08 0 0.03" size="0.01"/>
      <geom name="noviz_collision_base" type="box" size="0.2 0.2 0.2"/>
      <site name="base-peg,0,180,conn_site1" pos="-0.05 0 0.03" size="0.01"/>
      <site name="base-rod,0,180,conn_site2" pos="0.05 0 0.03" size="0.01"/>
      <site name="1_base_top_site" pos="0 0 0.03" size="0.01"/>
      <site name="1_base_bottom_site" pos="0 0 -0.03" size="0.01"/>
    </body>
    <body name="2_peg" pos="-0.05 0 0.1">
      <geom name="peg_geom" type="cylinder" size="0.015 0.04" euler="0 0 90"/>
      <geom name="peg_cap" type="ellipsoid" pos="0 0 0.04" size="0.02 0.01 0.005"/>
      <site name="peg-base,0,180,conn_site1" pos="0 0 -0.04" size="0.01"/>
      <site name="2_peg_top_site" pos="0 0 0.04" size="0.01"/>
      <site name="2_peg_bottom_site" pos="0 0 -0.04" size="0.01"/>
    </body>
    <body name="3_rod" pos="0.05 0 0.06">
      <geom name="rod_geom" type="capsule" fromto="0 0 0 0 0 0.1" size="0.01"/>
      <site name="rod-base,0,180,conn_site1" pos="0 0 0" size="0.01"/>
      <site name="3_rod_top_site" pos="0 0 0.11" size="0.01"/>
      <site name="3_rod_bottom_site" pos="0 0 -0.01" size="0.01"/>
    </body>
  </worldbody>
</mujoco>
"""


def _toy(tmp_path, text=TOY_BLOCKS):
    path = tmp_path / "toy_blocks.xml"
    path.write_text(text)
    return ikea.load(path)


def _box(v):
    return v.min(axis=0), v.max(axis=0)


def test_primitive_geoms_are_parts_with_mjcf_sizes(tmp_path):
    f = _toy(tmp_path)
    assert [p.name for p in f.parts] == ["1_base", "2_peg", "3_rod"]
    base, peg, rod = f.parts
    # box size = half-extents; the sphere knob (radius 0.01 at x=0.08, z=0.03) pokes out
    lo, hi = _box(base.vertices)
    np.testing.assert_allclose(lo, [-0.1, -0.05, -0.03], atol=1e-9)
    np.testing.assert_allclose(hi[:2], [0.1, 0.05], atol=1e-9)
    np.testing.assert_allclose(hi[2], 0.04, atol=1e-3)  # not the 0.2 noviz collision box
    # cylinder: radius 0.015, half-length 0.04 along local z (euler about z keeps it upright);
    # the ellipsoid cap (0.02, 0.01, 0.005) at z=0.04 reaches z=0.045
    lo, hi = _box(peg.vertices)
    np.testing.assert_allclose([lo[2], hi[2]], [-0.04, 0.045], atol=1e-3)
    np.testing.assert_allclose(hi[0], 0.02, atol=1e-3)
    np.testing.assert_allclose(hi[1], 0.015, atol=1e-3)
    # capsule fromto (0,0,0)-(0,0,0.1), radius 0.01: z from -0.01 to 0.11
    lo, hi = _box(rod.vertices)
    np.testing.assert_allclose([lo[2], hi[2]], [-0.01, 0.11], atol=1e-3)
    np.testing.assert_allclose(hi[0], 0.01, atol=1e-3)
    assert f.welds == ((0, 1), (0, 2))
    e = enumerate_states(f)
    assert e.complete.n_placed == 3


def test_primitive_geom_poses_and_fromto_directions(tmp_path):
    text = TOY_BLOCKS.replace(
        'type="cylinder" size="0.015 0.04" euler="0 0 90"',
        'type="cylinder" size="0.015 0.04" euler="90 0 0"',  # lies along y now
    ).replace('fromto="0 0 0 0 0 0.1"', 'fromto="0 0 0 0.1 0 0"')  # along +x
    f = _toy(tmp_path, text)
    _, peg, rod = f.parts
    lo, hi = _box(peg.vertices)
    np.testing.assert_allclose([lo[1], hi[1]], [-0.04, 0.04], atol=1e-3)
    lo, hi = _box(rod.vertices)
    np.testing.assert_allclose([lo[0], hi[0]], [-0.01, 0.11], atol=1e-3)
    np.testing.assert_allclose([lo[2], hi[2]], [-0.01, 0.01], atol=1e-3)
    # quat w x y z: 90 degrees about y turns the cap's 0.02 x half-axis upright
    quat = TOY_BLOCKS.replace('type="ellipsoid" pos="0 0 0.04"',
                              'type="ellipsoid" pos="0 0 0.04" quat="0.7071068 0 0.7071068 0"')
    peg = _toy(tmp_path, quat).parts[1]
    np.testing.assert_allclose(peg.vertices[:, 2].max(), 0.06, atol=1e-3)


def test_primitive_geom_errors_name_the_geom(tmp_path):
    bad = TOY_BLOCKS.replace('type="box" pos="0 0 0" size="0.1 0.05 0.03"', 'type="box"')
    with pytest.raises(FurnitureError, match="base_geom.*size"):
        _toy(tmp_path, bad)
    bad = TOY_BLOCKS.replace('size="0.015 0.04"', 'size="-0.015 0.04"')
    with pytest.raises(FurnitureError, match="peg_geom"):
        _toy(tmp_path, bad)
    bad = TOY_BLOCKS.replace('type="capsule"', 'type="hfield"')
    with pytest.raises(FurnitureError, match="hfield"):
        _toy(tmp_path, bad)
