"""The benchmark pairs of a build (``tables/pairs.parquet``): per drawn furniture,
balanced positives and negatives drawn from its own states and from the other
furniture of its class, the hard tier, and the difficulty tiers' mined pairs.

:func:`draw_negatives` is shared with the build units
(:mod:`builder.pair_difficulty`), which measure the difficulty of exactly the
negatives :func:`make_pairs` will draw (same generator, same pools).
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from builder import difficulty, schema
from builder.errors import DatasetError
from builder.geometry import rng_for
from builder.versions import FurnitureSpec, VersionConfig

NEGATIVE_KINDS = ("incomplete", "misassembled", "other_furniture")


def draw_negatives(
    rng: np.random.Generator, k: int, sizes: dict[str, int], n_views: int
) -> list[tuple[str, int, int]]:
    """The negatives of one drawn furniture: ``(kind, index in its pool, view index)``.

    ``k`` split evenly over :data:`NEGATIVE_KINDS` (:func:`_split_quota`), each kind's
    picks sorted, then one random view per negative. Both :func:`make_pairs` and the
    build unit (which measures the pairs' difficulty) call it, with the same generator.
    """
    quota = _split_quota(k, sizes)
    picks = []
    for kind in NEGATIVE_KINDS:
        if not quota[kind]:
            continue
        # other furniture are few: repeat them (each pair still shows another view)
        replace = kind == "other_furniture" and quota[kind] > sizes[kind]
        idx = rng.choice(sizes[kind], size=quota[kind], replace=replace)
        picks += [(kind, int(i)) for i in np.sort(idx)]
    return [(kind, i, int(rng.integers(n_views))) for kind, i in picks]


def _other_furniture(spec_id: str, cls: str, split: str, pool: list, key=lambda o: o) -> list:
    """Furniture of ``cls`` but ``spec_id``, sorted by id; those of ``split`` only if any."""
    others = sorted(
        (o for o in pool if key(o)["class"] == cls and key(o)["furniture_id"] != spec_id),
        key=lambda o: (key(o)["split"] != split, key(o)["furniture_id"]),
    )
    same_split = [o for o in others if key(o)["split"] == split]
    return same_split or others


def n_other_furniture(cfg: VersionConfig, spec: FurnitureSpec) -> int:
    """How many other furniture :func:`make_pairs` draws ``spec``'s negatives from."""
    pool = [{"class": f.cls, "furniture_id": f.id, "split": f.split} for f in cfg.furniture]
    return len(_other_furniture(spec.id, spec.cls, spec.split, pool))


class _ViewDrawings:
    """Views of the built dataset as :class:`builder.difficulty.PackedDrawing` (read once)."""

    def __init__(self, root: Path):
        self.root = root
        self._memo: dict[str, object] = {}
        self._chamfer: dict[tuple[str, str], float | None] = {}

    def chamfer(self, other: dict, drawn: str, ref_cloud: list | None) -> float | None:
        """Chamfer of ``other``'s complete cloud against ``ref_cloud`` (furniture
        ``drawn``'s), once per pair of furniture: other furniture repeat."""
        key = (other["furniture_id"], drawn)
        if key not in self._chamfer:
            oc = (other.get("difficulty") or {}).get("chamfer_cloud")
            self._chamfer[key] = (
                difficulty.chamfer(np.asarray(oc), np.asarray(ref_cloud))
                if oc and ref_cloud else None
            )
        return self._chamfer[key]

    def prefetch(self, paths, workers: int | None = None) -> None:
        """Read the views at ``paths`` not read yet, ``workers`` threads at once."""
        todo = sorted(set(paths) - self._memo.keys())
        workers = workers or os.cpu_count() or 1
        if workers == 1 or len(todo) < 2:
            for path in todo:
                self.get(path)
            return
        with ThreadPoolExecutor(workers) as pool:
            self._memo.update(zip(todo, pool.map(self._read, todo), strict=True))

    def get(self, path: str):
        if path not in self._memo:
            self._memo[path] = self._read(path)
        return self._memo[path]

    def _read(self, path: str):
        img = cv2.imread(str(self.root / path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise DatasetError(f"{self.root / path}: unreadable view")
        # packed: a version-2 build compares ~25,000 views (384 kB each unpacked)
        return difficulty.PackedDrawing.of(img)


def make_pairs(cfg: VersionConfig, records: list[dict], root: Path | None = None) -> list[dict]:
    """Balanced benchmark pairs per split, negatives stratified by kind, with tiers.

    For each drawn furniture F: K negatives split evenly over ``incomplete``,
    ``misassembled`` (F's states) and ``other_furniture`` (the complete state of
    another furniture of F's class, same split first), and K positives (F's
    complete state); each pair shows one of F's views, drawn at random. The hard
    tier keeps negatives that have every part placed (misassembled) or are another
    furniture, and whose cloud extent and spread are within ``hard_stat_tolerance``
    of F's complete cloud, plus as many positives.

    With ``cfg.tiers`` (1.1.0 on), every negative carries its difficulty
    (:mod:`builder.difficulty`; F's own states measured by the build unit, other
    furniture here from the two furniture's views under ``root``), the ``subtle`` and
    ``ambiguous`` flags (plus as many positives each), and the subtle negatives the
    unit mined follow the K (``mined``), with as many more positives.
    """
    ok = [r for r in records if "error" not in r]
    complete = {}
    for r in ok:
        c = next(s for s in r["states"] if s["kind"] == "complete")
        complete[r["furniture_id"]] = (r, c)
    tiers = cfg.tiers
    drawings = _ViewDrawings(root) if (tiers is not None and root is not None) else None
    view_at = {r["furniture_id"]: {v["azimuth"]: v for v in r["views"]} for r in ok}
    # first every furniture's draws, then its other furniture's views read at once (a
    # thread pool: PNG decoding and the masks' OpenCV calls release the GIL), then rows
    drawn = []
    for split in schema.SPLITS:
        for r in sorted((r for r in ok if r["split"] == split), key=lambda r: r["furniture_id"]):
            fid, cls = r["furniture_id"], r["class"]
            rng = rng_for(cfg.seed, "pairs", schema.split_seed_key(split), fid)
            k = cfg.pairs_per_furniture[split]
            others = _other_furniture(fid, cls, split, ok)
            pools = {
                "incomplete": [
                    (r, s) for s in r["states"] if s["kind"] == "incomplete" and not s.get("mined")
                ],
                "misassembled": [
                    (r, s)
                    for s in r["states"]
                    if s["kind"] == "misassembled" and not s.get("mined")
                ],
                "other_furniture": [complete[o["furniture_id"]] for o in others],
            }
            views = r["views"]
            sizes = {kind: len(v) for kind, v in pools.items()}
            negatives = [
                (kind, *pools[kind][i], views[v])
                for kind, i, v in draw_negatives(rng, k, sizes, len(views))
            ]
            drawn.append((split, r, rng, negatives))
    if drawings is not None:
        drawings.prefetch(
            path
            for _, _, _, negatives in drawn
            for kind, rec, _, v in negatives
            if kind == "other_furniture"
            for path in _other_paths(rec, view_at, v)
        )
    pairs = []
    tol = cfg.hard_stat_tolerance
    for split, r, rng, negatives in drawn:
        fid, cls = r["furniture_id"], r["class"]
        _, pos = complete[fid]
        views = r["views"]
        measured = (r.get("difficulty") or {}).get("pairs", {})
        ref_cloud = (r.get("difficulty") or {}).get("chamfer_cloud")
        diff = []
        for kind, rec, s, v in negatives:
            d = None
            if tiers is None:
                pass
            elif kind != "other_furniture":
                d = measured.get(f"{s['state_id']}|{v['view_id']}")
            else:
                d = _other_difficulty(drawings, rec, view_at, v, fid, ref_cloud)
            diff.append(d)
        mined = (r.get("difficulty") or {}).get("mined", []) if tiers is not None else []
        by_id = {s["state_id"]: s for s in r["states"]}
        view_by_id = {v["view_id"]: v for v in views}
        n_regular = len(negatives)
        for m in mined:
            negatives.append((m["kind"], r, by_id[m["state_id"]], view_by_id[m["view_id"]]))
            diff.append([m["outline_iou"], m["line_f1"], m["chamfer"]])
        pe, ps = pos["stats"]
        rows = []
        n_hard = [0, 0]  # among the K, among the mined
        n_subtle = n_ambiguous = 0
        for j, ((kind, rec, s, v), d) in enumerate(zip(negatives, diff, strict=True)):
            e, sp = s["stats"]
            full = kind == "other_furniture" or s["n_placed"] == rec["n_parts"]
            hard = bool(full and abs(e / pe - 1) <= tol and abs(sp / ps - 1) <= tol)
            n_hard[j >= n_regular] += hard
            subtle = bool(d is not None and tiers.subtle(d[0], d[1]))
            ambiguous = bool(d is not None and tiers.ambiguous(d[1]))
            n_subtle += subtle
            n_ambiguous += ambiguous
            rows.append(
                (f"{split}-{fid}-n{j:05d}", v, s["state_id"], rec["furniture_id"], 0, kind,
                 hard, d, subtle, ambiguous, j >= n_regular)
            )
        order = rng.permutation(len(views))
        for j in range(len(negatives)):
            v = views[int(order[j % len(views)])]
            # hard positives: the first of the K's and the first of the mined ones,
            # so the K's pairs are the same whether or not anything is mined
            hard = j < n_hard[0] if j < n_regular else j - n_regular < n_hard[1]
            rows.append(
                (f"{split}-{fid}-p{j:05d}", v, pos["state_id"], fid, 1, "positive", hard,
                 None, j < n_subtle, j < n_ambiguous, False)
            )
        for pid, v, sid, sfid, label, kind, hard, d, subtle, ambiguous, was_mined in rows:
            pairs.append(
                {
                    "pair_id": pid,
                    "split": split,
                    "furniture_id": fid,
                    "class": cls,
                    "view_id": v["view_id"],
                    "state_id": sid,
                    "state_furniture_id": sfid,
                    "label": label,
                    "negative_kind": kind,
                    "hard": hard,
                    "outline_iou": None if d is None else d[0],
                    "line_f1": None if d is None else d[1],
                    "chamfer": None if d is None else d[2],
                    "subtle": subtle,
                    "ambiguous": ambiguous,
                    "mined": was_mined,
                }
            )
    return sorted(pairs, key=lambda p: p["pair_id"])


def _other_paths(other: dict, view_at: dict, view: dict) -> tuple[str, ...]:
    """The two views :func:`_other_difficulty` compares (none if ``other`` has no view at
    ``view``'s azimuth)."""
    ov = view_at[other["furniture_id"]].get(view["azimuth"])
    return () if ov is None else (ov["path"], view["path"])


def _other_difficulty(
    drawings, other: dict, view_at: dict, view: dict, drawn: str, ref_cloud
) -> list | None:
    """``[outline_iou, line_f1, chamfer]`` of another furniture's complete state at
    ``view``'s azimuth (its own view there), or ``None`` if it has no view there."""

    paths = () if drawings is None else _other_paths(other, view_at, view)
    if not paths:
        return None
    o, lf = difficulty.compare_packed(*(drawings.get(path) for path in paths))
    return [o, lf, drawings.chamfer(other, drawn, ref_cloud)]


def _split_quota(k: int, sizes: dict[str, int]) -> dict[str, int]:
    """``k`` items split evenly over kinds, capped by what each has (other furniture repeat)."""
    caps = {kind: (k if kind == "other_furniture" and n else n) for kind, n in sizes.items()}
    quota = dict.fromkeys(sizes, 0)
    left = k
    open_kinds = [kind for kind in sizes if caps[kind] > 0]
    while left > 0 and open_kinds:
        share = max(1, left // len(open_kinds))
        for kind in list(open_kinds):
            take = min(share, caps[kind] - quota[kind], left)
            quota[kind] += take
            left -= take
            if quota[kind] >= caps[kind]:
                open_kinds.remove(kind)
            if left == 0:
                break
    return quota
