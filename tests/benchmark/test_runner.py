from benchmark import runner
from benchmark.budget import get_budget
from benchmark.registry import get_task


def test_runner_caps_the_training_pairs_where_the_baseline_says(synthetic_data, monkeypatch):
    from baselines.simple import BiasProbe

    smoke = get_budget("smoke")
    n_all = len(get_task("conformity").pairs(synthetic_data, "train"))
    got = {}
    fit = BiasProbe.fit

    def spy(self, pairs):
        got["n"] = len(pairs)
        return fit(self, pairs)

    monkeypatch.setattr(BiasProbe, "fit", spy)
    assert BiasProbe(budget=smoke).train_pairs_cap() == smoke.max_train_pairs
    monkeypatch.setattr(BiasProbe, "train_pairs_cap", lambda self: 40)
    rec = runner.run_one(synthetic_data, "conformity", "bias-probe", 0, smoke, "cpu",
                         results_dir=None)
    assert got["n"] == rec["n_train_pairs"] <= 40 < n_all  # a stratified sample of 40
    monkeypatch.setattr(BiasProbe, "train_pairs_cap", lambda self: None)
    rec = runner.run_one(synthetic_data, "conformity", "bias-probe", 0, smoke, "cpu",
                         results_dir=None)
    assert got["n"] == rec["n_train_pairs"] == n_all
