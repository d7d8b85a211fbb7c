"""Contact sheets of procedural furniture (builder/sheets.py)."""

import numpy as np

from builder import sheets


def test_class_sheet(tmp_path):
    sheet = sheets.class_sheet("stool", n=4, cols=2, size=64)
    assert sheet.dtype == np.uint8 and sheet.ndim == 2
    assert sheet.shape[1] == 2 * 64 and sheet.shape[0] > 2 * 64
    assert (sheet < 128).any() and (sheet == 255).mean() > 0.5  # black lines on white
    paths = sheets.write_class_sheets(tmp_path, classes=("bench",), n=2, size=64)
    assert [p.name for p in paths] == ["bench.png"] and paths[0].stat().st_size > 0


def test_cli_procedural_sheet_writes_one_png_per_class(tmp_path, capsys):
    from builder import cli

    assert cli.main(["procedural", "--class", "stool", "-n", "2", "--sheet", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stool.png"]
    assert "wrote" in capsys.readouterr().err


def test_furniture_sheet_rows_of_azimuths_then_states(tmp_path):
    import cv2

    from builder import cli, procedural, versions

    # the CLI names the newest version's furniture (its seed)
    f = procedural.load("bench_proc_0001", seed=versions.newest().seed)
    picked = sheets.sheet_states(f)
    assert picked[0].kind == "complete" and 1 < len(picked) <= 4
    assert [s.id for s in sheets.sheet_states(f)] == [s.id for s in picked]  # deterministic
    sheet = sheets.furniture_sheet(f, [0, 90, 180, 270, 45], size=64)
    assert sheet.dtype == np.uint8 and sheet.shape[1] == 4 * 64
    assert sheet.shape[0] > 3 * 64  # two rows of azimuths, one of states, a title
    out = tmp_path / "s.png"
    args = ["sheet", f.id, "--azimuths", "0", "90", "180", "270", "45", "--size", "64"]
    assert cli.main([*args, "--out", str(out)]) == 0
    assert np.array_equal(cv2.imread(str(out), cv2.IMREAD_UNCHANGED), sheet)
