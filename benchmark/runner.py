"""Running baselines on tasks: one result per (task, baseline, seed)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from benchmark import ablation, metrics, predictions, results
from benchmark.budget import Budget
from benchmark.data import BenchmarkData, PairSet
from benchmark.interfaces import option_kwargs
from benchmark.registry import get_baseline, get_task
from builder.geometry import rng_for

#: Pairs per kind (positives included) kept in each result for the leaderboard's pictures.
SAMPLES_PER_KIND = 2
#: The timings that add up to ``total_s`` (others, like rates, are not durations).
DURATIONS = ("load_s", "fit_s", "predict_s", "metrics_s")


def cap_pairs(pairs: PairSet, max_pairs: int | None, rng: np.random.Generator) -> PairSet:
    """A deterministic sample of at most ``max_pairs`` pairs, stratified by kind.

    Each kind (positive, incomplete, ...) keeps its share (rounded down, at least one).
    """
    if max_pairs is None or len(pairs) <= max_pairs:
        return pairs
    kinds = pairs.frame["negative_kind"].to_numpy()
    keep = []
    for kind in sorted(set(kinds)):
        idx = np.flatnonzero(kinds == kind)
        k = max(1, int(len(idx) * max_pairs / len(pairs)))
        keep.append(rng.choice(idx, min(k, len(idx)), replace=False))
    return pairs.subset(np.sort(np.concatenate(keep)))


def sample_indices(pairs: PairSet) -> np.ndarray:
    """A fixed few pairs of a task/split per kind (hard ones first), for pictures."""
    rng = rng_for("samples", pairs.task, pairs.split)
    f = pairs.frame
    out = []
    for kind in sorted(f["negative_kind"].unique()):
        idx = np.flatnonzero((f["negative_kind"] == kind).to_numpy())
        hard = idx[f["hard"].to_numpy()[idx]]
        pool = hard if len(hard) >= SAMPLES_PER_KIND else idx
        out.extend(rng.choice(pool, min(SAMPLES_PER_KIND, len(pool)), replace=False).tolist())
    return np.array(sorted(out), dtype=np.int64)


def pair_families(pairs: PairSet) -> np.ndarray:
    """``(n,) object``: the error families of each pair's state (``()`` unless misassembled)."""
    st = pairs.data.states.set_index("state_id")["error_families"]
    f = pairs.frame
    fam = st.reindex(f["state_id"].to_numpy()).to_numpy(object)
    mis = (f["negative_kind"] == "misassembled").to_numpy()
    return np.array([tuple(x) if m and x is not None else () for x, m in zip(fam, mis,
                                                                           strict=True)],
                    dtype=object)


def pair_sources(pairs: PairSet) -> np.ndarray:
    """``(n,) object``: ``procedural`` or ``ikea``, the source of each pair's drawn furniture."""
    fam = pairs.data.furniture.set_index("furniture_id")["family"]
    got = fam.reindex(pairs.frame["furniture_id"].to_numpy()).to_numpy(object)
    return np.where(got == "proc", "procedural", "ikea").astype(object)


def score_record(
    pairs: PairSet,
    scores: np.ndarray,
    *,
    baseline: str,
    seed: int,
    budget: Budget,
    device: str,
    timings: dict,
    config: dict | None = None,
    n_train_pairs: int = 0,
    training: dict | None = None,
    privileged: bool = False,
) -> dict:
    """The result record of scores on a task's evaluated pairs (metrics computed here).

    ``training``: a baseline's :meth:`~benchmark.interfaces.Baseline.training_report`, kept as
    the record's ``training`` field; its throughput goes to ``timings`` as
    ``train_pairs_per_s`` (a rate: not part of ``total_s``).
    """
    t0 = time.perf_counter()
    rep = metrics.report(
        pairs.frame, scores, task=pairs.task, split=pairs.split, n_resamples=budget.bootstrap,
        families=pair_families(pairs), sources=pair_sources(pairs),
    )
    timings = {**timings, "metrics_s": time.perf_counter() - t0}
    timings["total_s"] = sum(v for k, v in timings.items() if k in DURATIONS)
    rate = ((training or {}).get("throughput") or {}).get("pairs_per_s")
    if rate is not None:
        timings["train_pairs_per_s"] = float(rate)
    f = pairs.frame
    samples = [
        {
            "pair_id": f["pair_id"].iloc[i],
            "label": int(f["label"].iloc[i]),
            "negative_kind": f["negative_kind"].iloc[i],
            "hard": bool(f["hard"].iloc[i]),
            "score": float(scores[i]),
        }
        for i in sample_indices(pairs)
    ]
    record = {
        "schema_version": results.SCHEMA_VERSION,
        "task": pairs.task,
        "baseline": baseline,
        "seed": int(seed),
        "split": pairs.split,
        "created": results.now_utc(),
        "dataset": pairs.data.describe(),
        "budget": {**budget.to_dict(), "device": device},
        "timings": {k: round(v, 4) for k, v in timings.items()},
        "code_version": results.code_version(),
        "hardware": results.hardware(device),
        "baseline_config": config or {},
        "privileged": bool(privileged),
        "n_train_pairs": int(n_train_pairs),
        **rep,
        "samples": samples,
        **({"training": training} if training is not None else {}),
    }
    # every scored record meets the schema, written or not (write_result checks again)
    results.validate(record, f"<{baseline} on {pairs.task}, seed {seed}>")
    return record


