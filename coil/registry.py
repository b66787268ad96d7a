"""Names → entries, one way for every registry: rewarders, optimisers, robots, tasks, methods.

Every registry is a :class:`Registry`: a public dict from a name to the entry that carries that
name (``entry.name``), filled by :meth:`Registry.register` where the entries are defined. The
components that are classes register themselves when their class statement sets ``name`` (their
base's ``__init_subclass__`` calls :meth:`~Registry.register`: :data:`coil.imitation.REWARDERS`,
:data:`coil.morpho.OPTIMIZERS`), so a new rewarder or optimiser is one class in one file, and the
name a checkpoint records is the one it is found by. The entries that are data (robots, tasks,
methods: :data:`coil.robots.ROBOTS`, :data:`coil.tasks.TASKS`, ``METHODS``) are listed in their
registry's constructor. Why one type rather than a dict per module: the name lives on the entry
everywhere (no second spelling in a decorator or a dict key), and a second entry under a taken
name is refused instead of silently replacing the first.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Generic, Protocol, TypeVar


class Named(Protocol):
    @property
    def name(self) -> str: ...


T = TypeVar("T", bound=Named)


class Registry(dict[str, T], Generic[T]):
    """``name → entry`` for entries of one ``kind`` (``"robot"``: named in errors), in the order
    they were registered."""

    def __init__(self, kind: str, entries: Iterable[T] = ()) -> None:
        super().__init__()
        self.kind = kind
        for entry in entries:
            self.register(entry)

    def register(self, entry: T) -> T:
        """Add ``entry`` under ``entry.name``; returns it. A different entry under a name already
        taken is a ``ValueError`` (a module imported again, redefining the same class, is not)."""
        old = self.get(entry.name)
        if old is not None and _definition(old) != _definition(entry):
            raise ValueError(
                f"two {self.kind}s named {entry.name!r}: {_definition(old)} and "
                f"{_definition(entry)}"
            )
        self[entry.name] = entry
        return entry


def _definition(entry: object) -> object:
    """What makes two entries the same: a class's module and name, a data entry itself."""
    if isinstance(entry, type):
        return f"{entry.__module__}.{entry.__qualname__}"
    return entry
