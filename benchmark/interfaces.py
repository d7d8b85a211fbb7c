"""The interfaces a contributor implements: :class:`Baseline` (conformity scorers),
:class:`Policy` (assembly policies), :class:`Task` (conformity pair lists) and
:class:`AssemblyTask` (furniture to assemble).

This module imports no implementation: the built-in baselines (package ``baselines``)
and outside ones alike implement these classes and register through the
``assembly2d.baselines`` entry-point group (:mod:`benchmark.registry`).

A baseline is a class registered with :func:`benchmark.registry.register_baseline`;
the harness makes one instance per (task, seed), calls :meth:`Baseline.fit` once on the
task's training pairs (only when :attr:`Baseline.trains`) and :meth:`Baseline.predict`
on the evaluated pairs::

    from benchmark.interfaces import Baseline
    from benchmark.registry import register_baseline

    @register_baseline("my-model")
    class MyModel(Baseline):
        trains = True

        def fit(self, pairs: PairSet) -> None:
            for sample in pairs:          # Sample(pair, image, points, normals)
                ...

        def predict(self, pairs: PairSet) -> np.ndarray:
            return scores                 # (len(pairs),) float64 in [0, 1]

``seed``, ``budget`` (:class:`benchmark.budget.Budget`: epochs, training-pair cap) and
``device`` (``cpu`` or ``cuda``, already resolved) come from the command line, and so
do ``options``: the values of the names a baseline declares in :attr:`Baseline.options`
(``--option name=value``, or shortcuts like ``--checkpoint``).

Optional hooks for baselines that train: :meth:`Baseline.training_report` (curves and
throughput, recorded in the result's ``training`` field and as
``<task>__<baseline>__seed<k>.curves.json``) and :meth:`Baseline.save_artifacts`
(checkpoints, model cards), called by the runner after the result is written.
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import pandas as pd

from benchmark.budget import Budget, get_budget
from benchmark.data import BenchmarkData, PairSet
from builder import schema
from builder.errors import ConfigError, DatasetError

if TYPE_CHECKING:
    from benchmark.envs import AssembleEnv

PAIR_COLUMNS = [f.name for f in schema.PAIRS]


# ---------------------------------------------------------------------- options
class Options:
    """Declared string options of a baseline or policy (``--option name=value``).

    A subclass lists the names it takes in :attr:`options` (name -> one line of help);
    :meth:`_take_options` refuses any other name, and the ``check_*`` methods refuse a
    value of the wrong form, each with one line naming the option.
    """

    name: ClassVar[str] = ""
    options: ClassVar[dict[str, str]] = {}

    def _take_options(self, options: dict[str, str] | None) -> None:
        unknown = sorted(set(options or {}) - set(type(self).options))
        if unknown:
            known = ", ".join(sorted(type(self).options)) or "none"
            raise ConfigError(
                f"baseline {self.name!r} takes no option {', '.join(map(repr, unknown))} "
                f"(it takes: {known})"
            )
        #: The option values given (names declared in :attr:`options`).
        self.opts: dict[str, str] = dict(options or {})

    def check_int_options(self, *names: str) -> None:
        """Refuse any option of ``names`` that is given but not an integer >= 1."""
        for name in names:
            v = self.opts.get(name)
            if v is not None and (not str(v).isdigit() or int(v) < 1):
                raise ConfigError(f"{self.name}: {name}={v!r}: expected an integer >= 1")

    def check_float_option(self, name: str, low: float = 0.0, *, strict: bool = False,
                           below: float = float("inf"),
                           at_most: float | None = None) -> float | None:
        """Option ``name`` as a finite float ``>= low`` (``> low`` if ``strict``) and
        ``< below`` (``<= at_most`` when given), or ``None`` when not given; refuses any
        other value."""
        v = self.opts.get(name)
        if v is None:
            return None
        try:
            x = float(v)
        except ValueError:
            x = float("nan")
        # below is at most inf, so x < below also refuses inf (and nan fails every test)
        high = x < below if at_most is None else x <= at_most
        if not ((x > low if strict else x >= low) and high):
            bound = (f" and <= {at_most:g}" if at_most is not None
                     else "" if below == float("inf") else f" and < {below:g}")
            raise ConfigError(f"{self.name}: {name}={v!r}: expected a number "
                              f"{'>' if strict else '>='} {low:g}{bound}")
        return x

    def check_choice_option(self, name: str, choices: tuple[str, ...]) -> None:
        """Refuse option ``name`` if it is given but not one of ``choices``."""
        v = self.opts.get(name)
        if v is not None and v not in choices:
            raise ConfigError(
                f"{self.name}: {name}={v!r}: expected {' or '.join(map(repr, choices))}")


def option_kwargs(cls, values: dict[str, str] | None, *, exclude: tuple[str, ...] = ()) -> dict:
    """Constructor keywords of ``cls`` for option ``values``: ``{"options": {...}}`` with
    the names ``cls`` declares (but ``exclude``), or ``{}`` when none is given, so that a
    plugin whose constructor predates options keeps working."""
    declared = getattr(cls, "options", None) or {}
    mine = {k: v for k, v in (values or {}).items() if k in declared and k not in exclude}
    return {"options": mine} if mine else {}


# ---------------------------------------------------------------------- baselines
class Baseline(Options, abc.ABC):
    """A conformity scorer: (drawing, point cloud) -> score in [0, 1].

    Attributes
    ----------
    name : str
        Registry name (set by :func:`benchmark.registry.register_baseline`).
    trains : bool
        Whether :meth:`fit` learns anything; training-free baselines never see the
        training split.
    description : str
        One line for the leaderboard.
    options : dict
        Option names this baseline takes -> one line of help (values are strings).
    """

    name: ClassVar[str] = ""
    trains: ClassVar[bool] = False
    description: ClassVar[str] = ""
    #: The kind of task it solves (:class:`Policy` subclasses solve ``assembly``).
    task_kind: ClassVar[str] = "conformity"
    options: ClassVar[dict[str, str]] = {}
    #: Reads more than a drawing and a cloud (e.g. the state's meshes): a ceiling, not a
    #: competitor; results say ``privileged: true`` and the leaderboard shows it apart.
    privileged: ClassVar[bool] = False
    #: Its training reads the training states' meshes (the dataset's USD layers), e.g. to
    #: redraw them as targets; scoring reads only drawings and clouds. Data without USD
    #: layers (the synthetic test data) cannot train it.
    trains_on_meshes: ClassVar[bool] = False

    def __init__(
        self,
        *,
        seed: int = 0,
        budget: Budget | None = None,
        device: str = "cpu",
        options: dict[str, str] | None = None,
    ):
        self.seed = int(seed)
        self.budget = budget if budget is not None else get_budget("cpu")
        self.device = device
        self._take_options(options)

    @property
    def epochs(self) -> int:
        """Training epochs: the ``epochs`` option (for a baseline that declares it), else
        the budget's."""
        return int(self.opts.get("epochs") or self.budget.epochs)

    def train_pairs_cap(self) -> int | None:
        """How many training pairs the runner gives :meth:`fit` (a deterministic stratified
        sample; ``None``: all): the budget's ``max_train_pairs``. The cap bounds a
        baseline whose cost grows with the pool; one that draws a fixed number of pairs
        per epoch may take a larger pool at the same cost (override)."""
        return self.budget.max_train_pairs

    def fit(self, pairs: PairSet) -> None:  # noqa: B027 - optional hook, no-op by default
        """Learn from training pairs (already capped to :meth:`train_pairs_cap`)."""

    @abc.abstractmethod
    def predict(self, pairs: PairSet) -> np.ndarray:
        """Scores of the pairs, in ``pairs`` order.

        Returns
        -------
        scores : (len(pairs),) float64
            In [0, 1]; higher means "the cloud is the drawn furniture, complete".
        """

    def config(self) -> dict:
        """Hyper-parameters recorded in results (override to add yours)."""
        return {}

    def training_report(self) -> dict | None:
        """What training measured, after :meth:`fit` (``None``: nothing to report).

        Recognized keys: ``curves`` (``{model: {epoch: [...], train_loss: [...],
        train_accuracy, val_loss, val_accuracy}}``, drawn by the HTML leaderboard) and
        ``throughput`` (``{pairs_per_s, train_pairs, train_seconds}``: copied into the
        result's ``timings`` as ``train_pairs_per_s``); any other JSON values are kept.
        """
        return None

    def save_artifacts(self, out_dir: Path, stem: str, record: dict) -> list[Path]:
        """Write files of this run (checkpoints, model cards) under ``out_dir``.

        Called after the result ``<stem>.json`` is written to ``out_dir``, with its
        record; returns the paths written.
        """
        return []

    def __repr__(self) -> str:
        return f"<baseline {self.name} seed={self.seed}>"


