"""Compute budgets and device selection, passed through to every baseline.

A budget bounds the *training* effort (epochs, training pairs) and the bootstrap
size; it never subsamples the evaluated pairs, so scores under different budgets
are computed on the same test list and stay comparable.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from builder.errors import ConfigError, UnknownNameError


@dataclass(frozen=True)
class Budget:
    """How much work a run may do.

    Attributes
    ----------
    name : str
        ``smoke``, ``cpu`` or ``full``.
    epochs : int
        Training epochs for baselines that train (the thesis model: 20 at ``full``).
    max_train_pairs : int or None
        Cap on the training pairs a baseline sees (a deterministic stratified sample);
        ``None``: all.
    bootstrap : int
        Bootstrap resamples for the 95% intervals.
    """

    name: str
    epochs: int
    max_train_pairs: int | None
    bootstrap: int

    def to_dict(self) -> dict:
        return asdict(self)


BUDGETS: dict[str, Budget] = {
    "smoke": Budget("smoke", epochs=1, max_train_pairs=2_000, bootstrap=200),
    "cpu": Budget("cpu", epochs=5, max_train_pairs=20_000, bootstrap=1_000),
    "full": Budget("full", epochs=20, max_train_pairs=None, bootstrap=2_000),
}


def get_budget(name: str) -> Budget:
    try:
        return BUDGETS[name]
    except KeyError:
        raise UnknownNameError("budget", name, BUDGETS) from None


def resolve_device(device: str) -> str:
    """``auto`` -> ``cuda`` when torch sees a GPU, else ``cpu``; ``cuda`` without one is refused."""
    if device not in ("auto", "cpu", "cuda"):
        raise UnknownNameError("device", device, ("auto", "cpu", "cuda"))
    if device == "cpu":
        return "cpu"
    available = _cuda_available()
    if device == "cuda" and not available:
        raise ConfigError("--device cuda: no CUDA device is visible to torch")
    return "cuda" if available else "cpu"


def _cuda_available() -> bool:
    try:
        # lazy: optional dependency: a missing one gets a clear message
        import torch
    except ImportError:  # torch is a dependency, but training-free runs need not fail without it
        return False
    return bool(torch.cuda.is_available())
