"""Assembly states as OpenUSD layers.

Per furniture two text layers (``usd/<furniture>/``):

- ``parts.usda``: an ``Xform`` root (the default prim, model kind ``assembly``)
  holding one ``Mesh`` per part (kind ``component``), the mesh in the part's own
  frame (metres) and its ``xformOp:transform`` at the target pose, so the layer
  alone shows the assembled furniture;
- ``states.usda``: the same root with a ``state`` variant set, one variant per
  state (named :func:`state_variant_name`); a variant references the placed parts'
  prims of ``parts.usda``, overrides only their transforms and holds the state's
  labels. The default selection is the complete state, so a viewer opening the
  layer composes one state, and :func:`open_state` opens any other one.

Conventions: ``kind`` and ``assetInfo`` through ``Usd.ModelAPI`` (asset name = the
furniture id, version = the dataset version, provenance under ``assetInfo``'s
``assembly2d`` dictionary); labels are custom uniform attributes in the
``assembly2d:`` namespace, e.g. ``assembly2d:stateKind`` (``complete``,
``incomplete``, ``misassembled``; not USD's model ``kind``), ``assembly2d:label``,
``assembly2d:wrong``, ``assembly2d:errorFamilies``.

Both layers are ``upAxis = "Z"``, ``metersPerUnit = 1``, in the furniture's assembled
frame (not normalized; the root's ``assembly2d:normalization`` holds the normalization).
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
from builder.errors import DatasetError, MissingDependencyError, UnknownNameError
from builder.store import atomic_path


def _pxr():
    try:
        # lazy: optional dependency: a missing one gets a clear message
        from pxr import Gf, Sdf, Vt
    except ImportError as exc:  # pragma: no cover - usd-core is a core dependency
        raise MissingDependencyError("usd-core", "usd") from exc
    return Gf, Sdf, Vt


#: Namespace of the dataset's own attributes and ``assetInfo`` dictionary.
NAMESPACE = "assembly2d"
#: The variant set of ``states.usda`` that picks one state.
VARIANT_SET = "state"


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


def state_variant_name(state_id: str) -> str:
    """Name of a state's variant in the ``state`` variant set of ``states.usda``."""
    return identifier(state_id)


def state_prim_path(furniture_id: str, state_id: str) -> str:
    """Path of a state's variant in ``states.usda``: ``/<furniture>{state=<variant>}``.

    The ``usd_prim`` column of the states table; ``Sdf.Layer.GetPrimAtPath`` takes it
    as is, a composed stage after selecting the variant (see :func:`open_state`).
    """
    return f"/{identifier(furniture_id)}{{{VARIANT_SET}={state_variant_name(state_id)}}}"


def part_prim_path(furniture_id: str, index: int) -> str:
    """Prim path of part ``index`` in ``parts.usda``."""
    return f"/{identifier(furniture_id)}/{part_prim_name(index)}"


# ----------------------------------------------------------------- provenance
def asset_info(furniture, name: str, version: str = "") -> dict:
    """``assetInfo`` of a root: asset name and version, provenance under ``assembly2d``.

    ``source`` is the source file's name, not its absolute path, so the bytes do
    not depend on where the assets live. ``version`` is the dataset version
    (omitted when empty, e.g. a state exported outside a built dataset).
    """
    source = Path(furniture.source).name if furniture.source else ""
    info = {
        "name": name,
        NAMESPACE: {
            "source": source,
            "sourceSha256": furniture.source_files.get(source, ""),
            "license": furniture.license,
        },
    }
    if version:
        info["version"] = version
    return info


def furniture_labels(furniture) -> dict:
    """The furniture's ``assembly2d:`` attributes (name without namespace -> value)."""
    return {
        "furniture": furniture.id,
        "class": furniture.cls,
        "family": furniture.family,
        "nParts": int(furniture.n_parts),
        "normalization": np.asarray(furniture.normalization, dtype=np.float64),
    }


def state_labels(state) -> dict:
    """A state's ``assembly2d:`` attributes: id, kind, label, placed and wrong parts, errors."""
    return {
        "stateId": state.id,
        "stateKind": state.kind,
        "label": int(state.label),
        "nPlaced": int(state.n_placed),
        "placed": [int(i) for i in state.placed],
        "wrong": [int(i) for i in state.wrong],
        "errorFamilies": [str(e) for e in state.errors],
    }