class Policy(Options, abc.ABC):
    """An assembly policy: picks attach actions in :class:`benchmark.envs.AssembleEnv`.

    Registered like a conformity baseline (same registry, same decorator); the
    ``assembly`` tasks make one instance per (furniture, seed), call :meth:`fit` once
    when :attr:`trains` (RL trains on the furniture it is evaluated on, as in
    AssembleRL: the action list is the furniture's own), then per episode
    :meth:`reset` and :meth:`act` until the episode ends::

        @register_baseline("my-policy")
        class MyPolicy(Policy):
            reward = "oracle3d"

            def act(self, env, obs, info) -> int:
                return int(np.flatnonzero(info["action_mask"])[0])

    Attributes
    ----------
    reward : str
        The reward provider the environment is built with (the signal a policy trains
        on or searches with); success is judged geometrically whatever it is.
    observe : tuple of str
        What the policy looks at (see :class:`benchmark.envs.AssembleEnv`).
    options : dict
        Option names it takes -> one line of help, as a :class:`Baseline`'s
        (``evaluate --option``; ``checkpoint`` is given to :meth:`load` instead).
    """

    name: ClassVar[str] = ""
    trains: ClassVar[bool] = False
    description: ClassVar[str] = ""
    task_kind: ClassVar[str] = "assembly"
    reward: ClassVar[str] = "oracle3d"
    #: Observation keys the policy reads (``AssembleEnv(observe=...)``): fewer is faster.
    observe: ClassVar[tuple[str, ...]] = ("graph", "points", "goal")

    def __init__(self, *, seed: int = 0, budget: Budget | None = None, device: str = "cpu",
                 options: dict[str, str] | None = None):
        self.seed = int(seed)
        self.budget = budget if budget is not None else get_budget("cpu")
        self.device = device
        self._take_options(options)

    def fit(self, make_env: Callable[..., AssembleEnv]) -> None:  # noqa: B027 - optional hook
        """Train on one furniture; ``make_env(**overrides)`` builds a fresh environment."""

    def reset(self, episode_seed: int) -> None:  # noqa: B027 - optional hook
        """Called before each episode with the seed its environment is reset with."""

    @abc.abstractmethod
    def act(self, env: AssembleEnv, obs: dict, info: dict) -> int:
        """The action to take (an index into ``env.actions``; should be valid)."""

    def config(self) -> dict:
        """Hyper-parameters recorded in results (override to add yours)."""
        return {"reward": self.reward}

    def __repr__(self) -> str:
        return f"<policy {self.name} seed={self.seed}>"


