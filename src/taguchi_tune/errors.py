"""Exceptions shared by the whole package.

User errors (bad files, bad options, bad values) are :class:`InputError`: the command line prints
their one-line message and exits with code 2. Errors of the run itself (a backend that crashed, a
store held by another process) are :class:`RuntimeFailure`: exit code 1.
"""

from __future__ import annotations

import errno
import warnings

__all__ = ["ExtremeValueWarning", "InputError", "RuntimeFailure", "TaguchiTuneError",
           "describe_os_error", "location", "warn_extreme"]


class TaguchiTuneError(Exception):
    """Base class of every error this package raises on purpose.

    ``hint`` says what the command line can do about it (``taguchi-tune resume STORE``); the
    library's own message never names a command, the command line appends the hint.
    """

    hint: str | None = None


class InputError(TaguchiTuneError, ValueError):
    """Bad input from the user: a file, an option or a value that cannot be used.

    Parameters
    ----------
    message
        What is wrong, in one line.
    where
        Where it is wrong, e.g. ``"runs.csv, line 4, column 'KP'"``; prefixed to the message.
    hint
        What to run about it on the command line (shown there after the message).
    about
        For a refusal raised where the file is not known (a backend's pre-run check, a
        strategy's design): the campaign key it is about, for the caller that knows the file
        to place it (``("factors", "FF2")``, ``("axis", "M5", "motor")``, ``("noise",
        "axis")``, ``("backend", "sheet")``; docs/backends.md, "check before run").
    """

    def __init__(self, message: str, where: str | None = None, *,
                 hint: str | None = None, about: tuple[str, ...] | None = None) -> None:
        self.where = where
        self.detail = message
        self.hint = hint
        self.about = about
        super().__init__(f"{where}: {message}" if where else message)


class RuntimeFailure(TaguchiTuneError, RuntimeError):
    """A failure while running (not the user's input): exit code 1."""


class ExtremeValueWarning(UserWarning):
    """A value that is legal but extreme: the work goes on, and the user is told.

    A gain bound of 1e20, a measured index of 1e-18 or an S/N of 300 dB can be computed with,
    but it is far more often a wrong unit or a typo than the user's intent. The command line
    prints each as one ``taguchi-tune CMD: warning: ...`` line on stderr (exit code unchanged);
    a Python caller sees an ordinary :mod:`warnings` warning it can filter or turn into an
    error (``warnings.simplefilter("error", ExtremeValueWarning)``). docs/errors.md lists them.

    Parameters
    ----------
    message
        What is extreme and why it matters, in one line.
    where
        Where the value was read (``"camp.toml, line 12, key 'factors.KP.upper'"``).
    """

    def __init__(self, message: str, where: str | None = None) -> None:
        self.where = where
        self.detail = message
        super().__init__(f"{where}: {message}" if where else message)


def warn_extreme(message: str, where: str | None = None) -> None:
    """Issue an :class:`ExtremeValueWarning` (attributed to the caller's caller)."""
    warnings.warn(ExtremeValueWarning(message, where), stacklevel=3)


def location(
    file: str | None = None,
    line: int | None = None,
    column: str | None = None,
    key: str | None = None,
) -> str:
    """Format a location as ``file, line N, column 'C'`` / ``file, key 'a.b'`` for messages."""
    parts: list[str] = []
    if file:
        parts.append(str(file))
    if line is not None:
        parts.append(f"line {line}")
    if column is not None:
        parts.append(f"column '{column}'")
    if key is not None:
        parts.append(f"key '{key}'")
    return ", ".join(parts)


# Errors of the user's own paths (a typo, a folder, no permission): exit 2. Everything else (disk
# full, I/O error, a read-only file system, too many open files) is the system's: exit 1.
_USER_ERRNOS = frozenset({
    errno.ENOENT, errno.EACCES, errno.EPERM, errno.EISDIR, errno.ENOTDIR, errno.EEXIST,
    errno.ENAMETOOLONG, errno.ELOOP, errno.EINVAL,
})


def describe_os_error(exc: OSError) -> tuple[str, int]:
    """One line for an :class:`OSError` and the exit code it deserves.

    Parameters
    ----------
    exc
        The error (``PermissionError``, ``IsADirectoryError``, ``FileNotFoundError``, a full
        disk ...).

    Returns
    -------
    tuple of (str, int)
        ``"FILE: reason"`` (the file when the error names one) and 2 for an error of the user's
        paths (missing, a folder, no permission) or 1 for an error of the system (disk full,
        I/O error, read-only file system).
    """
    reason = exc.strerror or str(exc) or type(exc).__name__
    files = [str(f) for f in (exc.filename, exc.filename2) if f is not None]
    if exc.errno == errno.ENOSPC:
        reason += " (free some space and run the command again)"
    message = f"{' -> '.join(files)}: {reason}" if files else reason
    return message, 2 if exc.errno in _USER_ERRNOS else 1
