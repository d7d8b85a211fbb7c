"""``python -m builder browse``: a static HTML browser of a built dataset folder.

The site (``SITE/index.html`` and ``SITE/f/<furniture>/index.html``) needs no
server and fetches nothing at view time: it opens from ``file://`` and works
offline. Its 3D point viewer is a pinned three.js build shipped in
``builder/browse_site/static`` (see ``browse_site/vendor/build.sh``); point clouds
are written as small classic scripts (``clouds/<state>.js``) because browsers
refuse ``fetch`` and ES modules from ``file://``.

What a furniture page shows:

- up to :data:`N_DRAWINGS` of its drawings (``views/``), evenly spaced in azimuth;
- its correct assembly order (the ``/assembly/step`` channel of ``mcap/<id>.mcap``);
- every state in a list filtered in the page by kind and error family, with a
  line drawing (:class:`builder.render.LineRenderer`, from the parts and state
  poses in ``usd/``) and a point cloud (``pointclouds/``) for a deterministic
  sample: the complete state, the assembly-order states, ``per_group`` incomplete
  states spread over the number of placed parts, and ``per_group`` misassembled
  states per error family (evenly spaced in state-id order). The sample keeps
  the version-1 site within about a minute on two cores.

Pages and images are written with temp-then-rename; the output does not depend
on the number of workers (same dataset, same bytes).
"""

from __future__ import annotations

import base64
import concurrent.futures as cf
import json
import multiprocessing as mp
import os
import shutil
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import cv2
import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

from builder import geometry, render, usd
from builder.camera import Camera
from builder.errors import ConfigError, DatasetError, MissingDependencyError
from builder.reader import DatasetReader
from builder.sequence import decode_pointcloud
from builder.store import atomic_path, atomic_write_bytes, atomic_write_text

#: File in SITE marking it as a browser site, so a rerun may write into it.
SITE_MARKER = ".assembly2d-browser"
KINDS = ("complete", "incomplete", "misassembled")
FAMILIES = ("wrong_angle", "wrong_site", "wrong_face", "wrong_end")
#: Drawings shown per furniture.
N_DRAWINGS = 8
#: Default number of drawn states per kind (incomplete) and per error family.
PER_GROUP = 6
#: State thumbnails: side in pixels, and the azimuths (degrees) tried per furniture: the one
#: whose complete-furniture drawing has the most ink is used for all its states (a side
#: view of a bookcase is a bare board).
THUMB_SIZE = 192
THUMB_AZIMUTHS = (30.0, 120.0, 210.0, 300.0)

_REQUIRED = ("dataset_info.json",)


# ---------------------------------------------------------------------- dataset
@dataclass
class Dataset:
    """The tables of a built dataset the site is made from."""

    root: Path
    info: dict
    furniture: list[dict]
    states: object  # pandas.DataFrame, one row per state
    views: object  # pandas.DataFrame, one row per drawing


