"""``viewmatch``: the drawing compared with the cloud's projections at every azimuth.

See :mod:`baselines.viewmatch` for the method; this module holds the settings per
budget, training, scoring, checkpoints and the model card. torch is imported when a
model is built or used, not when the registry imports the module. It is a little over 600
lines because it is one model's whole life cycle (settings, the training loop of both
losses, the coarse-to-fine scoring, checkpoints); the listwise loss's pieces are in
:mod:`baselines.viewmatch.ranking`.
"""

from __future__ import annotations

import sys
import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from baselines.checkpointed import Checkpointed
from baselines.threads import torch_threads
from baselines.viewmatch.ranking import (
    decision_members,
    decisions_or_none,
    epoch_batches,
    listwise_loss,
)
from benchmark.data import PairSet, group_order
from benchmark.decision_ranks import win_rate as decision_win_rate
from benchmark.interfaces import Baseline
from benchmark.progress import track
from benchmark.registry import get_task, register_baseline
from benchmark.runner import cap_pairs
from builder.errors import ConfigError, DatasetError
from builder.geometry import rng_for, stable_seed

CHECKPOINT_FORMAT = "assembly2d-viewmatch"
CHECKPOINT_VERSION = 1
#: States whose clouds one scoring pass reads at once (~50 MB of points and normals).
PREFETCH = 1024


@dataclass(frozen=True)
class Settings:
    """Hyper-parameters of one budget (recorded in results and checkpoints).

    Attributes
    ----------
    res : int
        Side of the drawing and projection images (the 256 px camera scaled down).
    width : int
        First conv layer's channels per branch (then x2, x4).
    pooling : str
        ``max`` or ``attention`` over azimuths.
    train_azimuths : int
        Azimuths per training pair: the drawing's own and ``train_azimuths - 1`` others
        of the split drawn at random (all azimuths of the split when scoring).
    azimuth_step : int
        Scoring uses every ``azimuth_step``-th azimuth of the split (1: all).
    pairs_per_epoch : int or None
        Training pairs per epoch (drawn without replacement); ``None``: all.
    val_pairs : int
        Validation pairs scored after each epoch (a fixed stratified sample).
    val_azimuth_step : int
        Coarse step of that validation scoring: every ``val_azimuth_step``-th azimuth
        of the split, then those within ``val_azimuth_step - 1`` of each pair's best
        (the ``coarse_step`` search; a cheaper search, curves only).
    train_pool : str
        ``"budget"``: the runner caps the training pairs at the budget's
        ``max_train_pairs``; ``"all"``: every training pair is in the pool the epochs
        draw from. The cost is set by ``pairs_per_epoch`` x epochs either way, so a
        larger pool costs only its loading (chosen on validation: see docs/benchmark.md).
    resample_clouds : bool
        Where the data can draw fresh clouds of its states (``resampled_clouds``, e.g.
        :class:`benchmark.own_states.OwnStatesData`), epoch ``e > 1`` trains on draw
        ``e - 1``: a reward model meets its own sample of every state, so it must not
        learn one sample of a few correct states. Other data: the stored clouds.
    """

    res: int = 64
    width: int = 16
    pooling: str = "max"
    train_azimuths: int = 4
    azimuth_step: int = 1
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-4
    pairs_per_epoch: int | None = None
    val_pairs: int = 400
    val_azimuth_step: int = 6
    threads: int = 2
    resample_clouds: bool = True
    train_pool: str = "budget"

    def to_dict(self) -> dict:
        return asdict(self)


SETTINGS: dict[str, Settings] = {
    "smoke": Settings(width=8, train_azimuths=3, pairs_per_epoch=512, val_pairs=100,
                      val_azimuth_step=12),
    # sized for <= 30 min on 2 shared cores (train pairs/s measured in the run's curves);
    # pool and pairs per epoch chosen on 2.3.0 validation (docs/benchmark.md, ViewMatch)
    "cpu": Settings(width=12, train_azimuths=3, pairs_per_epoch=60000, train_pool="all"),
    "full": Settings(width=32, train_azimuths=8, val_pairs=1500, val_azimuth_step=2),
}


def torch_seed_of(seed: int) -> int:
    return stable_seed("viewmatch", seed) % (1 << 63)


def threads_of(settings: Settings) -> int:
    """torch threads (:func:`baselines.threads.torch_threads` of the settings' count)."""
    return torch_threads(settings.threads)


