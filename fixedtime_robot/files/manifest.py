"""A re-run into the same ``--out`` replaces the whole previous result: the manifest.

Every command that writes a result directory (``simulate``, ``compare``, ``campaign``, ``run``)
records the files it wrote there in a manifest, ``.fixedtime-robot.json``. The next command into
that directory first writes its own files (each atomically), then removes the files of the
previous result that it did not write again, and the directories they leave empty, and records
its own. So no file of another run is left beside a new result (the first run's ``result.png``
and ``playback.html`` beside a second run made without them, or a law folder ``compare`` no
longer ran), and a file of the previous result is removed only once the new result is
written. A page ``play --html`` writes into a result directory joins that result's manifest
(:func:`include`), so it goes with it too.

Only files this package wrote are ever removed: those the manifest lists (inside the directory,
regular files, never an input of the command running), or, in a directory written before
manifests existed, the names the command itself writes. Swapping the whole directory for a
fresh one would be atomic too, but ``--out`` may name a directory that also holds the user's
own files (``--out .``); they are never touched.
"""

from __future__ import annotations

import json
import os
import stat
from collections.abc import Iterable
from pathlib import Path

from .outputs import atomic_write_text, is_input

__all__ = ["MANIFEST", "previous_files", "replace_result", "touched", "include"]

#: the manifest's name, in the result directory
MANIFEST = ".fixedtime-robot.json"
#: the largest manifest read [bytes]
_MAX_BYTES = 1 << 20


def _inside(directory: Path, name: str) -> Path | None:
    """``directory / name`` when ``name`` is a plain relative path that stays inside it."""
    rel = Path(name)
    if rel.is_absolute() or not rel.parts or any(part in ("..", "") for part in rel.parts):
        return None
    return directory / rel


def previous_files(directory: str | os.PathLike[str],
                   legacy: Iterable[str] = ()) -> list[Path]:
    """The files of the previous result in ``directory``: those its manifest lists, or, with
    no manifest, those of ``legacy`` (relative names) that exist.

    Args:
        directory: the result directory.
        legacy: the names the command writes, for a directory written before manifests.

    Returns:
        Existing paths inside ``directory`` (a damaged manifest lists none).
    """
    d = Path(directory)
    names: list[str]
    try:
        fd = os.open(d / MANIFEST, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        names = list(legacy)
    else:
        try:
            ok = stat.S_ISREG(os.fstat(fd).st_mode)
            raw = os.read(fd, _MAX_BYTES) if ok else b""
        finally:
            os.close(fd)
        try:
            doc = json.loads(raw.decode("utf-8"))
            names = [str(x) for x in doc["files"] if isinstance(x, str)]
        except (ValueError, KeyError, TypeError):
            names = []
    found = []
    base = Path(os.path.realpath(d))
    for name in names:
        p = _inside(d, name)
        # its folder resolved inside the directory too (a symlinked folder leads out of it)
        if p is not None and os.path.lexists(p) and (
                Path(os.path.realpath(p.parent)) == base
                or base in Path(os.path.realpath(p.parent)).parents):
            found.append(p)
    return found


def touched(directory: str | os.PathLike[str], files: Iterable[str]) -> tuple[str, ...]:
    """The names in ``directory`` a command writing ``files`` may write or remove: ``files``
    and the previous result's (for the up-front checks: none of them may be an input).

    Args:
        directory: the result directory.
        files: the names the command writes (relative to it), also its legacy names.
    """
    names = list(files)
    d = Path(directory)
    names += [p.relative_to(d).as_posix() for p in previous_files(d, files)]
    return tuple(dict.fromkeys(names))


def replace_result(directory: str | os.PathLike[str], written: Iterable[str | os.PathLike[str]],
                   command: str, legacy: Iterable[str] = ()) -> list[Path]:
    """Make ``written`` the directory's whole result: remove the previous result's files that
    were not written again (regular files only, never an input) and the directories left
    empty, and record ``written`` in the manifest.

    Args:
        directory: the result directory.
        written: the files this command wrote (those outside ``directory`` are not recorded).
        command: the command, for the manifest.
        legacy: the names the command writes, for a directory written before manifests.

    Returns:
        The files removed.

    Raises:
        OutputPathError: the manifest cannot be written (a full disk, ...).
    """
    d = Path(directory)
    base = Path(os.path.realpath(d))
    names = []
    for w in written:
        try:
            rel = Path(os.path.realpath(Path(w).parent)).relative_to(base) / Path(w).name
        except ValueError:  # written elsewhere (--html PATH): not this directory's
            continue
        names.append(rel.as_posix())
    keep = {os.path.normpath(d / n) for n in names}
    removed = []
    for old in previous_files(d, legacy):
        if os.path.normpath(old) in keep or is_input(old):
            continue
        try:
            if not stat.S_ISREG(os.lstat(old).st_mode):  # not what this package wrote
                continue
            old.unlink()
        except OSError:  # gone meanwhile, or not ours to remove
            continue
        removed.append(old)
        for parent in old.parents:  # the folders it leaves empty (a law that did not run)
            if parent == d or d not in parent.parents:
                break
            try:
                parent.rmdir()
            except OSError:
                break
    atomic_write_text(d / MANIFEST, json.dumps(
        {"written_by": f"fixedtime-robot {command}", "files": sorted(set(names))},
        indent=1) + "\n")
    return removed


def include(directory: str | os.PathLike[str], path: str | os.PathLike[str]) -> None:
    """Add ``path`` to the result in ``directory`` (``play --html`` writing a result's page
    beside it), when the directory has a manifest and ``path`` lies inside it.

    Raises:
        OutputPathError: the manifest cannot be written (a full disk, ...).
    """
    d = Path(directory)
    if not os.path.isfile(d / MANIFEST):
        return  # not a result this package recorded: the legacy names cover its page
    try:
        doc = json.loads((d / MANIFEST).read_text("utf-8")) if os.path.getsize(
            d / MANIFEST) <= _MAX_BYTES else {}
    except (OSError, ValueError):
        doc = {}
    files = doc.get("files") if isinstance(doc, dict) else None
    if not isinstance(files, list):
        return
    base = Path(os.path.realpath(d))
    try:
        rel = (Path(os.path.realpath(Path(path).parent)).relative_to(base)
               / Path(path).name).as_posix()
    except ValueError:
        return
    if rel not in files:
        atomic_write_text(d / MANIFEST, json.dumps(
            {**doc, "files": sorted({*map(str, files), rel})}, indent=1) + "\n")
