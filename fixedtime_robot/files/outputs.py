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

**No output is an input.** A command declares the files it reads (:func:`reading`: the URDF,
the controller file, the reference, the bounds, the realism file...; the command line does it
for every command, from its options); the checks above and the writer then refuse a target
that is one of them, compared by device and inode (``st_dev``, ``st_ino``), so a symlink or a
hard link to an input is refused as the input itself is. A dangling symlink on the way to a
target, or a missing directory that cannot be made (a name too long), is refused up front too.

**A full disk** (``ENOSPC``), a quota, a read-only file system or any other write error is an
:class:`~fixedtime_robot.exceptions.OutputPathError` in one line naming the path; the target
keeps its previous content and no temporary file is left.
"""

from __future__ import annotations

import errno
import os
import re
import stat
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import IO, Any

from ..exceptions import OutputPathError

__all__ = ["check_output_dir", "check_output_file", "refuse_special", "atomic_write",
           "atomic_write_text", "write_temp", "commit_temps", "remove_stale_temps", "reading",
           "add_inputs", "refuse_input", "is_input", "write_error"]

#: the input files of the command running: (flag, path, (st_dev, st_ino)) each
_INPUTS: ContextVar[tuple[tuple[str, Path, tuple[int, int]], ...]] = ContextVar(
    "fixedtime_robot_inputs", default=())


def _identity(p: str | os.PathLike[str]) -> tuple[int, int] | None:
    """``(st_dev, st_ino)`` of the regular file ``p`` (a symlink followed), else None."""
    try:
        st = os.stat(p)
    except (OSError, ValueError):
        return None
    return (st.st_dev, st.st_ino) if stat.S_ISREG(st.st_mode) else None


def add_inputs(items: Iterable[tuple[str, str | os.PathLike[str] | None]]) -> None:
    """Declare more input files of the command running (see :func:`reading`); paths that are
    None, empty or not regular files are skipped."""
    found = []
    for flag, path in items:
        if path is None or str(path) == "":
            continue
        key = _identity(path)
        if key is not None:
            found.append((flag, Path(path), key))
    if found:
        _INPUTS.set(_INPUTS.get() + tuple(found))


@contextmanager
def reading(items: Iterable[tuple[str, str | os.PathLike[str] | None]]) -> Iterator[None]:
    """While inside, no output check or write may target one of these input files.

    Args:
        items: ``(flag, path)`` of each input, e.g. ``("--controller-file", "cf.json")``;
            paths that are None or not regular files are skipped.
    """
    token = _INPUTS.set(_INPUTS.get())
    try:
        add_inputs(items)
        yield
    finally:
        _INPUTS.reset(token)


def is_input(p: str | os.PathLike[str]) -> bool:
    """True when ``p`` is one of the declared input files (or a link to one)."""
    key = _identity(p)
    return key is not None and any(other == key for _, _, other in _INPUTS.get())


def refuse_input(p: Path, flag: str) -> None:
    """Refuse a target that is one of the declared input files (or a link to one).

    Raises:
        OutputPathError: ``p`` is the same file (device and inode) as an input.
    """
    key = _identity(p)
    if key is None:
        return
    for what, path, other in _INPUTS.get():
        if other == key:
            same = "" if os.path.abspath(p) == os.path.abspath(path) else (
                " (the same file, through a link)")
            raise OutputPathError(f"{flag} {p}: is the input {what} {path}{same}; writing "
                                  "there would destroy it: choose another output path")


def write_error(p: Path | str, exc: OSError) -> OutputPathError:
    """The one-line error of a failed write of ``p`` (a full disk says so)."""
    if isinstance(exc, OutputPathError):
        return exc
    why = exc.strerror or str(exc)
    hint = {errno.ENOSPC: "free some space or choose another disk",
            errno.EDQUOT: "free some of your quota or choose another disk",
            errno.EROFS: "choose a writable file system"}.get(exc.errno or 0,
                                                               "choose another path")
    return OutputPathError(f"cannot write {p}: {why}; nothing was replaced there; {hint}")


def _refuse_dangling(p: Path, flag: str) -> None:
    """Refuse a dangling symlink as the target or on the way to it, and a missing directory
    that cannot be made (a name longer than the file system allows)."""
    for x in (p, *p.parents):
        if len(os.fsencode(x.name)) > 255:
            raise OutputPathError(f"{flag} {p}: the name {x.name[:40]}... is longer than 255 "
                                  "bytes, more than a file system allows; choose a shorter one")
        if os.path.islink(x) and not os.path.exists(x):
            raise OutputPathError(f"{flag} {p}: {x} is a dangling symlink (to "
                                  f"{os.readlink(x)}); remove it or choose another path")
        if os.path.exists(x):
            break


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
        OutputPathError: ``path`` is a regular file, lies under one, is not writable, is or
            passes a dangling symlink, or one of ``files`` (names relative to it, such as
            ``stop/result.npz``) exists there as a directory, lies under a regular file, or is
            an input file.
    """
    p = Path(path)
    refuse_special(p, flag)
    _refuse_dangling(p, flag)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{flag} {p}: is a regular file, not a directory; choose another "
                              "path or remove the file")
    _writable_dir(_nearest_existing(p), flag, p)
    for name in files:
        target = p / name
        for sub in reversed(Path(name).parents[:-1]):  # the directories it goes in
            refuse_special(p / sub, flag)
            _refuse_dangling(p / sub, flag)
            if (p / sub).exists() and not (p / sub).is_dir():
                raise OutputPathError(f"{flag} {p}: {p / sub} is a regular file, where the "
                                      f"directory {sub} must go; remove it or choose another "
                                      "path")
        refuse_special(target, flag)
        if target.is_dir():
            raise OutputPathError(f"{flag} {p}: {target} is a directory, where the file "
                                  f"{name} must go; remove it or choose another path")
        refuse_input(target, flag)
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
            one), a dangling symlink, an input file (or a link to one), or its directory is not
            writable.
    """
    p = Path(path)
    refuse_special(p, flag)
    _refuse_dangling(p, flag)
    refuse_input(p, flag)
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
        OutputPathError: ``path`` exists and is not a regular file or a directory, is an input
            file, or cannot be written (a full disk, ...: one line naming it).

    Returns:
        The temporary file's path (rename it with :func:`commit_temps`).
    """
    refuse_special(path, "output")
    refuse_input(path, "output")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputPathError(f"cannot write {path}: {path.parent} is not a directory (a file "
                              "or a dangling symlink); choose another path") from None
    except OSError as exc:
        raise write_error(path, exc) from None
    remove_stale_temps(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp",
                                   dir=path.parent)
    except OSError as exc:
        raise write_error(path, exc) from None
    try:
        os.fchmod(fd, 0o644)  # mkstemp's 0600 would make results private to their writer
        with os.fdopen(fd, "wb") as fh:
            writer(fh)
            fh.flush()
            os.fsync(fh.fileno())
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise write_error(path, exc) from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(tmp)


def commit_temps(pairs: list[tuple[Path, Path]]) -> None:
    """Rename each finished temporary file over its target, in order (a target that became a
    FIFO, a device or a socket meanwhile is refused, and the temporary files removed).

    Raises:
        OutputPathError: a target is not a regular file or a directory, is an input file, or
            the rename failed (the temporary files not renamed yet are removed).
    """
    try:
        for _, target in pairs:
            refuse_special(target, "output")
            refuse_input(target, "output")
    except OutputPathError:
        for tmp, _ in pairs:
            tmp.unlink(missing_ok=True)
        raise
    for i, (tmp, target) in enumerate(pairs):
        try:
            os.replace(tmp, target)
        except OSError as exc:
            for rest, _ in pairs[i:]:
                rest.unlink(missing_ok=True)
            raise write_error(target, exc) from None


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
