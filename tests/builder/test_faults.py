"""Fault injection for ``python -m builder build``, in the manner of crash-consistency tests.

Every scenario drives the real command line in a subprocess: builds are killed with
SIGKILL at points drawn from a seeded ``numpy.random.Generator``, files of a built
dataset are corrupted, deleted or added, two builds race for one ``--out``, and
builds of one config land on folders holding another. The invariant checked after
each: the final MANIFEST equals a clean build's, or the command refuses with one
line (exit 2) and leaves the folder as it was; and no build process is left running.

Builds are version 2's ``smoke`` profile (procedural furniture, no assets) cut with
``--limit``; every subprocess carries a marker in its environment, so processes it
leaves behind (pool workers included) are found through ``/proc`` and killed at the end.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest

from builder import layout, lock, pipeline, versions
from tests.builder.assets_path import ikea_assets

REPO = Path(__file__).resolve().parents[2]
TAG = f"{versions.resolve(2).version}+smoke"
MARK = "ASSEMBLY2D_FAULT_TEST"

pytestmark = pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs /proc")


# ---------------------------------------------------------------- processes
def _marked(mark: str) -> list[int]:
    """Live processes whose environment carries ``MARK=mark`` (zombies excluded)."""
    needle = f"{MARK}={mark}".encode()
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if needle not in (d / "environ").read_bytes().split(b"\0"):
                continue
            state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:  # gone, or not ours to read
            continue
        if state != "Z":
            out.append(int(d.name))
    return sorted(out)


def _kill_marked(mark: str) -> None:
    for pid in _marked(mark):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


@pytest.fixture
def mark():
    """A marker for this test's build processes; anything still running at the end is killed."""
    m = uuid.uuid4().hex
    yield m
    _kill_marked(m)


def _env(mark: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "ASSEMBLY2D_ASSETS"}
    env[MARK] = mark
    return env


def _args(out: Path, *extra: str) -> list[str]:
    return [
        "build",
        "--version",
        "2",
        "--profile",
        "smoke",
        "--out",
        str(out),
        "--quiet",
        *extra,
    ]


def _build(out: Path, *extra: str, mark: str, env: dict | None = None):
    return subprocess.run(
        [sys.executable, "-m", "builder", *_args(out, *extra)],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env or _env(mark),
        timeout=600,
    )


def _start(out: Path, *extra: str, mark: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "builder", *_args(out, *extra)],
        cwd=REPO,
        env=_env(mark),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # so a test can kill the whole group too
    )


