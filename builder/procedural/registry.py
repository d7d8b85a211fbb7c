"""The design registry: the furniture classes and, per class, its designs in cycle order.

A design is a maker ``maker(b, r)`` that adds one furniture's parts and joints to the
builder ``b`` (:class:`builder.procedural.build._Build`), drawing every dimension and
choice from the parameter generator ``r``; it is registered with ``@design(cls, name)``
in its family module under :mod:`builder.procedural.designs`.

Both orders are part of the dataset contract, since an id names ``(class, index)``:

- :data:`CLASSES` is stated here, once, in the order dataset versions list procedural
  furniture; no import order can change it;
- a class's designs are in registration order, which is their order in their family
  module (each class's designs live in one module); ``design_of(cls, index)`` cycles
  through them. Reordering or inserting a design changes what existing ids generate:
  bump ``GENERATOR_VERSION``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np

from builder.errors import UnknownNameError

if TYPE_CHECKING:
    from builder.procedural.build import _Build

Maker = Callable[["_Build", np.random.Generator], None]

#: Furniture classes, in the order dataset versions list their procedural furniture.
CLASSES: tuple[str, ...] = ("table", "chair", "bookcase", "stool", "bench", "desk", "cabinet")

_makers: dict[tuple[str, str], Maker] = {}
_designs: dict[str, tuple[str, ...]] = {cls: () for cls in CLASSES}

#: Designs of each class, in the order the index cycles through them (read-only view,
#: filled by :func:`design`).
DESIGNS: Mapping[str, tuple[str, ...]] = MappingProxyType(_designs)


def design(cls: str, name: str) -> Callable[[Maker], Maker]:
    """Register the decorated maker as design ``name`` of ``cls``, next in the class's cycle."""

    def register(maker: Maker) -> Maker:
        # programming errors in a design module, raised at import time
        if cls not in _designs:
            raise ValueError(f"@design({cls!r}, {name!r}): unknown class; add it to CLASSES")
        if (cls, name) in _makers:
            raise ValueError(f"@design({cls!r}, {name!r}): registered twice")
        _makers[cls, name] = maker
        _designs[cls] += (name,)
        return maker

    return register


def maker(cls: str, name: str) -> Maker:
    """The maker registered as design ``name`` of ``cls``."""
    return _makers[cls, name]


def check_class(cls: str) -> None:
    """Raise :class:`UnknownNameError` (with a suggestion) unless ``cls`` is a class."""
    if cls not in DESIGNS:
        raise UnknownNameError("furniture class", cls, CLASSES)
