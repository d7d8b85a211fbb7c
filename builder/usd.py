"""Assembly states as OpenUSD layers.

Per furniture two text layers (``usd/<furniture>/``):

- ``parts.usda``: an ``Xform`` root (the default prim) holding one ``Mesh`` per part,
  the mesh in the part's own frame (metres) and its ``xformOp:transform`` at the
  target pose, so the layer alone shows the assembled furniture;
- ``states.usda``: one ``Xform`` per state under the same root; it references the
  placed parts' prims of ``parts.usda`` and overrides only their transforms.
  Labels and provenance are in the state prim's ``customData``. Only the complete
  state is visible, so a viewer opening the layer shows one furniture, not 1000
  overlapping ones.

Both layers are ``upAxis = "Z"``, ``metersPerUnit = 1``, in the furniture's assembled
frame (not normalized; the root's ``customData`` holds the normalization).
:func:`export_state` writes one state standalone, parts embedded.

Layers are authored with the Sdf API (no composed stage needed, much faster for
thousands of prims) and exported atomically; the text holds no timestamps, so the
same furniture and states give the same bytes.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from builder import sample
from builder.errors import DatasetError, MissingDependencyError
from builder.store import atomic_path


def _pxr():
    try:
        from pxr import Gf, Sdf, Vt
    except ImportError as exc:  # pragma: no cover - usd-core is a core dependency
        raise MissingDependencyError("usd-core", "usd") from exc
    return Gf, Sdf, Vt


# ------------------------------------------------------------------------ names
def identifier(text: str) -> str:
    """A valid USD prim name from any text: other characters become ``_``.

    A leading digit gets a ``_`` prefix (instead of being replaced, which could
    make two names collide).
    """
    name = re.sub(r"[^A-Za-z0-9_]", "_", text)
    return f"_{name}" if not name or name[0].isdigit() else name


def part_prim_name(index: int) -> str:
    """Prim name of part ``index``: ``part_00``, ... (source names are in ``customData``)."""
    return f"part_{index:02d}"


def state_prim_name(state_id: str) -> str:
    """Prim name of a state, e.g. ``table_lack_0825_c05_1a2b3c4d5e``."""
    return identifier(state_id)


def state_prim_path(furniture_id: str, state_id: str) -> str:
    """Prim path of a state in ``states.usda`` (the ``usd_prim`` column of the states table)."""
    return f"/{identifier(furniture_id)}/{state_prim_name(state_id)}"


def part_prim_path(furniture_id: str, index: int) -> str:
    """Prim path of part ``index`` in ``parts.usda``."""
    return f"/{identifier(furniture_id)}/{part_prim_name(index)}"


# ----------------------------------------------------------------- provenance
def furniture_info(furniture) -> dict:
    """Root ``customData``: what the furniture is and where it came from.

    ``source`` is the source file's name, not its absolute path, so the bytes do
    not depend on where the assets live.
    """
    source = Path(furniture.source).name if furniture.source else ""
    return {
        "furniture": furniture.id,
        "class": furniture.cls,
        "family": furniture.family,
        "n_parts": furniture.n_parts,
        "source": source,
        "source_sha256": furniture.source_files.get(source, ""),
        "license": furniture.license,
    }


def state_info(furniture, state) -> dict:
    """State ``customData``: id, labels, wrong parts, error families, provenance."""
    source = Path(furniture.source).name if furniture.source else ""
    return {
        "state_id": state.id,
        "furniture": furniture.id,
        "kind": state.kind,
        "label": int(state.label),
        "n_placed": state.n_placed,
        "placed": [int(i) for i in state.placed],
        "wrong": [int(i) for i in state.wrong],
        "error_families": [str(e) for e in state.errors],
        "source": source,
        "license": furniture.license,
    }


def _custom_data(info: dict) -> dict:
    """Python values to the Vt types ``customData`` holds (typed empty arrays)."""
    _, _, Vt = _pxr()
    out = {}
    for key, value in info.items():
        if key in ("placed", "wrong"):
            value = Vt.IntArray(value)
        elif key == "error_families":
            value = Vt.StringArray(value)
        out[key] = value
    return out


# -------------------------------------------------------------------- authoring
def _new_layer(default_prim: str):
    _, Sdf, _ = _pxr()
    layer = Sdf.Layer.CreateAnonymous(".usda")
    layer.pseudoRoot.SetInfo("upAxis", "Z")
    layer.pseudoRoot.SetInfo("metersPerUnit", 1.0)
    layer.defaultPrim = default_prim
    return layer


def _attr(spec, name: str, type_name, value, uniform: bool = False):
    _, Sdf, _ = _pxr()
    variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
    attr = Sdf.AttributeSpec(spec, name, type_name, variability)
    attr.default = value
    return attr


def _set_transform(spec, pose: np.ndarray) -> None:
    Gf, Sdf, Vt = _pxr()
    # USD matrices act on row vectors: translation in the last row
    _attr(spec, "xformOp:transform", Sdf.ValueTypeNames.Matrix4d, Gf.Matrix4d(pose.T.tolist()))
    _attr(
        spec,
        "xformOpOrder",
        Sdf.ValueTypeNames.TokenArray,
        Vt.TokenArray(["xformOp:transform"]),
        True,
    )


def _author_mesh(parent, name: str, part, pose: np.ndarray, group: int) -> None:
    """A ``Mesh`` prim: triangles in the part frame, uniform (per-face) normals, at ``pose``."""
    Gf, Sdf, Vt = _pxr()
    spec = Sdf.PrimSpec(parent, name, Sdf.SpecifierDef, "Mesh")
    spec.customData = {"part_index": int(part.index), "source_name": part.name, "group": int(group)}
    verts = np.ascontiguousarray(part.vertices, dtype=np.float32)
    faces = np.ascontiguousarray(part.faces, dtype=np.int32)
    _, normals = sample.face_areas_normals(part.vertices, part.faces)  # + 0.0 drops -0
    names = Sdf.ValueTypeNames
    extent = np.stack([verts.min(axis=0), verts.max(axis=0)])
    _attr(spec, "extent", names.Float3Array, Vt.Vec3fArray.FromNumpy(extent))
    _attr(
        spec,
        "faceVertexCounts",
        names.IntArray,
        Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)),
    )
    _attr(spec, "faceVertexIndices", names.IntArray, Vt.IntArray.FromNumpy(faces.reshape(-1)))
    n_attr = _attr(
        spec,
        "normals",
        names.Normal3fArray,
        Vt.Vec3fArray.FromNumpy(normals.astype(np.float32) + 0.0),
    )
    n_attr.SetInfo("interpolation", "uniform")
    _attr(spec, "points", names.Point3fArray, Vt.Vec3fArray.FromNumpy(verts))
    # triangle soup of flat boards: no subdivision (the default is catmullClark)
    _attr(spec, "subdivisionScheme", names.Token, "none", uniform=True)
    _set_transform(spec, pose)


def _root(layer, name: str, info: dict):
    _, Sdf, _ = _pxr()
    root = Sdf.PrimSpec(layer, name, Sdf.SpecifierDef, "Xform")
    root.customData = _custom_data(info)
    return root


def _export(layer, path: Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        if not layer.Export(str(tmp)):
            raise DatasetError(f"{path}: USD export failed")
    return path


def parts_layer(furniture):
    """The parts layer of a furniture as an anonymous ``Sdf.Layer``."""
    Gf, Sdf, Vt = _pxr()
    root_name = identifier(furniture.id)
    layer = _new_layer(root_name)
    info = furniture_info(furniture)
    with Sdf.ChangeBlock():
        root = _root(layer, root_name, info)
        root.customData = dict(
            root.customData, normalization=Gf.Matrix4d(furniture.normalization.T.tolist())
        )
        for part in furniture.parts:
            _author_mesh(
                root, part_prim_name(part.index), part, part.target, furniture.group_of[part.index]
            )
    return layer


def write_parts_layer(furniture, path: str | os.PathLike) -> Path:
    """Write ``parts.usda`` (one ``Mesh`` per part) atomically; returns the path."""
    return _export(parts_layer(furniture), Path(path))


def _reference_path(parts_path: Path, states_path: Path) -> str:
    rel = Path(os.path.relpath(Path(parts_path).resolve(), Path(states_path).resolve().parent))
    rel = rel.as_posix()
    # "./" anchors the path to the layer instead of the resolver's search path
    return rel if rel.startswith("../") else f"./{rel}"


def states_layer(furniture, states: Sequence, reference: str):
    """The states layer as an anonymous ``Sdf.Layer``.

    Parameters
    ----------
    furniture : builder.furniture.Furniture
    states : sequence of builder.states.AssemblyState
    reference : str
        Asset path of the parts layer as the states layer will see it (relative).
    """
    Gf, Sdf, Vt = _pxr()
    root_name = identifier(furniture.id)
    layer = _new_layer(root_name)
    seen: dict[str, str] = {}
    with Sdf.ChangeBlock():
        root = _root(layer, root_name, furniture_info(furniture))
        for state in states:
            if state.furniture != furniture.id:
                raise DatasetError(f"state {state.id!r} is not a state of {furniture.id!r}")
            name = state_prim_name(state.id)
            if name in seen:
                raise DatasetError(
                    f"states {seen[name]!r} and {state.id!r} map to one USD prim name {name!r}"
                )
            seen[name] = state.id
            spec = Sdf.PrimSpec(root, name, Sdf.SpecifierDef, "Xform")
            spec.customData = _custom_data(state_info(furniture, state))
            if state.kind != "complete":
                _attr(spec, "visibility", Sdf.ValueTypeNames.Token, "invisible")
            for index, pose in zip(state.placed, state.poses, strict=True):
                child = Sdf.PrimSpec(spec, part_prim_name(index), Sdf.SpecifierDef)
                child.referenceList.Prepend(
                    Sdf.Reference(reference, Sdf.Path(part_prim_path(furniture.id, index)))
                )
                _set_transform(child, np.asarray(pose, dtype=np.float64))
    return layer


def write_states_layer(
    furniture, states: Sequence, parts_layer_path: str | os.PathLike, path: str | os.PathLike
) -> Path:
    """Write ``states.usda`` atomically; references point at ``parts_layer_path``.

    The reference is the parts layer's path relative to ``path``'s folder (the
    final one, not the temporary file's), so the dataset can be moved as a whole.
    """
    path = Path(path)
    layer = states_layer(furniture, states, _reference_path(Path(parts_layer_path), path))
    return _export(layer, path)


def state_layer(furniture, state):
    """One state with its parts embedded, as an anonymous ``Sdf.Layer``."""
    _, Sdf, _ = _pxr()
    name = state_prim_name(state.id)
    layer = _new_layer(name)
    info = dict(furniture_info(furniture), **state_info(furniture, state))
    with Sdf.ChangeBlock():
        root = _root(layer, name, info)
        for index, pose in zip(state.placed, state.poses, strict=True):
            part = furniture.parts[index]
            _author_mesh(
                root,
                part_prim_name(index),
                part,
                np.asarray(pose, dtype=np.float64),
                furniture.group_of[index],
            )
    return layer


def export_state(furniture, state, path: str | os.PathLike) -> Path:
    """Write one state as a standalone USD file (``.usda``, ``.usdc`` or ``.usd``)."""
    path = Path(path)
    if path.suffix not in (".usda", ".usdc", ".usd"):
        raise DatasetError(f"{path}: a USD file name ends in .usda, .usdc or .usd")
    return _export(state_layer(furniture, state), path)


# --------------------------------------------------------------------- checking
def check(path: str | os.PathLike) -> list[str]:
    """Compliance problems of a USD file; empty when it passes.

    Uses ``pxr.UsdUtils.ComplianceChecker`` where the installed usd-core has it
    (up to 24.x), else its successor, the ``UsdValidation`` framework that
    ``usdchecker`` runs (all registered validators).
    """
    from pxr import Usd, UsdUtils

    path = str(path)
    checker_cls = getattr(UsdUtils, "ComplianceChecker", None)
    if checker_cls is not None:  # pragma: no cover - depends on the usd-core version
        checker = checker_cls()
        checker.CheckCompliance(path)
        return [*checker.GetErrors(), *checker.GetFailedChecks(), *checker.GetWarnings()]
    from pxr import UsdValidation

    stage = Usd.Stage.Open(path)
    if stage is None:
        return [f"{path}: Usd.Stage.Open failed"]
    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    return [
        f"{e.GetValidator().GetMetadata().name if e.GetValidator() else '?'}: {e.GetMessage()}"
        for e in context.Validate(stage)
        if not e.HasNoError()
    ]
