"""Session fixtures shared by the builder and benchmark tests: a real smoke build."""

from __future__ import annotations

from pathlib import Path

import pytest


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
    """The built smoke dataset folder (``OUT/assembly2d/1.1.0+smoke``)."""
    return smoke_out / "assembly2d" / "1.1.0+smoke"
