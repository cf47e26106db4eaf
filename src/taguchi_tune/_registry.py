"""Names -> extension objects, filled by built-in modules on first use and by entry points.

The one mechanism behind the backend kinds (:mod:`taguchi_tune.backends.registry`) and the
tuning strategies (:mod:`taguchi_tune.tuning.registry`): a built-in is imported only when its
name is asked for (the simulator pulls in the compiled plant), a package of its own registers
through an entry-point group.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import Generic, TypeVar

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Generic[T]):
    """Registered entries by name.

    Parameters
    ----------
    what
        What the names name, for messages (``"backend kind"``).
    group
        The entry-point group other packages register through.
    builtins
        ``name -> module`` whose import registers that name.
    """

    def __init__(self, what: str, group: str, builtins: Mapping[str, str]) -> None:
        self.what = what
        self.group = group
        self.builtins = dict(builtins)
        self._entries: dict[str, T] = {}

    def register(self, name: str, entry: T) -> None:
        """Register (or replace) ``name``."""
        self._entries[name] = entry

    def _load_plugins(self) -> None:
        for ep in entry_points(group=self.group):
            if ep.name not in self._entries:
                ep.load()

    def names(self) -> list[str]:
        """Every known name (built-ins, registered, plug-ins)."""
        self._load_plugins()
        return sorted(set(self._entries) | set(self.builtins))

    def get(self, name: str) -> T:
        """The entry ``name``.

        Raises
        ------
        KeyError
            For an unknown name (the message lists the known ones).
        """
        if name not in self._entries and name in self.builtins:
            importlib.import_module(self.builtins[name])
        if name not in self._entries:
            self._load_plugins()
        if name not in self._entries:
            raise KeyError(f"unknown {self.what} {name!r} (known: {', '.join(self.names())})")
        return self._entries[name]