def _author_labels(spec, labels: dict) -> None:
    """Custom uniform ``assembly2d:<name>`` attributes; the Sdf type follows the value."""
    Gf, Sdf, Vt = _pxr()
    names = Sdf.ValueTypeNames
    for key, value in labels.items():
        if isinstance(value, np.ndarray):  # a 4x4 pose (column vectors) as USD's row form
            type_name, value = names.Matrix4d, Gf.Matrix4d(value.T.tolist())
        elif isinstance(value, str):
            type_name = names.String
        elif isinstance(value, int):
            type_name = names.Int
        elif key == "errorFamilies":
            type_name, value = names.StringArray, Vt.StringArray(value)
        else:
            type_name, value = names.IntArray, Vt.IntArray(value)
        attr = Sdf.AttributeSpec(
            spec, f"{NAMESPACE}:{key}", type_name, Sdf.VariabilityUniform, declaresCustom=True
        )
        attr.default = value


def _set_models(layer, kinds: dict[str, str], asset: dict) -> None:
    """Model ``kind`` per prim path and the default prim's ``assetInfo``, via ``Usd.ModelAPI``.

    A stage on the (still small) anonymous layer; authoring goes to that layer.
    """
    # lazy: usd-core is heavy; only USD output needs it
    from pxr import Usd

    stage = Usd.Stage.Open(layer)
    for path, kind in kinds.items():
        Usd.ModelAPI(stage.GetPrimAtPath(path)).SetKind(kind)
    model = Usd.ModelAPI(stage.GetDefaultPrim())
    model.SetAssetInfo({k: v for k, v in asset.items() if k not in ("name", "version")})
    model.SetAssetName(asset["name"])
    if "version" in asset:
        model.SetAssetVersion(asset["version"])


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
    _author_labels(
        spec, {"partIndex": int(part.index), "sourceName": part.name, "group": int(group)}
    )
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


def _root(layer, name: str, labels: dict):
    _, Sdf, _ = _pxr()
    root = Sdf.PrimSpec(layer, name, Sdf.SpecifierDef, "Xform")
    _author_labels(root, labels)
    return root


