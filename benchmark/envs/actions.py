"""The action list of an assembly environment: one :class:`ActionSpec` per attach."""

from __future__ import annotations

from dataclasses import dataclass

from builder.errors import Assembly2DError


class InvalidActionError(Assembly2DError, TypeError):
    """An action that is not an integer at all (out-of-range integers get a penalty)."""


@dataclass(frozen=True)
class ActionSpec:
    """One entry of a furniture's fixed action list: attach ``part`` onto ``to``.

    ``site_to``/``site_part`` index ``Furniture.sites`` (``-1``: along a weld pair
    without mating connectors, at the assembled relative pose); ``angle`` in degrees
    about the site's up axis; ``flip_*``: the site frame turned upside down (face
    landmarks); ``option`` is the attach option's own label (``correct`` = a mating
    connector pair; which slot it reaches, if any, depends on the state).
    """

    index: int
    to: int
    part: int
    site_to: int
    site_part: int
    angle: float
    flip_to: bool
    flip_part: bool
    option: str

    def describe(self, furniture) -> dict:
        def site(i):
            return "weld" if i < 0 else furniture.sites[i].name

        return {
            "index": self.index, "to": self.to, "to_name": furniture.parts[self.to].name,
            "part": self.part, "part_name": furniture.parts[self.part].name,
            "site_to": site(self.site_to), "site_part": site(self.site_part),
            "angle": self.angle, "flip_to": self.flip_to, "flip_part": self.flip_part,
            "option": self.option,
        }
