"""``linedraw``: settings per budget, training on redrawn states, scoring, checkpoints.

See :mod:`baselines.linedraw` for the method. torch is imported when a model is built
or used, not when the registry imports the module.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace

import cv2
import numpy as np

from baselines.checkpointed import Checkpointed
from baselines.linedraw.splat import CHANNELS, splat
from baselines.render_compare import UsdScenes
from baselines.threads import torch_threads
from benchmark.data import PairSet
from benchmark.interfaces import Baseline
from benchmark.progress import track
from benchmark.registry import get_task, register_baseline
from builder import camera, difficulty
from builder.errors import DatasetError
from builder.geometry import rng_for, stable_seed

CHECKPOINT_FORMAT = "assembly2d-linedraw"
CHECKPOINT_VERSION = 1
#: Pixels kept around a splat's covered box when it is scored: more than the network's
#: receptive field (about 34 px), so a crop's logits are the full image's.
MARGIN_PX = 40
#: States whose clouds one scoring pass reads at once.
PREFETCH = 512


@dataclass(frozen=True)
class Settings:
    """Hyper-parameters of one budget (recorded in results and checkpoints).

    Attributes
    ----------
    width : int
        Channels of the network at half resolution.
    radius : int
        Surfel disk radius in pixels (2048-point clouds at 256 px).
    states_per_furniture : int
        Training states drawn per training furniture (each redrawn at one azimuth of
        the split, drawn at random).
    epochs : int
    batch_size : int
    crop : int
        Side of the training crops (centred on a random covered pixel).
    lr, weight_decay : float
        AdamW, one-cycle schedule.
    pos_weight : float
        Weight of line pixels in the binary cross-entropy (lines are ~3.5% of pixels).
    threshold : float
        Logit above which a pixel is a predicted line (0: probability 0.5).
    recall_weight : float
        ``phi = recall_weight * recall - distance`` (chosen on validation).
    match : str
        ``"lines"``: the measures of the predicted lines (logit above ``threshold``);
        ``"soft"``: the same measures weighted by the line probabilities (distance: the
        probability-weighted mean; recall: the mean over the drawing's line pixels of
        the highest probability within 2 px), so no pixel flips at a threshold.
    azimuth_deg : int
        Scoring searches the split's azimuths that are multiples of ``azimuth_deg``
        degrees (all of them where none is, e.g. the ``learned2d`` reward's one goal
        azimuth at ``view="goal"``).
    val_states : int
        Validation states whose line precision and recall are measured per epoch.
    threads : int
    """

    width: int = 32
    radius: int = 3
    states_per_furniture: int = 10
    epochs: int = 6
    batch_size: int = 16
    crop: int = 128
    lr: float = 2e-3
    weight_decay: float = 1e-4
    pos_weight: float = 2.0
    threshold: float = 0.0
    recall_weight: float = 4.0
    match: str = "lines"
    azimuth_deg: int = 10
    val_states: int = 600
    threads: int = 2

    def to_dict(self) -> dict:
        return asdict(self)


SETTINGS: dict[str, Settings] = {
    "smoke": Settings(width=8, states_per_furniture=2, epochs=1, crop=64, val_states=16,
                      azimuth_deg=30),
    # about 6 min on 2 cores on version 2 (5,690 training states, 569 furniture)
    "cpu": Settings(),
    "full": Settings(width=48, states_per_furniture=30, epochs=10, val_states=1500,
                     azimuth_deg=5),
}


def torch_seed_of(seed: int) -> int:
    return stable_seed("linedraw", seed) % (1 << 63)


def balanced_states(states, per_furniture: int, rng: np.random.Generator) -> list[str]:
    """Up to ``per_furniture`` state ids of each furniture of a states table, drawn
    without replacement, furniture in id order, each furniture's in id order."""
    out: list[str] = []
    for _, g in states.sort_values("state_id").groupby("furniture_id", sort=True):
        ids = g["state_id"].to_numpy(str)
        take = rng.choice(len(ids), min(per_furniture, len(ids)), replace=False)
        out += ids[np.sort(take)].tolist()
    return out