def _export(layer, path: Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        if not layer.Export(str(tmp)):
            raise DatasetError(f"{path}: USD export failed")
    return path


def parts_layer(furniture, version: str = ""):
    """The parts layer of a furniture as an anonymous ``Sdf.Layer``.

    ``version`` is the dataset version recorded as the asset version.
    """
    Gf, Sdf, Vt = _pxr()
    root_name = identifier(furniture.id)
    layer = _new_layer(root_name)
    with Sdf.ChangeBlock():
        root = _root(layer, root_name, furniture_labels(furniture))
        for part in furniture.parts:
            _author_mesh(
                root, part_prim_name(part.index), part, part.target, furniture.group_of[part.index]
            )
    kinds = {f"/{root_name}": "assembly"}
    kinds.update({part_prim_path(furniture.id, p.index): "component" for p in furniture.parts})
    _set_models(layer, kinds, asset_info(furniture, furniture.id, version))
    return layer


def write_parts_layer(furniture, path: str | os.PathLike, version: str = "") -> Path:
    """Write ``parts.usda`` (one ``Mesh`` per part) atomically; returns the path."""
    return _export(parts_layer(furniture, version), Path(path))


def _reference_path(parts_path: Path, states_path: Path) -> str:
    rel = Path(os.path.relpath(Path(parts_path).resolve(), Path(states_path).resolve().parent))
    rel = rel.as_posix()
    # "./" anchors the path to the layer instead of the resolver's search path
    return rel if rel.startswith("../") else f"./{rel}"


def states_layer(furniture, states: Sequence, reference: str, version: str = ""):
    """The states layer as an anonymous ``Sdf.Layer``: one ``state`` variant per state.

    Parameters
    ----------
    furniture : builder.furniture.Furniture
    states : sequence of builder.states.AssemblyState
        The default variant is the first complete state, else the first state.
    reference : str
        Asset path of the parts layer as the states layer will see it (relative).
    version : str
        Dataset version recorded as the asset version ("" for none).
    """
    Gf, Sdf, Vt = _pxr()
    root_name = identifier(furniture.id)
    layer = _new_layer(root_name)
    with Sdf.ChangeBlock():
        _root(layer, root_name, furniture_labels(furniture))
    _set_models(layer, {f"/{root_name}": "assembly"}, asset_info(furniture, furniture.id, version))
    root = layer.GetPrimAtPath(f"/{root_name}")
    seen: dict[str, str] = {}
    default = None
    with Sdf.ChangeBlock():
        variants = Sdf.VariantSetSpec(root, VARIANT_SET)
        for state in states:
            if state.furniture != furniture.id:
                raise DatasetError(f"state {state.id!r} is not a state of {furniture.id!r}")
            name = state_variant_name(state.id)
            if name in seen:
                raise DatasetError(
                    f"states {seen[name]!r} and {state.id!r} map to one USD variant name {name!r}"
                )
            seen[name] = state.id
            if default is None or (state.kind == "complete" and default[1] != "complete"):
                default = (name, state.kind)
            spec = Sdf.VariantSpec(variants, name).primSpec
            _author_labels(spec, state_labels(state))
            for index, pose in zip(state.placed, state.poses, strict=True):
                child = Sdf.PrimSpec(spec, part_prim_name(index), Sdf.SpecifierDef)
                child.referenceList.Prepend(
                    Sdf.Reference(reference, Sdf.Path(part_prim_path(furniture.id, index)))
                )
                _set_transform(child, np.asarray(pose, dtype=np.float64))
        root.variantSetNameList.Prepend(VARIANT_SET)
        if default is not None:
            root.variantSelections[VARIANT_SET] = default[0]
    return layer


def write_states_layer(
    furniture,
    states: Sequence,
    parts_layer_path: str | os.PathLike,
    path: str | os.PathLike,
    version: str = "",
) -> Path:
    """Write ``states.usda`` atomically; references point at ``parts_layer_path``.

    The reference is the parts layer's path relative to ``path``'s folder (the
    final one, not the temporary file's), so the dataset can be moved as a whole.
    """
    path = Path(path)
    layer = states_layer(furniture, states, _reference_path(Path(parts_layer_path), path), version)
    return _export(layer, path)


def open_state(path: str | os.PathLike, state_id: str):
    """A ``Usd.Stage`` of ``states.usda`` composing only state ``state_id``.

    The variant is selected in the stage's session layer before composition, so
    the file is not modified and no other state is composed. The state's parts
    are ``/<furniture>/part_XX``; its labels are the root's ``assembly2d:`` attributes.
    """
    # lazy: usd-core is heavy; only USD output needs it
    from pxr import Usd

    _, Sdf, _ = _pxr()
    layer = Sdf.Layer.FindOrOpen(str(path))
    if layer is None:
        raise DatasetError(f"{path}: cannot open the USD layer")
    root = layer.GetPrimAtPath(f"/{layer.defaultPrim}") if layer.defaultPrim else None
    variant_set = root.variantSets.get(VARIANT_SET) if root else None
    if variant_set is None:
        raise DatasetError(f"{path}: no {VARIANT_SET!r} variant set on the default prim")
    name = state_variant_name(state_id)
    known = [v.name for v in variant_set.variants.values()]
    if name not in known:
        raise UnknownNameError(f"state in {path}", name, known)
    session = Sdf.Layer.CreateAnonymous(".usda")
    over = Sdf.CreatePrimInLayer(session, root.path)
    over.specifier = Sdf.SpecifierOver
    over.variantSelections[VARIANT_SET] = name
    return Usd.Stage.Open(layer, session)


def state_layer(furniture, state, version: str = ""):
    """One state with its parts embedded, as an anonymous ``Sdf.Layer``."""
    _, Sdf, _ = _pxr()
    name = state_prim_name(state.id)
    layer = _new_layer(name)
    with Sdf.ChangeBlock():
        root = _root(layer, name, {**furniture_labels(furniture), **state_labels(state)})
        for index, pose in zip(state.placed, state.poses, strict=True):
            part = furniture.parts[index]
            _author_mesh(
                root,
                part_prim_name(index),
                part,
                np.asarray(pose, dtype=np.float64),
                furniture.group_of[index],
            )
    kinds = {f"/{name}": "assembly"}
    kinds.update({f"/{name}/{part_prim_name(i)}": "component" for i in state.placed})
    _set_models(layer, kinds, asset_info(furniture, state.id, version))
    return layer


def export_state(furniture, state, path: str | os.PathLike, version: str = "") -> Path:
    """Write one state as a standalone USD file (``.usda``, ``.usdc`` or ``.usd``)."""
    path = Path(path)
    if path.suffix not in (".usda", ".usdc", ".usd"):
        raise DatasetError(f"{path}: a USD file name ends in .usda, .usdc or .usd")
    return _export(state_layer(furniture, state, version), path)


# --------------------------------------------------------------------- checking
def model_problems(stage) -> list[str]:
    """Model-hierarchy problems: unknown kinds, models outside a contiguous hierarchy.

    The kind rules ``usdchecker`` no longer runs since ``UsdValidation`` replaced
    the ComplianceChecker (usd-core 25.x): a kind must be registered and a prim
    with a model kind must be a model (its parents are groups up to the root).
    """
    # lazy: usd-core is heavy; only USD output needs it
    from pxr import Kind, Usd

    problems = []
    for prim in stage.Traverse():
        kind = Usd.ModelAPI(prim).GetKind()
        if not kind:
            continue
        if not Kind.Registry.HasKind(kind):
            problems.append(f"kind: {prim.GetPath()} has unknown kind {kind!r}")
        elif Kind.Registry.IsA(kind, Kind.Tokens.model) and not prim.IsModel():
            problems.append(f"kind: {prim.GetPath()} ({kind}) is not under a group-kind parent")
    return problems


def check(path: str | os.PathLike) -> list[str]:
    """Compliance problems of a USD file; empty when it passes.

    Uses ``pxr.UsdUtils.ComplianceChecker`` where the installed usd-core has it
    (up to 24.x), else its successor, the ``UsdValidation`` framework that
    ``usdchecker`` runs (all registered validators), plus :func:`model_problems`.
    """
    # lazy: usd-core is heavy; only USD output needs it
    from pxr import Usd, UsdUtils

    path = str(path)
    checker_cls = getattr(UsdUtils, "ComplianceChecker", None)
    if checker_cls is not None:  # pragma: no cover - depends on the usd-core version
        checker = checker_cls()
        checker.CheckCompliance(path)
        stage = Usd.Stage.Open(path)
        return [
            *checker.GetErrors(),
            *checker.GetFailedChecks(),
            *checker.GetWarnings(),
            *(model_problems(stage) if stage else []),
        ]
    # lazy: usd-core is heavy; only USD output needs it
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
    ] + model_problems(stage)


