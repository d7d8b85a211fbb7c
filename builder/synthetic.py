"""Synthetic furniture of any part count, for measuring how the enumeration scales.

:func:`pegboard` builds a board (the seed part) with ``n_parts - 1`` pegs on its top
face in a grid, every peg welded to the board through its own connector. Pegs come in
two shapes (square and round, alternating), so interchangeable parts, wrong-angle and
wrong-site placements (a round peg in a square peg's hole) all occur, as in real
furniture with many dowels. The grid pitch stays at 6 cm whatever the count, so the
enumeration's tolerances (fractions of the furniture's size) still tell holes apart.
Used by ``python -m builder bench --stages scaling``; not part of any dataset version.
"""

from __future__ import annotations

import math

import numpy as np

from builder.furniture import CONNECTOR, LANDMARK, Furniture, Part, Site, choose_seed
from builder.geometry import pose

PITCH = 0.06  # metres between peg holes
PEG = 0.03  # peg side / diameter, metres
BOARD_T = 0.02  # board thickness, metres


def _part(index: int, name: str, mesh, target: np.ndarray) -> Part:
    return Part(index, name, np.asarray(mesh.vertices, float), np.asarray(mesh.faces), target)


def _landmarks(part: int, half: float) -> list[Site]:
    return [
        Site(part, f"{part}_top_site", LANDMARK, "", "", pose((0, 0, half)), None, 0, "top"),
        Site(part, f"{part}_bottom_site", LANDMARK, "", "", pose((0, 0, -half)), None, 0, "bottom"),
    ]


def pegboard(n_parts: int) -> Furniture:
    """A board and ``n_parts - 1`` pegs (square and round, alternating) in a grid.

    Parameters
    ----------
    n_parts : int
        At least 2.
    """
    # lazy: trimesh is slow to import; only mesh work needs it
    import trimesh

    if n_parts < 2:
        raise ValueError(f"a pegboard needs at least 2 parts, got {n_parts}")
    n_pegs = n_parts - 1
    cols = math.ceil(math.sqrt(n_pegs))
    rows = math.ceil(n_pegs / cols)
    w, d = cols * PITCH, rows * PITCH
    board = _part(0, "board", trimesh.creation.box((w, d, BOARD_T)), pose((0, 0, BOARD_T / 2)))
    parts, sites = [board], _landmarks(0, BOARD_T / 2)
    square = trimesh.creation.box((PEG, PEG, PEG))
    round_ = trimesh.creation.cylinder(radius=PEG / 2, height=PEG, sections=16)
    for k in range(n_pegs):
        x = (k % cols + 0.5) * PITCH - w / 2
        y = (k // cols + 0.5) * PITCH - d / 2
        mesh = square if k % 2 == 0 else round_
        i = k + 1
        parts.append(_part(i, f"peg{i}", mesh, pose((x, y, BOARD_T + PEG / 2))))
        sites.append(
            Site(0, f"board-peg,0,conn_site{i}", CONNECTOR, "board", "peg",
                 pose((x, y, BOARD_T / 2)), (0.0,), i)
        )
        sites.append(
            Site(i, "peg-board,0,conn_site1", CONNECTOR, "peg", "board",
                 pose((0, 0, -PEG / 2)), (0.0,), 1)
        )
        sites += _landmarks(i, PEG / 2)
    welds = tuple((0, i) for i in range(1, n_parts))
    return Furniture(
        f"pegboard_synthetic_{n_parts:04d}",
        "synthetic",
        "pegboard",
        parts,
        sites,
        welds,
        choose_seed(parts, welds),
        "synthetic",
        "CC0-1.0",
    )
