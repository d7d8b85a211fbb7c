"""Argument checks shared by the command lines (``python -m builder``, ``python -m benchmark``).

Every numeric option is parsed by one of the ``type=`` functions here, so a value out
of range is refused by argparse before any work starts; :class:`OneLineParser` makes
argparse's refusals one line on stderr (exit 2), as the library's own errors are
(:func:`builder.errors.run_cli`).
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path

from builder.errors import ConfigError

#: Most worker processes a build may start: 4 per core of this machine, and 256 at most
#: (a process per unit holds ~0.5 GB; more workers than cores only add memory).
MAX_WORKERS = min(256, 4 * (os.cpu_count() or 1))


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose refusals are one line (``prog: error: ...``), exit 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def int_range(lo: int, hi: int | None = None):
    """``type=`` for an integer in ``[lo, hi]`` (``hi`` None: no upper bound)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < lo or (hi is not None and value > hi):
            bound = f"at least {lo}" if hi is None else f"from {lo} to {hi}"
            raise argparse.ArgumentTypeError(f"{value} is out of range (must be {bound})")
        return value

    parse.__name__ = "integer"  # argparse names the type in some messages
    return parse


def finite_float(text: str) -> float:
    """``type=`` for a finite float (refuses ``inf``, ``nan``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def workers(text: str) -> int:
    """``type=`` for ``--workers``: 1 to :data:`MAX_WORKERS`."""
    return int_range(1, MAX_WORKERS)(text)


#: The numeric ranges the command lines use.
COUNT = int_range(1, 1_000_000)
SEED = int_range(0, 2**63 - 1)
IMAGE_PX = int_range(16, 8192)


def writable_dir(path: str | os.PathLike, what: str = "--out") -> Path:
    """Check that ``path`` can be written: it, or its nearest existing parent, takes a file.

    Nothing is created (a command that fails later leaves no empty folder behind).

    Raises
    ------
    ConfigError
        One line naming ``what`` and the folder, before any work starts.
    """
    p = Path(path)
    for q in (p, *p.parents):
        if q.exists() and not q.is_dir():
            raise ConfigError(f"{what} {p}: cannot write there ({q} is a file, not a folder)")
    existing = next(q for q in (p, *p.parents) if q.exists())
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ConfigError(f"{what} {p}: cannot write there ({reason})") from None
    return p


def writable_file(path: str | os.PathLike, what: str = "--out") -> Path:
    """Check the folder of output file ``path`` is writable (see :func:`writable_dir`)."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{what} {p}: is a folder, expected a file name")
    writable_dir(p.parent, what)
    return p