def _wait_for(cond, timeout: float = 120.0, step: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(step)
    return cond()


def _no_leftovers(mark: str, timeout: float = 5.0) -> None:
    assert _wait_for(lambda: not _marked(mark), timeout, 0.1), (
        f"build processes still running: {_marked(mark)}"
    )


def _refused(res, folder: Path) -> None:
    """Exit 2 with one line naming ``folder``, no traceback."""
    err = res.stderr.strip()
    assert res.returncode == 2, (res.returncode, err)
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert str(folder) in err, err


def _manifest(root: Path) -> bytes:
    return (root / "MANIFEST").read_bytes()


def _same_manifest(a: Path, b: Path) -> None:
    la, lb = a.read_text().splitlines(), b.read_text().splitlines()
    diff = sorted(set(la) ^ set(lb))
    assert not diff, "files differ: " + ", ".join(sorted({d[66:] for d in diff}))


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """``clean(limit)``: the dataset folder of a clean ``--limit`` build (built once each)."""
    built: dict[int, Path] = {}
    m = uuid.uuid4().hex

    def get(limit: int) -> Path:
        if limit not in built:
            out = tmp_path_factory.mktemp(f"clean{limit}")
            res = _build(out, "--limit", str(limit), "--workers", "2", mark=m)
            assert res.returncode == 0, res.stderr
            built[limit] = out / "assembly2d" / TAG
        return built[limit]

    yield get
    _kill_marked(m)


# ------------------------------------------------------- issue 16, item 1: identity
@pytest.mark.slow
def test_subset_then_other_subset_is_refused(tmp_path, mark):
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    assert _build(out, "--limit", "2", mark=mark).returncode == 0
    before = _manifest(root)
    _refused(_build(out, "--limit", "4", mark=mark), root)
    _refused(_build(out, "--furniture", "bookcase_proc_0000", mark=mark), root)
    assert _manifest(root) == before and pipeline.verify(root) == []
    _no_leftovers(mark)


@pytest.mark.slow
def test_records_of_another_config_are_not_reused(tmp_path, mark, clean):
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    units = root / ".build" / "units"
    proc = _start(out, "--limit", "2", "--workers", "1", mark=mark)
    assert _wait_for(lambda: units.is_dir() and any(units.glob("*.json")))
    proc.kill()
    proc.wait()
    res = _build(out, "--limit", "6", mark=mark)
    if res.returncode == 2:
        _refused(res, root)
    else:  # resumed: then it must be exactly the clean dataset
        assert res.returncode == 0, res.stderr
        _same_manifest(clean(6) / "MANIFEST", root / "MANIFEST")
        assert pipeline.verify(root) == []
    _kill_marked(mark)


# ---------------------------------------------- issue 16, item 2: failures are retried
def _copy_assets(dst: Path, ids: list[str]) -> Path:
    dst.mkdir()
    for fid in ids:
        shutil.copy(ikea_assets() / f"{fid}.xml", dst)
        shutil.copytree(ikea_assets() / fid, dst / fid)
    return dst


@pytest.mark.slow
def test_keep_going_failure_is_retried_after_fix(tmp_path, mark):
    ids = ["table_lack_0825", "chair_bernhard_0146"]
    src = _copy_assets(tmp_path / "assets", ids)
    leg = src / "table_lack_0825" / "leg1.stl"
    saved = leg.read_bytes()
    leg.unlink()

    def v1(out: Path, *extra: str):
        args = ["build", "--version", "1", "--profile", "smoke", "--furniture", *ids]
        args += ["--out", str(out), "--assets", str(src), "--quiet", *extra]
        return subprocess.run(
            [sys.executable, "-m", "builder", *args],
            capture_output=True,
            text=True,
            cwd=REPO,
            env=_env(mark),
            timeout=600,
        )

    out = tmp_path / "out"
    root = out / "assembly2d" / f"{versions.resolve(1).version}+smoke"
    kept = v1(out, "--keep-going")
    assert kept.returncode == 1 and "leg1.stl" in kept.stderr
    leg.write_bytes(saved)  # the user fixes the assets and runs the same command again
    again = v1(out, "--keep-going")
    assert again.returncode == 0, again.stderr
    info = json.loads((root / "dataset_info.json").read_text())
    assert info["failures"] == []
    assert [f["furniture_id"] for f in info["furniture"]] == sorted(ids)
    assert v1(tmp_path / "clean").returncode == 0
    _same_manifest(
        tmp_path / "clean" / "assembly2d" / root.name / "MANIFEST", root / "MANIFEST"
    )
    _no_leftovers(mark)


# ------------------------------------------ issue 16, item 3: stray files and verify
@pytest.mark.slow
def test_stray_files_do_not_enter_manifest(tmp_path, mark):
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    assert _build(out, "--limit", "2", mark=mark).returncode == 0
    before = _manifest(root)
    (root / "views" / "junk.png").write_bytes(b"\x89PNG junk")
    shard = next((root / "pointclouds").glob("*.parquet"))
    shutil.copy(shard, root / "pointclouds" / "train-00000-of-00009.parquet")
    assert _build(out, "--limit", "2", mark=mark).returncode == 0
    assert _manifest(root) == before
    assert pipeline.verify(root) == []
    _no_leftovers(mark)


@pytest.mark.slow
def test_verify_checks_shards_and_counts_against_info(tmp_path, clean):
    root = tmp_path / "copy"
    shutil.copytree(clean(4), root)
    assert pipeline.verify(root) == []
    shards = sorted((root / "pointclouds").glob("train-*.parquet"))
    odd = root / "pointclouds" / "train-00000-of-00006.parquet"
    shutil.copy(shards[0], odd)
    pipeline.write_manifest(root)  # the MANIFEST lists it: only the shard check can see it
    problems = pipeline.verify(root)
    assert any(str(odd) in p for p in problems), problems
    odd.unlink()
    views = sorted((root / "views").rglob("*.png"))
    views[0].unlink()
    pipeline.write_manifest(root)
    problems = pipeline.verify(root)
    assert any("views" in p for p in problems), problems


# ---------------------------------------- issue 16, item 4: workers die with the parent
@pytest.mark.slow
def test_workers_exit_when_build_is_killed(tmp_path, mark):
    out = tmp_path / "out"
    proc = _start(out, "--limit", "6", "--workers", "2", mark=mark)
    # the main process, two workers (and multiprocessing's resource tracker)
    assert _wait_for(lambda: len(set(_marked(mark)) - {proc.pid}) >= 2)
    time.sleep(1.0)
    os.kill(proc.pid, signal.SIGKILL)  # the main process only, as an OOM killer would
    proc.wait()
    _no_leftovers(mark)


# ------------------------------------------- issue 16, item 5: one build per folder
@pytest.mark.slow
def test_concurrent_build_is_refused(tmp_path, mark, clean):
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    first = _start(out, "--limit", "4", "--workers", "1", mark=mark)
    assert _wait_for(lambda: (root / ".build" / "units").is_dir())
    # the first build holds its lock but is stopped while the second tries: on a loaded
    # machine it could otherwise end before the second process has started up
    os.killpg(first.pid, signal.SIGSTOP)
    try:
        second = _build(out, "--limit", "4", "--workers", "1", mark=mark)
        assert first.poll() is None, "the first build ended before the second could race it"
    finally:
        os.killpg(first.pid, signal.SIGCONT)
    _refused(second, root)
    assert "another build" in second.stderr
    assert first.wait(timeout=600) == 0, first.stderr.read()
    _same_manifest(clean(4) / "MANIFEST", root / "MANIFEST")
    _no_leftovers(mark)


# ------------------------------------------------- random kills, then resume (item 6)
def _resumed_is_clean(out: Path, limit: int, mark: str, clean) -> None:
    """Rerunning the build ends with the clean build's MANIFEST, no records, lock or process."""
    root = out / "assembly2d" / TAG
    res = _build(out, "--limit", str(limit), "--workers", "2", mark=mark)
    assert res.returncode == 0, res.stderr
    _same_manifest(clean(limit) / "MANIFEST", root / "MANIFEST")
    assert pipeline.verify(root) == []
    assert not (root / ".build").exists() and not lock.lock_path(root).exists()
    _no_leftovers(mark)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sigkill_during_units_then_resume(tmp_path, mark, clean, seed):
    """Kill after a drawn number of completed units plus a drawn delay; the main or the group."""
    rng = np.random.default_rng(seed)
    done_before, delay = int(rng.integers(0, 4)), float(rng.uniform(0.0, 3.0))
    group = bool(rng.integers(0, 2))
    out = tmp_path / "out"
    units = out / "assembly2d" / TAG / ".build" / "units"
    proc = _start(out, "--limit", "4", "--workers", "2", mark=mark)
    _wait_for(lambda: units.is_dir() and len(list(units.glob("*.json"))) >= done_before)
    time.sleep(delay)
    if group:
        os.killpg(proc.pid, signal.SIGKILL)
    else:
        os.kill(proc.pid, signal.SIGKILL)  # the workers must go by themselves
    proc.wait()
    _no_leftovers(mark)
    _resumed_is_clean(out, 4, mark, clean)


@pytest.mark.slow
@pytest.mark.parametrize("seed, target", [
    (3, "croissant.json"), (6, "tables/pairs/test.parquet"), (7, "dataset_info.json"),
])
def test_sigkill_during_finalize_then_resume(tmp_path, mark, clean, seed, target):
    """Kill as soon as a file of the final step appears (plus a drawn delay up to 10 ms).

    Files written early enough in the final step that the kill lands before it ends (the
    MANIFEST is the last file and ``.build`` goes right after it: killing there races).
    """
    assert target in layout.FINAL_FILES
    rng = np.random.default_rng(seed)
    delay = float(rng.uniform(0.0, 0.01))
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    proc = _start(out, "--limit", "4", "--workers", "1", mark=mark)
    _wait_for(lambda: (root / target).exists() or proc.poll() is not None, step=0.002)
    time.sleep(delay)
    assert proc.poll() is None, f"the build ended before {target} was seen"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert (root / ".build").exists()  # killed inside the final step, not after it
    _resumed_is_clean(out, 4, mark, clean)


@pytest.mark.slow
def test_damaged_records_and_unit_files_are_redone(tmp_path, mark, clean):
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    units = root / ".build" / "units"
    proc = _start(out, "--limit", "4", "--workers", "1", mark=mark)
    _wait_for(lambda: units.is_dir() and len(list(units.glob("*.json"))) >= 2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    first, second = sorted(units.glob("*.json"))[:2]
    first.write_text('{"furniture_id": ')  # a torn record
    rel = sorted(json.loads(second.read_text())["files"])[0]
    data = bytearray((root / rel).read_bytes())
    data[len(data) // 2] ^= 0xFF  # a unit file that rotted after its record was written
    (root / rel).write_bytes(bytes(data))
    _resumed_is_clean(out, 4, mark, clean)


# ------------------------------------------- tamper with a finished dataset (item 6)
@pytest.mark.slow
def test_corrupt_delete_add_then_verify_and_rebuild(tmp_path, mark, clean):
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    shutil.copytree(clean(4), root)
    png = sorted((root / "views").rglob("*.png"))[3]
    png.write_bytes(png.read_bytes()[:-7])
    mcap = sorted((root / "mcap").glob("*.mcap"))[0]
    mcap.unlink()
    junk = root / "usd" / "notes.txt"
    junk.write_text("mine")
    res = subprocess.run(
        [sys.executable, "-m", "builder", "verify", str(root)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert res.returncode == 1 and "Traceback" not in res.stderr
    for p, what in ((png, "changed"), (mcap, "missing"), (junk, "extra file")):
        assert f"{p}: {what}" in res.stderr, res.stderr
    _resumed_is_clean(out, 4, mark, clean)
    assert not junk.exists()


@pytest.mark.slow
def test_unreadable_dataset_info_is_rebuilt(tmp_path, mark, clean):
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    shutil.copytree(clean(4), root)
    (root / "dataset_info.json").write_text("{not json")
    assert any("dataset_info.json" in p for p in pipeline.verify(root))
    _resumed_is_clean(out, 4, mark, clean)


# ------------------------------------------------------------------- locks (item 5)
def test_held_lock_refuses_with_one_line(tmp_path, mark):
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    with lock.hold(root) as path:
        res = _build(out, "--limit", "2", mark=mark)
        assert path.is_file() and str(os.getpid()) in path.read_text()
    _refused(res, root)
    assert "another build" in res.stderr and f"pid {os.getpid()}" in res.stderr
    assert not root.exists() and not lock.lock_path(root).exists()


@pytest.mark.slow
def test_stale_lock_of_dead_process_is_taken_over(tmp_path, mark, clean):
    out = tmp_path / "out"
    root = out / "assembly2d" / TAG
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    path = lock.lock_path(root)
    path.parent.mkdir(parents=True)
    doc = {"pid": dead.pid, "host": os.uname().nodename, "since": "2026-01-01T00:00:00Z"}
    path.write_text(json.dumps(doc))
    _resumed_is_clean(out, 4, mark, clean)
