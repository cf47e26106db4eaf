"""Which stores the server may show: only the ``.sqlite`` files under PATH, by name.

A campaign's address is its store's path relative to PATH (``lab/m5.sqlite``), and a request
is answered only when its name is one the last scan of PATH found: there is no path built from
a request, so ``..``, absolute paths and encoded slashes can name nothing else. The scan does
not descend into symbolic links to folders, skips hidden names (a store being created is a
hidden temporary file until it is complete, docs/store.md) and keeps a linked store only when
its target lies under PATH; each store is opened by its resolved path, so the lock file the
reader protocol uses is the one the campaign's writer uses.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Catalog", "Entry", "MAX_DEPTH", "MAX_STORES", "valid_name"]

#: Folders below PATH that are searched for stores.
MAX_DEPTH = 4
#: Stores listed at most (a folder of thousands is a mistake, not a campaign list).
MAX_STORES = 500
_SUFFIX = ".sqlite"


@dataclass(frozen=True)
class Entry:
    """A store the server may show: its name (the address) and resolved file."""

    name: str
    path: str


def valid_name(name: str) -> bool:
    """Whether ``name`` could be a relative store name at all (checked before any lookup)."""
    if not name or len(name) > 1024 or name.startswith("/") or "\\" in name:
        return False
    if any(ord(ch) < 32 or ord(ch) == 127 for ch in name):
        return False
    return all(part not in ("", ".", "..") for part in name.split("/"))


def _inside(path: str, root: str) -> bool:
    try:
        return os.path.commonpath([path, root]) == root
    except ValueError:
        return False


class Catalog:
    """The stores under PATH (a store file or a folder of stores), rescanned on demand.

    Parameters
    ----------
    root
        The PATH given to ``taguchi-tune serve``.
    rescan_s
        A scan younger than this is reused.
    """

    def __init__(self, root: str | os.PathLike[str], rescan_s: float = 1.0) -> None:
        self.root = Path(root)
        self.real_root = os.path.realpath(self.root)
        self.single = os.path.isfile(self.real_root)
        self.rescan_s = rescan_s
        self._entries: dict[str, Entry] = {}
        self._at = -1e9
        self.skipped = 0  # links out of PATH, and stores past MAX_STORES

    def _scan(self) -> dict[str, Entry]:
        if self.single:
            if not os.path.isfile(self.real_root):
                return {}
            name = self.root.name
            return {name: Entry(name, self.real_root)}
        found: dict[str, Entry] = {}
        seen: set[str] = set()
        skipped = 0
        root = self.real_root
        candidates: list[tuple[bool, str]] = []
        for folder, dirs, files in os.walk(root, followlinks=False):
            depth = 0 if folder == root else os.path.relpath(folder, root).count(os.sep) + 1
            dirs[:] = sorted(d for d in dirs if not d.startswith(".") and depth < MAX_DEPTH)
            candidates += [(os.path.islink(os.path.join(folder, f)), os.path.join(folder, f))
                           for f in sorted(files)
                           if not f.startswith(".") and f.endswith(_SUFFIX)]
        for _link, full in sorted(candidates, key=lambda c: c[0]):  # real files before links
            real = os.path.realpath(full)
            if not _inside(real, root) or not os.path.isfile(real):
                skipped += 1  # a link that leaves PATH (or a dangling one)
                continue
            if real in seen:
                continue  # a link to a store listed already
            if len(found) >= MAX_STORES:
                skipped += 1
                continue
            seen.add(real)
            name = Path(os.path.relpath(full, root)).as_posix()
            found[name] = Entry(name, real)
        self.skipped = skipped
        return dict(sorted(found.items()))

    def entries(self, fresh: bool = False) -> dict[str, Entry]:
        """The stores found, by name (rescanned when the last scan is older than
        ``rescan_s``, or ``fresh``)."""
        now = time.monotonic()
        if fresh or now - self._at >= self.rescan_s:
            self._entries = self._scan()
            self._at = now
        return self._entries

    def lookup(self, name: str) -> Entry | None:
        """The store called ``name``, or ``None`` (never a file the scan did not list)."""
        if not valid_name(name):
            return None
        entry = self.entries().get(name)
        if entry is None:
            entry = self.entries(fresh=True).get(name)  # a store made since the last scan
        if entry is None:
            return None
        real = os.path.realpath(self.real_root if self.single else
                                os.path.join(self.real_root, name))
        if real != entry.path:  # the link was pointed elsewhere since the scan
            return None
        return entry
