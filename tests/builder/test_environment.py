"""The libraries that decide a dataset's bytes: pins, records, and folders built with others."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from builder import environment, identity, pipeline, versions
from builder.errors import ConfigError
from tests.builder.assets_path import ikea_assets

REPO = Path(__file__).resolve().parents[2]
SMOKE = versions.resolve(1, "smoke")


def test_constraints_file_is_the_pins():
    # the quickstart installs with -c constraints.txt: a pin changed in one place only
    # would publish MANIFESTs no fresh install reproduces
    assert (REPO / "constraints.txt").read_text() == environment.constraints_text()


def test_installed_names_every_pinned_package():
    env = environment.installed()
    assert sorted(env["packages"]) == sorted(environment.PINNED)
    assert env["python"] == f"{sys.version_info.major}.{sys.version_info.minor}"
    assert all(v for v in env["packages"].values())  # each is a dependency of the builder


def test_mismatches_and_differences_in_words():
    env = environment.installed()
    pinned = {"python": env["python"], "packages": dict(environment.PINNED)}
    assert environment.mismatches(pinned) == []
    off = {"python": env["python"], "packages": {**environment.PINNED, "embreex": "2.17.7"}}
    assert environment.mismatches(off) == ["embreex 2.17.7 installed, 4.4.0.post1 pinned"]
    assert environment.differences(off, pinned) == ["embreex 2.17.7 there, 4.4.0.post1 here"]
    assert environment.differences(None, pinned) == ["libraries not recorded there"]
    assert environment.differences(pinned, pinned) == []


def test_identity_depends_on_the_libraries(monkeypatch):
    here = identity.Identity.of(SMOKE)
    assert here.environment == environment.installed()
    other_env = {**here.environment,
                 "packages": {**here.environment["packages"], "opencv-python-headless": "4.12.0"}}
    monkeypatch.setattr(environment, "installed", lambda: other_env)
    there = identity.Identity.of(SMOKE)
    assert there.digest != here.digest
    assert any("opencv-python-headless 4.12.0 there" in d for d in here.differences(there))
    # an identity file written before libraries were recorded reads back as "not recorded"
    old = {k: v for k, v in here.to_json().items() if k != "environment"}
    assert identity.Identity.from_json(old).environment is None
    assert "libraries not recorded there" in here.differences(identity.Identity.from_json(old))


def test_dataset_records_its_libraries(smoke_dataset):
    info = json.loads((smoke_dataset / "dataset_info.json").read_text())
    env = info["environment"]
    assert env["packages"] == environment.installed()["packages"] and env["machine"]
    card = (smoke_dataset / "README.md").read_text()
    assert f"embreex {env['packages']['embreex']}" in card


def test_folder_built_with_other_libraries_is_refused(smoke_out, tmp_path):
    src = smoke_out / "assembly2d" / f"{SMOKE.version}+smoke"
    out = tmp_path / "out"
    root = out / "assembly2d" / src.name
    shutil.copytree(src, root)
    info = json.loads((root / "dataset_info.json").read_text())
    info["environment"]["packages"]["embreex"] = "2.17.7.post7"
    (root / "dataset_info.json").write_text(json.dumps(info))
    before = (root / "MANIFEST").read_bytes()
    with pytest.raises(ConfigError, match=r"embreex 2\.17\.7\.post7 there"):
        pipeline.build(SMOKE, out=out, assets=str(ikea_assets()), progress=False)
    assert (root / "MANIFEST").read_bytes() == before  # nothing touched


def test_build_warns_when_off_the_pins(tmp_path):
    # a library off its pin: the build still runs, and says its bytes are not the published ones
    code = (
        "import sys; from builder import environment, cli;"
        "environment.PINNED['numpy'] = '0.0.1';"
        "sys.exit(cli.main(sys.argv[1:]))"
    )
    res = subprocess.run(
        [sys.executable, "-c", code, "build", "--version", "2", "--profile", "smoke",
         "--limit", "1", "--out", str(tmp_path / "o"), "--quiet"],
        capture_output=True, text=True, cwd=REPO, timeout=600,
    )
    assert res.returncode == 0, res.stderr
    warning = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warning) == 1 and "numpy" in warning[0] and "0.0.1 pinned" in warning[0]