def _auroc(labels: np.ndarray, scores: np.ndarray) -> float | None:
    # lazy: scikit-learn is slow to import; only this model needs it
    from sklearn.metrics import roc_auc_score

    return float(roc_auc_score(labels, scores)) if len(set(labels.tolist())) == 2 else None


@register_baseline("viewmatch")
class ViewMatch(Checkpointed, Baseline):
    """Two-branch CNN: the drawing vs. the cloud splatted at each azimuth, pooled (max)."""

    checkpoint_format = CHECKPOINT_FORMAT
    checkpoint_version = CHECKPOINT_VERSION
    settings_type = Settings
    trains = True
    description = ("drawing vs. depth+normal splats of the cloud at every view azimuth; "
                   "two-branch CNN, max over azimuths")
    options = {
        "checkpoint": "load this trained model (model.pt of an earlier run) instead of training",
        "azimuth_step": "score every k-th azimuth of the split (default: the budget's, 1 = all)",
        "coarse_step": "coarse-to-fine search: every k-th scoring azimuth, then those within "
                       "k-1 degrees-steps of each pair's best (default 1: exhaustive)",
        "epochs": "training epochs (default: the budget's)",
        "pairs_per_epoch": "training pairs per epoch (default: the budget's settings; "
                           "at most the split's pairs)",
        "train_pool": "'budget': the budget caps the training pairs; 'all': epochs draw "
                      "from every training pair (default: the budget's settings)",
        "train_azimuths": "azimuths per training pair: the drawing's own and k-1 random "
                          "others of the split (default: the budget's; 1: the own view "
                          "only, a model for a known view, e.g. learned2d view='goal')",
        "loss": "'bce' (default): binary cross-entropy per pair; 'listwise': softmax "
                "cross-entropy over each decision's pairs (conformity-ranking), the right "
                "successors against the wrong ones, as greedy search ranks them",
        "init": "start training from this model (model.pt of an earlier run; its "
                "architecture) instead of fresh weights",
        "lr": "peak learning rate (default: the budget's; e.g. lower to fine-tune an init)",
    }

    def __init__(self, *, seed=0, budget=None, device="cpu", options=None):
        super().__init__(seed=seed, budget=budget, device=device, options=options)
        self.settings = SETTINGS[self.budget.name]
        self.torch_seed = torch_seed_of(self.seed)
        self.net = None
        self.report: dict | None = None
        self.trained_on: dict | None = None
        self.checkpoint_meta: dict | None = None
        self.check_int_options("azimuth_step", "coarse_step", "epochs", "pairs_per_epoch",
                               "train_azimuths")
        self.check_choice_option("train_pool", ("budget", "all"))
        self.check_choice_option("loss", ("bce", "listwise"))
        self.loss = self.opts.get("loss") or "bce"
        self.initialized_from: dict | None = None
        if self.opts.get("train_pool") is not None:
            self.settings = replace(self.settings, train_pool=self.opts["train_pool"])
        if self.opts.get("train_azimuths") is not None:
            self.settings = replace(self.settings, train_azimuths=int(self.opts["train_azimuths"]))
        lr = self.check_float_option("lr", 0.0, strict=True)
        if lr is not None:
            if lr >= 1.0:
                raise ConfigError(f"{self.name}: lr={self.opts['lr']!r}: expected a number "
                                  "below 1")
            self.settings = replace(self.settings, lr=lr)
        self._splatter = None

    @property
    def pairs_per_epoch(self) -> int | None:
        """Training pairs per epoch: the ``pairs_per_epoch`` option, else the settings'
        (``None``: all)."""
        n = self.opts.get("pairs_per_epoch") or self.settings.pairs_per_epoch
        return None if n is None else int(n)

    # ------------------------------------------------------------------ pieces
    def _new_net(self, settings: Settings):
        # lazy: torch is heavy; only code that builds a model imports it
        import torch

        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.viewmatch.net import ViewMatchNet

        with torch.random.fork_rng(devices=[]):
            torch.default_generator.manual_seed(self.torch_seed)
            return ViewMatchNet(settings.width, settings.pooling)

    def splatter(self):
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.viewmatch.render import Splatter

        if self._splatter is None or self._splatter.res != self.settings.res:
            self._splatter = Splatter(self.settings.res)
        return self._splatter

    def _drawings(self, data, view_ids) -> np.ndarray:
        """``(len(view_ids), 2, res, res) float32`` drawing inputs (memoized per view)."""
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.viewmatch.render import drawing_input

        memo = data.memo.setdefault(("viewmatch-drawing", self.settings.res), {})
        out = np.empty((len(view_ids), 2, self.settings.res, self.settings.res), np.float32)
        for i, v in enumerate(view_ids):
            x = memo.get(v)
            if x is None:
                x = memo[v] = drawing_input(data.image(v), self.settings.res)
            out[i] = x
        return out

    def train_pairs_cap(self) -> int | None:
        return None if self.settings.train_pool == "all" else self.budget.max_train_pairs

    def scoring_azimuths(self, data, split: str) -> np.ndarray:
        step = int(self.opts.get("azimuth_step") or self.settings.azimuth_step)
        return np.asarray(data.azimuths(split), dtype=np.int64)[::step]

    # ------------------------------------------------------------------ fitting
    def fit(self, pairs: PairSet) -> None:
        if self.opts.get("checkpoint"):
            self._load_checkpoint(self.opts["checkpoint"])
            return
        # lazy: torch is heavy; only code that builds a model imports it
        import torch

        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d.training import make_optimizer, torch_context

        s = self.settings
        t_load = time.perf_counter()
        f = pairs.frame
        data = pairs.data
        state_ids, state_index = np.unique(f["state_id"].to_numpy(str), return_inverse=True)
        view_ids, view_index = np.unique(f["view_id"].to_numpy(str), return_inverse=True)
        pts, nrm = data.clouds(state_ids, normals=True, cache=False)
        pts, nrm = torch.from_numpy(np.asarray(pts, np.float32)), torch.from_numpy(
            np.asarray(nrm, np.float32))
        redraw = getattr(data, "resampled_clouds", None) if s.resample_clouds else None
        drawings = torch.from_numpy(self._drawings(data, view_ids))
        az_of = dict(zip(data.views["view_id"], data.views["azimuth"].astype(np.int64),
                         strict=True))
        true_az = np.array([az_of[v] for v in view_ids], np.int64)[view_index]
        split_az = np.asarray(data.azimuths(pairs.split), np.int64)
        labels = torch.from_numpy(f["label"].to_numpy(np.float32))
        val = self._val_pairs(pairs)
        members = decision_members(f, self.name) if self.loss == "listwise" else None
        # the validation pairs' decisions, for the curve (None: not ranking pairs)
        val_groups = (decisions_or_none(val.frame["pair_id"])
                      if members is not None and val is not None else None)
        load_s = time.perf_counter() - t_load

        n = len(pairs)
        k = min(s.train_azimuths, len(split_az))
        per_epoch = min(self.pairs_per_epoch or n, n)
        epochs = self.epochs
        order = torch.Generator().manual_seed(stable_seed("viewmatch-order", self.torch_seed))
        az_rng = rng_for("viewmatch-azimuths", self.torch_seed)
        # every epoch's batches first: the learning rate decays over their exact count
        plan = [epoch_batches(n, per_epoch, s.batch_size, order, members)
                for _ in range(epochs)]
        curves = {k_: [] for k_ in ("epoch", "lr_factor", "train_loss", "train_accuracy",
                                    "val_loss", "val_accuracy", "val_auroc", "train_pairs",
                                    "train_seconds")}
        if members is not None:
            curves["val_decision_win_rate"] = []
        with torch_context(self.device, threads_of(s)):
            net = self._start_net(s).to(self.device)
            opt = make_optimizer(net.parameters(), weight_decay=s.weight_decay)
            for g in opt.param_groups:
                g["lr"] = s.lr
            splat = self.splatter()
            steps_total = sum(len(b) for b in plan)
            step = 0
            for epoch in range(1, epochs + 1):
                if redraw is not None and epoch > 1:
                    p_, q_ = redraw(state_ids, epoch - 1)
                    pts, nrm = torch.from_numpy(p_), torch.from_numpy(q_)
                net.train()
                loss_sum, right, t_train, seen, units = 0.0, 0, 0.0, 0, 0
                batches = plan[epoch - 1]
                for idx in track(batches, f"{self.name}: epoch {epoch}/{epochs}", len(batches)):
                    t0 = time.perf_counter()
                    # the drawing's own azimuth and k-1 others of the split
                    az = np.empty((len(idx), k), np.int64)
                    az[:, 0] = true_az[idx]
                    for i, a0 in enumerate(az[:, 0]):
                        others = split_az[split_az != a0]
                        az[i, 1:] = az_rng.choice(others, k - 1, replace=False)
                    si = torch.from_numpy(state_index[idx])
                    x = splat.splat(pts[si].to(self.device), nrm[si].to(self.device), az)
                    d = drawings[torch.from_numpy(view_index[idx])].to(self.device)
                    y = labels[torch.from_numpy(idx)].to(self.device)
                    for g in opt.param_groups:  # linear decay per step
                        g["lr"] = s.lr * (1.0 - step / steps_total)
                    logits = net(d, x)
                    if members is None:
                        loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, y)
                        won, m = int(((logits.detach() >= 0).float() == y).sum()), len(idx)
                    else:  # the batch holds whole decisions, in order
                        # the batch's decisions numbered 0 .. g-1 (listwise_loss's input)
                        gid = torch.from_numpy(np.unique(members[1][idx], return_inverse=True)[1])
                        loss, won, m = listwise_loss(logits, y, gid)
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    step += 1
                    t_train += time.perf_counter() - t0
                    loss_sum += float(loss.detach()) * m
                    right += won
                    units += m
                    seen += len(idx)
                curves["epoch"].append(epoch)
                curves["lr_factor"].append(round(1.0 - step / steps_total, 6))
                # per pair (bce) or per decision (listwise: accuracy = decisions won)
                curves["train_loss"].append(loss_sum / max(units, 1))
                curves["train_accuracy"].append(right / max(units, 1))
                curves["train_pairs"].append(seen)
                curves["train_seconds"].append(round(t_train, 3))
                self.net = net
                if val is not None:
                    # coarse-to-fine, not every k-th azimuth alone: train and val drawings
                    # lie on all 360 degrees, so a k-th-azimuth grid misses most drawings'
                    # own view by up to k/2 degrees (exhaustive val AUROC 0.936 where the
                    # grid alone gave 0.799, version 2.3.0)
                    vs = (self._score(val, 1, coarse=s.val_azimuth_step, label="val")
                          if net.pooling == "max"  # the fine stage needs max pooling
                          else self._score(val, s.val_azimuth_step, label="val"))
                    y_val = val.labels.astype(np.float64)
                    p = np.clip(vs, 1e-7, 1 - 1e-7)
                    curves["val_loss"].append(float(-np.mean(
                        y_val * np.log(p) + (1 - y_val) * np.log(1 - p))))
                    curves["val_accuracy"].append(float(((vs >= 0.5) == (y_val == 1)).mean()))
                    curves["val_auroc"].append(_auroc(y_val, vs))
                    if members is not None:
                        curves["val_decision_win_rate"].append(
                            None if val_groups is None else
                            decision_win_rate(val_groups, val.labels, vs))
                else:
                    for key in ("val_loss", "val_accuracy", "val_auroc",
                                "val_decision_win_rate"):
                        if key in curves:
                            curves[key].append(None)
                print(f"{self.name}: epoch {epoch}/{epochs}: train loss "
                      f"{curves['train_loss'][-1]:.4f}, acc {curves['train_accuracy'][-1]:.3f};"
                      f" val AUROC {curves['val_auroc'][-1]}"
                      + (f", decisions won {curves['val_decision_win_rate'][-1]}"
                         if members is not None else "")
                      + f"; {seen / max(t_train, 1e-9):.1f} pairs/s", file=sys.stderr,
                      flush=True)
            net.cpu()
        seconds = sum(curves["train_seconds"])
        n_pairs = sum(curves["train_pairs"])
        self.trained_on = {"task": pairs.task, "split": pairs.split, "n_pairs": n,
                           "dataset": data.describe()}
        self.report = {
            "curves": {"viewmatch": curves},
            "clouds": "a fresh draw per epoch after the first" if redraw is not None
                      else "the stored cloud of each state",
            "throughput": {"train_pairs": n_pairs, "train_seconds": round(seconds, 3),
                           "pairs_per_s": round(n_pairs / seconds, 3) if seconds else None},
            "load_s": round(load_s, 3),
            "device": self.device,
            "threads": threads_of(s),
            "checkpoint": None,
            "initialized_from": self.initialized_from,
        }

    def _start_net(self, settings: Settings):
        """Fresh weights, or the ``init`` model's (its architecture must be the budget's)."""
        net = self._new_net(settings)
        path = self.opts.get("init")
        if not path:
            return net
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines import models

        blob = models.load_checkpoint(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "model",
                                      "a viewmatch")
        theirs = blob.get("settings") or {}
        for key in ("res", "width", "pooling"):
            if theirs.get(key) != getattr(settings, key):
                raise ConfigError(f"--option init={path}: a model of {key} {theirs.get(key)!r},"
                                  f" this budget's is {getattr(settings, key)!r}")
        net.load_state_dict(blob["model"])
        self.initialized_from = {"path": str(path), "trained_on": blob.get("trained_on")}
        return net

    def _val_pairs(self, pairs: PairSet) -> PairSet | None:

        try:
            val = get_task(pairs.task).pairs(pairs.data, "val")
        except (DatasetError, KeyError, LookupError):
            return None
        rng = rng_for("viewmatch-val", pairs.task)
        groups = decisions_or_none(val.frame["pair_id"]) if self.loss == "listwise" else None
        if groups is None:
            return cap_pairs(val, self.settings.val_pairs, rng)
        # whole decisions (a decision's win needs all its pairs), as many as hold val_pairs
        keys, sizes = np.unique(groups, return_counts=True)
        chosen, total = [], 0
        for g in rng.permutation(len(keys)):
            if total >= self.settings.val_pairs:
                break
            chosen.append(keys[g])
            total += sizes[g]
        return val.subset(np.flatnonzero(np.isin(groups, chosen)))

    # --------------------------------------------------------------- predicting
    def predict(self, pairs: PairSet) -> np.ndarray:
        if self.net is None:
            raise RuntimeError(f"{self.name}: predict() before fit()")
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d.training import torch_context

        with torch_context(self.device, threads_of(self.settings)):
            scores = self._score(pairs, None)
        if self.device != "cpu":  # (a no-op .cpu() still walks every tensor: ~2 ms a call)
            self.net.cpu()
        return scores

    def azimuth_logits(self, pairs: PairSet, step: int | None = None):
        """Per-azimuth logits ``(len(pairs), a) float32`` and the azimuths ``(a,) int64``."""
        return self._score(pairs, step, per_azimuth=True)

    def _score(self, pairs: PairSet, step: int | None, *, per_azimuth: bool = False,
               label: str | None = None, coarse: int | None = None):
        """Scores ``(n,) float64`` (or per-azimuth logits) of pairs; each cloud splatted
        and each drawing encoded once, clouds in chunks of states. ``step``: every
        ``step``-th azimuth of the split only; ``coarse``: the coarse-to-fine search with
        that step (default: the ``coarse_step`` option)."""
        # lazy: torch is heavy; only code that builds a model imports it
        import torch

        net = self.net if self.device == "cpu" else self.net.to(self.device)
        net.eval()
        data = pairs.data
        azim = self.scoring_azimuths(data, pairs.split)
        if step is not None:
            azim = np.asarray(data.azimuths(pairs.split), np.int64)[::step]
        f = pairs.frame
        state_ids, state_index = np.unique(f["state_id"].to_numpy(str), return_inverse=True)
        view_ids, view_index = np.unique(f["view_id"].to_numpy(str), return_inverse=True)
        coarse = int(coarse or self.opts.get("coarse_step") or 1)
        full = azim
        if coarse > 1 and not per_azimuth and net.pooling == "max":
            azim = full[::coarse]
        else:
            coarse = 1
        a = len(azim)
        out = np.empty((len(pairs), a) if per_azimuth else len(pairs), np.float64)
        chunk = max(1, 256 // a)  # states per splat batch
        order, bounds = group_order(state_index, len(state_ids))
        splat = self.splatter()
        with torch.no_grad():
            dmaps = torch.cat([net.drawing(torch.from_numpy(
                self._drawings(data, view_ids[i : i + 256])).to(self.device))
                for i in range(0, len(view_ids), 256)])
            chunks = range(0, len(state_ids), chunk)
            block: tuple = (-1, None, None)  # clouds read PREFETCH states at a time
            for c0 in track(chunks, f"{self.name} ({label or pairs.task})", len(chunks)):
                ids = state_ids[c0 : c0 + chunk]
                b0 = c0 - c0 % (PREFETCH // chunk * chunk)
                if block[0] != b0:  # a reader call reads whole shards: few, large calls
                    bp, bq = data.clouds(state_ids[b0 : b0 + PREFETCH // chunk * chunk],
                                         normals=True)
                    block = (b0, torch.from_numpy(np.asarray(bp, np.float32)),
                             torch.from_numpy(np.asarray(bq, np.float32)))
                p = block[1][c0 - b0 : c0 - b0 + len(ids)].to(self.device)
                q = block[2][c0 - b0 : c0 - b0 + len(ids)].to(self.device)
                x = splat.splat(p, q, np.broadcast_to(azim, (len(ids), a)))
                pm = net.projection(x.flatten(0, 1))
                pm = pm.reshape(len(ids), a, *pm.shape[1:])
                rows = order[bounds[c0] : bounds[c0 + len(ids)]]
                local = state_index[rows] - c0
                drows = dmaps[torch.from_numpy(view_index[rows])]
                logits = net.compare(drows, pm[torch.from_numpy(local)])
                if per_azimuth:
                    out[rows] = logits.double().cpu().numpy()
                    continue
                pooled = net.pool(logits)
                if coarse > 1:
                    pooled = self._refine(net, splat, p, q, full, coarse, azim, logits, drows,
                                          local, pooled)
                out[rows] = torch.sigmoid(pooled.double()).cpu().numpy()
        return (out, azim) if per_azimuth else out

    @staticmethod
    def _refine(net, splat, p, q, full, coarse, azim, logits, drows, local, pooled):
        """The fine stage of the coarse-to-fine search: per state, the azimuths of ``full``
        within ``coarse - 1`` steps of any of its pairs' best coarse azimuth; each pair's
        logit is the max over the coarse and these azimuths."""
        # lazy: torch is heavy; only code that builds a model imports it
        import torch

        pos = {int(v): i for i, v in enumerate(full)}
        best = azim[logits.argmax(dim=1).cpu().numpy()]
        pooled = pooled.clone()
        for st in np.unique(local):
            mine = np.flatnonzero(local == st)
            near = sorted({int(full[j]) for b in best[mine]
                           for j in range(pos[int(b)] - coarse + 1, pos[int(b)] + coarse)
                           if 0 <= j < len(full)} - set(azim.tolist()))
            if not near:
                continue
            x = splat.splat(p[st : st + 1], q[st : st + 1], np.asarray([near]))
            pm = net.projection(x[0])[None].expand(len(mine), -1, -1, -1, -1)
            fine = net.compare(drows[torch.from_numpy(mine)], pm).max(dim=1).values
            idx = torch.from_numpy(mine)
            pooled[idx] = torch.maximum(pooled[idx], fine)
        return pooled

    # ---------------------------------------------------------------- reporting
    def training_report(self) -> dict | None:
        return self.report

    def config(self) -> dict:
        s = self.settings
        return {
            "model": (f"two-branch conv stacks ({s.width}-{2 * s.width}-{4 * s.width}, "
                      f"stride 2, batch norm) on {s.res}x{s.res} drawing (ink max/mean) and "
                      "projection (mask, depth, camera-frame normal) images; concatenated "
                      f"{s.res // 8}x{s.res // 8} maps -> conv head -> logit per azimuth; "
                      f"{s.pooling} over azimuths"),
            "loss": "binary cross-entropy on the pooled logit" if self.loss == "bce" else
                    "listwise: softmax cross-entropy over each decision's pooled logits "
                    "(the right successors against all)",
            "init": self.opts.get("init"),
            "optimizer": "AdamW", "lr": s.lr, "weight_decay": s.weight_decay,
            "schedule": "lr decays linearly to 0 over all steps",
            "epochs": self.epochs,
            "pairs_per_epoch": self.pairs_per_epoch,
            "coarse_step": int(self.opts.get("coarse_step") or 1),
            "azimuths": {"train": f"the drawing's own + {s.train_azimuths - 1} random of the split",
                         "score": f"every {int(self.opts.get('azimuth_step') or s.azimuth_step)}"
                                  "-th azimuth of the split"},
            "settings": s.to_dict(),
            "torch_seed": self.torch_seed,
            "threads": threads_of(s),
            "deterministic": True,
            "checkpoint": self.opts.get("checkpoint"),
            "trained_on": self.trained_on,
        }

    # -------------------------------------------------------------- checkpoints
    def _card_writer(self):
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.viewmatch.model_card import write_model_card

        return write_model_card
