"""Checkpoint plumbing shared by the trained baselines with one network and one frozen
settings dataclass per budget (``viewmatch``, ``linedraw``).

A checkpoint is a dict saved with ``torch.save``: format name and version, the
baseline's seeds, budget and settings, what it was trained on, its training report and
the network's ``state_dict`` under ``"model"``. torch is imported when a checkpoint is
written or read, not when the registry imports a baseline.
"""

from __future__ import annotations

from dataclasses import fields, replace
from pathlib import Path
from typing import ClassVar

from builder.errors import ConfigError, SeedMismatchError


class Checkpointed:
    """Mixin: ``checkpoint_blob``, ``save_checkpoint``, ``load`` and ``save_artifacts``.

    The class sets :attr:`checkpoint_format`, :attr:`checkpoint_version`,
    :attr:`settings_type` (a frozen dataclass with ``to_dict``) and implements
    ``_new_net(settings)`` and ``_card_writer()``; instances hold ``seed``,
    ``torch_seed``, ``budget``, ``settings``, ``net``, ``trained_on``, ``report`` and
    ``checkpoint_meta``.
    """

    checkpoint_format: ClassVar[str] = ""
    checkpoint_version: ClassVar[int] = 1
    settings_type: ClassVar[type]
    #: Settings an option given now overrides over the checkpoint's (scoring options).
    scoring_settings: ClassVar[tuple[str, ...]] = ()

    def checkpoint_blob(self) -> dict:
        return {
            "format": self.checkpoint_format, "format_version": self.checkpoint_version,
            "baseline": self.name, "seed": self.seed, "torch_seed": self.torch_seed,
            "budget": self.budget.to_dict(), "settings": self.settings.to_dict(),
            "trained_on": self.trained_on, "training": self.report,
            "model": self.net.state_dict(),
        }

    def save_checkpoint(self, path: str | Path) -> Path:
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines.assemblerl2d.training import save_blob

        if self.net is None:
            raise RuntimeError(f"{self.name}: nothing trained to save")
        return save_blob(self.checkpoint_blob(), path)

    def load(self, path: str | Path) -> None:
        """Load a :meth:`save_checkpoint` file (the ``learned2d`` reward's hook)."""
        self._load_checkpoint(path, check_seed=False)

    def _load_checkpoint(self, path: str | Path, *, check_seed: bool = True) -> None:
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines import models

        blob = models.load_checkpoint(path, self.checkpoint_format, self.checkpoint_version,
                                      "model", f"a {self.name}")
        if check_seed and blob.get("seed") != self.seed:
            raise SeedMismatchError(path, blob.get("seed"))
        self.seed, self.torch_seed = int(blob["seed"]), int(blob["torch_seed"])
        mine = {k: getattr(self.settings, k) for k in self.scoring_settings
                if self.opts.get(k) is not None}
        known = {f.name for f in fields(self.settings_type)}
        unknown = sorted(set(blob["settings"]) - known)
        if unknown:
            raise ConfigError(f"--checkpoint {path}: settings this code does not know "
                              f"({', '.join(unknown)}); it was written by another version")
        self.settings = replace(replace(self.settings_type(), **blob["settings"]), **mine)
        net = self._new_net(self.settings)
        try:
            net.load_state_dict(blob["model"])
        except RuntimeError as exc:
            raise ConfigError(f"--checkpoint {path}: the model does not fit "
                              f"({str(exc).splitlines()[0]})") from None
        self.net = net
        self.trained_on = blob.get("trained_on")
        self.report = dict(blob.get("training") or {}, checkpoint=str(path))
        self.checkpoint_meta = {"path": str(path), "budget": blob.get("budget")}

    def save_artifacts(self, out_dir: str | Path, stem: str, record: dict) -> list[Path]:
        """``models/<stem>/model.pt`` (unless loaded from one) and its model card."""
        # lazy: torch is heavy; only code that builds a model imports it
        from baselines import models

        return models.save_artifacts(self, out_dir, stem, record, self._card_writer())