def with_shuffled_drawing_ablation(record: dict, model, test: PairSet, budget: Budget,
                                   baseline_name: str) -> dict:
    """``record`` plus ``ablation.shuffled_drawing``: the same model on shuffled drawings.

    See :mod:`benchmark.ablation`. Its time is ``timings.ablation_s`` (not in ``total_s``).
    """

    t0 = time.perf_counter()
    shuffled = ablation.shuffled_drawings(test)
    scores = predictions.check_scores(model.predict(shuffled), len(shuffled),
                                      f"baseline {baseline_name!r} (shuffled drawings)")
    rep = metrics.report(shuffled.frame, scores, task=test.task, split=test.split,
                         n_resamples=budget.bootstrap)
    entry = ablation.summarize(rep, record["metrics"]["auroc"].get("value"),
                               ablation.reader_bound(test, shuffled))
    timings = {**record["timings"], "ablation_s": round(time.perf_counter() - t0, 4)}
    return {**record, "timings": timings,
            "ablation": {**record.get("ablation", {}), "shuffled_drawing": entry}}


def run_one(
    data: BenchmarkData,
    task_name: str,
    baseline_name: str,
    seed: int,
    budget: Budget,
    device: str,
    *,
    results_dir: str | Path | None = results.DEFAULT_RESULTS,
    predictions_dir: str | Path | None = None,
    options: dict[str, str] | None = None,
) -> dict:
    """Fit (if the baseline trains), predict the task's test pairs, score, write the result.

    ``options``: option values; those the baseline declares (``cls.options``) are
    passed to it, the others ignored (they are meant for other baselines of the run).

    Returns
    -------
    record : dict
        The result record; also written to ``results_dir`` unless it is ``None`` (with
        the training curves as ``<stem>.curves.json`` and the baseline's artifacts), and
        the raw scores to ``predictions_dir/<task>__<baseline>__seed<k>.csv`` if given.
    """
    task = get_task(task_name)
    cls = get_baseline(baseline_name)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    test = task.pairs(data, task.eval_split)
    model = cls(seed=seed, budget=budget, device=device, **option_kwargs(cls, options))
    n_train = 0
    if cls.trains:
        train = task.pairs(data, task.train_split)
        train = cap_pairs(train, model.train_pairs_cap(), rng_for("train-cap", task.name, seed))
        n_train = len(train)
        timings["load_s"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        model.fit(train)
        timings["fit_s"] = time.perf_counter() - t0
    else:
        timings["load_s"] = time.perf_counter() - t0
        timings["fit_s"] = 0.0
    t0 = time.perf_counter()
    scores = model.predict(test)
    timings["predict_s"] = time.perf_counter() - t0
    scores = predictions.check_scores(scores, len(test), f"baseline {baseline_name!r}")
    training = model.training_report() if cls.trains else None
    record = score_record(
        test, scores, baseline=baseline_name, seed=seed, budget=budget, device=device,
        timings=timings, config=model.config(), n_train_pairs=n_train, training=training,
        privileged=getattr(cls, "privileged", False),
    )
    if cls.trains:  # learned models: does the score depend on the drawing at all?
        record = with_shuffled_drawing_ablation(record, model, test, budget, baseline_name)
    if results_dir is not None:
        path = results.write_result(record, results_dir)
        stem = path.name[: -len(".json")]
        if training and training.get("curves"):
            text = json.dumps({"task": task_name, "baseline": baseline_name, "seed": int(seed),
                               "curves": training["curves"]}, indent=2, sort_keys=True,
                              allow_nan=False)
            results.atomic_write(Path(results_dir) / f"{stem}.curves.json", text + "\n")
        model.save_artifacts(Path(results_dir), stem, record)
    if predictions_dir is not None:
        name = results.result_filename(task_name, baseline_name, seed).replace(".json", ".csv")
        predictions.write_predictions(Path(predictions_dir) / name, test.pair_ids, scores)
    return record


def evaluate(
    data: BenchmarkData,
    tasks: list[str],
    baselines: list[str],
    seeds: list[int],
    budget: Budget,
    device: str,
    *,
    results_dir: str | Path | None = results.DEFAULT_RESULTS,
    predictions_dir: str | Path | None = None,
    on_result: Callable[[dict], None] | None = None,
    options: dict[str, str] | None = None,
) -> list[dict]:
    """:func:`run_one` for every (task, baseline, seed), in that order."""
    out = []
    for t in tasks:
        for b in baselines:
            for s in seeds:
                rec = run_one(data, t, b, s, budget, device, results_dir=results_dir,
                              predictions_dir=predictions_dir, options=options)
                if on_result is not None:
                    on_result(rec)
                out.append(rec)
    return out