# -------------------------------------------------------------------------- tasks
class Task(abc.ABC):
    """A conformity task: a named, deterministic pair list per split."""

    name: str = ""
    description: str = ""
    kind: str = "conformity"
    train_split: str = "train"
    eval_split: str = "test"

    @abc.abstractmethod
    def build(self, data: BenchmarkData, split: str) -> pd.DataFrame:
        """The split's pairs, columns :data:`PAIR_COLUMNS` (any order of rows)."""

    def applies(self, data: BenchmarkData) -> bool:
        """Whether the dataset has what the task needs (a run of every task skips it if not)."""
        return True

    def pairs(self, data: BenchmarkData, split: str) -> PairSet:
        """The split's pairs as a :class:`PairSet`, validated, sorted by ``pair_id``, memoized."""
        split = schema.split_name(split)  # "val" still means validation
        key = ("task", self.name, split)
        if key not in data.memo:
            frame = self.build(data, split)
            _validate(frame, f"{data.root}: task {self.name!r}, split {split!r}")
            data.memo[key] = PairSet(data, frame[PAIR_COLUMNS], task=self.name, split=split)
        return data.memo[key]

    def __repr__(self) -> str:
        return f"<task {self.name}>"


def _validate(frame: pd.DataFrame, where: str) -> None:
    missing = [c for c in PAIR_COLUMNS if c not in frame.columns]
    if missing:
        raise DatasetError(f"{where}: pairs lack columns {', '.join(missing)}")
    if frame.empty:
        raise DatasetError(f"{where}: no pairs")
    dup = frame["pair_id"][frame["pair_id"].duplicated()]
    if len(dup):
        raise DatasetError(f"{where}: {len(dup)} duplicate pair ids, e.g. {dup.iloc[0]!r}")
    labels = frame["label"].to_numpy()
    if not np.isin(labels, (0, 1)).all():
        raise DatasetError(f"{where}: labels other than 0/1")
    kinds = frame["negative_kind"]
    bad = kinds[~kinds.isin(schema.PAIR_KINDS)]
    if len(bad):
        raise DatasetError(f"{where}: unknown negative_kind {bad.iloc[0]!r}")
    if ((labels == 1) != (kinds == "positive").to_numpy()).any():
        raise DatasetError(f"{where}: label 1 iff negative_kind 'positive' does not hold")
    if labels.min() == labels.max():
        raise DatasetError(f"{where}: pairs of one label only")


@dataclass(frozen=True)
class AssemblyTask:
    """An assembly task: furniture to assemble and the environment's settings.

    ``reward_task``: the conformity task a ``learned2d`` reward model that trains is
    trained on (on its ``train`` split) when no checkpoint is given; ``None``: a
    checkpoint is needed.
    """

    name: str
    description: str
    furniture: tuple[str, ...]
    split: str
    kind: str = "assembly"
    env_kwargs: dict = field(default_factory=dict)
    reward_task: str | None = None

    def __repr__(self) -> str:
        return f"<task {self.name}>"
