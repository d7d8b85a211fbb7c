"""Where furniture sources come from: a local folder, or the pinned upstream files.

Resolution order for commands that read furniture: ``--assets DIR``, then the
environment variable ``ASSEMBLY2D_ASSETS``, then the download cache
(``$XDG_CACHE_HOME/assembly2d/assets``, filled by ``python -m builder assets fetch``).
When none holds the furniture asked for, the pinned files are fetched into the cache
(progress on stderr, every file checked against its sha256) from the upstream commit,
or from ``$ASSEMBLY2D_ASSETS_URL`` (a mirror laid out like upstream's ``objects``
folder). Without network that fails within seconds, with one line naming the
alternatives.
"""

from __future__ import annotations

import json
import os
import re
import sys
import urllib.error
import urllib.request
from importlib import resources
from pathlib import Path

from rich.console import Console
from rich.progress import track

from builder.errors import AssetError, UnknownNameError
from builder.store import atomic_path, sha256_file

ENV_VAR = "ASSEMBLY2D_ASSETS"
#: Base URL of a mirror of the pinned files (default: the upstream commit on GitHub).
URL_ENV_VAR = "ASSEMBLY2D_ASSETS_URL"
#: Socket timeout per connect / read: an unreachable host fails fast instead of hanging.
TIMEOUT_S = 10.0
UPSTREAM_COMMIT = "ed4a905e7beb1daf3af7717d979e0ba93421077a"
UPSTREAM_BASE = (
    "https://raw.githubusercontent.com/clvrai/furniture/"
    f"{UPSTREAM_COMMIT}/furniture/env/models/assets/objects"
)


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "assembly2d" / "assets"


def download_url() -> str:
    """Where downloads come from: ``$ASSEMBLY2D_ASSETS_URL`` or the pinned upstream commit."""
    return os.environ.get(URL_ENV_VAR) or UPSTREAM_BASE


def pinned_files() -> dict[str, str]:
    """Relative path -> sha256 of every pinned upstream file shipped with the project."""
    text = resources.files("builder").joinpath("assets_sha256.json").read_text()
    return json.loads(text)["files"]


def _furniture_of(rel: str) -> str:
    return rel.split("/")[0].removesuffix(".xml")


def pinned_furniture() -> list[str]:
    """Ids of the pinned upstream furniture, sorted."""
    return sorted({_furniture_of(rel) for rel in pinned_files()})


def _cached(root: Path, furniture: list[str] | None) -> bool:
    """Whether the cache holds every pinned file of ``furniture`` (any furniture: None)."""
    if furniture is None:
        return root.is_dir() and any(root.glob("*.xml"))
    want = set(furniture)
    return all((root / rel).is_file() for rel in pinned_files() if _furniture_of(rel) in want)


def resolve(
    assets: str | Path | None = None,
    required: bool = True,
    furniture: list[str] | None = None,
) -> Path | None:
    """The folder holding ``<furniture>.xml`` files.

    ``--assets`` (``assets``), then ``$ASSEMBLY2D_ASSETS``, then the cache. When
    ``required`` and the cache lacks ``furniture`` (or is empty when ``furniture``
    is None), the pinned files are fetched into it first (see :func:`fetch`).

    Raises
    ------
    AssetError
        A given folder does not exist, or nothing is found and the download fails:
        one line naming ``--assets`` / ``ASSEMBLY2D_ASSETS``.
    """
    for candidate, what in ((assets, "--assets"), (os.environ.get(ENV_VAR), ENV_VAR)):
        if candidate:
            p = Path(candidate).expanduser()
            if not p.is_dir():
                raise AssetError(f"{what} {p}: no such folder")
            return p
    cached = cache_dir()
    if _cached(cached, furniture):
        return cached
    if not required:
        return cached if _cached(cached, None) else None

    url = download_url()
    want = None if furniture is None else set(furniture)
    needed = {k: v for k, v in pinned_files().items() if want is None or _furniture_of(k) in want}
    if not needed:
        raise AssetError(f"none of {', '.join(sorted(want or ()))} is a pinned furniture")
    try:
        # one small file first, quietly: offline, the user sees one error line, no bar
        probe = min(needed)
        fetch(url, cached, files={probe: needed[probe]}, progress=False)
        n = len({_furniture_of(k) for k in needed})
        print(
            f"no local IKEA assets: fetching {n} pinned furniture from {url} into {cached}",
            file=sys.stderr,
        )
        return fetch(url, cached, files=needed, progress=True)
    except AssetError as exc:
        raise AssetError(
            f"no IKEA furniture assets and the download failed ({exc}); pass --assets DIR or "
            f"set {ENV_VAR} to a copy of clvrai/furniture's objects folder "
            f"(or {URL_ENV_VAR} to a mirror)"
        ) from None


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

    check_id(furniture_id)
    explicit = assets or os.environ.get(ENV_VAR)
    if not explicit and furniture_id not in pinned_furniture():
        # the cache only ever holds pinned furniture: don't download for a typo
        raise UnknownNameError("furniture", furniture_id, pinned_furniture())
    root = resolve(assets, furniture=None if explicit else [furniture_id])
    p = root / f"{furniture_id}.xml"
    if p.is_file() and not p.resolve().is_relative_to(root.resolve()):
        raise AssetError(f"furniture id {furniture_id!r}: {p} leads outside the assets folder")
    if not p.is_file():
        raise UnknownNameError("furniture", furniture_id, [x.stem for x in root.glob("*.xml")])
    return p


def fetch(
    base_url: str | None = None,
    dest: str | Path | None = None,
    files: dict[str, str] | None = None,
    furniture: list[str] | None = None,
    progress: bool = True,
) -> Path:
    """Download the pinned files into ``dest`` (default: the cache), checking each sha256.

    Files already present with the right hash are kept. A download whose hash does
    not match is deleted and refused: nothing unverified stays in the cache.
    ``base_url`` defaults to :func:`download_url`. Progress goes to stderr.
    """
    base_url = base_url or download_url()
    dest = Path(dest) if dest else cache_dir()
    files = dict(files if files is not None else pinned_files())
    if furniture:
        files = {
            k: v for k, v in files.items() if k.split("/")[0].removesuffix(".xml") in furniture
        }
    dest.mkdir(parents=True, exist_ok=True)

    items = sorted(files.items())
    bar = track(
        items, description="fetching assets", disable=not progress, console=Console(stderr=True)
    )
    for rel, sha in bar:
        target = dest / rel
        if target.is_file() and sha256_file(target) == sha:
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        url = f"{base_url.rstrip('/')}/{rel}"
        try:
            # the shared atomic helper: temp file, checked, renamed, mode as open() gives
            with atomic_path(target) as tmp:
                with open(tmp, "wb") as out, \
                        urllib.request.urlopen(url, timeout=TIMEOUT_S) as resp:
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
