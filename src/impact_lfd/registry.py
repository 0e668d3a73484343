"""Registries: every name a user can pass (controllers, plants, scenarios, detectors, perturbation spaces).

The command line's choices, the pipeline's plan and the figures' colours read
these registries; no list of names is copied anywhere. Registering a new
entry makes it available everywhere::

    from impact_lfd.registry import CONTROLLERS
    CONTROLLERS.register("my_rs", lambda model, params, **kw: ..., description="...")

An unknown name raises :class:`~impact_lfd.errors.InputError` that lists the
valid ones.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from impact_lfd.errors import InputError

T = TypeVar("T")

__all__ = ["Registry", "Entry", "CONTROLLERS", "PLANTS", "SCENARIOS", "DETECTORS", "SPACES", "task_part"]


def task_part(table: dict[str, str], task: str, attr: str, unknown: str) -> Any:
    """What a command needs of a task: ``attr`` of the module ``table[task]`` names, imported on first use
    (so the planar commands never import the dual-Panda task). ``unknown``: the message's tail after
    "unknown task 'X'; ", to which the valid tasks are appended.

    Raises:
        InputError: ``task`` is not in ``table``.
    """
    if task not in table:
        raise InputError(f"unknown task {task!r}; {unknown}: {', '.join(table)}")
    import importlib

    return getattr(importlib.import_module(table[task]), attr)


@dataclass(frozen=True)
class Entry(Generic[T]):
    """One registered item: its name, the object (a factory or a value) and what it is."""

    name: str
    obj: T
    description: str = ""
    tags: frozenset[str] = field(default_factory=frozenset)
    style: dict[str, Any] = field(default_factory=dict)


class Registry(Generic[T]):
    """An ordered name -> object map with one-line errors.

    Args:
        what: singular noun for messages ("controller").
    """

    def __init__(self, what: str):
        self.what = what
        self._entries: dict[str, Entry[T]] = {}

    @property
    def _items(self) -> dict[str, Entry[T]]:
        _load_builtins()
        return self._entries

    def register(self, name: str, obj: T, description: str = "", *, tags=(), style: dict | None = None,
                 replace: bool = False) -> T:
        if not name or not isinstance(name, str):
            raise InputError(f"a {self.what} name must be a non-empty string, got {name!r}")
        _load_builtins()
        if name in self._entries and not replace:
            raise InputError(f"a {self.what} named {name!r} is already registered (pass replace=True)")
        self._entries[name] = Entry(name, obj, description, frozenset(tags), dict(style or {}))
        return obj

    def unregister(self, name: str) -> None:
        self._entries.pop(name, None)

    def entry(self, name: str) -> Entry[T]:
        try:
            return self._items[name]
        except (KeyError, TypeError):
            raise InputError(f"unknown {self.what} {name!r}; valid {self.what}s: {', '.join(self._items)}") \
                from None

    def get(self, name: str) -> T:
        return self.entry(name).obj

    def names(self, tag: str | None = None) -> list[str]:
        """Registered names in registration order (those with ``tag`` if given)."""
        return [n for n, e in self._items.items() if tag is None or tag in e.tags]

    def check(self, names) -> list[str]:
        """``names`` as a list, or InputError naming the unknown ones and the valid ones."""
        names = list(names)
        bad = [n for n in names if n not in self._items]
        if bad:
            raise InputError(f"unknown {self.what}(s) {', '.join(map(repr, bad))}; valid {self.what}s: "
                             f"{', '.join(self._items)}")
        return names

    def __contains__(self, name: object) -> bool:
        return name in self._items

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._items))

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"Registry({self.what!r}, {list(self._items)})"


#: name -> factory(model, params, solver=None) -> Controller
CONTROLLERS: Registry[Callable[..., Any]] = Registry("controller")
#: name -> factory(params) -> Plant
PLANTS: Registry[Callable[..., Any]] = Registry("plant")
#: name -> Scenario (a frozen dataclass with .setup(task, model_ref, params))
SCENARIOS: Registry[Any] = Registry("scenario")
#: name -> factory(params) -> ImpactDetector
DETECTORS: Registry[Callable[..., Any]] = Registry("detector")
#: name -> perturbation space of ``impact-lfd sweep`` (:class:`impact_lfd.perturbations.Space`)
SPACES: Registry[Any] = Registry("perturbation space")


_LOADED = False


def _load_builtins() -> None:
    """Register the built-in entries on first use (``impact_lfd.builtins``)."""
    global _LOADED
    if not _LOADED:
        _LOADED = True
        import impact_lfd.builtins  # noqa: F401
