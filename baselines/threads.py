"""How many torch CPU threads a baseline runs with (one rule for every baseline).

``ASSEMBLY2D_TORCH_THREADS`` overrides a model's own count; either way the count is at
most the cores this process may run on (``bench-env`` and pinned runs give it one):
more threads than cores only contend.
"""

from __future__ import annotations

import os

from builder.errors import ConfigError

ENV = "ASSEMBLY2D_TORCH_THREADS"


def cpu_cores() -> int:
    """The cores this process may run on (the affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def torch_threads(wanted: int | None) -> int:
    """torch CPU threads: ``$ASSEMBLY2D_TORCH_THREADS``, else ``wanted`` (``None`` or 0:
    every core), at most :func:`cpu_cores`; a malformed variable is refused."""
    env = os.environ.get(ENV)
    if env:
        try:
            n = int(env)
        except ValueError:
            raise ConfigError(f"{ENV}={env!r}: expected an integer") from None
        if n < 1:
            raise ConfigError(f"{ENV}={env!r}: expected >= 1")
    else:
        n = int(wanted) if wanted else cpu_cores()
    return max(1, min(n, cpu_cores()))
