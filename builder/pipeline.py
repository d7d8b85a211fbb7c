"""``python -m builder build``: a dataset version from furniture to files.

Work is split into independent units, one per furniture (enumerate, point clouds,
USD, views, MCAP). Each unit writes its files atomically and then a completion
record under ``.build/``; a killed build rerun skips completed units and ends
with the same MANIFEST. A final single-process step removes files no unit wrote
(:mod:`builder.layout`), writes the tables, the benchmark pairs,
``dataset_info.json``, the card, ``croissant.json`` and ``MANIFEST``, and removes
``.build/`` (kept when units failed under ``--keep-going``, so a rerun retries just
those). Units run on a local process pool or on Ray; their bytes do not depend on
which, nor on the worker count.

A folder is written by one build at a time (:mod:`builder.lock`) and only for its
own config: a folder holding the dataset or completion records of another
config (:mod:`builder.identity`) is refused with one line.

(Over 600 lines: the build's steps from unit to MANIFEST and its verify, read top to
bottom; the folder concepts live in identity, lock, layout and workers.)
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing as mp
import os
import shutil
import sys
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

import builder
from builder import assets as assets_mod
from builder import (
    camera,
    card,
    croissant,
    environment,
    layout,
    lock,
    pointcloud,
    procedural,
    render,
    schema,
    sequence,
    usd,
)
from builder.assets import UPSTREAM_COMMIT
from builder.errors import Assembly2DError, ConfigError, DatasetError
from builder.geometry import rng_for
from builder.identity import Identity
from builder.loading import load_furniture
from builder.pair_difficulty import UnitTiers
from builder.pairs import make_pairs
from builder.states import assembly_order, enumerate_states
from builder.store import TMP_PREFIX, atomic_write_bytes, atomic_write_text, sha256_file
from builder.versions import FurnitureSpec, VersionConfig
from builder.workers import die_with_parent

BUILD_DIR = ".build"
IKEA_SOURCE = {
    "name": "IKEA Furniture Assembly Environment (clvrai/furniture)",
    "url": "https://github.com/clvrai/furniture",
    "license": "MIT",
}


# ---------------------------------------------------------------------- helpers
def dataset_root(out: str | os.PathLike, cfg: VersionConfig) -> Path:
    tag = cfg.version + (f"+{cfg.profile}" if cfg.profile else "")
    return Path(out) / schema.NAME / tag


def check_out_dir(out: Path) -> None:
    """``--out`` must be new, empty, or hold only dataset trees: never someone's other files."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a folder")
    if out.is_dir():
        other = sorted(p.name for p in out.iterdir() if p.name != schema.NAME)
        if other:
            shown = ", ".join(other[:5]) + (", ..." if len(other) > 5 else "")
            raise ConfigError(
                f"--out {out} is not a dataset folder (it holds {shown}); "
                "choose an empty or new folder"
            )


def cloud_stats(points: np.ndarray) -> tuple[float, float]:
    """Trivial statistics a model could game: bbox diagonal and RMS spread."""
    p = points.astype(np.float64)
    extent = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    spread = float(np.sqrt(((p - p.mean(axis=0)) ** 2).sum(axis=1).mean()))
    return extent, spread