def _cover_box(cover: np.ndarray, size: int) -> tuple[int, int, int, int]:
    """``(v0, v1, u0, u1)``: the covered pixels' box with :data:`MARGIN_PX`, on the
    network's 4 px grid (so a crop's strided layers see the full image's grid) and
    clipped to the image (``size`` divisible by 4)."""
    vv = np.flatnonzero(cover.any(axis=1))
    uu = np.flatnonzero(cover.any(axis=0))
    if not len(vv):
        return 0, 4, 0, 4
    box = []
    for lo, hi in ((vv[0], vv[-1] + 1), (uu[0], uu[-1] + 1)):
        box += [max(0, (lo - MARGIN_PX) // 4 * 4), min(size, -(-(hi + MARGIN_PX) // 4) * 4)]
    return tuple(int(b) for b in box)


@register_baseline("linedraw")
class LineDraw(Checkpointed, Baseline):
    """Predicts the cloud's line drawing at each azimuth; line distance and recall
    against the drawing, best azimuth."""

    checkpoint_format = CHECKPOINT_FORMAT
    checkpoint_version = CHECKPOINT_VERSION
    settings_type = Settings
    scoring_settings = ("azimuth_deg", "recall_weight", "match")
    trains = True
    trains_on_meshes = True
    description = ("predicts the line drawing of the cloud's surfel splat at each azimuth "
                   "(a CNN trained on redrawn training states); recall minus distance "
                   "against the drawing, best azimuth")
    options = {
        "checkpoint": "load this trained model (model.pt of an earlier run) instead of training",
        "epochs": "training epochs (default: the budget's)",
        "states_per_furniture": "training states per training furniture (default: the "
                                "budget's)",
        "azimuth_deg": "score the split's azimuths that are multiples of k degrees "
                       "(default: the budget's)",
        "recall_weight": "phi = recall_weight * recall - distance (default: the budget's, "
                         "chosen on validation)",
        "match": "'lines' (default): measure the predicted lines; 'soft': weigh the measures "
                 "by the line probabilities",
    }

    def __init__(self, *, seed=0, budget=None, device="cpu", options=None):
        super().__init__(seed=seed, budget=budget, device=device, options=options)
        self.settings = SETTINGS[self.budget.name]
        self.check_int_options("epochs", "states_per_furniture", "azimuth_deg")
        for key in ("epochs", "states_per_furniture", "azimuth_deg"):
            if self.opts.get(key) is not None:
                self.settings = replace(self.settings, **{key: int(self.opts[key])})
        self.check_choice_option("match", ("lines", "soft"))
        if self.opts.get("match") is not None:
            self.settings = replace(self.settings, match=self.opts["match"])
        w = self.check_float_option("recall_weight", 0.0)
        if w is not None:
            self.settings = replace(self.settings, recall_weight=w)
        self.torch_seed = torch_seed_of(self.seed)
        self.net = None
        self._fused = None  # (net, its scoring copy): see _scoring_net
        self.report: dict | None = None
        self.trained_on: dict | None = None
        self.checkpoint_meta: dict | None = None

    # ------------------------------------------------------------------ pieces
    def _new_net(self, settings: Settings):
        # lazy: torch is heavy; only code that builds a model imports it
        import torch

        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.linedraw.net import LineNet

        with torch.random.fork_rng(devices=[]):
            torch.default_generator.manual_seed(self.torch_seed)
            return LineNet(settings.width)

    def _threads(self) -> None:
        # lazy: torch is heavy; only code that builds a model imports it
        import torch

        torch.set_num_threads(torch_threads(self.settings.threads))

    def _examples(self, data, state_ids: list[str], split: str, what: str):
        """Surfel images and redrawn line masks of states, each at one random azimuth.

        Returns
        -------
        inputs : list of (6, h, w) float16
            Each splat cropped to its covered box (:func:`_cover_box`).
        targets : list of (h, w) bool
            The state's drawing's line pixels in the same box.
        """
        if "usd_path" not in data.states.columns:
            raise DatasetError(f"linedraw: dataset {data.root} has no USD layers to redraw "
                               "training states from (usd/<furniture>/states.usda)")
        states = data.states.set_index("state_id")
        azimuths = np.asarray(data.azimuths(split), dtype=np.int64)
        scenes = data.memo.setdefault(("render-compare-usd",), UsdScenes(data.root))
        inputs, targets = [], []
        for start in range(0, len(state_ids), PREFETCH):
            chunk = state_ids[start:start + PREFETCH]
            pts, nrm = data.clouds(chunk, normals=True)
            for j in track(range(len(chunk)), f"linedraw: redrawing {what} states "
                           f"{start + 1}-{start + len(chunk)} of {len(state_ids)}", len(chunk)):
                sid = chunk[j]
                row = states.loc[sid]
                if not isinstance(row["usd_path"], str) or not row["usd_path"]:
                    raise DatasetError(f"linedraw: state {sid!r} has no USD layer to redraw")
                a = int(azimuths[rng_for("linedraw-azimuth", self.seed, sid).integers(
                    len(azimuths))])
                lines = difficulty.line_mask(
                    scenes.renderer(sid, row).render(camera.Camera(float(a))))
                x = splat(pts[j], nrm[j], a, size=lines.shape[0], radius=self.settings.radius)
                v0, v1, u0, u1 = _cover_box(x[0] > 0, lines.shape[0])
                inputs.append(x[:, v0:v1, u0:u1].astype(np.float16))
                targets.append(lines[v0:v1, u0:u1])
        return inputs, targets

    def _crop(self, x: np.ndarray, y: np.ndarray, rng: np.random.Generator):
        """A ``crop`` x ``crop`` window of one example centred on a random covered pixel
        (zeros beyond its box), mirrored left-right half the time (the normal's x turns)."""
        c = self.settings.crop
        h, w = y.shape
        vv, uu = np.nonzero(x[0] > 0)
        k = int(rng.integers(len(vv))) if len(vv) else -1
        cv, cu = (int(vv[k]), int(uu[k])) if k >= 0 else (h // 2, w // 2)
        xo = np.zeros((CHANNELS, c, c), np.float32)
        yo = np.zeros((c, c), np.float32)
        v0, u0 = cv - c // 2, cu - c // 2
        sv = slice(max(0, v0), min(h, v0 + c))
        su = slice(max(0, u0), min(w, u0 + c))
        dv = slice(sv.start - v0, sv.stop - v0)
        du = slice(su.start - u0, su.stop - u0)
        xo[:, dv, du] = x[:, sv, su]
        yo[dv, du] = y[sv, su]
        if rng.random() < 0.5:
            xo, yo = xo[:, :, ::-1].copy(), yo[:, ::-1].copy()
            xo[2] *= -1.0
        return xo, yo

    def _logits(self, x: np.ndarray, *, scoring: bool = False) -> np.ndarray:
        """``(b, h, w) float32`` line logits of ``(b, 6, h, w)`` surfel images
        (``scoring``: by :meth:`_scoring_net`)."""
        # lazy: torch is heavy; only code that builds a model imports it
        import torch

        self.net.eval()  # batch norm's running statistics, whoever loaded the net
        x = torch.from_numpy(np.ascontiguousarray(x, np.float32))
        with torch.no_grad():
            if scoring:
                return self._scoring_net()(x.contiguous(memory_format=torch.channels_last)
                                           ).numpy()[:, 0]
            return self.net(x).numpy()[:, 0]

    def _scoring_net(self):
        """The trained net as scoring runs it: batch norm folded into the convolutions,
        channels-last memory. About 1.4x faster on a CPU core, logits within ~1e-7 of
        the net's. Built once per net (the reward scores every new state with it)."""
        if self._fused is None or self._fused[0] is not self.net:
            # lazy: torch is heavy; only code that builds a model imports it
            import torch
            from torch.fx.experimental.optimization import fuse

            fused = fuse(self.net.eval()).to(memory_format=torch.channels_last)  # a copy
            self._fused = (self.net, fused)
        return self._fused[1]

    def _line_scores(self, inputs, targets) -> dict:
        """Pixel precision and recall of the predicted lines over examples."""
        tp = fp = fn = 0
        for x, y in zip(inputs, targets, strict=True):
            p = self._logits(x[None])[0] > self.settings.threshold
            tp += int(np.count_nonzero(p & y))
            fp += int(np.count_nonzero(p & ~y))
            fn += int(np.count_nonzero(~p & y))
        return {"precision": tp / max(1, tp + fp), "recall": tp / max(1, tp + fn)}

    # ------------------------------------------------------------------ fitting
    def fit(self, pairs: PairSet) -> None:
        if self.opts.get("checkpoint"):
            self._load_checkpoint(self.opts["checkpoint"])
            return
        # lazy: torch is heavy; only code that builds a model imports it
        import torch
        import torch.nn.functional as F

        self._threads()
        s = self.settings
        data = pairs.data
        have = set(pairs.frame["state_id"].astype(str))
        table = data.states[data.states["state_id"].isin(have)]
        if table.empty:
            raise DatasetError(f"linedraw: no training states in task {pairs.task!r}")
        train_ids = balanced_states(table, s.states_per_furniture,
                                    rng_for("linedraw-states", self.seed, pairs.task))
        t0 = time.perf_counter()
        xs, ys = self._examples(data, train_ids, pairs.split, "training")
        val = self._val_examples(pairs)
        prep_s = time.perf_counter() - t0

        net = self._new_net(s)
        opt = torch.optim.AdamW(net.parameters(), lr=s.lr, weight_decay=s.weight_decay)
        per_epoch = max(1, len(xs) // s.batch_size)
        sched = torch.optim.lr_scheduler.OneCycleLR(opt, s.lr, total_steps=per_epoch * s.epochs)
        pos = torch.tensor(float(s.pos_weight))
        rng = rng_for("linedraw-batches", self.seed)
        curves = {"epoch": [], "train_loss": [], "val_precision": [], "val_recall": []}
        t1 = time.perf_counter()
        with torch.random.fork_rng(devices=[]):
            torch.default_generator.manual_seed(self.torch_seed)
            for epoch in range(1, s.epochs + 1):
                self.net = net.train()
                order = rng.permutation(len(xs))
                total = 0.0
                for b in track(range(per_epoch), f"linedraw: epoch {epoch}/{s.epochs}",
                               per_epoch):
                    idx = order[b * s.batch_size:(b + 1) * s.batch_size]
                    crops = [self._crop(xs[i], ys[i], rng) for i in idx]
                    x = torch.from_numpy(np.stack([c[0] for c in crops]))
                    y = torch.from_numpy(np.stack([c[1] for c in crops]))[:, None]
                    loss = F.binary_cross_entropy_with_logits(net(x), y, pos_weight=pos)
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    sched.step()
                    total += loss.item()
                net.eval()
                got = self._line_scores(*val) if val else {"precision": None, "recall": None}
                curves["epoch"].append(epoch)
                curves["train_loss"].append(total / per_epoch)
                curves["val_precision"].append(got["precision"])
                curves["val_recall"].append(got["recall"])
        train_s = time.perf_counter() - t1
        self.net = net.eval()
        self.trained_on = {"task": pairs.task, "split": pairs.split, "n_states": len(train_ids),
                           "n_furniture": int(table["furniture_id"].nunique()),
                           "dataset": data.describe()}
        self.report = {
            "curves": {self.name: curves},
            "throughput": {"pairs_per_s": per_epoch * s.batch_size * s.epochs / train_s,
                           "train_pairs": len(train_ids), "train_seconds": train_s},
            "redraw_seconds": prep_s, "val_states": len(val[0]) if val else 0,
        }

    def _val_examples(self, pairs: PairSet):
        try:
            val = get_task(pairs.task).pairs(pairs.data, "val")
        except (DatasetError, KeyError, LookupError):
            return None
        data = pairs.data
        have = set(val.frame["state_id"].astype(str))
        table = data.states[data.states["state_id"].isin(have)]
        if table.empty:
            return None
        per = max(1, -(-self.settings.val_states // max(1, table["furniture_id"].nunique())))
        ids = balanced_states(table, per, rng_for("linedraw-val", pairs.task))
        ids = ids[: self.settings.val_states]
        return self._examples(data, ids, val.split, "validation")

    # --------------------------------------------------------------- predicting
    def scoring_azimuths(self, data, split: str) -> np.ndarray:
        a = np.asarray(data.azimuths(split), dtype=np.int64)
        mine = a[a % self.settings.azimuth_deg == 0]
        return mine if len(mine) else a

    def logits(self, points: np.ndarray, normals: np.ndarray, azimuth: float,
               size: int = camera.SIZE) -> np.ndarray:
        """``(size, size) float32``: line logits of one cloud at an azimuth (``-inf``
        beyond the covered box and its margin, where no line is predicted).

        Parameters
        ----------
        points, normals : (n, 3) float32
        """
        if self.net is None:
            raise RuntimeError(f"{self.name}: logits() before fit()")
        x = splat(points, normals, azimuth, size=size, radius=self.settings.radius)
        v0, v1, u0, u1 = _cover_box(x[0] > 0, size)
        out = np.full((size, size), -np.inf, np.float32)
        out[v0:v1, u0:u1] = self._logits(x[None, :, v0:v1, u0:u1], scoring=True)[0]
        return out

    def lines(self, points: np.ndarray, normals: np.ndarray, azimuth: float,
              size: int = camera.SIZE) -> np.ndarray:
        """``(size, size) bool``: the predicted line drawing of one cloud at an azimuth."""
        return self.logits(points, normals, azimuth, size) > self.settings.threshold

    def measures(self, logits: np.ndarray, drawing: difficulty.Drawing) -> tuple[float, float]:
        """``(distance, recall)`` of predicted line ``logits`` against a drawing, by
        :attr:`Settings.match`."""
        if self.settings.match == "lines":
            return difficulty.distance_and_recall(logits > self.settings.threshold, drawing)
        p = 1.0 / (1.0 + np.exp(-logits.astype(np.float64)))
        total = p.sum()
        distance = float((p * drawing.dist).sum() / total) if total > 0 else 0.0
        near = cv2.dilate(p, difficulty.NEAR_KERNEL)
        recall = float(near[drawing.lines].mean()) if drawing.lines.any() else 0.0
        return distance, recall

    def predict(self, pairs: PairSet) -> np.ndarray:
        if self.net is None:
            raise RuntimeError(f"{self.name}: predict() before fit()")
        self._threads()
        data = pairs.data
        azimuths = self.scoring_azimuths(data, pairs.split)
        frame = pairs.frame
        views = frame["view_id"].to_numpy()
        state_ids, rows_of = pairs.rows_by_state()
        memo = data.memo.setdefault(("linedraw-drawing",), {})
        w = self.settings.recall_weight
        best = np.full(len(pairs), -np.inf)
        for start in range(0, len(state_ids), PREFETCH):
            chunk = state_ids[start:start + PREFETCH]
            pts, nrm = data.clouds(list(chunk), normals=True)
            for j in track(range(len(chunk)), f"linedraw ({pairs.task})", len(chunk)):
                rows = rows_of[start + j]
                for v in views[rows]:
                    if v not in memo:
                        memo[v] = difficulty.Drawing.of(data.image(v))
                size = memo[views[rows[0]]].lines.shape[0]
                for a in azimuths:
                    logits = self.logits(pts[j], nrm[j], float(a), size)
                    for r in rows:
                        dist, rec = self.measures(logits, memo[views[r]])
                        best[r] = max(best[r], w * rec - dist)
        # the score is the logistic of phi: the ranking of phi, and learned2d's logit
        # potential gives phi back
        return 1.0 / (1.0 + np.exp(-best))

    # ------------------------------------------------------------------ records
    def training_report(self) -> dict | None:
        return self.report

    def config(self) -> dict:
        return {**self.settings.to_dict(), "budget": self.budget.name,
                "model": f"LineNet(width={self.settings.width}) on {CHANNELS}-channel surfel "
                         f"splats (radius {self.settings.radius} px)",
                "score": "sigmoid(max over azimuths of recall_weight * recall - distance)",
                "tolerance_px": difficulty.TOL_PX, "trained_on": self.trained_on,
                "checkpoint": (self.checkpoint_meta or {}).get("path")}

    def _card_writer(self):
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.linedraw.model_card import write_model_card

        return write_model_card
