"""Result files: one JSON per (task, baseline, seed), ``<task>__<baseline>__seed<k>.json``.

Schema (``schema_version`` 1)::

    schema_version, task, baseline, seed, split, created (UTC ISO 8601)
    dataset      {name, version, fingerprint, path}
    budget       {name, epochs, max_train_pairs, bootstrap, device}
    timings      {load_s, fit_s, predict_s, metrics_s, total_s}
    code_version "git describe" of the checkout, else the package version
    hardware     {cpu, cpu_count, platform, python, device, gpu}
    baseline_config, n_train_pairs
    metrics      {accuracy|balanced_accuracy|auroc|average_precision|f1: {value, ci95},
                  confusion_matrix [[tn, fp], [fn, tp]], n, n_positive, n_negative, n_furniture}
    per_class    {class: <metrics>}            per_kind {kind: <metrics>} (positives vs kind)
    per_family   {wrong_angle|wrong_site|wrong_face|wrong_end: <metrics>} (positives vs the
                  misassembled negatives of that error family)
    hard         {metrics, per_class, per_kind, per_family} (the hard tier)
    tiers        {subtle|ambiguous: {metrics, per_class, per_kind, per_family} or null}
                  (difficulty tiers of the pairs table; null where the pairs have none)
    per_source   {ikea|procedural: <metrics>} by the drawn furniture's source (those present)
    privileged   true for a baseline that reads more than drawing and cloud (a ceiling)
    curves       {roc, hard_roc, subtle_roc, ambiguous_roc: {fpr, tpr}}
    samples      [{pair_id, label, negative_kind, hard, score}] (a fixed few per task)
    ablation     (baselines that train) {shuffled_drawing: {auroc: {value, ci95},
                  per_class: {class: auroc}, hard_auroc, drop, shuffle}}: the same model
                  on drawings permuted within each class (benchmark/ablation.py);
                  timings then also hold ablation_s (not part of total_s)
    training     (baselines that report it) {curves: {model: {epoch, train_loss,
                  train_accuracy, val_loss, val_accuracy, ...}}, per_class, throughput:
                  {train_pairs, train_seconds, pairs_per_s}, peak_rss_mb, device, ...};
                  timings then also hold train_pairs_per_s (not part of total_s)

Beside a result, ``<stem>.curves.json`` holds the training curves and
``models/<stem>/`` a baseline's artifacts (checkpoint, model card).

Undefined values (e.g. AUROC of a single-class subset) are ``null``.

Assembly tasks (:mod:`benchmark.assembly_tasks`) write the same envelope with
``task_kind = "assembly"``::

    metrics      {success_rate|correct_connection_rate|episode_length|return|dead_end_rate|
                  invalid_rate: {value, ci95}, n_episodes, n_furniture}
    per_class    {class: <metrics>}            per_furniture {furniture: <metrics>}
    episodes     [{furniture, class, episode, success, correct_connections, ...}]
    env          {id, reward, reward_kwargs, ...}
    dataset      {name: "assembly2d-env", version: "Assemble-v1", fingerprint, path, furniture}
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import re
import subprocess
import tempfile
from pathlib import Path

from benchmark.metrics import ASSEMBLY_METRICS, METRICS
from builder.errors import Assembly2DError

SCHEMA_VERSION = 1
DEFAULT_RESULTS = Path("results")
_NAME_RE = re.compile(
    r"^(?P<task>[a-z0-9.-]+)__(?P<baseline>[a-z0-9.-]+)__seed(?P<seed>\d+)\.json$"
)
REQUIRED = ("schema_version", "task", "baseline", "seed", "split", "dataset", "budget",
            "timings", "code_version", "hardware", "metrics", "per_class")
#: Fields each kind of task adds (``task_kind``; absent means ``conformity``).
REQUIRED_BY_KIND = {"conformity": ("per_kind", "hard"), "assembly": ("per_furniture", "episodes")}


class ResultsError(Assembly2DError):
    """A result file is malformed or of an unknown schema version."""


def result_filename(task: str, baseline: str, seed: int) -> str:
    return f"{task}__{baseline}__seed{int(seed)}.json"


def atomic_write(path: str | Path, data: str | bytes) -> Path:
    """Write a file atomically (temp file in the same folder, then ``os.replace``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    raw = data.encode() if isinstance(data, str) else data
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(raw)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give what open() would
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def code_version() -> str:
    """``git describe --always --dirty --tags`` of this checkout, else the package version."""
    here = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=here, capture_output=True, text=True, timeout=10, check=True,
        )
        if out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        from importlib.metadata import version

        return version("assembly2d")
    except Exception:  # noqa: BLE001 - not installed: fall back to the module's version
        from benchmark import __version__

        return __version__


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def hardware(device: str) -> dict:
    """CPU, core count, platform, Python and the device (with the GPU name on CUDA)."""
    gpu = None
    if device == "cuda":
        import torch

        gpu = torch.cuda.get_device_name(0)
    return {
        "cpu": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "device": device,
        "gpu": gpu,
    }


