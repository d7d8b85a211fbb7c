"""Result files: one JSON per (task, baseline, seed), ``<task>__<baseline>__seed<k>.json``.

Schema (``schema_version`` 1; the JSON Schema ``benchmark/schemas/result.schema.json``,
package data, is the contract every written, scored or loaded result is checked against)::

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
                  per_class: {class: auroc}, hard_auroc, drop, shuffle, perfect_reader:
                  {auroc, drop, reader}}}: the same model on drawings permuted within
                  each class, and a perfect reader's figures on that shuffle
                  (benchmark/ablation.py);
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
import functools
import json
import os
import platform
import re
import subprocess
import tempfile
from importlib import resources
from pathlib import Path

import jsonschema

from builder.errors import Assembly2DError

SCHEMA_VERSION = 1
DEFAULT_RESULTS = Path("results")
_NAME_RE = re.compile(
    r"^(?P<task>[a-z0-9.-]+)__(?P<baseline>[a-z0-9.-]+)__seed(?P<seed>\d+)\.json$"
)
#: The JSON Schema of a result file (package data).
SCHEMA_RESOURCE = ("benchmark", "schemas/result.schema.json")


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
        # lazy: optional dependency: a missing one gets a clear message
        from importlib.metadata import version

        return version("assembly2d")
    except Exception:  # noqa: BLE001 - not installed: fall back to the module's version
        # lazy: optional dependency: a missing one gets a clear message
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
        # lazy: torch is heavy; only code that builds a model imports it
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


def schema() -> dict:
    """The result JSON Schema (draft 2020-12), read from the package data."""
    return json.loads(_schema_text())


@functools.cache
def _schema_text() -> str:

    package, name = SCHEMA_RESOURCE
    return resources.files(package).joinpath(name).read_text(encoding="utf-8")


@functools.cache
def _validator():
    try:
        # lazy: optional dependency: a missing one gets a clear message
        import jsonschema
    except ImportError:  # pragma: no cover - jsonschema is a core dependency
        # lazy: optional dependency: a missing one gets a clear message
        from builder.errors import MissingDependencyError

        raise MissingDependencyError("jsonschema", "dev") from None
    doc = schema()
    cls = jsonschema.validators.validator_for(doc)
    cls.check_schema(doc)
    return cls(doc)


def _one_line(text: str, limit: int = 160) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def validate(record: dict, where: str) -> None:
    """Check ``record`` against the result schema; ``where`` names the file in errors.

    Raises :class:`ResultsError` with one line: ``<where>: <JSON path>: <what is wrong>``
    (the most relevant error, :func:`jsonschema.exceptions.best_match`).
    """

    if not isinstance(record, dict):
        raise ResultsError(f"{where}: $: not a JSON object")
    version = record.get("schema_version")
    if version != SCHEMA_VERSION:  # checked first: another version needs other code
        raise ResultsError(
            f"{where}: $.schema_version: schema_version {version!r}, this code reads "
            f"{SCHEMA_VERSION}"
        )
    error = jsonschema.exceptions.best_match(_validator().iter_errors(record))
    if error is not None:
        raise ResultsError(f"{where}: {error.json_path}: {_one_line(error.message)}")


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
