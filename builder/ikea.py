"""Importer for the IKEA Furniture Assembly Environment (MuJoCo XML + binary STL).

Encoding (clvrai/furniture, ``furniture/env/models/assets/objects``):

- every ``<body>`` holding a visual mesh geom (``type="mesh"``) is a part; bodies
  may nest, and their ``pos``/``quat`` (``w x y z``) compose to the assembled pose;
- a body may hold several mesh geoms, each with its own ``pos``/``quat``; meshes are
  declared in ``<asset>`` with a per-axis ``scale``; ``noviz_*`` geoms are collision
  boxes and are skipped;
- primitive geoms (``box``, ``cylinder``, ``capsule``, ``sphere``, ``ellipsoid``, as in
  the upstream toy blocks) are part geometry too, meshed with :mod:`trimesh.creation`
  in MJCF's size semantics (:func:`primitive_mesh`);
- ``<site name="A-B,ang1,ang2,...,conn_siteN">`` is a connector with label pair A-B
  and allowed angles (none listed = any rotation); ``*_top_site``, ``*_bottom_site``
  and ``*_corner_siteN`` are landmarks; other sites are ignored;
- ``<equality><weld body1 body2>`` lists the part pairs that connect.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from builder import geometry
from builder.errors import FurnitureError
from builder.furniture import CONNECTOR, LANDMARK, Furniture, Part, Site, choose_seed
from builder.store import sha256_file

LICENSE = "MIT (clvrai/furniture, IKEA Furniture Assembly Environment, Lee et al. ICRA 2021)"

_LANDMARK_RE = re.compile(r"_(top|bottom|corner)_site(\d*)$")
_CONN_RE = re.compile(r"conn_site(-?\d*)[A-Za-z]*$")


def _floats(text: str | None, n: int, what: str, fid: str, path: Path) -> np.ndarray | None:
    if text is None:
        return None
    try:
        vals = np.array([float(t) for t in text.split()], dtype=np.float64)
    except ValueError:
        raise FurnitureError(fid, path, f"{what} {text!r} is not a list of numbers") from None
    if n == 3 and len(vals) == 1:  # MuJoCo allows one scale for all axes
        vals = np.repeat(vals, 3)
    if len(vals) != n:
        raise FurnitureError(fid, path, f"{what} {text!r} needs {n} numbers")
    if not np.isfinite(vals).all():
        raise FurnitureError(fid, path, f"{what} {text!r} is not finite")
    return vals


def _local_pose(el: ET.Element, fid: str, path: Path, degrees: bool) -> np.ndarray:
    """Pose of an element relative to its parent body (pos + quat | euler | axisangle)."""
    pos = _floats(el.get("pos"), 3, f"{el.tag} pos", fid, path)
    p = np.eye(4)
    if pos is not None:
        p[:3, 3] = pos
    quat = _floats(el.get("quat"), 4, f"{el.tag} quat", fid, path)
    euler = _floats(el.get("euler"), 3, f"{el.tag} euler", fid, path)
    axisangle = _floats(el.get("axisangle"), 4, f"{el.tag} axisangle", fid, path)
    if quat is not None:
        if np.linalg.norm(quat) < 1e-12:
            raise FurnitureError(fid, path, f"{el.tag} {el.get('name')!r} has a zero quaternion")
        p[:3, :3] = geometry.quat_to_matrix(quat)
    elif euler is not None:

        p[:3, :3] = Rotation.from_euler("xyz", euler, degrees=degrees).as_matrix()
    elif axisangle is not None:

        axis, ang = axisangle[:3], axisangle[3]
        ang = np.deg2rad(ang) if degrees else ang
        p[:3, :3] = Rotation.from_rotvec(axis / np.linalg.norm(axis) * ang).as_matrix()
    return p


def _load_stl(path: Path, fid: str) -> tuple[np.ndarray, np.ndarray]:
    # lazy: trimesh is slow to import; only mesh work needs it
    import trimesh

    if not path.is_file():
        raise FurnitureError(fid, path, "mesh file is missing")
    try:
        # process=False: trimesh would silently drop NaN vertices; check first, merge after
        mesh = trimesh.load(
            path, file_type=path.suffix.lstrip(".").lower() or "stl", force="mesh", process=False
        )
    except Exception as exc:  # trimesh raises many types for corrupt files
        raise FurnitureError(fid, path, f"cannot read mesh: {exc}") from None
    if len(mesh.faces) == 0:
        raise FurnitureError(fid, path, "mesh has no triangles")
    if not np.isfinite(mesh.vertices).all():
        raise FurnitureError(fid, path, "mesh has NaN or infinite vertices")
    mesh.merge_vertices()
    v = np.asarray(mesh.vertices, dtype=np.float64)
    f = np.asarray(mesh.faces, dtype=np.int64)
    return v, f


#: Geom types read as part geometry (MJCF's default type is sphere).
PRIMITIVES = ("box", "cylinder", "capsule", "sphere", "ellipsoid")
#: Sizes MJCF reads per primitive: (numbers needed, numbers needed with ``fromto``).
_SIZE_N = {"box": (3, 2), "cylinder": (2, 1), "capsule": (2, 1), "sphere": (1, 1),
           "ellipsoid": (3, 2)}


def _is_part_geom(g: ET.Element) -> bool:
    """Every visual geom of a body (other types than mesh and PRIMITIVES are refused later)."""
    return not (g.get("name") or "").startswith("noviz")


def primitive_mesh(g: ET.Element, fid: str, path: Path, degrees: bool):
    """Vertices and faces of a primitive geom in its body's frame.

    MJCF size semantics: ``box`` half-extents (x, y, z); ``cylinder`` and ``capsule``
    radius and half-length of the cylindrical part along the geom's z; ``sphere``
    radius; ``ellipsoid`` the three semi-axes. With ``fromto="x1 y1 z1 x2 y2 z2"``
    the geom's z axis runs from the first point to the second (half-length = half
    the distance, ``pos``/``quat`` ignored, as MuJoCo does) and only the other sizes
    are read.

    Returns
    -------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    """
    # lazy: trimesh is slow to import; only mesh work needs it
    import trimesh

    kind = g.get("type") or "sphere"
    name = g.get("name") or kind
    if kind not in PRIMITIVES:
        raise FurnitureError(fid, path, f"geom {name!r}: type {kind!r} is not supported")
    if g.get("size") is None:
        raise FurnitureError(fid, path, f"geom {name!r} ({kind}) needs a size")
    size = _floats(g.get("size"), len(g.get("size").split()), f"geom {name!r} size", fid, path)
    fromto = _floats(g.get("fromto"), 6, f"geom {name!r} fromto", fid, path)
    if fromto is not None and kind == "sphere":
        fromto = None  # MuJoCo ignores fromto on spheres
    need = _SIZE_N[kind][1 if fromto is not None else 0]
    if len(size) < need or not (size[:need] > 0).all():
        raise FurnitureError(
            fid, path, f"geom {name!r} ({kind}) needs {need} positive size value(s), "
            f"got {g.get('size')!r}")
    size = size[:need]
    if fromto is not None:
        a, b = fromto[:3], fromto[3:]
        half = float(np.linalg.norm(b - a)) / 2.0
        if half <= 0:
            raise FurnitureError(fid, path, f"geom {name!r}: fromto points coincide")
        pose = np.eye(4)
        pose[:3, :3] = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], (b - a) / (2 * half))[:3, :3]
        pose[:3, 3] = (a + b) / 2.0
        size = np.append(size, half)
    else:
        pose = _local_pose(g, fid, path, degrees)
    if kind == "box":
        mesh = trimesh.creation.box(extents=2.0 * size)
    elif kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=32)
    elif kind == "capsule":
        mesh = trimesh.creation.capsule(height=2.0 * size[1], radius=size[0], count=[32, 32])
    else:  # sphere, ellipsoid: a unit icosphere scaled per axis
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        mesh.apply_scale(np.broadcast_to(size, 3) if kind == "ellipsoid" else size[0])
    v = geometry.transform_points(pose, np.asarray(mesh.vertices, dtype=np.float64))
    return v, np.asarray(mesh.faces, dtype=np.int64)


def parse_site(name: str, part: int, frame: np.ndarray) -> Site | None:
    """A :class:`Site` from an XML site name, or ``None`` for sites that are neither."""
    if _CONN_RE.search(name) and "," in name:
        tokens = name.split(",")
        label, middle, last = tokens[0], tokens[1:-1], tokens[-1]
        if label.count("-") != 1:
            return None
        role, partner = label.split("-")
        angles = tuple(float(t) for t in middle if t.strip() != "") or None
        idx = _CONN_RE.search(last).group(1)
        return Site(
            part,
            name,
            CONNECTOR,
            role,
            partner,
            frame,
            angles,
            int(idx) if idx not in ("", "-") else 0,
        )
    m = _LANDMARK_RE.search(name)
    if m:
        kind, num = m.group(1), m.group(2)
        return Site(part, name, LANDMARK, "", "", frame, None, int(num or 0), kind + num)
    return None


def load(xml_path: str | Path, furniture_id: str | None = None) -> Furniture:
    """Load one IKEA-env furniture in its assembled configuration.

    Parameters
    ----------
    xml_path : path to ``<id>.xml``; meshes are resolved against the compiler's
        ``meshdir`` or the XML's folder.
    furniture_id : defaults to the file stem.

    Raises
    ------
    FurnitureError
        Unparsable XML, missing or broken meshes, bad numbers, unknown bodies in
        welds, sites without a partner label, fewer than two parts.
    """
    path = Path(xml_path)
    fid = furniture_id or path.stem
    if not path.is_file():
        raise FurnitureError(fid, path, "XML file is missing")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise FurnitureError(fid, path, f"cannot parse XML: {exc}") from None
    compiler = root.find("compiler")
    degrees = compiler is None or compiler.get("angle", "degree") != "radian"
    meshdir = path.parent / (compiler.get("meshdir", "") if compiler is not None else "")
    files = {path.name: sha256_file(path)}

    meshes: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for m in root.iter("mesh"):
        if m.get("file") is None:
            continue
        name = m.get("name") or Path(m.get("file")).stem
        mpath = meshdir / m.get("file")
        v, f = _load_stl(mpath, fid)
        scale = _floats(m.get("scale"), 3, "mesh scale", fid, path)
        if scale is not None:
            v = v * scale
            if np.prod(scale) < 0:  # a mirroring scale flips the winding
                f = f[:, ::-1]
        meshes[name] = (v, f)
        files[
            str(mpath.relative_to(path.parent)) if mpath.is_relative_to(path.parent) else mpath.name
        ] = sha256_file(mpath)

    world = root.find("worldbody")
    if world is None:
        raise FurnitureError(fid, path, "no <worldbody>")
    parts: list[Part] = []
    sites: list[Site] = []
    body_part: dict[str, int] = {}

    def visit(body: ET.Element, parent_pose: np.ndarray) -> None:
        bpose = parent_pose @ _local_pose(body, fid, path, degrees)
        name = body.get("name") or f"body{len(body_part)}"
        geoms = [g for g in body.findall("geom") if _is_part_geom(g)]
        if geoms:
            vs, fs, offset = [], [], 0
            for g in geoms:
                if (g.get("type") or ("mesh" if g.get("mesh") else "sphere")) != "mesh":
                    v, f = primitive_mesh(g, fid, path, degrees)
                else:
                    mname = g.get("mesh")
                    if mname not in meshes:
                        raise FurnitureError(
                            fid, path, f"geom in body {name!r} names unknown mesh {mname!r}"
                        )
                    v, f = meshes[mname]
                    v = geometry.transform_points(_local_pose(g, fid, path, degrees), v)
                vs.append(v)
                fs.append(f + offset)
                offset += len(v)
            idx = len(parts)
            parts.append(Part(idx, name, np.concatenate(vs), np.concatenate(fs), bpose))
            body_part[name] = idx
            for s in body.findall("site"):
                site = parse_site(s.get("name") or "", idx, _local_pose(s, fid, path, degrees))
                if site is not None:
                    sites.append(site)
        for child in body.findall("body"):
            visit(child, bpose)

    for body in world.findall("body"):
        visit(body, np.eye(4))

    welds = set()
    for w in root.iter("weld"):
        b1, b2 = w.get("body1"), w.get("body2")
        for b in (b1, b2):
            if b not in body_part:
                raise FurnitureError(fid, path, f"weld names body {b!r}, which is not a part")
        i, j = body_part[b1], body_part[b2]
        if i != j:
            welds.add((min(i, j), max(i, j)))
    welds = tuple(sorted(welds))

    tokens = fid.split("_")
    cls = tokens[0] if len(tokens) > 1 else "furniture"
    family = tokens[1] if len(tokens) > 2 else fid
    seed = choose_seed(parts, welds) if parts else 0
    f = Furniture(
        id=fid,
        family=family,
        cls=cls,
        parts=parts,
        sites=sites,
        welds=welds,
        seed=seed,
        source=str(path),
        license=LICENSE,
        source_files=files,
    )
    f.validate()
    return f
