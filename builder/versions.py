"""Dataset versions: frozen configs with release notes, resolved like TFDS.

``--version 1`` resolves to the newest ``1.x.y``. PATCH: same data, other
serialization or metadata; MINOR: existing records unchanged, new ones added;
MAJOR: data changed.
"""

from __future__ import annotations

import dataclasses
import dataclasses as dc
from dataclasses import dataclass, field

from builder import procedural, schema
from builder.difficulty import CHEAP_SLACK, Tiers
from builder.errors import ConfigError, UnknownNameError
from builder.states import EnumerationConfig


@dataclass(frozen=True)
class FurnitureSpec:
    id: str
    cls: str
    split: str
    source: str = "ikea"  # ikea | procedural


@dataclass(frozen=True)
class VersionConfig:
    """Everything that decides a version's bytes."""

    version: str
    release_date: str
    release_notes: str
    furniture: tuple[FurnitureSpec, ...]
    seed: int = 1
    n_points: int = 2048
    view_size: int = 256
    view_step: int = 1  # degrees between azimuths
    enumeration: EnumerationConfig = field(default_factory=EnumerationConfig)
    #: enumeration of generated furniture (None: the same as ``enumeration``)
    enumeration_procedural: EnumerationConfig | None = None
    #: negatives per drawn furniture in the benchmark pairs (positives match them)
    pairs_per_furniture: dict = field(
        default_factory=lambda: {"train": 1000, "val": 250, "test": 250}
    )
    hard_stat_tolerance: float = 0.15  # hard tier: extent and spread within this ratio
    #: tiers by difficulty (builder.difficulty); None: no difficulty columns (1.0.0)
    tiers: Tiers | None = field(default_factory=Tiers)
    #: subtle negatives mined per drawn furniture beyond the pairs above (+ as many positives)
    mined_subtle_per_furniture: dict = field(
        default_factory=lambda: {"train": 50, "val": 50, "test": 150}
    )
    #: mining effort per drawn furniture, by split: states tried per subtle negative
    #: wanted; and random views tried per state
    mine_candidates_per_subtle: dict = field(
        default_factory=lambda: {"train": 4, "val": 4, "test": 6}
    )
    mine_azimuths_per_state: int = 4
    #: subtle views kept per mined state at most
    mine_views_per_state: int = 3
    #: mining gives up on a furniture once this many states were tried (0: never) and
    #: fewer than ``mine_min_rate`` subtle negatives per state tried were found
    mine_stop_after: int = 0
    mine_min_rate: float = 0.0
    #: a tried state's view gets its full drawing when its cheap outline IoU reaches the
    #: subtle outline threshold minus this (:data:`builder.difficulty.CHEAP_SLACK` up to
    #: 1.3.0 and 2.3.0)
    mine_cheap_slack: float = CHEAP_SLACK
    #: drawings of posed states (the tiers' measures and mining) come from one Embree
    #: scene of the state's triangles when it has at most this many, else from one scene
    #: per part (0, up to 1.1.0 and 2.1.0: always per part). The two agree up to float32
    #: rounding of grazing rays, so a version fixes it (builder.render.LineRenderer.posed).
    render_merge_faces: int = 0
    #: those states' drawings query one cached Embree scene per posed part in the world
    #: frame instead of building the state's scene (False up to 1.3.0 and 2.3.0; see
    #: ``world_parts`` of :meth:`builder.render.LineRenderer.posed`)
    render_world_parts: bool = False
    notes: tuple[str, ...] = ()
    profile: str = ""
    #: set on versions whose layout a later one replaced: they no longer build
    superseded_by: str = ""

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["furniture"] = [dataclasses.asdict(f) for f in self.furniture]
        # budgets added after 1.0.0 appear only where a version sets them
        d["enumeration"] = self.enumeration.to_dict()
        if self.enumeration_procedural is not None:
            d["enumeration_procedural"] = self.enumeration_procedural.to_dict()
        # fields added after 2.1.0 appear only where a version sets them (older versions'
        # configs, and so their fingerprints and bytes, stay as they were)
        for name in LATE_VERSION_FIELDS:
            if d[name] == VersionConfig.__dataclass_fields__[name].default:
                del d[name]
        return d

    def enumeration_for(self, spec: FurnitureSpec) -> EnumerationConfig:
        if spec.source == "procedural" and self.enumeration_procedural is not None:
            return self.enumeration_procedural
        return self.enumeration

    def splits(self) -> dict[str, list[FurnitureSpec]]:
        out: dict[str, list[FurnitureSpec]] = {s: [] for s in schema.SPLITS}
        for f in self.furniture:
            out[schema.split_name(f.split)].append(f)
        return out


