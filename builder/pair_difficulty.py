"""The build unit's part of the difficulty tiers: mine subtle negatives, measure pairs.

A unit (one furniture F, :func:`builder.pipeline.run_unit`) knows F's meshes, so it
measures what needs them (:mod:`builder.difficulty`):

- the pairs' own negatives of F (incomplete and misassembled states): the unit draws
  them exactly as :func:`builder.pairs.make_pairs` will (same generator, same
  pools, :func:`builder.pairs.draw_negatives`), renders each state at its pair's
  azimuth and compares it with F's view there;
- subtle negatives mined on purpose from every enumerated state of F (those the cap
  dropped included) at several of F's views (:func:`builder.difficulty.mine_subtle`);
  mined states the cap dropped are added to F's states.

``other_furniture`` negatives are measured by :func:`builder.pairs.make_pairs`
from the two furniture's views (their complete states are drawn there already).
"""

from __future__ import annotations

import numpy as np

from builder import difficulty, pairs, schema
from builder.geometry import rng_for


class UnitTiers:
    """Mining and measurement for one furniture's unit.

    Parameters
    ----------
    cfg : VersionConfig
    spec : FurnitureSpec
    furniture : Furniture
    enumeration : Enumeration
    views : list of dict
        The unit's views (``view_id``, ``azimuth``), in order.
    images : list of (s, s) uint8
        The complete state's drawing of each view.
    """

    def __init__(self, cfg, spec, furniture, enumeration, views, images):

        self.cfg, self.spec, self.f, self.e = cfg, spec, furniture, enumeration
        self.views, self.images = views, images
        self.azimuths = [float(v["azimuth"]) for v in views]
        self.drawer = difficulty.StateDrawer(
            furniture, cfg.view_size, cfg.render_merge_faces, cfg.render_world_parts
        )
        self._ref: dict[int, difficulty.Drawing] = {}
        # the pairs' own negatives, drawn as make_pairs draws them
        pools = {
            kind: [s for s in enumeration.states if s.kind == kind]
            for kind in ("incomplete", "misassembled")
        }
        sizes = {**{k: len(v) for k, v in pools.items()},
                 "other_furniture": pairs.n_other_furniture(cfg, spec)}
        rng = rng_for(cfg.seed, "pairs", schema.split_seed_key(spec.split), furniture.id)
        k = cfg.pairs_per_furniture[spec.split]
        self.own = [
            (pools[kind][i], v)
            for kind, i, v in pairs.draw_negatives(rng, k, sizes, len(views))
            if kind in pools
        ]
        self.mined: list[tuple] = []

    def reference(self, v: int) -> difficulty.Drawing:
        if v not in self._ref:
            self._ref[v] = difficulty.Drawing.of(self.images[v])
        return self._ref[v]

    def mine(self) -> list:
        """Mine the subtle negatives; returns the mined states the cap did not keep."""
        quota = int(self.cfg.mined_subtle_per_furniture.get(self.spec.split, 0))
        if quota <= 0:
            return []
        e = self.e
        states: dict[int, object] = {}

        def state(i: int):
            if i not in states:
                states[i] = e.pool[i].node.to_state(e.space)
            return states[i]

        complete = e.complete.pose_map()
        cheap = _Lazy(lambda v: self.drawer.cheap_outline(complete, self.azimuths[v]))
        refs = _Lazy(self.reference)
        found = difficulty.mine_subtle(
            # a tried state's poses only: most tried states are not kept
            self.drawer, e.pool, lambda i: e.pool[i].node.pose_map(e.space), self.azimuths,
            refs, cheap,
            quota=quota, tiers=self.cfg.tiers,
            rng=rng_for(self.cfg.seed, "mine-subtle", schema.split_seed_key(self.spec.split),
                        self.f.id),
            max_candidates=self.cfg.mine_candidates_per_subtle[self.spec.split] * quota,
            azimuths_per_state=self.cfg.mine_azimuths_per_state,
            views_per_state=self.cfg.mine_views_per_state,
            stop_after=self.cfg.mine_stop_after, min_rate=self.cfg.mine_min_rate,
            cheap_slack=self.cfg.mine_cheap_slack,
        )
        regular = {(s.id, v) for s, v in self.own}
        kept = {s.id: s for s in e.states}
        extra: dict[str, object] = {}
        for m in found:
            s = state(m.pool_index)
            if (s.id, m.view_index) in regular:
                continue  # already a pair of the quota: keep pairs distinct
            s = kept.get(s.id, s)
            if s.id not in kept:
                extra.setdefault(s.id, s)
            self.mined.append((s, m.view_index, m.outline_iou, m.line_f1))
        return list(extra.values())

    def measure(self, clouds: dict) -> dict:
        """Difficulty of the own and mined negatives (needs every state's cloud).

        Returns
        -------
        record : dict
            ``pairs``: ``"<state_id>|<view_id>" -> [outline_iou, line_f1, chamfer]``;
            ``mined``: ``[{state_id, kind, view_id, outline_iou, line_f1, chamfer}]``;
            ``chamfer_cloud``: the first :data:`~builder.difficulty.CHAMFER_POINTS` of
            the complete cloud, ``(k, 3)`` as lists (other furniture are measured
            against it).
        """
        ref_cloud = clouds[self.e.complete.id][0]
        to_complete = difficulty.ChamferReference(ref_cloud)
        cham: dict[str, float] = {}

        def chamfer(sid: str) -> float:
            if sid not in cham:
                cham[sid] = to_complete(clouds[sid][0])
            return cham[sid]

        pairs = {}
        by_state: dict[str, list] = {}
        for s, v in self.own:
            by_state.setdefault(s.id, [s, []])[1].append(v)
        for sid in sorted(by_state):
            s, vs = by_state[sid]
            renderer = self.drawer.renderer(s.pose_map())
            for v in sorted(set(vs)):
                img = renderer.render(self.drawer.camera(self.azimuths[v], self.cfg.view_size))
                o, lf = difficulty.compare(img, self.reference(v))
                pairs[f"{sid}|{self.views[v]['view_id']}"] = [o, lf, chamfer(sid)]
        mined = [
            {"state_id": s.id, "kind": s.kind, "view_id": self.views[v]["view_id"],
             "outline_iou": o, "line_f1": lf, "chamfer": chamfer(s.id)}
            for s, v, o, lf in self.mined
        ]
        pts = np.asarray(ref_cloud, dtype=np.float64)[: difficulty.CHAMFER_POINTS]
        return {"pairs": pairs, "mined": mined, "chamfer_cloud": np.round(pts, 6).tolist()}


class _Lazy(dict):
    """A dict that computes a missing key's value once."""

    def __init__(self, make):
        super().__init__()
        self._make = make

    def __missing__(self, key):
        value = self[key] = self._make(key)
        return value
