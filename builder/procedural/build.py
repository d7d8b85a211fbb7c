"""The furniture builder :class:`_Build`: collects parts, connector pairs and welds while
a design runs, then makes the validated :class:`builder.furniture.Furniture`.

:meth:`_Build.join` writes one connector pair per weld (see the package docstring for
the site conventions); :data:`_SQUARE` and :data:`_FLIP` are the allowed-angle sets
most joints use.
"""

from __future__ import annotations

import numpy as np

from builder import geometry
from builder.furniture import CONNECTOR, LANDMARK, Furniture, Part, Site, choose_seed
from builder.procedural.draws import _pick
from builder.procedural.mesh import Mesh, _bar, _translate

LICENSE = "CC0-1.0 (generated)"


FAMILY = "proc"


_SQUARE = (0.0, 90.0, 180.0, 270.0)


_FLIP = (0.0, 180.0)


class _Build:
    """Collects parts, connector pairs and welds, then makes the :class:`Furniture`."""

    def __init__(self, fid: str, cls: str, site_rng: np.random.Generator):
        self.fid, self.cls = fid, cls
        self.parts: list[Part] = []
        self.conns: list[Site] = []
        self.welds: set[tuple[int, int]] = set()
        self._theta: dict[tuple[str, str], float] = {}
        self._site_rng = site_rng
        self.variant: dict[str, object] = {}

    def add(self, role: str, mesh: Mesh, target: np.ndarray) -> int:
        i = len(self.parts)
        v, f = mesh
        self.parts.append(
            Part(
                i,
                f"{i}_{role}",
                np.ascontiguousarray(v, dtype=np.float64),
                np.ascontiguousarray(f, dtype=np.int64),
                np.asarray(target, dtype=np.float64),
            )
        )
        return i

    def add_world(self, role: str, mesh: Mesh) -> int:
        """A part given in assembled coordinates; its frame is world-aligned at its bbox centre."""
        v = mesh[0]
        c = (v.min(axis=0) + v.max(axis=0)) / 2
        return self.add(role, (v - c, mesh[1]), _translate(*c))

    def add_bar(self, role: str, axis: str, lo, hi) -> int:
        mesh, pose = _bar(axis, lo, hi)
        return self.add(role, mesh, pose)

    def join(self, child: int, parent: int, point, z, child_role: str, parent_role: str, angles):
        """Join ``child`` to ``parent`` at world ``point``; ``z`` leaves the child into the parent.

        The child's site keeps the child's local x axis (projected) as its forward
        axis, so identical parts get identical sites; the parent's site is turned
        by the label pair's angle offset, one of ``angles`` (``None``: any).
        """
        z = np.asarray(z, dtype=np.float64)
        z = z / np.linalg.norm(z)
        tc = self.parts[child].target
        x = tc[:3, 0] if abs(tc[:3, 0] @ z) < 0.9 else tc[:3, 1]
        x = x - (x @ z) * z
        x /= np.linalg.norm(x)
        world = np.eye(4)
        world[:3, 0], world[:3, 1], world[:3, 2] = x, np.cross(z, x), z
        world[:3, 3] = point
        key = (child_role, parent_role)
        if key not in self._theta:
            self._theta[key] = float(_pick(self._site_rng, angles or _SQUARE))
        theta = self._theta[key]
        n = len(self.conns) // 2 + 1
        ang = "" if angles is None else ",".join(f"{a:g}" for a in angles) + ","
        s_child = geometry.invert(tc) @ world
        s_parent = geometry.invert(self.parts[parent].target) @ world @ geometry.rot_z(-theta)
        for part, frame, role, partner in (
            (child, s_child, child_role, parent_role),
            (parent, s_parent, parent_role, child_role),
        ):
            self.conns.append(
                Site(
                    part,
                    f"{role}-{partner},{ang}conn_site{n}",
                    CONNECTOR,
                    role,
                    partner,
                    frame,
                    None if angles is None else tuple(float(a) for a in angles),
                    n,
                )
            )
        self.welds.add((min(child, parent), max(child, parent)))

    def furniture(self, design: str, index: int, seed: int) -> Furniture:
        sites = list(self.conns)
        for p in self.parts:
            lo, hi = p.vertices.min(axis=0), p.vertices.max(axis=0)
            c = (lo + hi) / 2
            marks = [("top", 0, (c[0], c[1], hi[2])), ("bottom", 0, (c[0], c[1], lo[2]))]
            for k, zz in enumerate((lo[2], hi[2])):
                for m, (xx, yy) in enumerate(
                    ((hi[0], hi[1]), (hi[0], lo[1]), (lo[0], hi[1]), (lo[0], lo[1]))
                ):
                    marks.append(("corner", 4 * k + m + 1, (xx, yy, zz)))
            for kind, num, pos in marks:
                frame = np.eye(4)
                frame[:3, 3] = pos
                name = f"{kind}{num or ''}"
                site_name = f"{p.name}_{kind}_site{num or ''}"
                sites.append(Site(p.index, site_name, LANDMARK, "", "", frame, None, num, name))
        welds = tuple(sorted(self.welds))
        query = "&".join(f"{k}={v}" for k, v in self.variant.items())
        query = (query + "&" if query else "") + f"index={index}&seed={seed}"
        f = Furniture(
            id=self.fid,
            family=FAMILY,
            cls=self.cls,
            parts=self.parts,
            sites=sites,
            welds=welds,
            seed=choose_seed(self.parts, welds),
            source=f"procedural:{self.cls}/{design}?{query}",
            license=LICENSE,
        )
        f.validate()
        return f
