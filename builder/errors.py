"""The builder's error hierarchy.

Expected failures (bad input, missing assets, unknown names) raise a subclass of
:class:`Assembly2DError`; the CLI prints its message on one line and exits non-zero
without a traceback. Anything else is a bug.
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Iterable


def _rebuild(cls: type, message: str, state: dict) -> Exception:
    err = Exception.__new__(cls)
    Exception.__init__(err, message)
    err.__dict__.update(state)
    return err


class Assembly2DError(Exception):
    """Base class of every expected error."""

    exit_code = 2

    def __reduce__(self):
        # subclasses take other constructor arguments: pickle (for worker processes) by message
        return _rebuild, (type(self), str(self), dict(self.__dict__))


class FurnitureError(Assembly2DError):
    """A furniture source is malformed: names the furniture and the file."""

    def __init__(self, furniture: str, path: object, message: str):
        self.furniture = furniture
        self.path = str(path) if path is not None else None
        where = f" ({self.path})" if self.path else ""
        super().__init__(f"furniture {furniture!r}{where}: {message}")


class AssetError(Assembly2DError):
    """Assets are missing, unreachable or fail their checksum."""


class ConfigError(Assembly2DError):
    """A version, profile, option or output folder is not acceptable."""


class SeedMismatchError(ConfigError):
    """A checkpoint was trained with another seed than the run asks for.

    ``path`` and ``trained_seed`` let a caller that passed the checkpoint under another
    flag (the ``learned2d`` reward's ``--reward-checkpoint``) name its own fix.
    """

    def __init__(self, path, trained_seed):
        self.path, self.trained_seed = str(path), trained_seed
        super().__init__(f"--checkpoint {path}: trained with seed {trained_seed}; "
                         f"run with --seeds {trained_seed}")


class DatasetError(Assembly2DError):
    """A built dataset is missing, incomplete or corrupted."""


class MissingDependencyError(Assembly2DError):
    """An optional dependency is not installed; the message names the extra."""

    def __init__(self, package: str, extra: str):
        super().__init__(
            f"{package} is not installed: pip install 'assembly2d[{extra}]' "
            f"(or pip install {package})"
        )


class UnknownNameError(Assembly2DError, KeyError):
    """A lookup by name failed; suggests the nearest known names."""

    def __init__(self, kind: str, name: str, known: Iterable[str]):
        known = sorted(known)
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        listing = "" if close else f"; known: {', '.join(known)}" if len(known) <= 30 else ""
        self.name = name
        Exception.__init__(self, f"unknown {kind} {name!r}{hint}{listing}")

    def __str__(self) -> str:  # KeyError would repr() the message
        return self.args[0]


def run_cli(func, args) -> int:
    """Run a CLI command: expected errors print one line and return their exit code."""

    try:
        return func(args)
    except Assembly2DError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
