"""Output paths checked before any computation, and files written atomically.

A run that takes minutes must not end in a traceback because ``--out`` names a regular file or
a read-only directory, and a full disk must not replace a good result with half of a new one.
:func:`check_output_dir` and :func:`check_output_file` say what is wrong in one line before the
work starts; :func:`atomic_write` writes a temporary file in the target's directory and renames
it over the target only once it is complete (``os.replace`` is atomic on POSIX).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

from ..exceptions import OutputPathError

__all__ = ["check_output_dir", "check_output_file", "atomic_write", "atomic_write_text",
           "write_temp", "commit_temps"]


def _nearest_existing(p: Path) -> Path:
    for parent in (p, *p.parents):
        if parent.exists():
            return parent
    return Path(".")


def _writable_dir(d: Path, flag: str, target: Path) -> None:
    """``d`` exists and is a directory we can create files in (tried, not guessed)."""
    if not d.is_dir():
        raise OutputPathError(f"{flag} {target}: {d} is a regular file, not a directory; "
                              "choose another path")
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=d)
    except OSError as exc:
        raise OutputPathError(f"{flag} {target}: cannot write in {d} ({exc.strerror}); "
                              "choose a writable directory") from None
    os.close(fd)
    os.unlink(probe)


def check_output_dir(path: str | os.PathLike[str], flag: str = "--out",
                     files: Iterable[str] = ()) -> Path:
    """Check that ``path`` can be (or already is) a writable directory, before computing.

    Args:
        path: the output directory (created later, by the writer).
        flag: the option that named it, for the message.
        files: names to be written inside it; none may be an existing directory.

    Returns:
        ``Path(path)``.

    Raises:
        OutputPathError: ``path`` is a regular file, lies under one, is not writable, or one of
            ``files`` exists there as a directory.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{flag} {p}: is a regular file, not a directory; choose another "
                              "path or remove the file")
    _writable_dir(_nearest_existing(p), flag, p)
    for name in files:
        if (p / name).is_dir():
            raise OutputPathError(f"{flag} {p}: {p / name} is a directory, where the file "
                                  f"{name} must go; remove it or choose another path")
    return p


def check_output_file(path: str | os.PathLike[str], flag: str) -> Path:
    """Check that ``path`` can be written as a file, before computing.

    Args:
        path: the output file.
        flag: the option that named it, for the message.

    Returns:
        ``Path(path)``.

    Raises:
        OutputPathError: ``path`` is a directory, or its directory is not writable.
    """
    p = Path(path)
    if p.is_dir():
        raise OutputPathError(f"{flag} {p}: is a directory, not a file; give a file name")
    _writable_dir(_nearest_existing(p.parent), flag, p)
    return p


def write_temp(path: Path, writer: Callable[[IO[bytes]], Any]) -> Path:
    """Write a temporary file beside ``path`` with ``writer(fh)``; removed if that fails.

    Returns:
        The temporary file's path (rename it with :func:`commit_temps`).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o644)  # mkstemp's 0600 would make results private to their writer
        with os.fdopen(fd, "wb") as fh:
            writer(fh)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def commit_temps(pairs: list[tuple[Path, Path]]) -> None:
    """Rename each finished temporary file over its target, in order."""
    for tmp, target in pairs:
        os.replace(tmp, target)


def atomic_write(path: str | os.PathLike[str], writer: Callable[[IO[bytes]], Any]) -> Path:
    """Write ``path`` through a temporary file and a rename: never half a file.

    Args:
        path: the target file.
        writer: writes the content to a binary file object.

    Returns:
        ``Path(path)``.
    """
    p = Path(path)
    commit_temps([(write_temp(p, writer), p)])
    return p


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """:func:`atomic_write` of UTF-8 text."""
    return atomic_write(path, lambda fh: fh.write(text.encode("utf-8")))
