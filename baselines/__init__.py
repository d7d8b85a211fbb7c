"""The built-in baselines of the assembly2d benchmark: implementations of
:mod:`benchmark.interfaces`, registered through the ``assembly2d.baselines`` entry points
declared in ``pyproject.toml`` (the benchmark never imports this package).

Conformity: :mod:`~baselines.simple` (random, constant, bias probe),
:mod:`~baselines.silhouette`, :mod:`~baselines.assemblerl2d` (the thesis network; its
parts in :mod:`~baselines.models`, :mod:`~baselines.ppfnet`, :mod:`~baselines.pointnet2`,
:mod:`~baselines.assemblerl2d.training`, :mod:`~baselines.pretrain`). Assembly policies:
:mod:`~baselines.policies` (random, greedy), :mod:`~baselines.ppo`.
"""