#: :class:`VersionConfig` fields added after 2.1.0, recorded only when not at their default.
LATE_VERSION_FIELDS = (
    "render_merge_faces", "mine_stop_after", "mine_min_rate", "mine_cheap_slack",
    "render_world_parts",
)


def _ikea(split_table: dict[str, dict[str, list[str]]]) -> tuple[FurnitureSpec, ...]:
    out = []
    for cls, splits in split_table.items():
        for split, ids in splits.items():
            out.extend(FurnitureSpec(i, cls, split) for i in ids)
    return tuple(sorted(out, key=lambda f: f.id))


V1_SPLITS = {
    "bookcase": {
        "train": ["bookcase_agerum_0006", "bookcase_besta_0165", "bookcase_expedit_0374"],
        "val": ["bookcase_billy_0191"],
        "test": ["bookcase_hensvik_0565"],
    },
    "chair": {
        "train": ["chair_agam_0005", "chair_agne_0010", "chair_bernhard_0146", "chair_ingolf_0650"],
        "val": ["chair_ivar_0668"],
        "test": ["chair_balser_0115"],
    },
    "table": {
        "train": ["table_hemnes_0541", "table_lack_0825"],
        "val": ["table_klubbo_0743"],
        "test": ["table_benno_0141", "table_dalom_0267"],
    },
}

V1_0_0 = VersionConfig(
    version="1.0.0",
    release_date="2026-12-12",
    release_notes=(
        "First release: the AssembleRL-2D thesis dataset (Tables 4.2 and 4.4): 16 IKEA "
        "furniture models from the IKEA Furniture Assembly Environment, manual-like line "
        "drawings, enumerated assembly states (1 complete, up to 1000 negatives each) as "
        "OpenUSD and 2048-point clouds with normals, assembly sequences as MCAP, and "
        "benchmark pairs with a hard tier."
    ),
    furniture=_ikea(V1_SPLITS),
    notes=(
        "Furniture variants were chosen by matching the part counts given in the thesis.",
        "The thesis' Tables 4.2 and 4.4 disagree on some splits; Table 4.2 is followed.",
    ),
    tiers=None,
    mined_subtle_per_furniture={"train": 0, "val": 0, "test": 0},
)

_TIERS_NOTE = (
    "Pairs carry their difficulty, measured from the meshes: outline_iou and line_f1 of "
    "the negative state's own drawing at the pair's azimuth vs the positive's, and the "
    "chamfer distance of the clouds; tiers subtle (outline_iou >= 0.95, line_f1 <= 0.9) "
    "and ambiguous (line_f1 >= 0.98) are flags. Subtle negatives are mined on purpose "
    "from every enumerated state (the capped-out ones included) over several azimuths "
    "and added, with as many positives, after the existing pairs; mined states not kept "
    "by the cap are added to the states (point clouds, USD) after the existing ones."
)

#: OpenUSD conventions of 1.1.0 / 2.1.0 (see builder.usd).
USD_NOTE = (
    "OpenUSD conventions: model kinds (furniture root 'assembly', parts 'component'), "
    "provenance and the dataset version in the root's assetInfo, labels as 'assembly2d:' "
    "attributes instead of customData, and states.usda one 'state' variant per state "
    "(default: the complete state) instead of one prim per state; the states table's "
    "usd_prim names the variant (/<furniture>{state=<variant>})."
)

