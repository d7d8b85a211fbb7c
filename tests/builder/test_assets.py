"""Asset resolution and the pinned download, against a local HTTP server on loopback."""

from __future__ import annotations

import functools
import hashlib
import http.server
import json
import shutil
import subprocess
import sys
import threading
import time

import pytest

from builder import assets
from builder.errors import AssetError, UnknownNameError
from tests.builder.assets_path import ikea_assets


def _serve(root, timeout_s: float = 600.0):
    """An HTTP server for ``root`` on 127.0.0.1; it also stops by itself after ``timeout_s``."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(root))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    httpd.RequestHandlerClass.log_message = lambda *a, **k: None
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    stopper = threading.Timer(timeout_s, httpd.shutdown)
    stopper.daemon = True
    stopper.start()
    return httpd, stopper


#: The upstream path of the pinned objects folder, mirrored on the loopback server.
UPSTREAM_PATH = assets.UPSTREAM_BASE.split("raw.githubusercontent.com/", 1)[1]


@pytest.fixture
def server(tmp_path):
    """Serve a copy of two furniture from 127.0.0.1 (the copy can be tampered with)."""
    src = ikea_assets()
    root = tmp_path / "served"
    root.mkdir()
    for fid in ("table_lack_0825", "chair_bernhard_0146"):
        shutil.copy(src / f"{fid}.xml", root)
        shutil.copytree(src / fid, root / fid)
    httpd, stopper = _serve(root)
    yield f"http://127.0.0.1:{httpd.server_address[1]}", root
    stopper.cancel()
    httpd.shutdown()
    httpd.server_close()


@pytest.fixture
def mirror(tmp_path):
    """The whole shared copy served under upstream's own path (raw.githubusercontent.com/...)."""
    src = ikea_assets()
    objects = tmp_path / "mirror" / UPSTREAM_PATH
    objects.parent.mkdir(parents=True)
    shutil.copytree(src, objects, ignore=shutil.ignore_patterns("LICENSE", "*.md"))
    httpd, stopper = _serve(tmp_path / "mirror")
    yield f"http://127.0.0.1:{httpd.server_address[1]}/{UPSTREAM_PATH}"
    stopper.cancel()
    httpd.shutdown()
    httpd.server_close()


#: Nothing listens on the discard port of loopback: refused at once, like a machine offline.
OFFLINE_URL = "http://127.0.0.1:9"


def _bare_env(tmp_path, **extra) -> dict:
    """A subprocess environment with no assets anywhere: empty cache, no ASSEMBLY2D_ASSETS."""
    return {
        "XDG_CACHE_HOME": str(tmp_path / "c"),
        "PATH": "/usr/bin:/bin",
        "HOME": str(tmp_path),
        assets.URL_ENV_VAR: OFFLINE_URL,
        **extra,
    }


def test_pinned_hashes_match_shared_copy():
    pinned = assets.pinned_files()
    root = ikea_assets()
    assert len(pinned) >= 200
    for rel in ("table_lack_0825.xml", "table_lack_0825/leg1.stl"):
        assert hashlib.sha256((root / rel).read_bytes()).hexdigest() == pinned[rel]


def test_fetch_from_local_server(server, tmp_path, monkeypatch):
    url, _ = server
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv(assets.ENV_VAR, raising=False)
    dest = assets.fetch(url, furniture=["table_lack_0825"], progress=False)
    assert dest == tmp_path / "cache" / "assembly2d" / "assets"
    assert (dest / "table_lack_0825.xml").is_file()
    assert (dest / "table_lack_0825" / "leg1.stl").is_file()
    assert not (dest / "chair_bernhard_0146.xml").exists()
    # nothing given: the cache is found
    assert assets.resolve() == dest
    # a second fetch keeps verified files
    mtime = (dest / "table_lack_0825.xml").stat().st_mtime_ns
    assets.fetch(url, furniture=["table_lack_0825"], progress=False)
    assert (dest / "table_lack_0825.xml").stat().st_mtime_ns == mtime


def test_checksum_mismatch_is_refused(server, tmp_path):
    url, root = server
    stl = root / "table_lack_0825" / "leg2.stl"
    stl.write_bytes(stl.read_bytes()[:-10] + b"tampered!!")
    dest = tmp_path / "dl"
    with pytest.raises(AssetError, match="checksum mismatch") as info:
        assets.fetch(url, dest=dest, furniture=["table_lack_0825"], progress=False)
    assert "leg2.stl" in str(info.value)
    assert not (dest / "table_lack_0825" / "leg2.stl").exists()
    assert not list(dest.rglob(".fetch-*"))  # no half-written temp file left


