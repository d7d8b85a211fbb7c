import json

import numpy as np

from baselines.__main__ import main


def test_bench_json_last_line(capsys):
    """One tiny run (smoke settings): both rates measured, ratio their quotient."""
    assert main(["bench", "--budget", "smoke", "--rounds", "2", "--steps", "1", "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    fig = json.loads(out[-1])
    assert fig["train_pairs_per_s"] > 0 and fig["resnet18_images_per_s"] > 0
    r = fig["rounds"]
    assert len(r["train_pairs_per_s"]) == len(r["ratio"]) == 2
    assert abs(fig["ratio"] - np.median(np.array(r["train_pairs_per_s"])
                                        / np.array(r["resnet18_images_per_s"]))) < 1e-2
    assert (fig["image_size"], fig["batch_size"], fig["threads"]) == (32, 16, 1)
    assert "ratio" in out[-2]


def test_bench_bad_input_is_one_line(capsys):
    assert main(["bench", "--budget", "nope"]) == 2
    assert capsys.readouterr().err.startswith("error: ")
