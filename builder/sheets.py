"""Contact sheets for people: line-drawing tiles on one image.

- :func:`furniture_sheet`: one furniture at several azimuths, then its complete state and a
  few negatives (the ``sheet FURNITURE_ID`` command);
- :func:`class_sheet` / :func:`write_class_sheets`: a class's procedural furniture, one tile
  each, so a person can judge the generator's variety (``sheet --class``,
  ``procedural --sheet``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import track

from builder import procedural, render, states
from builder.camera import Camera
from builder.errors import ConfigError
from builder.furniture import Furniture
from builder.states import COMPLETE, INCOMPLETE, MISASSEMBLED


def sheet_states(furniture: Furniture, n_negatives: int = 3) -> list[states.AssemblyState]:
    """The complete state and a few negatives, chosen deterministically."""
    enumerated = sorted(states.enumerate_states(furniture).states, key=lambda s: s.id)
    complete = [s for s in enumerated if s.kind == COMPLETE][:1]
    incomplete = sorted(
        (s for s in enumerated if s.kind == INCOMPLETE), key=lambda s: (-s.n_placed, s.id)
    )[:1]
    mis = [s for s in enumerated if s.kind == MISASSEMBLED]
    step = max(1, len(mis) // max(1, n_negatives - len(incomplete)))
    return complete + incomplete + mis[::step][: n_negatives - len(incomplete)]


def furniture_sheet(f: Furniture, azimuths, size: int) -> np.ndarray:
    """One furniture at each of ``azimuths`` (rows of four), then a row of its
    :func:`sheet_states` drawn at the first azimuth.

    Returns
    -------
    sheet : (h, w) uint8
    """
    r = render.LineRenderer.from_furniture(f)
    tiles = [(r.render(Camera(float(a), size=size)), f"azimuth {a}") for a in azimuths]
    rows = [tiles[i : i + 4] for i in range(0, len(tiles), 4)]
    state_tiles = []
    for s in sheet_states(f):
        img = render.LineRenderer.from_furniture(f, s.pose_map()).render(
            Camera(float(azimuths[0]), size=size)
        )
        state_tiles.append((img, f"{s.kind}: {s.id.removeprefix(f.id + '-')}"))
    rows += [state_tiles[i : i + 4] for i in range(0, len(state_tiles), 4)]
    return render.contact_sheet(rows, title=f"{f.id} ({f.cls}, {f.n_parts} parts)")


def class_sheet(
    cls: str,
    n: int = 24,
    seed: int = 0,
    cols: int = 6,
    size: int = 192,
    azimuth: float = 300.0,
    start: int = 0,
) -> np.ndarray:
    """A contact sheet of ``n`` procedural furniture of a class, so a person can judge variety.

    Each tile is the manual-style line drawing (:func:`builder.render.render_furniture`)
    at ``azimuth`` (default: front three-quarter view; generated fronts face -y),
    labelled with the index, design and part count.

    Returns
    -------
    sheet : (h, w) uint8
    """
    procedural.check_class(cls)
    if n < 1 or cols < 1:
        raise ConfigError(f"a contact sheet needs n >= 1 and cols >= 1, got n={n}, cols={cols}")
    tiles = []
    progress = {"description": f"drawing {cls}", "transient": True, "console": Console(stderr=True)}
    for i in track(range(start, start + n), **progress):
        f = procedural.generate(cls, i, seed)
        label = f"{i:04d} {procedural.design_of(cls, i)} {f.n_parts}p"
        tiles.append((render.render_furniture(f, azimuth, size=size), label))
    rows = [tiles[k : k + cols] for k in range(0, len(tiles), cols)]
    title = f"procedural {cls}: {n} furniture from index {start}, seed {seed}, azimuth {azimuth:g}"
    return render.contact_sheet(rows, title=title)


def write_class_sheets(out_dir, classes=procedural.CLASSES, **kwargs) -> list:
    """Write ``<out_dir>/<class>.png`` for each class (atomically); returns the paths."""
    paths = []
    for cls in classes:
        path = Path(out_dir) / f"{cls}.png"
        render.write_png(path, np.ascontiguousarray(class_sheet(cls, **kwargs)))
        paths.append(path)
    return paths