def test_unreachable_server(tmp_path):
    with pytest.raises(AssetError, match="download failed"):
        assets.fetch(
            "http://127.0.0.1:9", dest=tmp_path, furniture=["table_lack_0825"], progress=False
        )


def test_resolution_order(tmp_path, monkeypatch):
    src = ikea_assets()  # before ASSEMBLY2D_ASSETS goes
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "empty-cache"))
    monkeypatch.setenv(assets.URL_ENV_VAR, OFFLINE_URL)
    monkeypatch.delenv(assets.ENV_VAR, raising=False)
    with pytest.raises(AssetError, match="--assets DIR or set ASSEMBLY2D_ASSETS"):
        assets.resolve()
    assert assets.resolve(required=False) is None  # no download when not required
    monkeypatch.setenv(assets.ENV_VAR, str(src))
    assert assets.resolve() == src
    assert assets.resolve(tmp_path) == tmp_path  # --assets wins
    with pytest.raises(AssetError, match="no such folder"):
        assets.resolve(tmp_path / "nope")


def test_cli_fetch_and_missing_assets(server, tmp_path):
    url, _ = server
    env = _bare_env(tmp_path)
    out = subprocess.run(
        [sys.executable, "-m", "builder", "inspect", "table_lack_0825"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert "--assets" in out.stderr and "ASSEMBLY2D_ASSETS" in out.stderr
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "builder",
            "assets",
            "fetch",
            "--url",
            url,
            "--furniture",
            "chair_bernhard_0146",
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    assert out.returncode == 0, out.stderr
    out = subprocess.run(
        [sys.executable, "-m", "builder", "inspect", "chair_bernhard_0146", "--json"],
        capture_output=True,
        text=True,
        env=env,
    )
    assert out.returncode == 0, out.stderr


def test_resolve_fetches_what_is_missing(mirror, tmp_path, monkeypatch):
    """Nothing local: the furniture asked for are fetched from $ASSEMBLY2D_ASSETS_URL."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.setenv(assets.URL_ENV_VAR, mirror)
    monkeypatch.delenv(assets.ENV_VAR, raising=False)
    cache = tmp_path / "cache" / "assembly2d" / "assets"
    assert assets.xml_path("table_lack_0825") == cache / "table_lack_0825.xml"
    assert sorted(p.name for p in cache.glob("*.xml")) == ["table_lack_0825.xml"]
    # a second furniture: fetched on demand, the first one kept
    assert assets.resolve(furniture=["chair_bernhard_0146"]) == cache
    assert (cache / "chair_bernhard_0146.xml").is_file()
    pinned = assets.pinned_files()
    for rel in [r for r in pinned if r.startswith(("table_lack_0825", "chair_bernhard_0146"))]:
        assert hashlib.sha256((cache / rel).read_bytes()).hexdigest() == pinned[rel]
    # a typo is not a reason to download
    with pytest.raises(UnknownNameError, match="table_lack_0825"):
        assets.xml_path("table_lack_0826")


def test_offline_without_assets_is_one_line_and_fast(tmp_path):
    """No local copy, no network: exit 2 with one line, no hang, nothing written to --out."""
    out = tmp_path / "out"
    t0 = time.monotonic()
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "builder",
            "build",
            "--version",
            "1",
            "--profile",
            "smoke",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        env=_bare_env(tmp_path),
        timeout=120,
    )
    elapsed = time.monotonic() - t0
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: no IKEA furniture assets"), lines
    assert (
        "--assets" in lines[0] and "ASSEMBLY2D_ASSETS" in lines[0] and "Traceback" not in lines[0]
    )
    assert elapsed < 60, elapsed  # a bound against hanging, not a speed target
    assert not out.exists()


@pytest.mark.slow
def test_build_fetches_pinned_assets_itself(mirror, tmp_path):
    """`build` with nothing local fetches (with checksums) into the cache, then builds."""
    out = tmp_path / "out"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "builder",
            "build",
            "--version",
            "1",
            "--profile",
            "smoke",
            "--furniture",
            "table_lack_0825",
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        env=_bare_env(tmp_path, **{assets.URL_ENV_VAR: mirror}),
        timeout=900,
    )
    assert res.returncode == 0, res.stderr
    assert "fetching 1 pinned furniture" in res.stderr
    cache = tmp_path / "c" / "assembly2d" / "assets"
    assert sorted(p.name for p in cache.glob("*.xml")) == ["table_lack_0825.xml"]
    info = json.loads(next(out.glob("assembly2d/*/dataset_info.json")).read_text())
    assert [f["furniture_id"] for f in info["furniture"]] == ["table_lack_0825"]
    assert not info["failures"]
