"""Typed registries of tasks and baselines (lm-eval style).

A registry maps a name to an object of one declared type. Registering a name twice
is an error (two plugins fighting over a name is a bug, not an override); looking up
an unknown name raises :class:`builder.errors.UnknownNameError`, which suggests the
nearest known names.

Both registries fill from entry points on first lookup, one name per entry:
``assembly2d.tasks`` (a :class:`~benchmark.interfaces.Task` or
:class:`~benchmark.interfaces.AssemblyTask` instance) and ``assembly2d.baselines`` (a
:class:`~benchmark.interfaces.Baseline` or :class:`~benchmark.interfaces.Policy`
subclass). The built-in baselines are declared there in this project's
``pyproject.toml`` exactly as an outside package declares its own, so the benchmark never
imports the ``baselines`` package::

    # pyproject.toml of a plugin
    [project.entry-points."assembly2d.baselines"]
    my-model = "my_package.model:MyModel"

    # my_package/model.py
    from benchmark.interfaces import Baseline

    class MyModel(Baseline): ...

A module may also register at import with :func:`register_baseline` (the built-ins do,
so a class is usable before any lookup); the entry point then just imports it.
"""

from __future__ import annotations

import importlib.metadata
import re
from collections.abc import Callable, Iterator
from typing import Generic, TypeVar

from benchmark.interfaces import AssemblyTask, Baseline, Policy, Task
from builder.errors import Assembly2DError, UnknownNameError

#: Entry-point groups the registries load.
TASK_GROUP, BASELINE_GROUP = "assembly2d.tasks", "assembly2d.baselines"

T = TypeVar("T")

#: Names end up in result file names ``<task>__<baseline>__seed<k>.json``: no "__".
NAME_RE = re.compile(r"^[a-z0-9]+(?:[-.][a-z0-9]+)*$")


class RegistryError(Assembly2DError, ValueError):
    """A registration is refused: duplicate name, bad name or wrong type."""


class Registry(Generic[T]):
    """Name -> object of a declared type.

    Parameters
    ----------
    kind : str
        What is registered ("task", "baseline"), for messages.
    check : callable
        ``check(obj) -> bool``: whether ``obj`` has the declared type.
    expected : str
        The declared type, for messages.
    loader : callable, optional
        Called once before the first lookup to import the modules that register.
    """

    def __init__(
        self,
        kind: str,
        check: Callable[[object], bool],
        expected: str,
        loader: Callable[[], None] | None = None,
    ):
        self.kind = kind
        self._check = check
        self._expected = expected
        self._loader = loader
        self._loaded = loader is None
        self._items: dict[str, T] = {}

    def _load(self) -> None:
        if not self._loaded:
            self._loaded = True  # before importing: modules register into us
            self._loader()

    def register(self, name: str, obj: T | None = None):
        """Register ``obj`` under ``name``; without ``obj``, a decorator."""
        if obj is None:
            return lambda o: self.register(name, o)
        if not isinstance(name, str) or not NAME_RE.match(name):
            raise RegistryError(
                f"bad {self.kind} name {name!r}: lowercase letters, digits, single '-' or '.'"
            )
        if not self._check(obj):
            raise RegistryError(f"{self.kind} {name!r} must be {self._expected}, got {obj!r}")
        if name in self._items:
            raise RegistryError(
                f"{self.kind} {name!r} is already registered ({self._items[name]!r})"
            )
        self._items[name] = obj
        return obj

    def get(self, name: str) -> T:
        self._load()
        try:
            return self._items[name]
        except KeyError:
            raise UnknownNameError(self.kind, name, self._items) from None

    def names(self) -> list[str]:
        """Registered names, sorted."""
        self._load()
        return sorted(self._items)

    def resolve(self, spec: str | None) -> list[str]:
        """Names from a comma-separated list (``None`` or ``"all"``: every name), checked."""
        if spec is None or spec.strip() in ("", "all"):
            return self.names()
        names = [s.strip() for s in spec.split(",") if s.strip()]
        for n in names:
            self.get(n)
        return list(dict.fromkeys(names))

    def __contains__(self, name: object) -> bool:
        self._load()
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        self._load()
        return len(self._items)


def _entry_point_loader(group: str) -> Callable[[], None]:
    """A loader that registers every entry point of ``group`` under its name."""

    def load() -> None:
        for ep in sorted(importlib.metadata.entry_points(group=group), key=lambda e: e.name):
            registry = TASKS if group == TASK_GROUP else BASELINES
            try:
                obj = ep.load()
            except Exception as e:  # a broken plugin names itself, it doesn't hide others
                raise RegistryError(f"{group} entry point {ep.name!r} ({ep.value}): {e}") from e
            have = registry._items.get(ep.name)
            if have is None:
                if registry is BASELINES and getattr(obj, "name", "") in ("", ep.name):
                    obj.name = ep.name
                registry.register(ep.name, obj)
            elif have is not obj:
                raise RegistryError(
                    f"{group} entry point {ep.name!r} ({ep.value}) is not the object "
                    f"registered under that name ({have!r})"
                )

    return load


def _is_task(obj: object) -> bool:
    return isinstance(obj, (Task, AssemblyTask))


def _is_baseline(obj: object) -> bool:
    return isinstance(obj, type) and issubclass(obj, (Baseline, Policy))


TASKS: Registry[Task] = Registry(
    "task", _is_task, "a benchmark.interfaces.Task or AssemblyTask instance",
    _entry_point_loader(TASK_GROUP),
)
BASELINES: Registry[type[Baseline]] = Registry(
    "baseline", _is_baseline, "a subclass of benchmark.interfaces.Baseline or Policy",
    _entry_point_loader(BASELINE_GROUP),
)


def register_task(task):
    """Register a :class:`benchmark.interfaces.Task` instance under ``task.name``."""
    return TASKS.register(task.name, task)


def register_baseline(name: str):
    """Class decorator: register a :class:`~benchmark.interfaces.Baseline` subclass as ``name``."""

    def deco(cls):
        cls.name = name
        return BASELINES.register(name, cls)

    return deco


def get_task(name: str):
    return TASKS.get(name)


def get_baseline(name: str):
    return BASELINES.get(name)
