"""``render-compare``: a privileged ceiling that redraws the candidate state.

It reads more than a drawing and a cloud: the state's meshes and poses, from the
dataset's OpenUSD layers (``usd/<furniture>/parts.usda`` for the part meshes and the
normalization, ``states.usda`` for each state's part poses). It draws the candidate
state with the dataset's own renderer (:class:`builder.render.LineRenderer`) at every
azimuth of the split's views and scores a pair by the best line F1
(:mod:`builder.difficulty`: line pixels matched within 2 px) between those drawings
and the given one. A conforming state has a view whose drawing is the given drawing,
so its score is 1; what the drawing can show of an error is what it can detect.

It is a ceiling, not a competitor (``privileged = True``): results say so and the
leaderboard shows it apart. A state's drawings at all azimuths are rendered once and
memoized per dataset (as masks: lines and their distance transforms), so the pairs of
one state cost one set of renders.
"""

from __future__ import annotations

import numpy as np

from benchmark.data import PairSet
from benchmark.interfaces import Baseline
from benchmark.progress import track
from benchmark.registry import register_baseline
from builder import camera, difficulty, render, usd
from builder.errors import DatasetError


def _pxr():
    # lazy: usd-core is heavy; only USD output needs it
    from pxr import Sdf

    return Sdf


class UsdScenes:
    """Part meshes and state poses of one dataset, read from its USD layers (memoized)."""

    def __init__(self, root):
        self.root = root
        self._parts: dict[str, tuple] = {}
        self._layers: dict[str, object] = {}

    def _layer(self, path):
        Sdf = _pxr()
        key = str(path)
        if key not in self._layers:
            layer = Sdf.Layer.FindOrOpen(key)
            if layer is None:
                raise DatasetError(f"{path}: cannot open the USD layer")
            self._layers[key] = layer
        return self._layers[key]

    def parts(self, furniture_id: str, usd_path: str):
        """``(prepared parts, normalization (4, 4))`` of a furniture's ``parts.usda``."""

        if furniture_id not in self._parts:
            path = (self.root / usd_path).parent / "parts.usda"
            norm, parts = usd.read_parts(path, furniture_id)
            ordered = [parts[i][:2] for i in range(len(parts))]
            self._parts[furniture_id] = (render.LineRenderer.prepare(ordered, furniture_id), norm)
        return self._parts[furniture_id]

    def poses(self, usd_path: str, prim: str) -> dict[int, np.ndarray]:
        """Part index -> pose (assembled frame) of a state of ``states.usda``."""

        return usd.read_state_poses(self._layer(self.root / usd_path), prim)

    def renderer(self, state_id: str, row) -> render.LineRenderer:
        """The dataset renderer posed as one state (``row``: its ``states`` table row)."""
        prepared, norm = self.parts(row["furniture_id"], row["usd_path"])
        poses = self.poses(row["usd_path"], row["usd_prim"])
        return render.LineRenderer.posed(prepared, {k: norm @ p for k, p in poses.items()},
                                         state_id, merge_faces=difficulty.MERGE_FACES)


def best_line_f1(stack_lines: np.ndarray, stack_dist: np.ndarray, drawing: difficulty.Drawing,
                 tol: float = difficulty.TOL_PX) -> float:
    """Best line F1 between a drawing and a state's drawings at every azimuth.

    Parameters
    ----------
    stack_lines : (a, s, s) bool
    stack_dist : (a, s, s) float32
        Line pixels of the state's drawing at each azimuth, and their distance transforms.
    drawing : Drawing
        The given drawing's masks.
    """
    n_state = stack_lines.reshape(len(stack_lines), -1).sum(axis=1)
    n_draw = int(drawing.lines.sum())
    near = drawing.within(tol)
    hit_p = (stack_lines & near[None]).reshape(len(stack_lines), -1).sum(axis=1)
    precision = np.divide(hit_p, n_state, out=np.zeros(len(n_state)), where=n_state > 0)
    recall = (stack_dist[:, drawing.lines] <= tol).mean(axis=1) if n_draw else np.zeros(
        len(n_state))
    denom = precision + recall
    f1 = np.divide(2 * precision * recall, denom, out=np.zeros_like(denom), where=denom > 0)
    return float(f1.max())


@register_baseline("render-compare")
class RenderCompare(Baseline):
    """Best line F1 between the drawing and the candidate state redrawn at every azimuth."""

    description = ("privileged ceiling: redraws the state from its USD meshes at every "
                   "azimuth, best line F1 against the drawing")
    privileged = True

    def predict(self, pairs: PairSet) -> np.ndarray:
        data = pairs.data
        azimuths = data.azimuths(pairs.split)
        size = int(data.image(pairs.frame["view_id"].iloc[0]).shape[0])
        cams = [camera.Camera(float(a), size=size) for a in azimuths]
        scenes = data.memo.setdefault(("render-compare-usd",), UsdScenes(data.root))
        dmemo = data.memo.setdefault(("render-compare-drawing",), {})
        states = data.states.set_index("state_id")
        frame = pairs.frame
        view_ids = frame["view_id"].to_numpy()
        state_ids, rows = pairs.rows_by_state()
        scores = np.empty(len(pairs), np.float64)
        for i in track(range(len(state_ids)), f"render-compare ({pairs.task})", len(state_ids)):
            sid = state_ids[i]
            renderer = scenes.renderer(sid, states.loc[sid])
            lines = np.stack([difficulty.line_mask(renderer.render(c)) for c in cams])
            dist = np.stack([difficulty.distance_to_lines(m) for m in lines])
            for j in rows[i]:
                v = view_ids[j]
                if v not in dmemo:
                    dmemo[v] = difficulty.Drawing.of(data.image(v))
                scores[j] = best_line_f1(lines, dist, dmemo[v])
        return scores

    def config(self) -> dict:
        return {"tolerance_px": difficulty.TOL_PX, "ink": difficulty.INK,
                "azimuths": "every azimuth of the split's views",
                "reads": "the state's meshes and poses (usd/<furniture>/*.usda)"}
