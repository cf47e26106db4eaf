"""The locks of a campaign store: ``fcntl.flock`` on a sidecar ``F.sqlite.lock`` file.

* **One writer**: an exclusive lock. An ``flock`` lock belongs to the open file and the kernel
  drops it when the process dies, however it dies (``kill -9`` included), so a crash never
  leaves a stale lock to clean by hand. The writer's pid is written into the file only to make
  a refusal useful; the lock, not the pid, decides.
* **Readers**: a shared lock, held while a read-only store is open on a quiescent file (no
  writer). It keeps a writer from starting in the middle of a read, which would change a file
  the reader reads as immutable (docs/store.md). A writer that finds only readers waits for
  them (up to ``READER_WAIT_S``); a reader that finds a writer takes no lock and reads through
  SQLite's WAL instead.
* **Nothing left behind**: the last holder removes the lock file as it releases the lock (the
  writer always, a reader when it can take the lock exclusively), so a finished, failed or
  refused command leaves only the store. Removing a lock file races with a process that has
  just opened it; every taker therefore checks, once it holds the lock, that the path still
  names the file it locked, and starts again if not (the usual pattern for removable lock
  files).

The lock lives on a sidecar, not on the database file: closing any descriptor of the database
file would drop the POSIX locks SQLite itself holds on it in this process.
"""

from __future__ import annotations

import fcntl
import os
import time
from types import TracebackType

from taguchi_tune.errors import RuntimeFailure

__all__ = ["READER_WAIT_S", "StoreLock", "lock_path"]

READER_WAIT_S = 30.0
"""How long a writer waits for read-only opens (status, report, export) to finish."""

_POLL_S = 0.05


def lock_path(store_path: str) -> str:
    """The sidecar lock file of ``store_path``."""
    return f"{store_path}.lock"


def _same_file(fd: int, path: str) -> bool:
    """Whether ``path`` still names the file open on ``fd`` (it was not removed meanwhile)."""
    try:
        mine, now = os.fstat(fd), os.stat(path)
    except FileNotFoundError:
        return False
    return (mine.st_dev, mine.st_ino) == (now.st_dev, now.st_ino)


class StoreLock:
    """The exclusive (writer) or shared (reader) lock on a store; use :meth:`writer` or
    :meth:`reader` to take one.

    Parameters
    ----------
    path
        The lock file (``lock_path(store)``).
    fd
        The open, locked descriptor.
    exclusive
        Whether the lock is the writer's.
    """

    def __init__(self, path: str, fd: int, exclusive: bool) -> None:
        self.path = path
        self._fd: int | None = fd
        self.exclusive = exclusive

    @classmethod
    def writer(cls, store_path: str, *, wait_s: float = READER_WAIT_S) -> StoreLock:
        """Take the one-writer lock of ``store_path``.

        Waits up to ``wait_s`` seconds for readers to finish; refuses at once when another
        writer holds the store.

        Raises
        ------
        RuntimeFailure
            When another process (or another open store in this process) writes the store,
            when readers keep it longer than ``wait_s``, or when the lock file cannot be made;
            the message names the file (and the writer's pid).
        """
        path = lock_path(store_path)
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise RuntimeFailure(
                    f"cannot lock store {store_path}: {exc.strerror} ({path}); a writer needs "
                    "write access to the store's folder"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                readers_only = _readers_only(fd)
                holder = None if readers_only else _read_pid(fd)
                os.close(fd)
                if not readers_only and holder is None and time.monotonic() < deadline:
                    # Held exclusively with no pid: a reader removing the file as it releases
                    # (a writer writes its pid at once); gone in microseconds.
                    time.sleep(_POLL_S)
                    continue
                if not readers_only:
                    who = f"pid {holder}" if holder else "another process"
                    raise RuntimeFailure(
                        f"store {store_path} is in use by another taguchi-tune process ({who}, "
                        f"lock {path}); wait for it to finish or stop it, then resume"
                    ) from None
                if time.monotonic() >= deadline:
                    raise RuntimeFailure(
                        f"store {store_path} is being read by another process (status, report, "
                        f"export) for more than {wait_s:g} s (lock {path}); try again when it "
                        "has finished"
                    ) from None
                time.sleep(_POLL_S)
                continue
            except BaseException:
                os.close(fd)
                raise
            if not _same_file(fd, path):
                os.close(fd)  # the last holder removed it after we opened it: take the new one
                continue
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            return cls(path, fd, exclusive=True)

    @classmethod
    def reader(cls, store_path: str) -> tuple[StoreLock | None, bool]:
        """Take a shared lock of ``store_path`` if no writer holds it.

        Returns
        -------
        lock : StoreLock or None
            The held lock; ``None`` when a writer holds the store, or when the lock file can be
            neither opened nor created (a folder this process may not write, where no writer
            of this user can run either).
        writer : bool
            Whether a writer holds the store.
        """
        path = lock_path(store_path)
        while True:
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError:
                try:
                    fd = os.open(path, os.O_RDONLY)
                except OSError:
                    return None, False
            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)  # a writer: read through the WAL, without a lock
                return None, True
            except BaseException:
                os.close(fd)
                raise
            if not _same_file(fd, path):
                os.close(fd)
                continue
            return cls(path, fd, exclusive=False), False

    @property
    def held(self) -> bool:
        """Whether this object still holds the lock."""
        return self._fd is not None

    def release(self) -> None:
        """Release the lock (idempotent), removing the lock file when no one else holds it."""
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            last = self.exclusive
            if not last:
                try:  # other readers still hold it when this fails; they remove it
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    last = True
                except OSError:
                    last = False
            if last and _same_file(fd, self.path):
                try:
                    os.unlink(self.path)  # while locked: a late opener sees it went and retries
                except OSError:
                    pass  # a read-only folder: the file stays, harmless (the lock decides)
        finally:
            os.close(fd)  # closing the descriptor drops the flock

    def __enter__(self) -> StoreLock:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.release()


def _readers_only(fd: int) -> bool:
    """Whether the lock that refused an exclusive request is held shared (by readers only)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return False
    fcntl.flock(fd, fcntl.LOCK_UN)
    return True


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text else None
    except (OSError, ValueError):
        return None
