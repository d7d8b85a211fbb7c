import json

from baselines.__main__ import main


def test_bench_json_last_line(capsys):
    """One tiny run (smoke settings): both rates measured, ratio their quotient."""
    assert main(["bench", "--budget", "smoke", "--rounds", "2", "--steps", "1", "--json"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    fig = json.loads(out[-1])
    assert fig["train_pairs_per_s"] > 0 and fig["resnet18_images_per_s"] > 0
    assert abs(fig["ratio"] - fig["train_pairs_per_s"] / fig["resnet18_images_per_s"]) < 1e-2
    assert len(fig["rounds"]["train_pairs_per_s"]) == 2
    assert (fig["image_size"], fig["batch_size"], fig["threads"]) == (32, 16, 1)
    assert "ratio" in out[-2]


def test_bench_bad_input_is_one_line(capsys):
    assert main(["bench", "--budget", "nope"]) == 2
    assert capsys.readouterr().err.startswith("error: ")
