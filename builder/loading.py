"""One way to get a :class:`builder.furniture.Furniture` from an id.

Procedural ids (``table_proc_0007``) are generated; any other id is read from the IKEA
assets (``--assets`` / ``ASSEMBLY2D_ASSETS`` / the cache, see :mod:`builder.assets`).
The dataset build reads through :func:`load_furniture` with ``verify_pinned=True`` so
a dataset is never built from an IKEA file other than the pinned upstream one.
"""

from __future__ import annotations

from pathlib import Path

from builder import assets as assets_mod
from builder import ikea, procedural
from builder.errors import AssetError


def load_furniture(
    furniture_id: str, assets: str | Path | None = None, *, seed: int = 0,
    verify_pinned: bool = False,
):
    """A furniture by id.

    Parameters
    ----------
    furniture_id : str
        A procedural id (``<class>_proc_<k>``) or an IKEA model's id (``chair_ivar_0668``).
    assets : str or Path, optional
        Folder of the IKEA models (default: ``ASSEMBLY2D_ASSETS``, then the cache).
    seed : int
        Version seed of procedural furniture.
    verify_pinned : bool
        Refuse IKEA files whose sha256 differs from the pinned upstream file.
    """
    if procedural.parse_id(furniture_id) is not None:
        return procedural.load(furniture_id, seed=seed)
    f = ikea.load(assets_mod.xml_path(furniture_id, None if assets is None else str(assets)),
                  furniture_id)
    if verify_pinned:
        pinned = assets_mod.pinned_files()
        for name, digest in sorted(f.source_files.items()):
            want = pinned.get(name)
            if want is not None and want != digest:
                raise AssetError(
                    f"{Path(f.source).parent / name}: checksum mismatch (expected sha256 "
                    f"{want}, got {digest}); this is not the pinned upstream file"
                )
    return f
