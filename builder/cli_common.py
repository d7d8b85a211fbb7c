"""Conventions both command lines share: ``--version``, examples in ``--help``, ``-v``/``-q``.

Diagnostics go through :mod:`logging` (module loggers ``builder.*``, ``benchmark.*``,
``baselines.*``) to standard error; progress bars and a command's results are not
logs and are unaffected. Levels: ``-q`` warnings only, ``-qq`` errors only, default
info, ``-v`` debug.
"""

from __future__ import annotations

import argparse
import logging
import sys
from importlib.metadata import PackageNotFoundError, version

from builder.cliargs import OneLineParser

#: The packages whose loggers the command lines configure.
PACKAGES = ("builder", "benchmark", "baselines")
_LEVELS = {-2: logging.ERROR, -1: logging.WARNING, 0: logging.INFO, 1: logging.DEBUG}


def package_version() -> str:
    """The installed distribution's version, else the source tree's ``__version__``."""

    try:
        return version("assembly2d")
    except PackageNotFoundError:  # run from a checkout that is not installed
        # lazy: optional dependency: a missing one gets a clear message
        from builder import __version__

        return __version__


def new_parser(prog: str, description: str, examples: str) -> argparse.ArgumentParser:
    """A top-level parser with ``--version``, ``-v``/``-q`` and an examples epilog."""
    ap = OneLineParser(
        prog=prog,
        description=description,
        epilog="examples:\n" + examples.strip("\n"),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--version", action="version", version=f"%(prog)s (assembly2d) {package_version()}"
    )
    # dests apart from the subcommands' own (build --quiet): subparsers share the namespace
    ap.add_argument(
        "-v", "--verbose", dest="log_verbose", action="count", default=0,
        help="more diagnostics (debug messages)",
    )
    ap.add_argument(
        "-q", "--quiet", dest="log_quiet", action="count", default=0,
        help="fewer diagnostics: -q warnings only, -qq errors only",
    )
    return ap


class _Handler(logging.StreamHandler):
    """Writes to the *current* ``sys.stderr`` (tests and callers may swap it)."""

    def __init__(self):
        super().__init__()

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value):  # StreamHandler.__init__ assigns it; always stderr here
        pass


def setup_logging_from(args: argparse.Namespace) -> int:
    """:func:`setup_logging` from a namespace parsed by a :func:`new_parser` parser."""
    return setup_logging(getattr(args, "log_verbose", 0), getattr(args, "log_quiet", 0))


def setup_logging(verbose: int = 0, quiet: int = 0) -> int:
    """Configure the package loggers for a command line run; returns the level set.

    Idempotent: a second call replaces the handler the first one added.
    """
    level = _LEVELS[max(-2, min(1, int(verbose) - int(quiet)))]
    for name in PACKAGES:
        logger = logging.getLogger(name)
        for h in [h for h in logger.handlers if isinstance(h, _Handler)]:
            logger.removeHandler(h)
        handler = _Handler()
        handler.setFormatter(logging.Formatter("%(levelname)s: %(message)s"
                                               if level == logging.DEBUG else "%(message)s"))
        logger.addHandler(handler)
        logger.setLevel(level)  # propagation stays on: an application's handlers still see it
    return level