# -------------------------------------------------------------------------- unit
def run_unit(spec: FurnitureSpec, shard: str, cfg: VersionConfig, root: str, assets) -> dict:
    """Build every file of one furniture and return its completion record."""

    root = Path(root)
    clock = [time.perf_counter()]
    seconds = {}

    def lap(stage: str) -> None:  # per-stage wall time, for the build's breakdown
        clock.append(time.perf_counter())
        seconds[stage] = round(clock[-1] - clock[-2], 3)

    f = load_furniture(spec.id, assets, seed=cfg.seed, verify_pinned=True)
    if f.cls != spec.cls:
        raise ConfigError(f"furniture {spec.id!r}: class {f.cls!r}, config says {spec.cls!r}")
    e = enumerate_states(f, cfg.enumeration_for(spec))
    lap("enumerate")
    files: list[Path] = []

    # views (kept in memory: the pairs' difficulty compares drawings with them)
    renderer = render.LineRenderer.from_furniture(f)
    views, images = [], []
    drawing = None
    for az in camera.view_azimuths(spec.split)[:: cfg.view_step]:
        img = renderer.render(camera.Camera(az, size=cfg.view_size))
        png = render.encode_png(img)
        rel = f"views/{spec.split}/{f.cls}/{f.id}/{az:03d}.png"
        # no fsync per drawing (~25,000 in version 2): a resumed build re-hashes every
        # file of a completion record (_record_ok), so one lost in a crash is rebuilt
        atomic_write_bytes(root / rel, png, sync=False)
        files.append(root / rel)
        views.append({"view_id": f"{f.id}-az{az:03d}", "azimuth": az, "path": rel})
        images.append(img)
        drawing = png if drawing is None else drawing
    lap("views")

    # subtle negatives mined from every enumerated state; new ones join the states
    tiering = None
    all_states = list(e.states)
    if cfg.tiers is not None:

        tiering = UnitTiers(cfg, spec, f, e, views, images)
        all_states += tiering.mine()
        lap("mining")

    # point clouds: one shard per furniture
    rows, stats, clouds = [], {}, {}
    for s in all_states:
        pts, nrm = pointcloud.sample_state(
            f, s, cfg.n_points, rng=rng_for(cfg.seed, s.id, "points")
        )
        rows.append(
            {
                "state_id": s.id,
                "furniture_id": f.id,
                "label": s.label,
                "points": pts,
                "normals": nrm,
            }
        )
        stats[s.id] = cloud_stats(pts)
        clouds[s.id] = (pts, nrm)
    shard_path = root / shard
    pointcloud.write_shard(shard_path, rows)
    files.append(shard_path)
    lap("pointclouds")

    # USD
    usd_dir = root / "usd" / f.id
    # the version tag (root's name, e.g. 1.1.0+smoke) is the layers' asset version
    parts_path = usd.write_parts_layer(f, usd_dir / "parts.usda", root.name)
    states_path = usd.write_states_layer(
        f, all_states, parts_path, usd_dir / "states.usda", root.name
    )
    files += [Path(parts_path), Path(states_path)]
    lap("usd")
    difficulty = tiering.measure(clouds) if tiering is not None else {}
    lap("difficulty")

    # MCAP: the correct assembly order, step by step
    order = assembly_order(f, e.complete)
    seq_clouds = [
        clouds.get(s.id)
        or pointcloud.sample_state(f, s, cfg.n_points, rng=rng_for(cfg.seed, s.id, "points"))
        for s in order
    ]
    mcap_path = sequence.write_sequence(
        root / "mcap" / f"{f.id}.mcap", f, order, drawing, seq_clouds
    )
    files.append(Path(mcap_path))
    lap("mcap")

    states = []
    n_kept = len(e.states)
    for i, s in enumerate(all_states):
        states.append(
            {
                "state_id": s.id,
                "kind": s.kind,
                "label": s.label,
                "n_placed": s.n_placed,
                "placed": list(s.placed),
                "wrong": list(s.wrong),
                "error_families": list(s.errors),
                "usd_prim": usd.state_prim_path(f.id, s.id),
                "pointcloud_row": i,
                "stats": stats[s.id],
                # beyond the cap, for the subtle tier: not in the capped pools of pairs
                "mined": i >= n_kept,
            }
        )
    counts = {**e.counts, "mined_states": len(all_states) - n_kept}
    return {
        "furniture_id": f.id,
        "class": f.cls,
        "family": f.family,
        "split": spec.split,
        "n_parts": f.n_parts,
        "n_sites": len(f.sites),
        "source": f.source if spec.source == "procedural" else Path(f.source).name,
        "source_kind": spec.source,
        "license": f.license,
        "source_files": f.source_files,
        "counts": counts,
        "pointcloud_path": shard,
        "usd_path": f"usd/{f.id}/states.usda",
        "states": states,
        "views": views,
        "difficulty": difficulty,
        "files": {str(p.relative_to(root)): sha256_file(p) for p in files},
        "seconds": seconds,
    }


def _unit_or_error(spec, shard, cfg, root, assets, keep_going):
    try:
        return run_unit(spec, shard, cfg, root, assets)
    except Assembly2DError as exc:
        if not keep_going:
            raise
        return {"furniture_id": spec.id, "error": str(exc)}