LAYOUT_1_1 = (
    "Layout for Hugging Face (no record changed: same states, points, drawings and pairs; "
    "random draws are keyed as before): the validation split is named `validation` (was "
    "`val`) in split columns, pair ids, `views/validation/` and `pointclouds/validation-*`; "
    "each index table is one Parquet file per split, `tables/<table>/<split>.parquet` (was "
    "`tables/<table>.parquet`), so every card config has train/validation/test splits; "
    "croissant.json is Croissant 1.1 with creator, url, array shapes and the card's RAI "
    "fields."
)


def _relayout(cfg: VersionConfig, version: str, release_date: str,
              release_notes: str) -> VersionConfig:
    """``cfg`` with split names of today: the same furniture, seeds and counts.

    Every per-split setting (a dict keyed by split names) is renamed too.
    """
    per_split = {
        f.name: {schema.split_name(k): v for k, v in getattr(cfg, f.name).items()}
        for f in dataclasses.fields(cfg)
        if isinstance(getattr(cfg, f.name), dict)
        and set(getattr(cfg, f.name)) <= set(schema.SPLITS) | set(schema.SPLIT_ALIASES)
    }
    return dataclasses.replace(
        cfg,
        version=version,
        release_date=release_date,
        release_notes=release_notes,
        furniture=tuple(
            dataclasses.replace(f, split=schema.split_name(f.split)) for f in cfg.furniture
        ),
        **per_split,
    )


#: 1.1.0 and 2.1.0: the same states and pairs as 1.0.0 and 2.0.0 (MINOR), with
#: difficulty tiers and mined subtle pairs added, in the Hugging Face layout, with
#: OpenUSD conventions; 1.0.0 and 2.0.0 no longer build (their readers still read them).
_RELEASE_1 = (
    "Difficulty tiers. " + _TIERS_NOTE + " " + LAYOUT_1_1 + " " + USD_NOTE
    + " Existing states and pairs of {prev} are unchanged (same ids, views, labels, kinds, "
    "hard flags; random draws keyed as before): MINOR version."
)
V1_1_0 = _relayout(
    dataclasses.replace(
        V1_0_0,
        # outline threshold raised from 0.9 to 0.95 on validation: at 0.9 the silhouette
        # baseline separated mined subtle negatives from their furniture's positives
        # (AUROC 0.98 klubbo, 0.70 billy, 0.73 ivar), at 0.95 less (0.51 billy, 0.63 ivar)
        tiers=Tiers(subtle_outline_iou=0.95),
        mined_subtle_per_furniture={"train": 50, "val": 50, "test": 300},
    ),
    "1.1.0", "2026-12-15", _RELEASE_1.replace("{prev}", "1.0.0"),
)
V1_0_0 = dataclasses.replace(V1_0_0, superseded_by="1.1.0")

PROCEDURAL_PER_CLASS = 100


def _procedural_split(index: int) -> str:
    """Splits by furniture, so test furniture are unseen: 8 of every 10 train, 1 val, 1 test."""
    return {8: "val", 9: "test"}.get(index % 10, "train")


def _procedural(per_class: int) -> tuple[FurnitureSpec, ...]:

    return tuple(
        FurnitureSpec(procedural.procedural_id(cls, i), cls, _procedural_split(i), "procedural")
        for cls in procedural.CLASSES
        for i in range(per_class)
    )


def _v2() -> VersionConfig:

    light = dc.replace(
        EnumerationConfig(), cap=100, expand_cap=20, expand_cap_correct=6, option_budget=1500
    )
    return VersionConfig(
        version="2.0.0",
        release_date="2026-12-12",
        release_notes=(
            "Beyond the thesis' 16 models: version 1's IKEA furniture plus 100 seeded "
            "procedural furniture per class (table, chair, bookcase, stool, bench, desk, "
            "cabinet), split by furniture (8/1/1 of every 10 indices train/val/test). "
            "Procedural furniture keep 100 negatives each and views every 10 degrees. "
            "Version 1's data is unchanged in kind but rebuilt: MAJOR version."
        ),
        furniture=tuple(
            sorted(_ikea(V1_SPLITS) + _procedural(PROCEDURAL_PER_CLASS), key=lambda f: f.id)
        ),
        seed=2,
        view_step=10,
        enumeration_procedural=light,
        pairs_per_furniture={"train": 100, "val": 50, "test": 50},
        tiers=None,
        mined_subtle_per_furniture={"train": 0, "val": 0, "test": 0},
        notes=V1_0_0.notes
        + ("Procedural furniture are generated from the version seed; no download needed.",),
    )


