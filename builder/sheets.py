"""Contact sheets of procedural furniture, so a person can judge the generator's variety:
one line-drawing tile per furniture, one sheet (PNG) per class.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import track

from builder import procedural, render
from builder.errors import ConfigError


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