# ---------------------------------------------------------------------- reading
def _row_matrix(m) -> np.ndarray:
    """``(4, 4) float64`` column-vector pose from a USD (row-vector) matrix."""
    return np.array(m, dtype=np.float64).reshape(4, 4).T


def read_parts(path: str | os.PathLike, furniture_id: str):
    """The part meshes of a ``parts.usda`` written by :func:`write_parts_layer`.

    Returns
    -------
    normalization : (4, 4) float64
        The furniture's normalization (assembled frame -> normalized frame).
    parts : dict
        Part index -> ``(vertices (n, 3) float64, faces (m, 3) int64, target (4, 4)
        float64)``, the mesh in the part frame and its assembled pose.
    """
    _, Sdf, _ = _pxr()
    layer = Sdf.Layer.FindOrOpen(str(path))
    if layer is None:
        raise DatasetError(f"{path}: missing or not a USD layer")
    root = layer.GetPrimAtPath(f"/{identifier(furniture_id)}")
    norm = root.attributes.get(f"{NAMESPACE}:normalization") if root else None
    if norm is None:
        raise DatasetError(f"{path}: no root prim with a normalization for {furniture_id}")
    parts = {}
    for mesh in root.nameChildren:
        attrs = mesh.attributes
        index = int(attrs[f"{NAMESPACE}:partIndex"].default)
        verts = np.asarray(attrs["points"].default, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(attrs["faceVertexIndices"].default, dtype=np.int64).reshape(-1, 3)
        parts[index] = (verts, faces, _row_matrix(attrs["xformOp:transform"].default))
    return _row_matrix(norm.default), parts


def read_state_poses(layer, usd_prim: str) -> dict[int, np.ndarray]:
    """Part index -> ``(4, 4) float64`` pose of the state at ``usd_prim`` (the states
    table's column: the variant path ``/<furniture>{state=<variant>}``) of an opened
    ``states.usda`` ``Sdf.Layer``, read without composing the stage."""
    spec = layer.GetPrimAtPath(usd_prim)
    if spec is None:
        raise DatasetError(f"{layer.identifier}: no state {usd_prim}")
    return {int(child.name.rsplit("_", 1)[1]):
            _row_matrix(child.attributes["xformOp:transform"].default)
            for child in spec.nameChildren}