# ------------------------------------------------------------------------ build
def plan(cfg: VersionConfig) -> list[tuple[FurnitureSpec, str]]:
    """Units in a fixed order, each with its point-cloud shard name."""
    out = []
    for split, specs in cfg.splits().items():
        specs = sorted(specs, key=lambda s: s.id)
        for i, spec in enumerate(specs):
            out.append((spec, layout.shard_name(split, i, len(specs))))
    return sorted(out, key=lambda u: u[0].id)


def fingerprint(cfg: VersionConfig, source_files: dict) -> str:
    doc = {"config": cfg.to_dict(), "sources": source_files, "code": builder.__version__,
           "environment": environment.installed()}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def _record_ok(record_path: Path, root: Path, identity: str) -> dict | None:
    """The completion record at ``record_path`` if it is of this identity and its files intact."""
    try:
        record = json.loads(record_path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("identity") != identity:
        return None
    for rel, digest in record.get("files", {}).items():
        p = root / rel
        if not p.is_file() or sha256_file(p) != digest:
            return None
    return record


def build(
    cfg: VersionConfig,
    out: str | os.PathLike = "data",
    assets: str | None = None,
    workers: int | None = None,
    executor: str = "local",
    address: str | None = None,
    keep_going: bool = False,
    progress: bool = True,
) -> Path:
    """Build ``cfg`` under ``out/assembly2d/<version>/`` and return that folder."""
    out = Path(out)
    check_out_dir(out)

    card.load_template()  # a missing template fails now, not after the whole build
    if any(s.source == "ikea" for s in cfg.furniture):

        ikea_ids = [s.id for s in cfg.furniture if s.source == "ikea"]
        # fetched here, once, when nothing local has them: workers then read a folder
        assets = str(assets_mod.resolve(assets, furniture=ikea_ids))
    root = dataset_root(out, cfg)

    with lock.hold(root):
        return _build_locked(cfg, root, assets, workers, executor, address, keep_going, progress)


def _claimed_by_other(root: Path, ident: Identity) -> list[str]:
    """How the records or dataset in ``root`` differ from ``ident`` (empty: ours, or none)."""
    try:
        other = Identity.from_json(json.loads((root / BUILD_DIR / "identity.json").read_text()))
    except FileNotFoundError:
        other = None
    except (OSError, ValueError, KeyError, TypeError):
        other = None  # unreadable: each record still carries its identity
    if other is not None and other.digest != ident.digest:
        return ident.differences(other)
    try:
        info = json.loads((root / "dataset_info.json").read_text())
    except (OSError, ValueError):
        return []  # none, or unreadable: nothing of it is reused, stray files are removed
    return ident.check_info(info)


def _build_locked(cfg, root, assets, workers, executor, address, keep_going, progress) -> Path:

    ident = Identity.of(cfg)
    other = _claimed_by_other(root, ident)
    if other:
        raise ConfigError(
            f"{root} holds a build of another config ({'; '.join(other[:3])}); "
            "use another --out, or delete that folder to rebuild it"
        )
    if (root / "MANIFEST").is_file() and not (root / BUILD_DIR).exists():
        problems = verify(root)
        if not problems and not json.loads((root / "dataset_info.json").read_text()).get(
            "failures"
        ):
            return root  # this config, complete and intact: nothing to do
    records_dir = root / BUILD_DIR / "units"
    records_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(root / BUILD_DIR / "identity.json", json.dumps(ident.to_json()))
    units = plan(cfg)
    records: dict[str, dict] = {}
    todo = []
    for spec, shard in units:
        rec = _record_ok(records_dir / f"{spec.id}.json", root, ident.digest)
        if rec is not None:
            records[spec.id] = rec
        else:
            todo.append((spec, shard))
    workers = max(1, workers or os.cpu_count() or 1)

    def finish(rec: dict) -> None:
        records[rec["furniture_id"]] = rec
        if "error" not in rec:  # failures are not completions: a rerun tries again
            rec["identity"] = ident.digest
            atomic_write_text(records_dir / f"{rec['furniture_id']}.json", json.dumps(rec))

    columns = (
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    )
    with Progress(*columns, disable=not progress, transient=False) as bar:
        task = bar.add_task(f"building {cfg.version}", total=len(units), completed=len(records))
        args = [(spec, shard, cfg, str(root), assets, keep_going) for spec, shard in todo]
        t0 = time.perf_counter()
        for rec in _execute(args, executor, workers, address):
            finish(rec)
            bar.advance(task)
        t_units = time.perf_counter() - t0
    t0 = time.perf_counter()
    info = finalize(cfg, root, [records[s.id] for s, _ in units])
    if not info["failures"]:  # kept otherwise: the next run retries the failed units only
        shutil.rmtree(root / BUILD_DIR)
    if progress:
        _print_breakdown(records.values(), t_units, time.perf_counter() - t0, len(todo))
    return root


def _print_breakdown(records, t_units: float, t_final: float, n_run: int) -> None:
    """One stderr line: wall time of the unit and final steps, stage seconds summed over units."""
    total: dict[str, float] = {}
    for r in records:
        for stage, s in r.get("seconds", {}).items():
            total[stage] = total.get(stage, 0.0) + s
    stages = ", ".join(f"{k} {v:.1f}" for k, v in total.items())
    print(
        f"units: {n_run} run, {t_units:.1f} s wall (stage seconds summed over all units: "
        f"{stages}); final step {t_final:.1f} s",
        file=sys.stderr,
    )


def _execute(args: list[tuple], executor: str, workers: int, address: str | None) -> Iterable[dict]:
    if not args:
        return
    if executor == "ray":
        yield from _execute_ray(args, workers, address)
    elif executor == "local":
        if workers == 1:
            for a in args:
                yield _unit_or_error(*a)
            return

        # spawn: no forked Embree/open3d state; workers die with this process (SIGKILL included)
        with cf.ProcessPoolExecutor(
            workers,
            mp_context=mp.get_context("spawn"),
            initializer=die_with_parent,
            initargs=(os.getpid(),),
        ) as pool:
            futures = [pool.submit(_unit_or_error, *a) for a in args]
            for fut in cf.as_completed(futures):
                yield fut.result()
    else:
        raise ConfigError(f"unknown executor {executor!r}; use local or ray")


def _execute_ray(args: list[tuple], workers: int, address: str | None) -> Iterable[dict]:
    try:
        # lazy: optional dependency: a missing one gets a clear message
        import ray
    except ImportError:
        # lazy: optional dependency: a missing one gets a clear message
        from builder.errors import MissingDependencyError

        raise MissingDependencyError("ray", "distributed") from None
    started = False
    if not ray.is_initialized():
        kw = {"address": address} if address else {"num_cpus": workers}
        ray.init(include_dashboard=False, log_to_driver=False, **kw)
        started = True
    try:
        remote = ray.remote(_unit_or_error)
        pending = [remote.remote(*a) for a in args]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    yield ray.get(ref)
                except ray.exceptions.RayTaskError as exc:
                    cause = exc.cause if isinstance(exc.cause, Exception) else exc
                    raise cause from None
    finally:
        if started:
            ray.shutdown()


# --------------------------------------------------------------------- finalize
def _write_table(root: Path, name: str, rows: list[dict]) -> None:
    """One Parquet file per split (``tables/<name>/<split>.parquet``), rows in given order."""
    sch = schema.TABLES[name]
    for split in schema.SPLITS:
        table = pa.Table.from_pylist([r for r in rows if r["split"] == split], schema=sch)
        path = root / schema.table_path(name, split)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{TMP_PREFIX}{path.name}")
        pq.write_table(table, tmp, compression="zstd", row_group_size=65536, write_statistics=True)
        os.replace(tmp, path)


def finalize(cfg: VersionConfig, root: Path, records: list[dict]) -> dict:
    """Tables, pairs, dataset_info.json, card, croissant.json and MANIFEST."""

    ok = [r for r in records if "error" not in r]
    failures = [
        {"furniture_id": r["furniture_id"], "error": r["error"]} for r in records if "error" in r
    ]
    if not ok:
        raise DatasetError("every furniture failed: " + "; ".join(f["error"] for f in failures))
    furniture_rows, state_rows, view_rows = [], [], []
    for r in ok:
        furniture_rows.append(
            {
                "furniture_id": r["furniture_id"],
                "class": r["class"],
                "family": r["family"],
                "split": r["split"],
                "n_parts": r["n_parts"],
                "n_sites": r["n_sites"],
                "n_states": len(r["states"]),
                "source": r["source"],
                "license": r["license"],
            }
        )
        for s in r["states"]:
            state_rows.append(
                {
                    "state_id": s["state_id"],
                    "furniture_id": r["furniture_id"],
                    "class": r["class"],
                    "split": r["split"],
                    "label": s["label"],
                    "kind": s["kind"],
                    "n_placed": s["n_placed"],
                    "n_parts": r["n_parts"],
                    "placed": s["placed"],
                    "wrong": s["wrong"],
                    "n_wrong": len(s["wrong"]),
                    "error_families": s["error_families"],
                    "usd_path": r["usd_path"],
                    "usd_prim": s["usd_prim"],
                    "pointcloud_path": r["pointcloud_path"],
                    "pointcloud_row": s["pointcloud_row"],
                }
            )
        for v in r["views"]:
            view_rows.append(
                {
                    "view_id": v["view_id"],
                    "furniture_id": r["furniture_id"],
                    "class": r["class"],
                    "split": r["split"],
                    "azimuth": v["azimuth"],
                    "path": v["path"],
                }
            )
    keep = set(layout.FINAL_FILES).union(*(r["files"] for r in ok))
    removed = layout.remove_strays(root, keep, skip=BUILD_DIR)
    if removed:
        print(
            f"{root}: removed {len(removed)} file(s) this build did not write "
            f"({', '.join(removed[:3])}{', ...' if len(removed) > 3 else ''})",
            file=sys.stderr,
        )
    pairs = make_pairs(cfg, ok, root)

    splits = {}
    for split in schema.SPLITS:
        rs = [r for r in ok if r["split"] == split]
        splits[split] = {
            "furniture": len(rs),
            "states": sum(len(r["states"]) for r in rs),
            "views": sum(len(r["views"]) for r in rs),
            "pairs": sum(1 for p in pairs if p["split"] == split),
            "hard_pairs": sum(1 for p in pairs if p["split"] == split and p["hard"]),
            "subtle_negatives": sum(
                1 for p in pairs if p["split"] == split and p["subtle"] and not p["label"]
            ),
            "ambiguous_negatives": sum(
                1 for p in pairs if p["split"] == split and p["ambiguous"] and not p["label"]
            ),
            "mined_negatives": sum(1 for p in pairs if p["split"] == split and p["mined"]),
        }
    kinds = dict.fromkeys(schema.KINDS, 0)
    families = dict.fromkeys(schema.ERROR_FAMILIES, 0)
    for s in state_rows:
        kinds[s["kind"]] += 1
        for e in s["error_families"]:
            families[e] += 1
    sources = {r["furniture_id"]: r["source_files"] for r in ok}
    tag = root.name
    info = {
        "name": schema.NAME,
        "version": tag,
        "release_date": cfg.release_date,
        "release_notes": cfg.release_notes,
        "license": "mit",
        "config": {**cfg.to_dict(), "cap": cfg.enumeration.cap},
        "splits": splits,
        "counts": {"kind": kinds, "error_family": families},
        "enumeration": {r["furniture_id"]: r["counts"] for r in ok},
        "furniture": [
            {k: row[k] for k in ("furniture_id", "class", "split", "n_parts", "n_states")}
            for row in sorted(furniture_rows, key=lambda x: x["furniture_id"])
        ],
        "sources": _sources(ok),
        "source_files": sources,
        "failures": failures,
        "notes": list(cfg.notes),
        "code_version": builder.__version__,
        "environment": environment.describe(),
        "fingerprint": fingerprint(cfg, sources),
        "has_views": bool(view_rows),
    }
    card_text = card.render(info)  # before any top-level file: a bad card writes nothing
    _write_table(root, "furniture", sorted(furniture_rows, key=lambda x: x["furniture_id"]))
    _write_table(root, "states", sorted(state_rows, key=lambda x: x["state_id"]))
    _write_table(root, "views", sorted(view_rows, key=lambda x: x["view_id"]))
    _write_table(root, "pairs", pairs)
    atomic_write_text(root / "dataset_info.json", json.dumps(info, indent=1, sort_keys=True) + "\n")
    atomic_write_text(root / "README.md", card_text)
    # the units' files were hashed when written (and again when a resumed build reused
    # them): hash only what this step wrote
    known = {rel: digest for r in ok for rel, digest in r["files"].items()}
    digests = _hashes(root, exclude=("croissant.json",), known=known)
    croissant.write_croissant(info, digests, root / "croissant.json", card_text)
    write_manifest(root, known={**known, **digests})
    return info


def _sources(records: list[dict]) -> list[dict]:

    out = []
    if any(r["source_kind"] == "ikea" for r in records):
        out.append(IKEA_SOURCE | {"commit": UPSTREAM_COMMIT})
    if any(r["source_kind"] == "procedural" for r in records):

        out.append(
            {
                "name": f"assembly2d procedural generator v{procedural.GENERATOR_VERSION}",
                "url": "builder/procedural.py",
                "license": procedural.LICENSE,
            }
        )
    return out


def _dataset_files(root: Path) -> list[Path]:
    out = []
    for p in root.rglob("*"):
        rel = p.relative_to(root)
        if rel.parts[0] == BUILD_DIR or rel.as_posix() == "MANIFEST" or not p.is_file():
            continue
        out.append(p)
    return sorted(out, key=lambda p: p.relative_to(root).as_posix())


def _hashes(
    root: Path, exclude: tuple[str, ...] = (), known: dict[str, str] | None = None
) -> dict[str, str]:
    """``relative path -> sha256`` of the dataset's files; ``known`` digests are taken as
    they are (files this build hashed when it wrote them)."""
    known = known or {}
    out = {}
    for p in _dataset_files(root):
        rel = p.relative_to(root).as_posix()
        if rel in exclude or p.name.startswith(TMP_PREFIX):
            continue
        out[rel] = known.get(rel) or sha256_file(p)
    return out


def write_manifest(root: Path, known: dict[str, str] | None = None) -> None:
    for p in _dataset_files(root):
        if p.name.startswith(TMP_PREFIX):  # leftovers of a killed write
            p.unlink()
    # croissant.json is written after the digests it lists: always hashed here
    known = {k: v for k, v in (known or {}).items() if k != "croissant.json"}
    lines = [f"{digest}  {rel}\n" for rel, digest in _hashes(root, known=known).items()]
    atomic_write_text(root / "MANIFEST", "".join(lines))


# ------------------------------------------------------------------------ verify
def verify(root: str | os.PathLike) -> list[str]:
    """Problems with a built dataset (empty when intact): one line per file."""
    root = Path(root)
    manifest = root / "MANIFEST"
    if not manifest.is_file():
        return [f"{manifest}: missing (not a built dataset, or the build did not finish)"]
    listed = {}
    for n, line in enumerate(manifest.read_text().splitlines(), 1):
        digest, sep, rel = line.partition("  ")
        if not sep or len(digest) != 64:
            return [f"{manifest}:{n}: malformed line"]
        listed[rel] = digest
    problems = []
    present = {p.relative_to(root).as_posix() for p in _dataset_files(root)}
    for rel in sorted(set(listed) - present):
        problems.append(f"{root / rel}: missing")
    for rel in sorted(present - set(listed)):
        problems.append(f"{root / rel}: extra file not in MANIFEST")
    for rel in sorted(set(listed) & present):
        if sha256_file(root / rel) != listed[rel]:
            problems.append(f"{root / rel}: changed (sha256 differs from MANIFEST)")
    for rel in sorted(r for r in set(listed) & present if r.startswith("tables/")):
        name = rel.split("/")[1].removesuffix(".parquet")  # tables/<name>[/<split>].parquet
        sch = schema.TABLES.get(name)
        if sch is None or not rel.endswith(".parquet"):
            continue
        p = root / rel
        try:
            got = pq.read_schema(p)
        except Exception as exc:  # corrupt parquet: report, don't crash
            problems.append(f"{p}: unreadable parquet ({exc})")
            continue
        if not got.remove_metadata().equals(sch):
            problems.append(f"{p}: schema differs from builder.schema.{name.upper()}")
    for rel in sorted(r for r in present if r.startswith("pointclouds/")):
        try:
            got = pq.read_schema(root / rel)
        except Exception as exc:
            problems.append(f"{root / rel}: unreadable parquet ({exc})")
            continue
        if not got.remove_metadata().equals(schema.POINTCLOUDS):
            problems.append(f"{root / rel}: schema differs from builder.schema.POINTCLOUDS")
    try:
        info = json.loads((root / "dataset_info.json").read_text())
    except (OSError, ValueError) as exc:
        problems.append(f"{root / 'dataset_info.json'}: unreadable ({exc})")
    else:
        problems += layout.check_counts(root, info, present)
    return problems