def now_utc() -> str:
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat().replace("+00:00", "Z")


def write_result(record: dict, results_dir: str | Path = DEFAULT_RESULTS) -> Path:
    """Validate and write a record atomically; returns its path."""
    validate(record, "<new result>")
    name = result_filename(record["task"], record["baseline"], record["seed"])
    text = json.dumps(record, indent=2, sort_keys=True, allow_nan=False) + "\n"
    return atomic_write(Path(results_dir) / name, text)


def task_kind(record: dict) -> str:
    """``conformity`` or ``assembly`` (records without ``task_kind`` are conformity)."""
    return record.get("task_kind", "conformity")


def validate(record: dict, where: str) -> None:
    if not isinstance(record, dict):
        raise ResultsError(f"{where}: not a JSON object")
    version = record.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ResultsError(
            f"{where}: schema_version {version!r}, this code reads {SCHEMA_VERSION}"
        )
    kind = task_kind(record)
    if kind not in REQUIRED_BY_KIND:
        raise ResultsError(f"{where}: unknown task_kind {kind!r}")
    missing = [k for k in REQUIRED + REQUIRED_BY_KIND[kind] if k not in record]
    if missing:
        raise ResultsError(f"{where}: missing fields {', '.join(missing)}")
    names = ASSEMBLY_METRICS if kind == "assembly" else METRICS
    _check_metrics(record["metrics"], names, f"{where}: metrics")
    if kind == "conformity":
        hard = record["hard"]
        if not isinstance(hard, dict):
            raise ResultsError(f"{where}: hard must be an object, got {_kind(hard)}")
        _check_metrics(hard.get("metrics"), names, f"{where}: hard.metrics")
    for name in ("per_class", *REQUIRED_BY_KIND[kind][:1]):
        if not isinstance(record[name], dict):
            raise ResultsError(f"{where}: {name} must be an object, got {_kind(record[name])}")


def _kind(v: object) -> str:
    return "null" if v is None else type(v).__name__


def _number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _check_metrics(metrics: object, names, where: str) -> None:
    """Every headline metric an object ``{value: number|null, ci95: [lo, hi]|null}``."""
    if not isinstance(metrics, dict):
        raise ResultsError(f"{where} must be an object, got {_kind(metrics)}")
    for k in names:
        m = metrics.get(k)
        if not isinstance(m, dict) or "value" not in m or "ci95" not in m:
            raise ResultsError(f"{where}.{k} must be an object with value and ci95")
        v, ci = m["value"], m["ci95"]
        if v is not None and not _number(v):
            raise ResultsError(f"{where}.{k}.value must be a number or null, got {v!r}")
        if ci is not None and not (
            isinstance(ci, list) and len(ci) == 2 and all(_number(c) for c in ci)
        ):
            raise ResultsError(f"{where}.{k}.ci95 must be [low, high] or null, got {ci!r}")


def load_results(results_dir: str | Path = DEFAULT_RESULTS) -> list[dict]:
    """Every ``<task>__<baseline>__seed<k>.json`` under ``results_dir``, validated, sorted."""
    d = Path(results_dir)
    if not d.is_dir():
        raise ResultsError(f"{d}: no results folder (run 'python -m benchmark evaluate')")
    out = []
    for path in sorted(d.glob("*.json")):
        m = _NAME_RE.match(path.name)
        if not m:
            continue
        try:
            rec = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ResultsError(f"{path}: unreadable ({exc})") from None
        validate(rec, str(path))
        if (rec["task"], rec["baseline"], str(rec["seed"])) != (
            m["task"], m["baseline"], m["seed"]
        ):
            raise ResultsError(f"{path}: file name does not match its task/baseline/seed")
        out.append(rec)
    if not out:
        raise ResultsError(f"{d}: no result files (<task>__<baseline>__seed<k>.json)")
    return out