_V2_0_0 = _v2()
V2_1_0 = _relayout(
    dataclasses.replace(
        _V2_0_0,
        tiers=Tiers(subtle_outline_iou=0.95),  # as 1.1.0 (chosen on 1.1.0's validation)
        # generated tables and stools have little inside their outline: test mining tries
        # more states (measured on 7 test furniture: 0 to 40 subtle of 1000 tried)
        mined_subtle_per_furniture={"train": 10, "val": 20, "test": 60},
        mine_candidates_per_subtle={"train": 4, "val": 4, "test": 15},
    ),
    "2.1.0", "2026-12-15", _RELEASE_1.replace("{prev}", "2.0.0"),
)
#: 1.2.0 and 2.2.0: 1.1.0 and 2.1.0 with the posed states' drawings from one Embree scene
#: up to 4,096 triangles (drawing a generated furniture's state: 4.4 -> 2.5 ms; a state of
#: more triangles keeps per-part scenes, faster there).
_RELEASE_2 = (
    "Faster builds: the drawings of posed states behind the difficulty measures (own and "
    "mined negatives' outline_iou and line_f1) come from one Embree scene of the state's "
    "triangles when it has at most {merge:,} (was: one scene per part). The two differ only in "
    "float32 rounding of grazing rays: {diff} States, views, point clouds and MCAP are "
    "{prev}'s byte for byte (USD layers carry the new version tag): MINOR version."
)


def _faster(prev: VersionConfig, version: str, diff: str) -> VersionConfig:
    """``prev`` drawn with one Embree scene per low-poly state (:data:`_RELEASE_2`)."""
    merge = 4096
    return dataclasses.replace(
        prev, version=version, release_date="2026-12-15", render_merge_faces=merge,
        release_notes=_RELEASE_2.format(prev=prev.version, diff=diff, merge=merge),
    )


V1_2_0 = _faster(
    V1_1_0, "1.2.0",
    "23 of 1.1.0's 22,504 pairs carry other values (outline_iou by at most "
    "0.0003, line_f1 by at most 0.0012), no tier flag changed.",
)
V2_2_0 = _faster(
    V2_1_0, "2.2.0",
    "54 of 2.1.0's 134,706 pairs carry other values (outline_iou by at most "
    "0.014, line_f1 by at most 0.005), no tier flag changed.",
)
#: 1.3.0 / 2.3.0: more subtle negatives on test for the same build time. Mining gives up
#: on a furniture once 200 states were tried with too few subtle negatives found per
#: state tried (measured, 2.2.0's settings: a generated stool or table found 0 in
#: 900 tries, 0.9-2.9 s each; version 1's table_dalom_0267 1 in 1,800, 3.3 s), and the
#: test quota grows where the states are there (version 1: bookcase_hensvik_0565 met
#: its quota of 300 after 695 of its 21,826 states; version 2: generated cabinets met
#: 60 after ~140 states).
_RELEASE_3 = (
    "More subtle negatives on test: up to {quota} mined per test furniture (was {was}; "
    "{tries} states tried per negative wanted, was {was_tries}: at most {cap} states, was "
    "{was_cap}), and a furniture's mining stops once {stop} states were tried with fewer "
    "than {rate} subtle negatives found per state tried (a furniture with nothing inside its "
    "outline, such as a stool or a table, no longer spends its whole search on a handful). "
    "Tiers unchanged (subtle: outline_iou >= 0.95, line_f1 <= 0.9). States, views, point "
    "clouds, USD and MCAP of {prev}'s capped states and its regular pairs (ids, views, "
    "labels, kinds, hard, outline_iou, line_f1, chamfer, subtle, ambiguous) are "
    "unchanged; the mined pairs, and the mined states beyond the cap, are mined anew "
    "(train and validation mine as before, except where the stop applies): MINOR version."
)


