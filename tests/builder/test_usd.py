import numpy as np
import pytest
from pxr import Kind, Sdf, Usd, UsdGeom

from builder import usd
from builder.errors import DatasetError, UnknownNameError
from builder.geometry import pose, transform_points
from tests.builder.conftest import complete, incomplete, misassembled


def _states(f):
    moved = pose((0.3, 0.0, 0.5), (np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0))
    return [complete(f), incomplete(f, 1), misassembled(f, 1, moved)]


def _write(f, states, root):
    parts = usd.write_parts_layer(f, root / "usd" / f.id / "parts.usda", "1.0.0")
    layer = usd.write_states_layer(f, states, parts, root / "usd" / f.id / "states.usda", "1.0.0")
    return parts, layer


def _world_points(stage, path):
    prim = stage.GetPrimAtPath(path)
    assert prim.IsValid() and prim.GetTypeName() == "Mesh", path
    mesh = UsdGeom.Mesh(prim)
    local = np.asarray(mesh.GetPointsAttr().Get(), dtype=np.float64)
    m = np.asarray(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default()))
    return local @ m[:3, :3] + m[3, :3]  # USD matrices act on row vectors


def _labels(prim) -> dict:
    """The prim's ``assembly2d:`` attributes, namespace stripped."""
    return {
        a.GetName().split(":", 1)[1]: a.Get()
        for a in prim.GetAttributes()
        if a.GetName().startswith("assembly2d:")
    }


def test_layers_compose_to_the_states_and_pass_the_checker(boxes, tmp_path):
    states = _states(boxes)
    parts, layer = _write(boxes, states, tmp_path)
    assert usd.check(parts) == [] and usd.check(layer) == []
    stage = Usd.Stage.Open(str(layer))
    assert UsdGeom.GetStageUpAxis(stage) == "Z" and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    root = stage.GetDefaultPrim()
    assert root.GetName() == boxes.id
    model = Usd.ModelAPI(root)
    assert model.GetKind() == Kind.Tokens.assembly and root.IsModel() and root.IsGroup()
    assert model.GetAssetName() == boxes.id and model.GetAssetVersion() == "1.0.0"
    assert model.GetAssetInfo()["assembly2d"] == {
        "license": "MIT",
        "source": "boxes.xml",
        "sourceSha256": "",
    }
    assert not any(p.HasAuthoredMetadata("customData") for p in stage.Traverse())
    # one variant per state; opening the layer composes the complete state only
    vset = root.GetVariantSets().GetVariantSet("state")
    assert vset.GetVariantNames() == sorted(usd.state_variant_name(s.id) for s in states)
    assert vset.GetVariantSelection() == usd.state_variant_name(states[0].id)
    assert len(list(stage.Traverse())) == 1 + states[0].n_placed
    for s in states:
        one = usd.open_state(layer, s.id)
        root = one.GetDefaultPrim()
        labels = _labels(root)
        assert labels["stateId"] == s.id and labels["stateKind"] == s.kind
        assert labels["label"] == s.label and labels["nPlaced"] == s.n_placed
        assert list(labels["placed"]) == list(s.placed) and list(labels["wrong"]) == list(s.wrong)
        assert list(labels["errorFamilies"]) == list(s.errors)
        assert labels["furniture"] == boxes.id and labels["nParts"] == boxes.n_parts
        assert [c.GetName() for c in root.GetChildren()] == [
            usd.part_prim_name(i) for i in s.placed
        ]
        for i, p in zip(s.placed, s.poses, strict=True):
            prim = root.GetChild(usd.part_prim_name(i))
            assert Usd.ModelAPI(prim).GetKind() == Kind.Tokens.component and prim.IsModel()
            got = _world_points(one, prim.GetPath())
            want = transform_points(p, boxes.parts[i].vertices)
            np.testing.assert_allclose(got, want, atol=1e-6)
        # the states table's usd_prim names the variant's spec in the layer
        sdf_layer = Sdf.Layer.FindOrOpen(str(layer))  # held: specs of a released layer are dormant
        spec = sdf_layer.GetPrimAtPath(usd.state_prim_path(boxes.id, s.id))
        assert spec and spec.attributes["assembly2d:stateId"].default == s.id
    assert one.GetRootLayer().identifier == str(layer) and not one.GetRootLayer().dirty
    # the states layer holds transforms only: geometry comes from the parts layer
    text = layer.read_text()
    assert "points" not in text and "@./parts.usda@" in text


def test_open_state_refuses_an_unknown_state(boxes, tmp_path):
    _, layer = _write(boxes, _states(boxes), tmp_path)
    with pytest.raises(UnknownNameError, match="state in"):
        usd.open_state(layer, "table_boxes_0001-c02-0000000000")


def test_checker_catches_a_broken_model_hierarchy(boxes, tmp_path):
    parts, _ = _write(boxes, _states(boxes), tmp_path)
    layer = Sdf.Layer.FindOrOpen(str(parts))
    layer.GetPrimAtPath(f"/{boxes.id}").kind = "component"  # components under a component
    layer.GetPrimAtPath(usd.part_prim_path(boxes.id, 1)).kind = "furniture"
    layer.Save()
    problems = usd.check(parts)
    assert any("part_00" in p and "group-kind" in p for p in problems), problems
    assert any("unknown kind 'furniture'" in p for p in problems), problems


