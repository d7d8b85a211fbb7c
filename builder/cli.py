"""``python -m builder``: the builder's command line.

Each subcommand is a ``_cmd_<name>(args)`` function registered in :func:`parser`.
Expected errors (:class:`builder.errors.Assembly2DError`) print one line and exit
non-zero; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys

from builder import cliargs
from builder.errors import ConfigError, UnknownNameError, run_cli
from builder.loading import load_furniture

log = logging.getLogger(__name__)

EXAMPLES = """
  python -m builder build --version 1                     # the thesis dataset into data/
  python -m builder build --version 2 --profile smoke     # a small build, no assets needed
  python -m builder verify data/assembly2d/1.0.0          # check files against the MANIFEST
  python -m builder inspect chair_ivar_0668               # a furniture and its state counts
  python -m builder render table_lack_0825 --azimuth 30 --out lack.png
  python -m builder export-usd chair_ivar_0668-c05-76c334ec56 --out ivar.usda
  python -m builder -q build --version 1 --quiet          # warnings and the summary only
"""


def _add_assets(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--assets",
        metavar="DIR",
        default=None,
        help="folder of IKEA-env furniture XML+STL (default: $ASSEMBLY2D_ASSETS, then the cache)",
    )


def _add_version(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--version",
        default=None,
        metavar="N",
        help="for a generated (procedural) id: the dataset version whose furniture it names "
        "(its seed; default: the newest version)",
    )


def _version(args):
    """The config of ``args.version`` (default: the newest version)."""
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import versions

    return versions.newest() if args.version is None else versions.resolve(args.version)


def _spec(cfg, furniture_id: str):
    """The version's spec of ``furniture_id``, or ``None`` if it does not hold it."""
    return next((sp for sp in cfg.furniture if sp.id == furniture_id), None)


def _load(furniture_id: str, args):
    """The furniture ``furniture_id`` as the dataset version ``args.version`` has it.

    A procedural id names one furniture per version seed (``table_proc_0008`` of seed 0
    is in no build), so it is generated with the chosen version's seed and refused if
    that version does not hold it.
    """
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import procedural

    if procedural.parse_id(furniture_id) is None:
        return load_furniture(furniture_id, args.assets)
    cfg = _version(args)
    if _spec(cfg, furniture_id) is None:
        raise ConfigError(f"{furniture_id}: not a furniture of version {cfg.version} "
                          "(choose the version with --version)")
    return load_furniture(furniture_id, args.assets, seed=cfg.seed)