def _more_mined(prev: VersionConfig, version: str, test_quota: int, test_tries: int,
                min_rate: float) -> VersionConfig:
    """``prev`` with the early stop of :data:`_RELEASE_3` (``min_rate``) and a larger test
    quota (``test_tries`` states tried per subtle negative wanted)."""
    was = prev.mined_subtle_per_furniture["test"]
    tries = prev.mine_candidates_per_subtle["test"]
    stop = 200
    return dataclasses.replace(
        prev, version=version, release_date="2026-12-15",
        release_notes=_RELEASE_3.format(
            quota=test_quota, was=was, prev=prev.version, tries=test_tries, was_tries=tries,
            cap=test_quota * test_tries, was_cap=was * tries, stop=stop, rate=min_rate),
        mined_subtle_per_furniture={**prev.mined_subtle_per_furniture, "test": test_quota},
        mine_candidates_per_subtle={**prev.mine_candidates_per_subtle, "test": test_tries},
        mine_stop_after=stop, mine_min_rate=min_rate,
    )


# version 1's test chair and tables find 4 and 3 in their first 200 states (50 and 52 in
# 2,160): 0.01 keeps them; version 2's generated benches and chairs (12-16 in 900) stop
V1_3_0 = _more_mined(V1_2_0, "1.3.0", 360, 6, 0.01)
V2_3_0 = _more_mined(V2_2_0, "2.3.0", 120, 7, 0.02)
#: 1.4.0: 1.3.0's mining in less time. The miner's slack was chosen on 1.3.0's train
#: and validation furniture (12, 2,458 full drawings, 115 subtle negatives found): a
#: cheap outline IoU of at least 0.91 / 0.92 / 0.93 / 0.94 / 0.95 before the full drawing
#: keeps 2,458 / 2,266 / 2,059 / 1,864 / 1,661 drawings and 115 / 113 / 112 / 111 / 108
#: of the negatives. At 3 states tried per negative wanted, test furniture
#: bookcase_hensvik_0565 still meets its quota (952 states tried in 1.3.0).
_RELEASE_4 = (
    "Faster subtle mining: a tried state's view is drawn in full only when its cheap "
    "outline IoU reaches {cheap} (the subtle threshold minus {slack}, was minus {was_slack}: "
    "on {prev}'s train and validation furniture 1,864 instead of 2,458 full drawings, 111 "
    "of the 115 subtle negatives), and test mining tries at most {tries} states per "
    "negative wanted (was {was_tries}: at most {cap} states, was {was_cap}; "
    "chair_balser_0115 and table_benno_0141 spent all {was_cap} to find about 50 each). "
    "Faster drawings: a posed state of at most {merge:,} triangles is queried as one Embree "
    "scene per posed part in the world frame, each built once per part and pose, instead "
    "of one scene of the state's triangles (the same triangles; every regular pair keeps "
    "{prev}'s outline_iou and line_f1). Tiers unchanged (subtle: outline_iou >= {thr}, "
    "line_f1 <= {f1}). States, views, point clouds, USD and MCAP of {prev}'s capped states "
    "and its regular pairs are unchanged; the mined pairs, and the mined states beyond the "
    "cap, are mined anew: MINOR version."
)


def _cheaper_mining(prev: VersionConfig, version: str, slack: float,
                    test_tries: int) -> VersionConfig:
    """``prev`` with the miner's slack ``slack`` and ``test_tries`` (:data:`_RELEASE_4`)."""
    quota = prev.mined_subtle_per_furniture["test"]
    was_tries = prev.mine_candidates_per_subtle["test"]
    t = prev.tiers
    return dataclasses.replace(
        prev, version=version, release_date="2026-12-20",
        release_notes=_RELEASE_4.format(
            cheap=round(t.subtle_outline_iou - slack, 6), slack=slack,
            was_slack=prev.mine_cheap_slack, prev=prev.version, tries=test_tries,
            was_tries=was_tries, cap=f"{quota * test_tries:,}", was_cap=f"{quota * was_tries:,}",
            thr=t.subtle_outline_iou, f1=t.subtle_line_f1, merge=prev.render_merge_faces),
        mine_cheap_slack=slack,
        mine_candidates_per_subtle={**prev.mine_candidates_per_subtle, "test": test_tries},
        render_world_parts=True,
    )