def test_parts_layer_alone_shows_the_assembled_furniture(boxes, tmp_path):
    parts, _ = _write(boxes, _states(boxes), tmp_path)
    stage = Usd.Stage.Open(str(parts))
    for p in boxes.parts:
        prim = stage.GetPrimAtPath(usd.part_prim_path(boxes.id, p.index))
        mesh = UsdGeom.Mesh(prim)
        assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
        assert mesh.GetNormalsInterpolation() == "uniform"
        assert len(mesh.GetNormalsAttr().Get()) == len(p.faces)
        assert list(mesh.GetFaceVertexIndicesAttr().Get()) == p.faces.reshape(-1).tolist()
        ext = np.asarray(mesh.GetExtentAttr().Get())
        np.testing.assert_allclose(ext, [p.vertices.min(0), p.vertices.max(0)], atol=1e-6)
        got = _world_points(stage, prim.GetPath())
        np.testing.assert_allclose(got, transform_points(p.target, p.vertices), atol=1e-6)
        assert prim.GetAttribute("assembly2d:sourceName").Get() == p.name
        assert prim.GetAttribute("assembly2d:partIndex").Get() == p.index
        assert Usd.ModelAPI(prim).GetKind() == Kind.Tokens.component and prim.IsModel()
    root = stage.GetDefaultPrim()
    assert Usd.ModelAPI(root).GetKind() == Kind.Tokens.assembly
    got = np.asarray(root.GetAttribute("assembly2d:normalization").Get()).T
    np.testing.assert_allclose(got, boxes.normalization)


def test_writing_twice_gives_identical_bytes_and_no_temp_files(boxes, tmp_path):
    a = _write(boxes, _states(boxes), tmp_path / "a")
    b = _write(boxes, _states(boxes), tmp_path / "b")
    for x, y in zip(a, b, strict=True):
        assert x.read_bytes() == y.read_bytes()
    assert sorted(p.name for p in a[0].parent.iterdir()) == ["parts.usda", "states.usda"]
    e1 = usd.export_state(boxes, _states(boxes)[2], tmp_path / "one.usda")
    e2 = usd.export_state(boxes, _states(boxes)[2], tmp_path / "two.usda")
    assert e1.read_bytes() == e2.read_bytes()


def test_standalone_export_embeds_the_parts(boxes, tmp_path):
    s = _states(boxes)[2]
    out = usd.export_state(boxes, s, tmp_path / "out" / "state.usda")
    assert usd.check(out) == []
    stage = Usd.Stage.Open(str(out))
    assert stage.GetRootLayer().GetCompositionAssetDependencies() == []
    root = stage.GetDefaultPrim()
    assert root.GetName() == usd.state_prim_name(s.id)
    assert root.GetAttribute("assembly2d:stateKind").Get() == "misassembled"
    model = Usd.ModelAPI(root)
    assert model.GetKind() == Kind.Tokens.assembly and model.GetAssetName() == s.id
    assert model.GetAssetVersion() == ""  # not part of a built dataset
    got = _world_points(stage, f"/{root.GetName()}/{usd.part_prim_name(1)}")
    np.testing.assert_allclose(
        got, transform_points(s.pose_of(1), boxes.parts[1].vertices), atol=1e-6
    )
    crate = usd.export_state(boxes, s, tmp_path / "state.usdc")
    assert Sdf.Layer.FindOrOpen(str(crate)).GetFileFormat().formatId == "usdc"
    with pytest.raises(DatasetError, match="ends in"):
        usd.export_state(boxes, s, tmp_path / "state.obj")


def test_checker_catches_a_broken_reference(boxes, tmp_path):
    _, layer = _write(boxes, _states(boxes), tmp_path)
    moved = layer.parent.parent / "elsewhere" / "states.usda"
    moved.parent.mkdir()
    layer.replace(moved)
    problems = usd.check(moved)
    assert problems and any("parts.usda" in p for p in problems)


def test_names_are_valid_identifiers_and_collisions_are_refused(boxes):
    for text in ["table_lack_0825-c05-1a2b3c4d5e", "0_part0", "a b.c", ""]:
        assert Sdf.Path.IsValidIdentifier(usd.identifier(text)), text
    assert usd.identifier("0_part0") != usd.identifier("_part0")
    s = complete(boxes)
    with pytest.raises(DatasetError, match="one USD variant name"):
        usd.states_layer(boxes, [s, complete(boxes)], "./parts.usda")


def test_real_furniture_layers_pass_the_checker(ikea, tmp_path):
    f = ikea("chair_ingolf_0650")
    states = [complete(f)] + [incomplete(f, i) for i in range(1, f.n_parts)]
    parts, layer = _write(f, states, tmp_path)
    assert usd.check(parts) == [] and usd.check(layer) == []
    stage = Usd.Stage.Open(str(layer))
    # the default variant (the complete state) only
    n = sum(1 for p in stage.Traverse() if p.GetTypeName() == "Mesh")
    assert n == f.n_parts
    last = usd.open_state(layer, states[-1].id)
    assert sum(1 for p in last.Traverse() if p.GetTypeName() == "Mesh") == states[-1].n_placed
