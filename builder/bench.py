"""Throughput of the build stages on one core (``python -m builder bench``).

One function per stage, each returning a flat dict of figures (keys prefixed by the
stage name) so that :func:`run` can merge them; stages the lead adds later go into
:data:`STAGES`. Timings are medians and 90th percentiles of per-item wall times with
one-time setup reported separately.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from builder.errors import ConfigError
from builder.geometry import rng_for
from builder.store import sha256_file
from builder.versions import V1_SPLITS

#: The 16 furniture of dataset version 1.0.0 (docs/design.md, "Versions").
V1_FURNITURE: tuple[str, ...] = tuple(
    fid for splits in V1_SPLITS.values() for ids in splits.values() for fid in ids
)


def single_core() -> int | None:
    """Pin this process to one CPU (the lowest it may use); return it, or None if unsupported."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    if not hasattr(os, "sched_setaffinity"):
        return None
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def _ms(values: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=np.float64) * 1e3
    return float(np.median(a)), float(np.percentile(a, 90))


def bench_render(
    furniture: Sequence,
    views: int = 72,
    size: int = 256,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Per-view render time of the complete state of each furniture.

    Parameters
    ----------
    furniture : sequence of Furniture
    views : int
        Azimuths per furniture, evenly spaced over 360 degrees.
    size : int
        Image side, pixels.

    Returns
    -------
    figures : dict
        ``render_ms_median``, ``render_ms_p90`` (over every view of every furniture),
        ``render_setup_ms_median``, ``render_setup_ms_max`` (one scene per furniture:
        feature edges + Embree BVH), ``render_views``, ``render_size`` and
        ``render_per_furniture`` (id -> median, p90, setup ms, faces).
    """
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.camera import Camera

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.render import LineRenderer

    cams = [Camera(360.0 * k / views, size=size) for k in range(views)]
    per_view: list[float] = []
    setups: list[float] = []
    per_furniture: dict[str, dict] = {}
    for f in furniture:
        t0 = time.perf_counter()
        r = LineRenderer.from_furniture(f)
        setup = time.perf_counter() - t0
        times = []
        for cam in cams:
            t0 = time.perf_counter()
            r.render(cam)
            times.append(time.perf_counter() - t0)
        med, p90 = _ms(times)
        per_furniture[f.id] = {
            "median_ms": round(med, 3),
            "p90_ms": round(p90, 3),
            "setup_ms": round(setup * 1e3, 1),
            "faces": int(r.n_faces),
        }
        per_view += times
        setups.append(setup)
        if progress:
            progress(f.id)
    med, p90 = _ms(per_view)
    smed = float(np.median(setups) * 1e3) if setups else float("nan")
    return {
        "render_ms_median": round(med, 3),
        "render_ms_p90": round(p90, 3),
        "render_setup_ms_median": round(smed, 1),
        "render_setup_ms_max": round(max(setups) * 1e3, 1) if setups else float("nan"),
        "render_views": len(per_view),
        "render_size": size,
        "render_per_furniture": per_furniture,
    }


def bench_enumerate(furniture: Sequence, progress: Callable[[str], None] | None = None) -> dict:
    """Wall time of the assembly-state enumeration of each furniture (version-1 config).

    Returns ``enumerate_s_median``, ``enumerate_s_max``, ``enumerate_slowest`` and
    ``enumerate_per_furniture`` (id -> seconds, states found, states kept).
    """
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import versions

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.states import enumerate_states

    cfg = versions.resolve(1).enumeration
    per: dict[str, dict] = {}
    for f in furniture:
        t0 = time.perf_counter()
        e = enumerate_states(f, cfg)
        dt = time.perf_counter() - t0
        per[f.id] = {
            "seconds": round(dt, 3),
            "found": e.counts["total_before_cap"],
            "kept": e.counts["total_after_cap"],
        }
        if progress:
            progress(f.id)
    secs = [v["seconds"] for v in per.values()]
    return {
        "enumerate_s_median": round(float(np.median(secs)), 3),
        "enumerate_s_max": round(max(secs), 3),
        "enumerate_slowest": max(per, key=lambda k: per[k]["seconds"]),
        "enumerate_per_furniture": per,
    }


def bench_points(furniture: Sequence, progress: Callable[[str], None] | None = None) -> dict:
    """Point-cloud sampling throughput (2048 points with normals per state)."""
    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import pointcloud

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.states import correct_state

    times = []
    for f in furniture:
        state = correct_state(f, range(f.n_parts))
        for k in range(20):
            t0 = time.perf_counter()
            pointcloud.sample_state(f, state, 2048, rng=rng_for("bench", f.id, k))
            times.append(time.perf_counter() - t0)
        if progress:
            progress(f.id)
    med, p90 = _ms(times)
    return {
        "points_ms_median": round(med, 3),
        "points_ms_p90": round(p90, 3),
        "points_states_per_s": round(1e3 / med, 1),
    }


def _timed_build(cmd: list[str], cwd: str | None, env: dict) -> tuple[float, float, float]:
    """``(wall s, CPU s, peak RSS MB)`` of one build in a child process.

    CPU and peak memory are the child's own with the workers it reaped (``os.wait4``):
    per build, so rounds of several builds don't add up.
    """
    # the bench pins itself to one core; the build gets the machine back
    every_cpu = getattr(os, "sched_setaffinity", None)
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        cmd, cwd=cwd, env=env,
        preexec_fn=(lambda: every_cpu(0, range(os.cpu_count() or 1))) if every_cpu else None,
    )
    try:
        _, status, usage = os.wait4(proc.pid, 0)
    except BaseException:  # interrupted: don't leave the build running
        proc.kill()
        proc.wait()
        raise
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024


def _manifest_sha(out: Path) -> str | None:
    manifests = sorted(out.glob("*/*/MANIFEST"))
    return sha256_file(manifests[0]) if manifests else None


def bench_build(
    furniture: Sequence = (),
    version: str = "1",
    profile: str | None = None,
    assets: str | None = None,
    workers: int | None = None,
    keep: str | os.PathLike | None = None,
    reference: str | os.PathLike | None = None,
    rounds: int = 1,
) -> dict:
    """Whole ``builder build`` runs in child processes: wall time, CPU, peak memory, size.

    Peak memory is the largest resident set of the build and its workers. The dataset
    goes to a temporary folder, removed after, or, for the first build of this code, to
    ``keep`` (kept; the figures give every build's ``MANIFEST`` sha256 either way).

    ``reference``: another checkout of this project (e.g. ``git worktree add DIR REV``),
    built the same way in the same run, alternating with this code over ``rounds``
    rounds (this code first in even rounds, the reference first in odd ones, so a host
    that drifts weighs on both alike). ``build_ratio`` is the median over rounds of this
    build's wall time over the reference's, in the same round; ``build_wall_s`` and
    ``build_reference_wall_s`` are medians.
    """

    args = ["build", "--version", str(version), "--quiet"]
    args += ["--profile", profile] if profile else []
    args += ["--assets", str(Path(assets).resolve())] if assets else []
    args += ["--workers", str(workers)] if workers else []
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    sides = {"this": (None, env)}
    ref = Path(reference).resolve() if reference is not None else None
    if ref is not None:
        if not (ref / "builder" / "__main__.py").is_file():
            raise ConfigError(f"{ref}: not a checkout of this project (no builder/__main__.py)")
        # the reference's own code first on the path (ahead of an installed assembly2d)
        sides["reference"] = (str(ref), {
            **env, "PYTHONPATH": os.pathsep.join(filter(None, (str(ref), env.get("PYTHONPATH"))))
        })
    rounds = max(1, int(rounds))
    runs: list[dict] = []
    kept = None
    for r in range(rounds):
        order = list(sides) if r % 2 == 0 else list(sides)[::-1]
        for side in order:
            if side == "this" and keep and kept is None:
                out = kept = Path(keep)
            else:
                out = Path(tempfile.mkdtemp(prefix="assembly2d-bench-"))
            cwd, side_env = sides[side]
            load = os.getloadavg()[0]
            try:
                wall, cpu, peak = _timed_build(
                    [sys.executable, "-m", "builder", *args, "--out", str(out.resolve())],
                    cwd, side_env,
                )
                files = [p for p in out.rglob("*") if p.is_file()]
                size, n_files = sum(p.stat().st_size for p in files), len(files)
                manifest = _manifest_sha(out)
            finally:
                if out != kept:
                    shutil.rmtree(out, ignore_errors=True)
            runs.append({"round": r, "code": side, "wall_s": round(wall, 2),
                         "cpu_s": round(cpu, 1), "peak_rss_mb": round(peak, 1),
                         "size_mb": round(size / 2**20, 1), "files": n_files,
                         "manifest_sha256": manifest, "load_average_1min_before": round(load, 2)})

    def of(side: str) -> list[dict]:
        return [x for x in runs if x["code"] == side]

    mine = of("this")
    figures = {
        "build_manifest_sha256": mine[0]["manifest_sha256"],
        # the same inputs must give the same bytes, round after round
        "build_manifests_agree": len({x["manifest_sha256"] for x in mine}) == 1,
        "build_cpu_s": round(statistics.median(x["cpu_s"] for x in mine), 1),
        "build_load_average_1min_after": round(os.getloadavg()[0], 2),
        "build_version": str(version) + (f"+{profile}" if profile else ""),
        "build_wall_s": round(statistics.median(x["wall_s"] for x in mine), 2),
        "build_peak_rss_mb": max(x["peak_rss_mb"] for x in mine),
        "build_size_mb": mine[0]["size_mb"],
        "build_files": mine[0]["files"],
        "build_workers": workers or os.cpu_count(),
        "build_rounds": runs,
    }
    if ref is not None:
        theirs = of("reference")
        figures |= {
            "build_reference": str(ref),
            "build_reference_wall_s": round(statistics.median(x["wall_s"] for x in theirs), 2),
            "build_reference_cpu_s": round(statistics.median(x["cpu_s"] for x in theirs), 1),
            "build_reference_manifest_sha256": theirs[0]["manifest_sha256"],
            "build_ratio": round(statistics.median(
                a["wall_s"] / b["wall_s"] for a, b in zip(mine, theirs, strict=True)), 3),
        }
    return figures


def _scaling_child(n_parts: int) -> None:
    """In a fresh process: enumerate one pegboard, print one JSON line of figures."""

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder import proximity, synthetic, versions

    # lazy: a subcommand's own dependencies: keeps the CLI's start-up and --help fast
    from builder.states import enumerate_states

    del proximity  # imported (open3d) before the baseline, so growth is the search's own
    cfg = versions.resolve(1).enumeration
    f = synthetic.pegboard(n_parts)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    e = enumerate_states(f, cfg)
    wall = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({
        "parts": n_parts,
        "seconds": round(wall, 2),
        "peak_rss_mb": round(peak / 1024, 1),
        "growth_mb": round((peak - base) / 1024, 1),
        "options": e.effort["options"],
        "found": e.counts["total_before_cap"],
        "kept": e.counts["total_after_cap"],
        "exhaustive": e.exhaustive,
        "bounded_by": e.effort["bounded_by"],
    }))


def bench_scaling(
    furniture: Sequence = (),
    parts: Sequence[int] = (20, 50, 100, 200),
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Enumeration time and memory against part count (version-1 config), one core.

    Each size is a :func:`builder.synthetic.pegboard` enumerated in a fresh child
    process, so its peak resident set is its own (``peak_rss_mb``; ``growth_mb`` is
    the part above the process's size before enumerating). ``furniture`` is ignored.

    Returns ``scaling_per_parts`` (parts -> seconds, peak_rss_mb, growth_mb,
    options, found, kept, exhaustive, bounded_by).
    """

    root = str(Path(__file__).resolve().parent.parent)
    env = {**os.environ, "OMP_NUM_THREADS": "1",
           "PYTHONPATH": os.pathsep.join(filter(None, (root, os.environ.get("PYTHONPATH"))))}
    per: dict[str, dict] = {}
    for n in parts:
        out = subprocess.run(
            [sys.executable, "-c", f"import builder.bench as b; b._scaling_child({n})"],
            check=True, capture_output=True, text=True, env=env,
        )
        per[str(n)] = json.loads(out.stdout.strip().splitlines()[-1])
        if progress:
            progress(f"{n} parts")
    return {"scaling_per_parts": per}


#: Stage name -> function(furniture list, **options) -> figures.
STAGES: dict[str, Callable[..., dict]] = {
    "render": bench_render,
    "enumerate": bench_enumerate,
    "points": bench_points,
    "build": bench_build,
    "scaling": bench_scaling,
}


def run(furniture: Sequence, stages: Sequence[str] = ("render",), **options) -> dict:
    """Every requested stage's figures merged into one dict."""
    out: dict = {"furniture": [f.id for f in furniture]}
    for name in stages:
        out.update(STAGES[name](furniture, **options.get(name, {})))
    return out
