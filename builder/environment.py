"""The libraries whose releases change a dataset's bytes, their pins, and what is installed.

"Same version and sources, same bytes" holds only for the same libraries. Measured on
version 1.3.0 (2026-12-18, one machine, one config):

- embreex 2.17.7.post7 with numpy 2.2.6 against embreex 4.4.0.post1 with numpy 2.4.6:
  169 of the 4,680 drawings and the pairs' difficulty values differ (Embree 2 and 4
  round grazing rays otherwise);
- opencv-python-headless 4.12.0.88 against 5.1.0.95 (all else equal): two point-cloud
  shards and two USD layers differ, poses in their last bits (the tables are equal);
- pyarrow writes its version into every Parquet footer (``created_by``), zstandard and
  pyarrow's bundled zstd decide the compressed bytes.

:data:`PINNED` fixes them (``constraints.txt`` at the repository root repeats it for pip:
the quickstart installs with ``-c constraints.txt``, a test keeps the two equal). Every
build records :func:`installed` in its identity and ``dataset_info.json``: a resumed
build never mixes units made with other libraries, and a folder built with other
libraries is refused like one of another config. Published MANIFEST digests hold for
these pins; a build with other versions warns once (:func:`mismatches`).

The CPU is not pinned: Embree picks its kernels by instruction set, so another machine
can round a grazing ray otherwise (``machine`` is recorded, not compared).
"""

from __future__ import annotations

import platform
import sys
from importlib import metadata

#: Distribution name -> the version the published MANIFESTs were built with.
PINNED: dict[str, str] = {
    "embreex": "4.4.0.post1",
    "jinja2": "3.1.6",
    "manifold3d": "4.0.0",
    "mcap": "1.6.0",
    "numpy": "2.4.6",
    "open3d": "0.20.0",
    "opencv-python-headless": "5.1.0.95",
    "pyarrow": "26.0.1",
    "rtree": "1.4.1",
    "scipy": "1.17.1",
    "trimesh": "5.2.5",
    "usd-core": "26.11",
    "zstandard": "0.26.0",
}


def installed() -> dict:
    """What decides the bytes here: ``{"python": "3.11", "packages": {name: version}}``.

    A package that is not installed is ``None`` (its import fails later, with the
    extra to install).
    """
    packages = {}
    for name in sorted(PINNED):
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            packages[name] = None
    return {"python": f"{sys.version_info.major}.{sys.version_info.minor}", "packages": packages}


def describe() -> dict:
    """:func:`installed` plus the machine (recorded in ``dataset_info.json``, not compared)."""
    return {**installed(), "machine": platform.machine()}


def mismatches(env: dict | None = None) -> list[str]:
    """``"<name> <installed> installed, <pinned> pinned"`` for each package off its pin."""
    got = (env or installed())["packages"]
    return [
        f"{name} {got.get(name)} installed, {want} pinned"
        for name, want in sorted(PINNED.items())
        if got.get(name) != want
    ]


def differences(there: dict | None, here: dict) -> list[str]:
    """How the environment a folder was built in (``there``) differs from ``here``, in words."""
    if not isinstance(there, dict) or not isinstance(there.get("packages"), dict):
        return ["libraries not recorded there"]
    out = []
    if there.get("python") != here.get("python"):
        out.append(f"python {there.get('python')} there, {here.get('python')} here")
    a, b = there["packages"], here["packages"]
    for name in sorted(set(a) | set(b)):
        if a.get(name) != b.get(name):
            out.append(f"{name} {a.get(name)} there, {b.get(name)} here")
    return out


def constraints_text() -> str:
    """``constraints.txt`` as :data:`PINNED` gives it (pip's ``-c`` format)."""
    head = (
        "# The libraries whose releases change a dataset's bytes, pinned to the versions the\n"
        "# published MANIFESTs were built with (builder/environment.py, PINNED; a test keeps\n"
        "# this file equal to it). Install with: pip install -e '.[dev]' -c constraints.txt\n"
    )
    return head + "".join(f"{name}=={v}\n" for name, v in sorted(PINNED.items()))