# ----------------------------------------------------------------------- commands
def _cmd_assets(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import assets

    if args.action == "fetch":
        if args.dest:
            cliargs.writable_dir(args.dest, "--dest")
        dest = assets.fetch(args.url, args.dest, furniture=args.furniture or None)
        print(f"assets ready in {dest}")
    else:
        print(assets.resolve(args.assets))
    return 0


def _cmd_inspect(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import describe

    f = _load(args.furniture, args)
    report = describe.report(f)
    if args.json:
        print(json.dumps(report, sort_keys=True))
    else:
        describe.print_report(report)
    return 0


# ---------------------------------------------------------- procedural furniture
def _cmd_procedural(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import procedural

    classes = procedural.CLASSES if args.cls == "all" else (args.cls,)
    rows = []
    for cls in classes:
        for f in procedural.generate_many(cls, args.n, seed=args.seed):
            lo, hi = f.bounds
            rows.append(
                {
                    "id": f.id,
                    "class": f.cls,
                    "source": f.source,
                    "parts": f.n_parts,
                    "connectors": len(f.connectors),
                    "size_m": [round(float(x), 3) for x in hi - lo],
                }
            )
    if args.json:
        print(json.dumps(rows, sort_keys=True))
    else:
        for r in rows:
            w, d, h = r["size_m"]
            spec = r["source"].removeprefix("procedural:").split("index=")[0].rstrip("?&")
            print(f"{r['id']}  {r['parts']:2d} parts  {w:.2f}x{d:.2f}x{h:.2f} m  {spec}")
    if args.sheet:
        # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
        from builder import sheets

        n_sheet = min(args.n, 48)
        for path in sheets.write_class_sheets(args.sheet, classes, n=n_sheet, seed=args.seed):
            log.info("wrote %s", path)
    return 0


# ------------------------------------------------------- views: render, sheet, bench
def _find_state(furniture, state_id: str, args):
    """The enumerated state of a furniture with id ``state_id``, as the version
    ``args.version`` (default: the newest) enumerates it."""
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.states import enumerate_states

    cfg = _version(args)
    spec = _spec(cfg, furniture.id)
    enumeration = cfg.enumeration if spec is None else cfg.enumeration_for(spec)
    states = enumerate_states(furniture, enumeration).states
    for s in states:
        if s.id == state_id:
            return s
    raise UnknownNameError(f"state of {furniture.id}", state_id, [s.id for s in states])


def _cmd_render(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import render

    render.check_size(args.size)
    cliargs.writable_file(args.out)
    f = _load(args.furniture, args)
    poses = _find_state(f, args.state, args).pose_map() if args.state else None
    img = render.render_furniture(f, args.azimuth, poses, size=args.size)
    render.write_png(args.out, img)
    print(args.out)
    return 0


def _cmd_sheet(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    import numpy as np

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import render

    render.check_size(args.size)
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import sheets

    cliargs.writable_file(args.out)

    if args.cls:
        sheet = sheets.class_sheet(args.cls, n=args.n, seed=args.seed)
        render.write_png(args.out, np.ascontiguousarray(sheet))
        print(args.out)
        return 0
    if not args.furniture:

        raise ConfigError("sheet needs a FURNITURE_ID or --class CLASS")
    f = _load(args.furniture, args)
    sheet = sheets.furniture_sheet(f, args.azimuths, size=args.size)
    render.write_png(args.out, np.ascontiguousarray(sheet))
    print(args.out)
    return 0


def _cmd_bench(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.console import Console

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.progress import track

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.table import Table

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import bench

    cpu = bench.single_core()
    ids = args.furniture or list(bench.V1_FURNITURE)
    console = Console(stderr=args.json)
    stages = [s.strip() for s in args.stages.split(",") if s.strip()]
    unknown = [s for s in stages if s not in bench.STAGES]
    if unknown:

        raise UnknownNameError("bench stage", unknown[0], bench.STAGES)
    if set(stages) <= {"scaling", "build"} and not args.furniture:
        ids = []  # these stages make or build their own furniture
    furniture = [
        load_furniture(i, args.assets) for i in track(ids, description="loading", console=console)
    ]
    options = {
        "scaling": {"parts": args.parts},
        "render": {"views": args.views, "size": args.size},
        "build": {
            "version": args.build_version,
            "profile": args.build_profile,
            "assets": args.assets,
            "workers": args.workers,
            "keep": args.build_keep,
            "reference": args.build_reference,
            "rounds": args.build_rounds,
        },
    }
    figures = {"furniture": [f.id for f in furniture]}
    with console.status("benchmarking") as status:
        for stage in stages:
            opts = dict(options.get(stage, {}))
            if stage != "build":
                opts["progress"] = lambda fid, s=stage: status.update(f"{s}: {fid}")
            status.update(stage)
            figures.update(bench.STAGES[stage](furniture, **opts))
    figures["cpu"] = cpu
    if "render" in stages:
        _print_render_table(console, figures, args)
    if "enumerate" in stages:
        table = Table(title="assembly-state enumeration (version-1 config), one core")
        for col in ("furniture", "seconds", "states found", "kept"):
            table.add_column(col, justify="left" if col == "furniture" else "right")
        for fid, row in figures["enumerate_per_furniture"].items():
            table.add_row(fid, f"{row['seconds']:.2f}", str(row["found"]), str(row["kept"]))
        table.add_row(
            "median / max",
            f"{figures['enumerate_s_median']:.2f} / {figures['enumerate_s_max']:.2f}",
            "",
            "",
            style="bold",
        )
        console.print(table)
    if "scaling" in stages:
        table = Table(title="enumeration against part count (synthetic pegboard, v1 config)")
        for col in ("parts", "seconds", "peak RSS MB", "growth MB", "options", "states found",
                    "exhaustive", "bounded by"):
            table.add_column(col, justify="right")
        for n, row in figures["scaling_per_parts"].items():
            table.add_row(n, f"{row['seconds']:.2f}", f"{row['peak_rss_mb']:.0f}",
                          f"{row['growth_mb']:.0f}", str(row["options"]), str(row["found"]),
                          str(row["exhaustive"]).lower(), ", ".join(row["bounded_by"]) or "-")
        console.print(table)
    for key in (
        "points_ms_median",
        "points_ms_p90",
        "points_states_per_s",
        "build_version",
        "build_wall_s",
        "build_peak_rss_mb",
        "build_size_mb",
        "build_files",
        "build_workers",
        "build_cpu_s",
        "build_manifest_sha256",
        "build_reference_wall_s",
        "build_reference_cpu_s",
        "build_reference_manifest_sha256",
        "build_ratio",
    ):
        if key in figures:
            console.print(f"{key}: {figures[key]}")
    if args.json:
        print(json.dumps(figures, sort_keys=True))
    return 0


def _print_render_table(console, figures, args) -> None:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from rich.table import Table

    table = Table(
        title=f"render, {args.size} px, {args.views} views each, one core (cpu {figures['cpu']})"
    )
    for col in ("furniture", "faces", "setup ms", "median ms", "p90 ms"):
        table.add_column(col, justify="left" if col == "furniture" else "right")
    for fid, row in figures["render_per_furniture"].items():
        table.add_row(
            fid,
            str(row["faces"]),
            f"{row['setup_ms']:.1f}",
            f"{row['median_ms']:.2f}",
            f"{row['p90_ms']:.2f}",
        )
    table.add_row(
        "all",
        "",
        f"{figures['render_setup_ms_median']:.1f}",
        f"{figures['render_ms_median']:.2f}",
        f"{figures['render_ms_p90']:.2f}",
        style="bold",
    )
    console.print(table)


def _add_view_commands(sub) -> None:
    p = sub.add_parser("render", help="draw one manual-like view as PNG")
    p.add_argument("furniture", metavar="FURNITURE_ID")
    p.add_argument(
        "--azimuth",
        type=cliargs.finite_float,
        required=True,
        metavar="DEG",
        help="degrees from +x towards +y (finite)",
    )
    p.add_argument(
        "--state",
        metavar="STATE_ID",
        default=None,
        help="an enumerated state (default: the complete furniture)",
    )
    p.add_argument("--size", type=cliargs.IMAGE_PX, default=256, metavar="PX", help="16 to 8192")
    p.add_argument("--out", required=True, metavar="FILE.png")
    _add_assets(p)
    _add_version(p)
    p.set_defaults(func=_cmd_render)

    p = sub.add_parser("sheet", help="contact sheet: several azimuths, complete vs negatives")
    p.add_argument("furniture", metavar="FURNITURE_ID", nargs="?")
    p.add_argument(
        "--class",
        dest="cls",
        default=None,
        help="instead: a sheet of generated furniture of a class",
    )
    p.add_argument("-n", type=cliargs.COUNT, default=24, help="with --class: how many")
    p.add_argument("--seed", type=cliargs.SEED, default=0, help="with --class: generator seed")
    p.add_argument("--out", required=True, metavar="FILE.png")
    p.add_argument("--size", type=cliargs.IMAGE_PX, default=256, metavar="PX", help="tile size")
    p.add_argument(
        "--azimuths",
        type=cliargs.int_range(-3600, 3600),
        nargs="+",
        default=[30, 75, 120, 165, 210, 255, 300, 345],
        metavar="DEG",
        help="the first one is also used for the states row",
    )
    _add_assets(p)
    _add_version(p)
    p.set_defaults(func=_cmd_sheet)

    p = sub.add_parser("bench", help="render throughput of the version-1 furniture on one core")
    p.add_argument("--json", action="store_true", help="last output line: one JSON object")
    p.add_argument(
        "--views", type=cliargs.int_range(1, 3600), default=72, help="azimuths per furniture"
    )
    p.add_argument("--size", type=cliargs.IMAGE_PX, default=256, metavar="PX")
    p.add_argument("--furniture", nargs="*", help="only these furniture ids")
    p.add_argument(
        "--stages",
        default="render,enumerate,points",
        help="comma-separated: render, enumerate, points, build (a whole build, minutes), "
        "scaling (enumeration of 20/50/100/200-part synthetic furniture, minutes)",
    )
    p.add_argument(
        "--parts",
        type=cliargs.int_range(2, 1000),
        nargs="+",
        default=[20, 50, 100, 200],
        help="part counts for the scaling stage",
    )
    p.add_argument("--build-version", default="1", help="version for the build stage")
    p.add_argument("--build-profile", default=None, help="profile for the build stage")
    p.add_argument(
        "--build-keep", default=None, metavar="DIR",
        help="keep the build stage's dataset under DIR (a new or empty folder; default: a "
        "temporary one, removed): two runs' MANIFESTs can then be compared",
    )
    p.add_argument(
        "--build-reference", default=None, metavar="DIR",
        help="another checkout of this project (git worktree add DIR REV), built in the same "
        "run, alternating with this code: build_ratio is this build's wall time over the "
        "reference's",
    )
    p.add_argument(
        "--build-rounds", type=cliargs.int_range(1, 20), default=1, metavar="N",
        help="builds of each code for the build stage (medians over rounds)",
    )
    p.add_argument(
        "--workers",
        type=cliargs.workers,
        default=None,
        help=f"workers for the build stage (1 to {cliargs.MAX_WORKERS})",
    )
    _add_assets(p)
    p.set_defaults(func=_cmd_bench)


def _cmd_build(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import environment, pipeline, versions

    cfg = versions.resolve(args.version, args.profile)
    if args.furniture or args.limit:
        # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
        import dataclasses

        known = {f.id: f for f in cfg.furniture}
        chosen = list(cfg.furniture)
        if args.furniture:

            for fid in args.furniture:
                if fid not in known:
                    raise UnknownNameError(f"furniture of version {cfg.version}", fid, known)
            chosen = [f for f in chosen if f.id in set(args.furniture)]
        if args.limit:
            chosen = chosen[: args.limit]
        cfg = dataclasses.replace(cfg, furniture=tuple(chosen), profile=cfg.profile or "custom")
    cliargs.writable_dir(args.out)
    off_pin = environment.mismatches()
    if off_pin:
        # the build is still deterministic here, only not comparable with published MANIFESTs
        print(
            f"warning: {'; '.join(off_pin)}: the bytes will differ from the published "
            "MANIFESTs (install with -c constraints.txt)",
            file=sys.stderr,
        )
    root = pipeline.build(
        cfg,
        out=args.out,
        assets=args.assets,
        workers=args.workers,
        executor=args.executor,
        address=args.address,
        keep_going=args.keep_going,
        progress=not args.quiet,
    )
    info = json.loads((root / "dataset_info.json").read_text())
    failed = info.get("failures", [])
    print(
        f"built {info['name']} {info['version']} in {root}: "
        + ", ".join(
            f"{k} {v['furniture']} furniture / {v['states']} states / {v['pairs']} pairs"
            for k, v in info["splits"].items()
        )
    )
    for f in failed:
        log.error("failed: %s: %s", f["furniture_id"], f["error"])
    return 1 if failed else 0


def _cmd_verify(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import pipeline

    problems = pipeline.verify(args.data)
    for p in problems:
        print(p, file=sys.stderr)
    if problems:
        print(f"{args.data}: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print(f"{args.data}: intact")
    return 0


def _cmd_export_usd(args) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import usd

    fid = args.state.rsplit("-", 2)[0]
    f = _load(fid, args)
    state = _find_state(f, args.state, args)
    cliargs.writable_file(args.out)
    usd.export_state(f, state, args.out)
    print(f"wrote {args.out}")
    return 0


def _cmd_export_hf(args) -> int:
    # lazy: optional extra 'hf'
    from builder import hf

    out = hf.export(args.data, args.out, progress=not args.quiet)
    print(f"wrote {out} (load with datasets.load_dataset({str(out)!r}))")
    return 0


def _cmd_browse(args) -> int:
    # lazy: only the browse command needs it
    from builder import browse

    site = browse.write_site(
        args.data,
        args.out,
        per_group=args.per_group,
        workers=args.workers,
        progress=not args.quiet,
    )
    print(f"wrote {site / 'index.html'}")
    return 0


def _add_dataset_commands(sub) -> None:
    p = sub.add_parser("build", help="build a dataset version")
    p.add_argument("--version", required=True, help="1 (newest 1.x.y), 1.0 or 1.0.0")
    p.add_argument("--out", default="data", metavar="DIR", help="default: data/")
    p.add_argument(
        "--workers",
        type=cliargs.workers,
        default=None,
        help=f"default: all cores; 1 to {cliargs.MAX_WORKERS} (4 per core, 256 at most)",
    )
    p.add_argument("--executor", choices=["local", "ray"], default="local")
    p.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    p.add_argument("--furniture", nargs="+", metavar="ID", help="only these furniture")
    p.add_argument(
        "--limit", type=cliargs.COUNT, default=None, help="only the first N furniture (N >= 1)"
    )
    p.add_argument("--profile", default=None, help="a small build, e.g. smoke")
    p.add_argument("--keep-going", action="store_true", help="build the rest if one fails")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_assets(p)
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser("verify", help="check a built dataset against its MANIFEST and schemas")
    p.add_argument("data", metavar="DATA_DIR")
    p.set_defaults(func=_cmd_verify)

    p = sub.add_parser(
        "export-hf", help="write the benchmark pairs as a self-contained Hugging Face folder"
    )
    p.add_argument("data", metavar="DATA_DIR", help="a built dataset version folder")
    p.add_argument("--out", required=True, metavar="HF_DIR", help="a new or empty folder")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_export_hf)

    p = sub.add_parser("browse", help="write a static HTML browser of a built dataset")
    p.add_argument("data", metavar="DATA_DIR", help="a built dataset, OUT/assembly2d/VERSION")
    p.add_argument("--out", required=True, metavar="SITE", help="site folder (new or a site)")
    p.add_argument(
        "--per-group",
        type=cliargs.int_range(0, 1000),
        default=6,
        metavar="N",
        help="states drawn per furniture: N incomplete and N per error family (default 6)",
    )
    p.add_argument("--workers", type=cliargs.workers, default=None,
                   help=f"default: all cores (1 to {cliargs.MAX_WORKERS})")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_browse)

    p = sub.add_parser("export-usd", help="write one state as a standalone USD file")
    p.add_argument("state", metavar="STATE_ID")
    p.add_argument("--out", required=True, metavar="FILE")
    _add_assets(p)
    _add_version(p)
    p.set_defaults(func=_cmd_export_usd)


def parser() -> argparse.ArgumentParser:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.cli_common import new_parser

    ap = new_parser("python -m builder", __doc__.splitlines()[0], EXAMPLES)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("assets", help="fetch or locate the IKEA furniture assets")
    p.add_argument("action", choices=["fetch", "where"])
    p.add_argument(
        "--url",
        default=None,
        help="base URL (default: $ASSEMBLY2D_ASSETS_URL, else the pinned upstream commit)",
    )
    p.add_argument("--dest", default=None, help="target folder (default: the cache)")
    p.add_argument("--furniture", nargs="*", help="only these furniture ids")
    _add_assets(p)
    p.set_defaults(func=_cmd_assets)

    p = sub.add_parser("inspect", help="print a furniture and its enumeration counts")
    p.add_argument("furniture", metavar="FURNITURE_ID")
    p.add_argument("--json", action="store_true", help="one JSON object")
    _add_assets(p)
    _add_version(p)
    p.set_defaults(func=_cmd_inspect)

    p = sub.add_parser("procedural", help="list procedural furniture; contact sheets per class")
    p.add_argument("--class", dest="cls", default="all", help="table, chair, ... or all (default)")
    p.add_argument(
        "-n", type=cliargs.int_range(1, 10_000), default=24, help="furniture per class (default 24)"
    )
    p.add_argument(
        "--seed",
        type=cliargs.SEED,
        default=0,
        help="generator seed (default 0); a version's furniture are its seed's: 2 for version 2",
    )
    p.add_argument("--sheet", metavar="DIR", help="write DIR/<class>.png contact sheets")
    p.add_argument("--json", action="store_true", help="one JSON list")
    p.set_defaults(func=_cmd_procedural)

    _add_view_commands(sub)
    _add_dataset_commands(sub)

    return ap


def main(argv: list[str] | None = None) -> int:
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.cli_common import setup_logging_from

    args = parser().parse_args(argv)
    setup_logging_from(args)
    if getattr(args, "url", "") is None:
        # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
        from builder.assets import download_url

        args.url = download_url()
    return run_cli(args.func, args)
