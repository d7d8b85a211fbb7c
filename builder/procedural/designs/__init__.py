"""The designs, one module per family; importing this package registers them all.

Each class's designs live in one module and register (``@design``) in source order,
which is the order ``design_of`` cycles through (see :mod:`builder.procedural.registry`).
"""

from builder.procedural.designs import chairs, desks, seating, storage, tables

__all__ = ["chairs", "desks", "seating", "storage", "tables"]
