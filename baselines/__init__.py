"""Baselines for the assembly2d benchmark; every module here registers itself on import.

Except the helper modules in :data:`HELPER_MODULES` (network code, training
machinery, the pretraining command): the registry does not import them, so that
finding a baseline never imports torch.
"""

#: Modules of this package that register no baseline (skipped by the registry).
HELPER_MODULES = frozenset({"models", "ppfnet", "pointnet2", "pretrain", "training", "bench"})
