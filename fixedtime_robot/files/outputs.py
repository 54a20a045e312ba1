"""Output paths checked before any computation, and files written atomically: the one writer.

A run that takes minutes must not end in a traceback because ``--out`` names a regular file or
a read-only directory, and a full disk must not replace a good result with half of a new one.
:func:`check_output_dir` and :func:`check_output_file` say what is wrong in one line before the
work starts; :func:`atomic_write` writes a temporary file in the target's directory and renames
it over the target only once it is complete (``os.replace`` is atomic on POSIX).

Only a regular file (or nothing) is ever written over: a target that exists as a FIFO, a
device, a socket (or a symlink to one) is refused, before computing and again when writing, so
``--json /dev/full`` cannot replace a device node with a file. Temporary files carry their
writer's process id (``.NAME.PID.XXXX.tmp``); a writer removes those of dead writers (killed
mid-write) before it writes.
"""

from __future__ import annotations

import errno
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

from ..exceptions import OutputPathError

__all__ = ["check_output_dir", "check_output_file", "refuse_special", "atomic_write",
           "atomic_write_text", "write_temp", "commit_temps", "remove_stale_temps"]


def _kind(p: Path) -> str | None:
    """What ``p`` is when it exists and is neither a regular file nor a directory (a symlink is
    followed; a dangling one counts as nothing), else None."""
    try:
        mode = os.stat(p).st_mode
    except OSError as exc:  # missing, or under a regular file: the directory checks say so
        return "a symlink loop" if exc.errno == errno.ELOOP else None
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    from .inputs import file_kind

    return file_kind(mode)


def refuse_special(p: Path, flag: str) -> None:
    """Refuse a target that exists and is not a regular file or a directory.

    Raises:
        OutputPathError: ``p`` is a FIFO, a device, a socket, a symlink to one, or a symlink
            loop; nothing is written over it.
    """
    kind = _kind(p)
    if kind is not None:
        raise OutputPathError(f"{flag} {p}: is {kind}, not a regular file or a directory; "
                              "results are written only over regular files: choose another "
                              "path")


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
    refuse_special(p, flag)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{flag} {p}: is a regular file, not a directory; choose another "
                              "path or remove the file")
    _writable_dir(_nearest_existing(p), flag, p)
    for name in files:
        refuse_special(p / name, flag)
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
        OutputPathError: ``path`` is a directory, a FIFO, a device, a socket (or a symlink to
            one), or its directory is not writable.
    """
    p = Path(path)
    refuse_special(p, flag)
    if p.is_dir():
        raise OutputPathError(f"{flag} {p}: is a directory, not a file; give a file name")
    _writable_dir(_nearest_existing(p.parent), flag, p)
    return p


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process: alive
        return True
    return True


def remove_stale_temps(path: Path) -> list[Path]:
    """Remove the temporary files of ``path`` that a dead writer left (killed mid-write).

    Args:
        path: the target file.

    Returns:
        The files removed.
    """
    pattern = re.compile(rf"\.{re.escape(path.name)}\.(\d+)\.[^.]+\.tmp")
    removed = []
    try:
        names = os.listdir(path.parent)
    except OSError:
        return removed
    for name in names:
        m = pattern.fullmatch(name)
        if m and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))):
            try:
                os.unlink(path.parent / name)
                removed.append(path.parent / name)
            except OSError:
                pass  # another writer removed it first
    return removed


def write_temp(path: Path, writer: Callable[[IO[bytes]], Any]) -> Path:
    """Write a temporary file beside ``path`` with ``writer(fh)``; removed if that fails.

    Raises:
        OutputPathError: ``path`` exists and is not a regular file or a directory.

    Returns:
        The temporary file's path (rename it with :func:`commit_temps`).
    """
    refuse_special(path, "output")
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp",
                               dir=path.parent)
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
    """Rename each finished temporary file over its target, in order (a target that became a
    FIFO, a device or a socket meanwhile is refused, and the temporary files removed).

    Raises:
        OutputPathError: a target is not a regular file or a directory.
    """
    try:
        for _, target in pairs:
            refuse_special(target, "output")
    except OutputPathError:
        for tmp, _ in pairs:
            tmp.unlink(missing_ok=True)
        raise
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
