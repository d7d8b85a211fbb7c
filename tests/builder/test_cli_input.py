"""Hostile-but-fair command lines (issue 16 item 6): one line on stderr and exit 2.

Every case runs the CLI in-process; argparse's own refusals (``SystemExit(2)``) count
as exit 2 as long as they are one line too.
"""

from __future__ import annotations

import os
import stat

import pytest

from builder.cli import main


def _run(argv, capsys) -> tuple[int, list[str]]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    return code, err


def _refused(argv, capsys, *words) -> str:
    code, err = _run(argv, capsys)
    assert code == 2, err
    assert len(err) == 1, err
    for w in words:
        assert w in err[0], err[0]
    return err[0]


def _not_a_dir(tmp_path):
    # root may write anywhere; a regular file where a folder should be stops everyone
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    return blocker / "sub"


def test_render_into_unwritable_out(tmp_path, capsys):
    out = _not_a_dir(tmp_path) / "x.png"
    _refused(["render", "table_proc_0000", "--azimuth", "30", "--out", str(out)], capsys,
             "blocker")


def test_build_into_unwritable_out(tmp_path, capsys):
    out = _not_a_dir(tmp_path)
    _refused(["build", "--version", "2", "--profile", "smoke", "--limit", "1", "--quiet",
              "--out", str(out)], capsys, "blocker")


@pytest.mark.parametrize("azimuth", ["inf", "-inf", "nan"])
def test_render_refuses_non_finite_azimuth(tmp_path, capsys, azimuth):
    out = tmp_path / "x.png"
    _refused(["render", "table_proc_0000", "--azimuth", azimuth, "--out", str(out)], capsys,
             "--azimuth")
    assert not out.exists()


@pytest.mark.parametrize(
    "argv, flag",
    [
        (["build", "--version", "1", "--workers", "0"], "--workers"),
        (["build", "--version", "1", "--workers", "-3"], "--workers"),
        (["build", "--version", "1", "--workers", "100000"], "--workers"),
        (["build", "--version", "1", "--limit", "0"], "--limit"),
        (["build", "--version", "1", "--limit", "-1"], "--limit"),
        (["bench", "--workers", "0"], "--workers"),
        (["bench", "--views", "0"], "--views"),
        (["bench", "--size", "3"], "--size"),
        (["render", "x", "--azimuth", "0", "--size", "-5", "--out", "x.png"], "--size"),
        (["sheet", "--class", "table", "-n", "0", "--out", "x.png"], "-n"),
        (["sheet", "--class", "table", "--seed", "-1", "--out", "x.png"], "--seed"),
        (["procedural", "-n", "-2"], "-n"),
        (["procedural", "--seed", "-1"], "--seed"),
    ],
)
def test_numeric_arguments_are_range_checked(tmp_path, monkeypatch, capsys, argv, flag):
    # a command that wrongly runs must write its x.png into tmp_path, not the checkout
    monkeypatch.chdir(tmp_path)
    _refused(argv, capsys, flag)
    assert not (tmp_path / "x.png").exists()


@pytest.mark.parametrize("fid", ["../x", "/etc/passwd", "a/b", "..", ".hidden"])
def test_furniture_id_outside_the_assets_is_refused(tmp_path, capsys, fid):
    assets = tmp_path / "assets"
    assets.mkdir()
    (assets / "table_toy_0001.xml").write_text("<mujoco/>")
    (tmp_path / "x.xml").write_text("<mujoco/>")  # what ../x would read
    line = _refused(["inspect", fid, "--assets", str(assets)], capsys, "furniture id")
    assert "x.xml" not in line


def test_render_png_has_normal_permissions(tmp_path, capsys):
    out = tmp_path / "x.png"
    old = os.umask(0o022)
    try:
        assert main(["render", "table_proc_0000", "--azimuth", "30", "--size", "32",
                     "--out", str(out)]) == 0
        sheet = tmp_path / "s.png"
        assert main(["sheet", "--class", "stool", "-n", "1", "--size", "32",
                     "--out", str(sheet)]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert stat.S_IMODE(sheet.stat().st_mode) == 0o644



def test_procedural_ids_name_the_version_s_furniture(smoke2_dataset, tmp_path, capsys):
    """A procedural id is generated with the chosen version's seed (default: the newest):
    its drawing is the build's, byte for byte, and its complete state exports; another
    version's seed names other furniture and is refused."""
    import cv2

    from builder.reader import DatasetReader

    r = DatasetReader(smoke2_dataset)
    view = r.table("views").query("furniture_id == 'table_proc_0008'").iloc[-1]
    png = tmp_path / "view.png"
    for extra in ([], ["--version", "2"]):
        assert main(["render", "table_proc_0008", "--azimuth", str(view["azimuth"]),
                     "--out", str(png), *extra]) == 0
        assert (cv2.imread(str(png), 0) == cv2.imread(str(smoke2_dataset / view["path"]), 0)).all()
    states = r.states.query("furniture_id == 'table_proc_0008' and kind == 'complete'")
    out = tmp_path / "state.usda"
    assert main(["export-usd", states["state_id"].iloc[0], "--out", str(out)]) == 0
    assert out.is_file()
    _refused(["render", "table_proc_0008", "--azimuth", "0", "--version", "1", "--out",
              str(tmp_path / "x.png")], capsys, "table_proc_0008", "version 1.")
    _refused(["inspect", "table_proc_0999"], capsys, "table_proc_0999", "--version")
