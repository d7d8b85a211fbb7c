"""Predictions files of outside models: ``pair_id, score`` as CSV or JSON Lines.

- CSV (``.csv``): a header naming ``pair_id`` and ``score`` (other columns ignored);
- JSONL (``.jsonl``, ``.ndjson``): one object per line with ``pair_id`` and ``score``.

Both are UTF-8 text (a leading byte order mark is allowed); any other suffix is an
unknown format, refused before the file is decoded.

A file is refused (:class:`PredictionsError`, one line naming the file and the
offending lines) when it lacks pair ids of the task's evaluated split, repeats one,
names unknown ones, or has scores that are not numbers, NaN, or outside [0, 1].
Line numbers count from 1 as an editor shows them (a CSV header is line 1).
Scores are parsed with Python's ``float`` and written with ``repr``, so a dumped
baseline's file scores exactly like the baseline.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from benchmark.results import atomic_write
from builder.errors import Assembly2DError

_SHOW = 8


class PredictionsError(Assembly2DError):
    """A predictions file is malformed or does not cover the task's pairs."""


def _lines(items: list, what: str) -> str:
    shown = ", ".join(str(x) for x in items[:_SHOW])
    more = f" and {len(items) - _SHOW} more" if len(items) > _SHOW else ""
    return f"{what} {shown}{more}"


def read_predictions(path: str | Path) -> list[tuple[int, str, object]]:
    """Raw ``(line, pair_id, score)`` entries of a file (score as text or JSON value)."""
    path = Path(path)
    if not path.is_file():
        raise PredictionsError(f"{path}: no such file")
    suffix = path.suffix.lower()
    # the format comes from the name, checked before any byte is decoded
    if suffix not in (".csv", ".jsonl", ".ndjson"):
        raise PredictionsError(f"{path}: unknown format {suffix!r} (use .csv or .jsonl)")
    rows: list[tuple[int, str, object]] = []
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise PredictionsError(f"{path}: unreadable ({exc.strerror or exc})") from None
    if raw.startswith(b"PAR1") or b"\0" in raw[:4096]:
        raise PredictionsError(f"{path}: not a text file (binary content, e.g. Parquet)")
    try:
        text = raw.decode("utf-8-sig")  # a byte order mark (Excel's CSV) is not data
    except UnicodeDecodeError as exc:
        raise PredictionsError(f"{path}: not a text file (not UTF-8: {exc.reason} "
                               f"at byte {exc.start})") from None
    if suffix == ".csv":
        reader = csv.reader(text.splitlines())
        header = next(reader, None)
        if header is None or "pair_id" not in header or "score" not in header:
            raise PredictionsError(f"{path}: line 1 must be a header naming pair_id and score")
        i_id, i_score = header.index("pair_id"), header.index("score")
        for line, rec in enumerate(reader, start=2):
            if not rec:
                continue
            if len(rec) <= max(i_id, i_score):
                raise PredictionsError(f"{path}: line {line} has {len(rec)} fields")
            rows.append((line, rec[i_id], rec[i_score]))
    elif suffix in (".jsonl", ".ndjson"):
        for line, raw in enumerate(text.splitlines(), start=1):
            if not raw.strip():
                continue
            try:
                obj = json.loads(raw)
            except json.JSONDecodeError as exc:
                raise PredictionsError(f"{path}: line {line} is not JSON ({exc.msg})") from None
            if not isinstance(obj, dict) or "pair_id" not in obj or "score" not in obj:
                raise PredictionsError(f"{path}: line {line} lacks pair_id or score")
            rows.append((line, str(obj["pair_id"]), obj["score"]))
    return rows


def _to_float(v: object) -> float | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, int | float):
        return float(v)
    if isinstance(v, str):
        try:
            return float(v.strip())
        except ValueError:
            return None
    return None


def align_scores(path: str | Path, pair_ids) -> np.ndarray:
    """Validate a predictions file against the evaluated pair ids; scores in that order.

    Parameters
    ----------
    path : path
    pair_ids : (n,) str
        The task's evaluated pairs.

    Returns
    -------
    scores : (n,) float64
    """
    path = Path(path)
    rows = read_predictions(path)
    index = {p: i for i, p in enumerate(pair_ids)}
    scores = np.full(len(index), np.nan)
    seen: dict[str, int] = {}
    dup, unknown, not_number, nan, out_of_range = [], [], [], [], []
    for line, pid, raw in rows:
        if pid in seen:
            dup.append(f"{line} ({pid!r}, first on line {seen[pid]})")
            continue
        seen[pid] = line
        if pid not in index:
            unknown.append(f"{line} ({pid!r})")
            continue
        v = _to_float(raw)
        if v is None:
            not_number.append(f"{line} ({raw!r})")
        elif math.isnan(v):
            nan.append(str(line))
        elif not 0.0 <= v <= 1.0:
            out_of_range.append(f"{line} ({v!r})")
        else:
            scores[index[pid]] = v
    missing = [p for p in index if p not in seen]
    problems = []
    if missing:
        problems.append(_lines([repr(p) for p in missing], f"{len(missing)} missing pair ids:"))
    if dup:
        problems.append(_lines(dup, f"{len(dup)} duplicate pair ids on lines"))
    if unknown:
        problems.append(_lines(unknown, f"{len(unknown)} unknown pair ids on lines"))
    if not_number:
        problems.append(_lines(not_number, f"{len(not_number)} non-numeric scores on lines"))
    if nan:
        problems.append(_lines(nan, f"{len(nan)} NaN scores on lines"))
    if out_of_range:
        problems.append(_lines(out_of_range, f"{len(out_of_range)} scores outside [0, 1] on lines"))
    if problems:
        raise PredictionsError(f"{path}: refused: " + "; ".join(problems))
    return scores


def check_scores(scores: np.ndarray, n: int, who: str) -> np.ndarray:
    """A baseline's scores: ``(n,) float64``, finite, in [0, 1]; else a clear error."""
    s = np.asarray(scores, dtype=np.float64)
    if s.shape != (n,):
        raise PredictionsError(f"{who}: returned scores of shape {s.shape}, expected ({n},)")
    bad = np.flatnonzero(~np.isfinite(s) | (s < 0) | (s > 1))
    if len(bad):
        raise PredictionsError(
            f"{who}: {len(bad)} scores not finite or outside [0, 1], e.g. pair #{bad[0]} = "
            f"{float(s[bad[0]])!r}"
        )
    return s


def write_predictions(path: str | Path, pair_ids, scores) -> Path:
    """Write ``pair_id,score`` CSV (scores as ``repr``: exact round trip), atomically."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["pair_id", "score"])
    for p, s in zip(pair_ids, np.asarray(scores, dtype=np.float64), strict=True):
        w.writerow([p, repr(float(s))])
    return atomic_write(path, buf.getvalue())