def load_dataset(root: str | os.PathLike) -> Dataset:
    """Read a built dataset folder (``OUT/assembly2d/<version>``).

    Raises
    ------
    DatasetError
        A required file is missing or unreadable (the message names it).
    """

    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder (give a built dataset, OUT/assembly2d/VERSION)")
    for rel in _REQUIRED:
        if not (root / rel).is_file():
            raise DatasetError(f"{root / rel}: missing; is {root} a built dataset folder?")
    try:
        info = json.loads((root / "dataset_info.json").read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{root / 'dataset_info.json'}: unreadable ({exc})") from None
    reader = DatasetReader(root)  # either table layout, split names of today
    tables = {name: reader.table(name) for name in ("furniture", "states", "views")}
    furniture = tables["furniture"].sort_values("furniture_id").to_dict("records")
    return Dataset(root, info, furniture, tables["states"], tables["views"])


def _spread(n: int, k: int) -> list[int]:
    """``k`` indices evenly spread over ``range(n)`` (all of them when ``n <= k``)."""
    if n <= k:
        return list(range(n))
    if k <= 0:
        return []
    return sorted({int(i) for i in np.linspace(0, n - 1, k).round()})


def sample_states(states, per_group: int, always: tuple[str, ...] = ()) -> list[str]:
    """The states of one furniture that get a drawing and a point cloud.

    Parameters
    ----------
    states : pandas.DataFrame
        That furniture's rows of ``tables/states.parquet``.
    per_group : int
        Incomplete states drawn, and misassembled states drawn per error family.
    always : tuple of str
        State ids drawn in any case (the assembly order's), when present.

    Returns
    -------
    state_ids : list of str, sorted
    """
    chosen = set(states.loc[states["kind"] == "complete", "state_id"])
    known = set(states["state_id"])
    chosen |= {s for s in always if s in known}
    inc = states[states["kind"] == "incomplete"].sort_values(["n_placed", "state_id"])
    ids = list(inc["state_id"])
    chosen |= {ids[i] for i in _spread(len(ids), per_group)}
    mis = states[states["kind"] == "misassembled"].sort_values("state_id")
    for family in FAMILIES:
        ids = [
            s
            for s, fam in zip(mis["state_id"], mis["error_families"], strict=True)
            if family in list(fam)
        ]
        chosen |= {ids[i] for i in _spread(len(ids), per_group)}
    return sorted(chosen)


def assembly_order(root: Path, furniture_id: str, clouds: bool = False) -> list[dict]:
    """The correct assembly order from ``mcap/<id>.mcap``; [] without that file.

    Returns
    -------
    steps : list of dict
        The ``/assembly/step`` messages in step order (``step``, ``part``,
        ``part_name``, ``state_id``, ``placed``, ...); with ``clouds``, each also
        has ``points : (n, 3) float32``, the step's ``/assembly/pointcloud``.
    """
    path = root / "mcap" / f"{furniture_id}.mcap"
    if not path.is_file():
        return []
    # lazy: only MCAP output needs it
    from mcap.reader import make_reader

    steps, points = [], {}
    topics = ["/assembly/step", "/assembly/pointcloud"] if clouds else ["/assembly/step"]
    try:
        with open(path, "rb") as fh:
            for _, channel, msg in make_reader(fh).iter_messages(topics=topics):
                if channel.topic == "/assembly/step":
                    steps.append(json.loads(msg.data))
                else:
                    points[msg.log_time] = decode_pointcloud(json.loads(msg.data))[:, :3]
    except Exception as exc:  # mcap raises its own error types for a damaged file
        raise DatasetError(f"{path}: unreadable MCAP ({exc})") from None
    steps.sort(key=lambda s: s["step"])
    if clouds:
        by_time = [points[t] for t in sorted(points)]
        if len(by_time) != len(steps):
            raise DatasetError(f"{path}: {len(steps)} steps but {len(by_time)} point clouds")
        for step, pts in zip(steps, by_time, strict=True):
            step["points"] = np.ascontiguousarray(pts, dtype=np.float32)
    return steps


# ------------------------------------------------------------------ USD scenes
class UsdScenes:
    """Part meshes and state poses of one furniture, read from its ``usd/`` layers.

    Reads the text layers with the Sdf API (no composed stage: a states layer
    holds about a thousand states).
    """

    def __init__(self, root: Path, furniture_id: str):
        # lazy: usd-core is heavy; only USD output needs it
        from pxr import Sdf

        self.furniture_id = furniture_id
        folder = root / "usd" / furniture_id
        states = folder / "states.usda"
        self._states = Sdf.Layer.FindOrOpen(str(states)) if states.is_file() else None
        if self._states is None:
            raise DatasetError(f"{states}: missing or not a USD layer")
        self.normalization, parts = usd.read_parts(folder / "parts.usda", furniture_id)
        self.parts = {i: (v, f) for i, (v, f, _) in parts.items()}
        self.targets = {i: t for i, (_, _, t) in parts.items()}

    def poses(self, usd_prim: str) -> dict[int, np.ndarray]:
        """Part index -> ``(4, 4) float64`` pose (assembled frame) of the state at ``usd_prim``."""

        return usd.read_state_poses(self._states, usd_prim)

    def meshes(self, poses: dict[int, np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
        """The posed part meshes in the normalized frame, as :class:`LineRenderer` takes them."""

        return [
            (
                geometry.transform_points(self.normalization @ poses[i], self.parts[i][0]),
                self.parts[i][1],
            )
            for i in sorted(poses)
        ]


# ------------------------------------------------------------------- one unit
def _clouds(root: Path, rows: list[dict]) -> dict[str, np.ndarray]:
    """State id -> ``(n, 3) float32`` points, read from the rows' point-cloud shards."""
    ids = [r["state_id"] for r in rows]
    pts, _ = DatasetReader(root).clouds(ids, cache=False)
    return dict(zip(ids, pts, strict=True))


def cloud_script(state_id: str, points: np.ndarray) -> str:
    """A classic script handing ``points : (n, 3) float32`` (little endian, base64) to the page."""
    data = base64.b64encode(np.ascontiguousarray(points, dtype="<f4").tobytes()).decode("ascii")
    return f"A2D.cloud({json.dumps(state_id)},{json.dumps(data)});\n"


def build_furniture_assets(
    root: str, site: str, furniture_id: str, rows: list[dict], views: list[dict]
) -> dict:
    """Write one furniture's images and clouds under ``SITE/f/<id>/`` (a worker's unit).

    The assembly-order states missing from the states table (the table keeps a
    capped sample) are drawn from their parts at the target poses (a correct
    partial assembly) with the step's cloud from the MCAP file.

    Parameters
    ----------
    rows : list of dict
        The states to draw (rows of the states table).
    views : list of dict
        The drawings to copy (rows of the views table).

    Returns
    -------
    dict with ``furniture_id``, ``drawn`` (state ids drawn), ``azimuth`` (of the
    thumbnails) and ``view`` (file name of the drawing with the most ink).
    """

    root_p, out = Path(root), Path(site) / "f" / furniture_id
    for v in views:
        src = root_p / v["path"]
        if not src.is_file():
            raise DatasetError(f"{src}: drawing listed in tables/views.parquet is missing")
        with atomic_path(out / "views" / f"{int(v['azimuth']):03d}.png") as tmp:
            shutil.copyfile(src, tmp)
    best_view = _most_ink([out / "views" / f"{int(v['azimuth']):03d}.png" for v in views])
    in_table = {r["state_id"] for r in rows}
    order = [
        s
        for s in assembly_order(root_p, furniture_id, clouds=True)
        if s["state_id"] not in in_table
    ]
    result = {"furniture_id": furniture_id, "drawn": [], "azimuth": None, "view": best_view}
    if not rows and not order:
        return result
    scenes = UsdScenes(root_p, furniture_id)
    whole = render.LineRenderer(scenes.meshes(scenes.targets), name=furniture_id)
    ink = [int((whole.render(Camera(a, size=THUMB_SIZE)) < 128).sum()) for a in THUMB_AZIMUTHS]
    azimuth = THUMB_AZIMUTHS[int(np.argmax(ink))]
    camera = Camera(azimuth, size=THUMB_SIZE)
    clouds = _clouds(root_p, rows) if rows else {}
    todo = [(r["state_id"], scenes.poses(r["usd_prim"]), clouds[r["state_id"]]) for r in rows]
    for s in order:
        poses = {int(i): scenes.targets[int(i)] for i in s["placed"]}
        todo.append((s["state_id"], poses, s["points"]))
    for sid, poses, points in todo:
        img = render.LineRenderer(scenes.meshes(poses), name=sid).render(camera)
        atomic_write_bytes(out / "states" / f"{sid}.png", render.encode_png(img))
        atomic_write_text(out / "clouds" / f"{sid}.js", cloud_script(sid, points))
    result.update(drawn=sorted(sid for sid, _, _ in todo), azimuth=azimuth)
    return result


def _most_ink(paths: list[Path]) -> str | None:
    """The name of the drawing with the most ink (the index thumbnail); None without any."""

    best, most = None, -1
    for p in paths:
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        n = -1 if img is None else int((img < 128).sum())
        if n > most:
            best, most = p.name, n
    return best


# ------------------------------------------------------------------------ site
def check_site_dir(site: Path, data_root: Path) -> None:
    """SITE must be new, empty or an earlier browser site, and outside the dataset."""
    site_r, data_r = site.resolve(), data_root.resolve()
    if site_r == data_r or data_r in site_r.parents:
        raise ConfigError(f"{site}: the site must not be inside the dataset folder {data_root}")
    if site.exists():
        if not site.is_dir():
            raise ConfigError(f"{site}: exists and is not a folder")
        if any(site.iterdir()) and not (site / SITE_MARKER).is_file():
            raise ConfigError(f"{site}: not empty and not a browser site; choose another --out")


def _env():
    try:
        # lazy: optional dependency: a missing one gets a clear message
        import jinja2
    except ImportError as exc:  # pragma: no cover - jinja2 is a core dependency
        raise MissingDependencyError("jinja2", "browse") from exc
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("builder", "browse_site/templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
    )
    return env


def _copy_static(site: Path) -> None:

    static = resources.files("builder") / "browse_site" / "static"
    for entry in sorted(static.iterdir(), key=lambda e: e.name):
        if entry.is_file():
            atomic_write_bytes(site / "static" / entry.name, entry.read_bytes())


def _pick_views(views) -> list[dict]:
    rows = views.sort_values("azimuth").to_dict("records")
    # i * n // k: evenly over the circle without repeating 0 deg as 359 deg
    k = min(N_DRAWINGS, len(rows))
    return [rows[i * len(rows) // k] for i in range(k)]


def _state_record(r, drawn: set[str], fid: str) -> dict:
    return {
        "id": r["state_id"],
        "short": r["state_id"].removeprefix(fid + "-"),
        "kind": r["kind"],
        "n_placed": int(r["n_placed"]),
        "placed": [int(i) for i in r["placed"]],
        "wrong": [int(i) for i in r["wrong"]],
        "families": [str(e) for e in r["error_families"]],
        "drawn": r["state_id"] in drawn,
    }


def _counts(states) -> dict:
    kinds = {k: int((states["kind"] == k).sum()) for k in KINDS}
    fams = {f: int(sum(f in list(e) for e in states["error_families"])) for f in FAMILIES}
    return {"kind": kinds, "family": fams}


def write_site(
    data: str | os.PathLike,
    out: str | os.PathLike,
    per_group: int = PER_GROUP,
    workers: int | None = None,
    progress: bool = True,
) -> Path:
    """Write the browser of the dataset at ``data`` into the folder ``out``.

    Parameters
    ----------
    data : path-like
        A built dataset folder (``OUT/assembly2d/<version>``).
    out : path-like
        The site folder: new, empty, or an earlier site (rewritten in place).
    per_group : int
        States drawn per kind / error family (see the module docstring).
    workers : int, optional
        Processes drawing the thumbnails (default: all cores).

    Returns
    -------
    site : Path, the folder holding ``index.html``
    """
    if int(per_group) != per_group or not 0 <= per_group <= 1000:
        raise ConfigError(f"--per-group must be an integer from 0 to 1000, got {per_group}")
    ds = load_dataset(data)
    site = Path(out)
    check_site_dir(site, ds.root)
    env = _env()
    site.mkdir(parents=True, exist_ok=True)
    atomic_write_text(site / SITE_MARKER, "written by python -m builder browse\n")
    _copy_static(site)

    plans, pages = [], []
    for f in ds.furniture:
        fid = f["furniture_id"]
        st = ds.states[ds.states["furniture_id"] == fid].sort_values("state_id")
        order = assembly_order(ds.root, fid)
        drawn = sample_states(st, per_group, tuple(s["state_id"] for s in order))
        rows = st[st["state_id"].isin(drawn)].to_dict("records")
        views = _pick_views(ds.views[ds.views["furniture_id"] == fid])
        plans.append((str(ds.root), str(site), fid, rows, views))
        pages.append((f, st, order, set(drawn), views))

    results = _run(plans, workers, progress)

    cards = []
    for f, st, order, drawn, views in pages:
        fid = f["furniture_id"]
        complete = st.loc[st["kind"] == "complete", "state_id"].tolist()
        res = results[fid]
        thumb = (
            f"f/{fid}/views/{res['view']}"
            if res["view"]
            else (f"f/{fid}/states/{complete[0]}.png" if complete else None)
        )
        counts = _counts(st)
        card = {
            "id": fid,
            "class": f["class"],
            "family": f["family"],
            "split": f["split"],
            "n_parts": int(f["n_parts"]),
            "n_states": int(len(st)),
            "counts": counts,
            "thumb": thumb,
        }
        cards.append(card)
        records = [_state_record(r, drawn, fid) for r in st.to_dict("records")]
        known = set(st["state_id"])
        # order states the capped table left out: selectable from the order strip only
        extra = [
            {
                "id": s["state_id"],
                "short": s["state_id"].removeprefix(fid + "-"),
                "kind": s["kind"],
                "n_placed": int(s["n_placed"]),
                "placed": [int(i) for i in s["placed"]],
                "wrong": [],
                "families": [],
                "drawn": True,
            }
            for s in order
            if s["state_id"] not in known
        ]
        page = env.get_template("furniture.html.j2").render(
            f=card,
            info=ds.info,
            meta={k: _plain(f[k]) for k in ("n_sites", "source", "license")},
            views=[{"azimuth": int(v["azimuth"])} for v in views],
            order=order,
            states=records,
            extra=extra,
            kinds=KINDS,
            families=FAMILIES,
            default_state=complete[0] if complete else (records[0]["id"] if records else ""),
            azimuth=res["azimuth"] if res["azimuth"] is not None else THUMB_AZIMUTHS[0],
            per_group=per_group,
            n_drawn=len(drawn),
        )
        atomic_write_text(site / "f" / fid / "index.html", page)
    index = env.get_template("index.html.j2").render(
        info=ds.info,
        cards=cards,
        splits=sorted({c["split"] for c in cards}),
        classes=sorted({c["class"] for c in cards}),
        kinds=KINDS,
        per_group=per_group,
    )
    atomic_write_text(site / "index.html", index)
    _remove_stale(site, _expected_files(site, pages, results))
    return site


def _expected_files(site: Path, pages: list[tuple], results: dict[str, dict]) -> set[Path]:
    """Every file this run wrote (pages, static files, images, clouds)."""

    static = resources.files("builder") / "browse_site" / "static"
    files = {site / SITE_MARKER, site / "index.html"}
    files |= {site / "static" / e.name for e in static.iterdir() if e.is_file()}
    for f, _, _, _, views in pages:
        folder = site / "f" / f["furniture_id"]
        files.add(folder / "index.html")
        files |= {folder / "views" / f"{int(v['azimuth']):03d}.png" for v in views}
        for sid in results[f["furniture_id"]]["drawn"]:
            files |= {folder / "states" / f"{sid}.png", folder / "clouds" / f"{sid}.js"}
    return files


def _remove_stale(site: Path, keep: set[Path]) -> None:
    """Delete what an earlier run left in the site (another sample, a removed furniture)."""
    for path in sorted(site.rglob("*"), reverse=True):  # children before their folders
        if path.is_file() or path.is_symlink():
            if path not in keep:
                path.unlink()
        elif path.is_dir() and not any(path.iterdir()):
            path.rmdir()


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def _run(plans: list[tuple], workers: int | None, progress: bool) -> dict[str, dict]:
    """:func:`build_furniture_assets` for every plan, in processes when ``workers > 1``.

    Returns
    -------
    results : dict furniture id -> the unit's result
    """

    workers = max(1, min(workers or os.cpu_count() or 1, len(plans) or 1))
    results = {}
    with Progress(
        "[progress.description]{task.description}",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        disable=not progress,
    ) as bar:
        task = bar.add_task("drawing states", total=len(plans))
        if workers == 1:
            for p in plans:
                results[p[2]] = build_furniture_assets(*p)
                bar.advance(task)
            return results

        # spawn, as the build does: no forked Embree state
        with cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            # most states first so the workers finish together
            order = sorted(plans, key=lambda p: (-len(p[3]), p[2]))
            futures = [pool.submit(build_furniture_assets, *p) for p in order]
            for fut in cf.as_completed(futures):
                res = fut.result()
                results[res["furniture_id"]] = res
                bar.advance(task)
    return results