V1_4_0 = _cheaper_mining(V1_3_0, "1.4.0", 0.01, 3)
VERSIONS: dict[str, VersionConfig] = {
    v.version: v
    for v in (
        V1_0_0, V1_1_0, V1_2_0, V1_3_0, V1_4_0,
        dataclasses.replace(_V2_0_0, superseded_by="2.1.0"), V2_1_0, V2_2_0, V2_3_0,
    )
}

#: Small builds for tests and quick looks, per major version.
PROFILES = {
    "smoke": {
        1: {
            "furniture": (
                "chair_bernhard_0146",
                "table_lack_0825",
                "chair_ivar_0668",
                "table_dalom_0267",
                "table_klubbo_0743",
            ),
            "cap": 40,
            "view_step": 30,
            "pairs": {"train": 40, "validation": 20, "test": 20},
            "mined": {"train": 10, "validation": 10, "test": 20},
        },
        # generated furniture only: builds with no assets at all
        2: {
            "furniture": tuple(
                f"{cls}_proc_{i:04d}"
                for cls in ("table", "chair", "bookcase")
                for i in (0, 1, 8, 9)
            ),
            "cap": 20,
            "view_step": 30,
            "pairs": {"train": 20, "validation": 10, "test": 10},
            "mined": {"train": 5, "validation": 5, "test": 10},
        },
    },
    # every generated furniture of the version, no IKEA assets needed
    "procedural": {2: {"furniture": "procedural"}},
}


def _key(v: str) -> tuple[int, ...]:
    return tuple(int(x) for x in v.split("."))


def newest() -> VersionConfig:
    """The config of the newest version (by number; superseded ones never are)."""
    return VERSIONS[max(VERSIONS, key=_key)]


def resolve(version: str | int, profile: str | None = None) -> VersionConfig:
    """The frozen config for ``version`` (``"1"`` or ``"1.0"`` picks the newest match).

    A profile keeps the version's seed and semantics but builds fewer furniture,
    states and views; its output is tagged ``<version>+<profile>``.
    """
    text = str(version).strip().lstrip("v")
    if not text or not all(p.isdigit() for p in text.split(".")) or len(text.split(".")) > 3:
        raise ConfigError(f"version {version!r} is not like 1, 1.0 or 1.0.0")
    want = _key(text)
    matches = [v for v in VERSIONS if _key(v)[: len(want)] == want]
    if not matches:
        raise UnknownNameError("dataset version", text, VERSIONS)
    cfg = VERSIONS[max(matches, key=_key)]
    if cfg.superseded_by:
        raise ConfigError(
            f"version {cfg.version} is superseded by {cfg.superseded_by} (the same records in "
            f"a new layout); build --version {cfg.superseded_by}"
        )
    if not profile:
        return cfg
    major = int(cfg.version.split(".")[0])
    if profile not in PROFILES or major not in PROFILES[profile]:
        known = [name for name, per in PROFILES.items() if major in per]
        raise UnknownNameError(f"profile of version {major}", profile, known)
    p = PROFILES[profile][major]
    if p["furniture"] == "procedural":
        return dataclasses.replace(
            cfg,
            furniture=tuple(f for f in cfg.furniture if f.source == "procedural"),
            profile=profile,
        )
    chosen = tuple(f for f in cfg.furniture if f.id in p["furniture"])
    enum = dataclasses.replace(cfg.enumeration, cap=p["cap"])
    enum_proc = cfg.enumeration_procedural and dataclasses.replace(
        cfg.enumeration_procedural, cap=p["cap"]
    )
    return dataclasses.replace(
        cfg,
        furniture=chosen,
        view_step=p["view_step"],
        enumeration=enum,
        enumeration_procedural=enum_proc,
        pairs_per_furniture=p["pairs"],
        # a version without tiers mines nothing, whatever the profile
        mined_subtle_per_furniture={
            k: (v if cfg.tiers is not None else 0) for k, v in p["mined"].items()
        },
        profile=profile,
    )
