"""Session fixtures shared by the builder and benchmark tests: a real smoke build."""

from __future__ import annotations

import os
from pathlib import Path

import pytest


def pytest_configure(config):
    """Under pytest-xdist (``-n``), give each worker its own share of the CPUs.

    The code sizes its threads and build workers by the CPUs it may use
    (``os.sched_getaffinity``): unpinned, two test workers on two cores would each run
    two torch threads and two build processes, and oversubscribed OpenMP threads spin
    (a training test took 98 s instead of 26 s).
    """
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    n = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
    if not worker.startswith("gw") or n < 2 or not hasattr(os, "sched_setaffinity"):
        return
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < n:
        return
    mine = cpus[int(worker[2:]) % n :: n]
    os.sched_setaffinity(0, set(mine))
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(len(mine))


@pytest.fixture(scope="session")
def smoke_out(tmp_path_factory) -> Path:
    """``--out`` of a smoke build of version 1 (built once per test session)."""
    from builder import pipeline, versions
    from tests.builder.assets_path import ikea_assets

    out = tmp_path_factory.mktemp("smoke-out")
    pipeline.build(
        versions.resolve(1, "smoke"), out=out, assets=str(ikea_assets()), workers=2, progress=False
    )
    return out


@pytest.fixture(scope="session")
def smoke_dataset(smoke_out) -> Path:
    """The built smoke dataset folder (``OUT/assembly2d/<newest 1.x.y>+smoke``)."""
    from builder import versions

    return smoke_out / "assembly2d" / f"{versions.resolve(1).version}+smoke"


@pytest.fixture(scope="session")
def smoke2_dataset(tmp_path_factory) -> Path:
    """The dataset folder of a smoke build of version 2 (generated furniture only), made
    with no IKEA assets reachable (no ``$ASSEMBLY2D_ASSETS``, an empty cache); built once
    per test session (a build costs about half a minute)."""
    from builder import pipeline, versions

    out = tmp_path_factory.mktemp("smoke2-out")
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("ASSEMBLY2D_ASSETS", raising=False)
        mp.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("smoke2-no-cache")))
        return pipeline.build(versions.resolve(2, "smoke"), out=out, workers=2, progress=False)
