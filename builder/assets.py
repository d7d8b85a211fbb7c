"""Where furniture sources come from: a local folder, or the pinned upstream files.

Resolution order for commands that read furniture: ``--assets DIR``, then the
environment variable ``ASSEMBLY2D_ASSETS``, then the download cache
(``$XDG_CACHE_HOME/assembly2d/assets``, filled by ``python -m builder assets fetch``).
"""

from __future__ import annotations

import json
import os
import re
import urllib.error
import urllib.request
from importlib import resources
from pathlib import Path

from builder.errors import AssetError
from builder.store import atomic_path, sha256_file

ENV_VAR = "ASSEMBLY2D_ASSETS"
UPSTREAM_COMMIT = "ed4a905e7beb1daf3af7717d979e0ba93421077a"
UPSTREAM_BASE = (
    "https://raw.githubusercontent.com/clvrai/furniture/"
    f"{UPSTREAM_COMMIT}/furniture/env/models/assets/objects"
)


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "assembly2d" / "assets"


def pinned_files() -> dict[str, str]:
    """Relative path -> sha256 of every pinned upstream file shipped with the project."""
    text = resources.files("builder").joinpath("assets_sha256.json").read_text()
    return json.loads(text)["files"]


def resolve(assets: str | Path | None = None, required: bool = True) -> Path | None:
    """The folder holding ``<furniture>.xml`` files.

    Raises
    ------
    AssetError
        When ``required`` and nothing is found, with a one-line hint.
    """
    for candidate, what in ((assets, "--assets"), (os.environ.get(ENV_VAR), ENV_VAR)):
        if candidate:
            p = Path(candidate).expanduser()
            if not p.is_dir():
                raise AssetError(f"{what} {p}: no such folder")
            return p
    cached = cache_dir()
    if cached.is_dir() and any(cached.glob("*.xml")):
        return cached
    if required:
        raise AssetError(
            "no IKEA furniture assets: pass --assets DIR or set ASSEMBLY2D_ASSETS to a copy "
            "of clvrai/furniture's objects folder, or run `python -m builder assets fetch`"
        )
    return None


#: What a furniture id may look like: letters, digits, ``_``, ``-`` and ``.``, starting
#: with a letter or digit (no ``/``, no ``..``, not absolute: ids name files in one folder).
ID_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,127}")


def check_id(furniture_id: str) -> str:
    """``furniture_id`` if it matches :data:`ID_RE`, else a one-line :class:`AssetError`."""
    if not isinstance(furniture_id, str) or not ID_RE.fullmatch(furniture_id):
        raise AssetError(
            f"furniture id {furniture_id!r}: expected letters, digits, '_', '-' or '.' "
            "(a name in the assets folder, not a path)"
        )
    return furniture_id


def xml_path(furniture_id: str, assets: str | Path | None = None) -> Path:
    """``<assets>/<furniture_id>.xml``; the id is checked and the file must lie in the folder."""
    from builder.errors import UnknownNameError

    check_id(furniture_id)
    root = resolve(assets)
    p = root / f"{furniture_id}.xml"
    if p.is_file() and not p.resolve().is_relative_to(root.resolve()):
        raise AssetError(f"furniture id {furniture_id!r}: {p} leads outside the assets folder")
    if not p.is_file():
        raise UnknownNameError("furniture", furniture_id, [x.stem for x in root.glob("*.xml")])
    return p


def fetch(
    base_url: str = UPSTREAM_BASE,
    dest: str | Path | None = None,
    files: dict[str, str] | None = None,
    furniture: list[str] | None = None,
    progress: bool = True,
) -> Path:
    """Download the pinned files into ``dest`` (default: the cache), checking each sha256.

    Files already present with the right hash are kept. A download whose hash does
    not match is deleted and refused: nothing unverified stays in the cache.
    """
    dest = Path(dest) if dest else cache_dir()
    files = dict(files if files is not None else pinned_files())
    if furniture:
        files = {
            k: v for k, v in files.items() if k.split("/")[0].removesuffix(".xml") in furniture
        }
    dest.mkdir(parents=True, exist_ok=True)
    from rich.progress import track

    items = sorted(files.items())
    for rel, sha in track(items, description="fetching assets", disable=not progress):
        target = dest / rel
        if target.is_file() and sha256_file(target) == sha:
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        url = f"{base_url.rstrip('/')}/{rel}"
        try:
            # the shared atomic helper: temp file, checked, renamed, mode as open() gives
            with atomic_path(target) as tmp:
                with open(tmp, "wb") as out, urllib.request.urlopen(url, timeout=60) as resp:
                    while chunk := resp.read(1 << 20):
                        out.write(chunk)
                got = sha256_file(tmp)
                if got != sha:
                    raise AssetError(
                        f"{url}: checksum mismatch (expected sha256 {sha}, got {got})"
                    )
        except (urllib.error.URLError, OSError) as exc:
            raise AssetError(f"{url}: download failed ({exc})") from None
    return dest
