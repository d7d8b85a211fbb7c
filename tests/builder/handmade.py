"""Small hand-made furniture whose assembly states are known by hand."""

from __future__ import annotations

import numpy as np
import trimesh

from builder.furniture import CONNECTOR, LANDMARK, Furniture, Part, Site, choose_seed
from builder.geometry import pose


def _part(index, name, mesh, target) -> Part:
    return Part(index, name, np.asarray(mesh.vertices, float), np.asarray(mesh.faces), target)


def _landmarks(part: int, half_height: float) -> list[Site]:
    return [
        Site(part, f"{part}_top_site", LANDMARK, "", "", pose((0, 0, half_height)), None, 0, "top"),
        Site(
            part,
            f"{part}_bottom_site",
            LANDMARK,
            "",
            "",
            pose((0, 0, -half_height)),
            None,
            0,
            "bottom",
        ),
    ]


def _conn(part, role, partner, position, angles, index=1) -> Site:
    name = f"{role}-{partner},{','.join(str(int(a)) for a in angles or ())},conn_site{index}"
    return Site(part, name, CONNECTOR, role, partner, pose(position), angles, index)


def make_table() -> Furniture:
    """A 1.0 x 0.6 top on four identical square 5 x 5 cm legs.

    By hand: the legs are interchangeable and turning one by 90 deg about its axis
    changes nothing, so the correct states are the 2^4 subsets of legs on the top
    (15 incomplete + 1 complete) and there is no wrong-angle state.
    """
    top = _part(0, "top", trimesh.creation.box((1.0, 0.6, 0.04)), pose((0, 0, 0.72)))
    parts, sites = [top], _landmarks(0, 0.02)
    corners = [(-0.45, -0.25), (-0.45, 0.25), (0.45, -0.25), (0.45, 0.25)]
    for i, (x, y) in enumerate(corners, start=1):
        parts.append(
            _part(i, f"leg{i}", trimesh.creation.box((0.05, 0.05, 0.7)), pose((x, y, 0.35)))
        )
        sites.append(_conn(0, "table", "leg", (x, y, -0.02), (0, 90, 180, 270), i))
        sites.append(_conn(i, "leg", "table", (0, 0, 0.35), (0, 90, 180, 270), 1))
        sites += _landmarks(i, 0.35)
    welds = tuple((0, i) for i in range(1, 5))
    return Furniture(
        "table_handmade_0001",
        "handmade",
        "table",
        parts,
        sites,
        welds,
        choose_seed(parts, welds),
        "handmade",
        "CC0-1.0",
    )


def _chiral_leg(side: float) -> trimesh.Trimesh:
    """A post with a foot pointing +x and a bump on the inner side (+y for side=+1).

    The left leg (side=+1) and the right leg (side=-1) are mirror images that no
    rotation maps onto each other.
    """
    post = trimesh.creation.box((0.04, 0.04, 0.45), transform=pose((0, 0, 0)))
    foot = trimesh.creation.box((0.12, 0.04, 0.03), transform=pose((0.06, 0, -0.21)))
    bump = trimesh.creation.box((0.02, 0.05, 0.05), transform=pose((0, -side * 0.04, 0.1)))
    return trimesh.util.concatenate([post, foot, bump])


def make_chair() -> Furniture:
    """A seat with a left and a right leg that are mirror images.

    By hand: the left leg in the right leg's place (through the seat's connector
    meant for the right leg: wrong site) is a misassembly, and so is the chair with
    both legs swapped.
    """
    seat = _part(0, "seat", trimesh.creation.box((0.4, 0.5, 0.04)), pose((0, 0, 0.47)))
    left = _part(1, "lleg", _chiral_leg(+1.0), pose((0, 0.2, 0.225)))
    right = _part(2, "rleg", _chiral_leg(-1.0), pose((0, -0.2, 0.225)))
    sites = _landmarks(0, 0.02) + _landmarks(1, 0.225) + _landmarks(2, 0.225)
    sites += [
        _conn(0, "seat", "lleg", (0, 0.2, -0.02), (0,), 1),
        _conn(0, "seat", "rleg", (0, -0.2, -0.02), (0,), 2),
        _conn(1, "lleg", "seat", (0, 0, 0.225), (0,), 1),
        _conn(2, "rleg", "seat", (0, 0, 0.225), (0,), 1),
    ]
    welds = ((0, 1), (0, 2))
    return Furniture(
        "chair_handmade_0001",
        "handmade",
        "chair",
        [seat, left, right],
        sites,
        welds,
        0,
        "handmade",
        "CC0-1.0",
    )


def make_bookcase() -> Furniture:
    """An open-front box (sides, top, bottom, back panel) with one inner shelf.

    The front faces +x (azimuth 0 looks into it); the back panel closes -x. By hand:
    the shelf lies inside the box, so without it the outline is the same from any
    azimuth; from the front its edges show through the open front, from behind the
    back panel, sides, top and bottom hide it completely.
    """
    w, d, h, t = 1.2, 0.4, 0.6, 0.02  # width (y), depth (x), height (z), board thickness
    boxes = [
        ("side_left", (d, t, h), (0.0, -(w - t) / 2, h / 2)),
        ("side_right", (d, t, h), (0.0, (w - t) / 2, h / 2)),
        ("bottom", (d, w - 2 * t, t), (0.0, 0.0, t / 2)),
        ("top", (d, w - 2 * t, t), (0.0, 0.0, h - t / 2)),
        ("back", (t, w - 2 * t, h - 2 * t), (-(d - t) / 2, 0.0, h / 2)),
        ("shelf", (d - t, w - 2 * t, 2 * t), (t / 2, 0.0, h / 2)),
    ]
    parts = [
        _part(i, name, trimesh.creation.box(size), pose(at))
        for i, (name, size, at) in enumerate(boxes)
    ]
    sites: list[Site] = []
    welds = tuple((0, i) for i in range(1, len(parts)))
    return Furniture(
        "bookcase_handmade_0001", "handmade", "bookcase", parts, sites, welds, 0,
        "handmade", "CC0-1.0",
    )
