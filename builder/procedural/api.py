"""Public API of the generator: ids, the design an index uses, generation, loading by
id, and the interpenetration check used by the tests.
"""

from __future__ import annotations

import numpy as np

from builder import geometry, sample
from builder.errors import ConfigError
from builder.furniture import Furniture
from builder.procedural import designs as _designs  # noqa: F401  (registers every design)
from builder.procedural.build import FAMILY, _Build
from builder.procedural.registry import DESIGNS, check_class, maker
from builder.proximity import SurfaceQuery

#: Bumped whenever the same (class, index, seed) would give different geometry or sites,
#: so a dataset version can record which generator made its furniture.
GENERATOR_VERSION = 1


def procedural_id(cls: str, index: int) -> str:
    """``<class>_proc_<nnnn>``, e.g. ``table_proc_0007``."""
    check_class(cls)
    if index < 0:
        raise ConfigError(f"procedural furniture index must be >= 0, got {index}")
    return f"{cls}_{FAMILY}_{index:04d}"


def procedural_ids(cls: str, n: int) -> list[str]:
    """The first ``n`` procedural ids of a class."""
    return [procedural_id(cls, i) for i in range(n)]


def parse_id(furniture_id: str) -> tuple[str, int] | None:
    """``(class, index)`` of a procedural id, or ``None`` if it is not one."""
    tokens = furniture_id.split("_")
    if (
        len(tokens) != 3
        or tokens[1] != FAMILY
        or not tokens[2].isdigit()
        or tokens[0] not in DESIGNS
    ):
        return None
    return tokens[0], int(tokens[2])


def design_of(cls: str, index: int) -> str:
    """The design a class's ``index``-th furniture uses (designs cycle with the index)."""
    check_class(cls)
    designs = DESIGNS[cls]
    return designs[index % len(designs)]


def generate(cls: str, index: int, seed: int = 0) -> Furniture:
    """The ``index``-th procedural furniture of class ``cls`` for generator seed ``seed``.

    Deterministic: the same arguments give identical arrays (every draw comes from
    generators seeded by ``rng_for("procedural", seed, cls, index, purpose)``).

    Raises
    ------
    UnknownNameError
        ``cls`` is not one of :data:`CLASSES`.
    ConfigError
        ``index`` is negative.
    """
    fid = procedural_id(cls, index)
    design = design_of(cls, index)
    params = geometry.rng_for("procedural", seed, cls, index, "params")
    b = _Build(fid, cls, geometry.rng_for("procedural", seed, cls, index, "sites"))
    maker(cls, design)(b, params)
    return b.furniture(design, index, seed)


def generate_many(cls: str, n: int, seed: int = 0) -> list[Furniture]:
    """The first ``n`` procedural furniture of a class: ``generate(cls, i, seed)`` for ``i < n``."""
    if n < 0:
        raise ConfigError(f"number of procedural furniture must be >= 0, got {n}")
    return [generate(cls, i, seed) for i in range(n)]


def load(furniture_id: str, seed: int = 0) -> Furniture:
    """A procedural furniture by id (``table_proc_0007``)."""
    parsed = parse_id(furniture_id)
    if parsed is None:
        raise ConfigError(
            f"{furniture_id!r} is not a procedural furniture id (<class>_proc_<nnnn>)"
        )
    return generate(parsed[0], parsed[1], seed)


def max_penetration(f: Furniture, count: int = 2048) -> tuple[float, tuple[int, int] | None]:
    """Deepest point of one part inside another in the complete state.

    Samples ``count`` points on each part (area weighted, plus its vertices), moves
    them into every other part's frame, flags those inside it by ray parity
    (:meth:`SurfaceQuery.inside`) and measures their depth exactly (float64, trimesh):
    open3d's float32 distances are off by up to ~1 mm on the needle triangles that
    boolean unions leave, which would make touching parts look interpenetrating.

    Returns
    -------
    depth : float
        Metres; 0 when parts only touch.
    pair : (int, int) or None
        ``(sampled part, containing part)`` of the deepest point.
    """
    # lazy: trimesh is slow to import; only mesh work needs it
    import trimesh

    queries = [SurfaceQuery(p.vertices, p.faces) for p in f.parts]
    pts = []
    for p in f.parts:
        rng = geometry.rng_for("procedural-penetration", f.id, p.index)
        s, _ = sample.sample_surface(p.vertices, p.faces, count, rng)
        pts.append(geometry.transform_points(p.target, np.concatenate([s, p.vertices])))
    best, pair = 0.0, None
    for i in range(f.n_parts):
        for j, q in enumerate(f.parts):
            if i == j:
                continue
            local = geometry.transform_points(geometry.invert(q.target), pts[i])
            lo, hi = q.vertices.min(0) - 1e-6, q.vertices.max(0) + 1e-6
            local = local[np.all((local > lo) & (local < hi), axis=1)]
            if len(local):
                local = local[queries[j].inside(local)]
            if not len(local):
                continue
            mesh = trimesh.Trimesh(q.vertices, q.faces, process=False)
            depth = float(trimesh.proximity.closest_point(mesh, local)[1].max())
            if depth > best:
                best, pair = depth, (i, j)
    return best, pair
