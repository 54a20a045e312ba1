"""The package's cache directory, and a small store of JSON documents kept there by key.

Everything the package caches lives under one directory, :func:`cache_dir`:
``$FIXEDTIME_ROBOT_CACHE`` if set, else ``$XDG_CACHE_HOME/fixedtime-robot``, else
``~/.cache/fixedtime-robot``, one subdirectory per kind (``meshes``: the simplified playback
meshes; ``bounds``: estimated bounds). Without a home directory the cache is a per-user
directory of the temporary directory, ``fixedtime-robot-UID``, made with mode 0700 and used
only when it is a real directory owned by this user that no one else can write or read
(:func:`private_dir`); otherwise there is none. Deleting it, or any file in it, is always
safe: what is missing is computed again.

A cached document is found by the SHA-256 of its key (any JSON-ready mapping: what the
document was computed from), and written atomically, so a reader sees a whole document or
none. A stored file is an input like any other: it is read through the one size-capped reader
(:func:`~fixedtime_robot.files.inputs.read_bytes`: regular files only, no FIFO, no device),
parsed with finite numbers only, and it carries the digest of its key and of its document. An
entry whose key, digest or layout does not match, or that the caller's schema refuses, is
ignored and reported in one line (:class:`CacheEntryWarning`); the caller computes it again.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import tempfile
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..exceptions import FixedTimeRobotError, InvalidArgumentError
from .inputs import decode_text, parse_document, read_bytes
from .outputs import atomic_write_text
from .serialization import to_jsonable

__all__ = ["cache_dir", "cache_key", "content_digest", "CachedDocument", "read_cached",
           "write_cached", "private_dir", "CacheEntryWarning", "MAX_CACHE_BYTES", "ENV"]

#: the environment variable naming the cache directory
ENV = "FIXEDTIME_ROBOT_CACHE"
#: the size cap of one cached document [bytes]
MAX_CACHE_BYTES = 16 * 2**20
#: the keys of a stored entry, each once
_ENTRY_KEYS = {"key", "key_sha256", "doc", "sha256"}


class CacheEntryWarning(UserWarning):
    """A cache entry that was ignored (damaged, foreign or not of its schema)."""


def _expand(text: str) -> Path:
    """``~`` and ``~user`` expanded, or a one-line error when they do not resolve."""
    try:
        return Path(text).expanduser()
    except RuntimeError:  # no such user, or no home directory
        raise InvalidArgumentError(
            f"{ENV}={text}: {text.split('/', 1)[0]} names no home directory (no such user, "
            f"or no home); set {ENV} to an absolute path") from None


def private_dir(path: Path) -> Path | None:
    """``path`` as a directory only this user can use: made with mode 0700 if missing, then
    used only when it is a real directory (no symlink), owned by this user, with no access for
    group or others.

    Args:
        path: the directory.

    Returns:
        ``path``, or None when it cannot be made or is not private.
    """
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = os.lstat(path)
    except OSError:
        return None
    uid = os.getuid() if hasattr(os, "getuid") else st.st_uid
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != uid or st.st_mode & 0o077:
        return None
    return path


def cache_dir(kind: str | None = None) -> Path | None:
    """The package's cache directory, or its subdirectory for ``kind``.

    Args:
        kind: a subdirectory (``"meshes"``, ``"bounds"``), or None for the top.

    Returns:
        ``$FIXEDTIME_ROBOT_CACHE[/kind]``, else ``$XDG_CACHE_HOME/fixedtime-robot[/kind]``, else
        ``~/.cache/fixedtime-robot[/kind]``; without a home directory the private
        ``fixedtime-robot-UID`` of the temporary directory (made, mode 0700), or None when that
        is not private (no cache). Not created otherwise.

    Raises:
        InvalidArgumentError: ``$FIXEDTIME_ROBOT_CACHE`` starts with a ``~user`` that does not
            resolve.
    """
    env = os.environ.get(ENV)
    if env:
        top: Path | None = _expand(env)
    else:
        base = os.environ.get("XDG_CACHE_HOME")
        if base:
            top = Path(base) / "fixedtime-robot"
        else:
            try:
                top = Path.home() / ".cache" / "fixedtime-robot"
            except RuntimeError:  # no home directory: a private one, or none
                uid = os.getuid() if hasattr(os, "getuid") else "user"
                top = private_dir(Path(tempfile.gettempdir()) / f"fixedtime-robot-{uid}")
    if top is None:
        return None
    return top if kind is None else top / kind


def cache_key(key: Mapping[str, Any]) -> str:
    """The SHA-256 of ``key`` as canonical JSON (sorted keys, numbers as Python prints them).

    Args:
        key: a JSON-ready mapping (numpy values are converted).

    Returns:
        Hex digest.
    """
    return content_digest(dict(key))


def content_digest(doc: Any) -> str:
    """The SHA-256 of any JSON-ready document as canonical JSON.

    Args:
        doc: the document (numpy values are converted).

    Returns:
        Hex digest.
    """
    text = json.dumps(to_jsonable(doc), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


class CachedDocument:
    """A document found in, or written to, the cache.

    Attributes:
        path: its file.
        doc: the document.
        hit: True when it was read from the cache, False when just written.
    """

    def __init__(self, path: Path, doc: Any, hit: bool) -> None:
        self.path, self.doc, self.hit = path, doc, hit

    def __repr__(self) -> str:
        return f"CachedDocument({str(self.path)!r}, hit={self.hit})"


def _path(kind: str, key: Mapping[str, Any]) -> Path | None:
    top = cache_dir(kind)
    return None if top is None else top / f"{cache_key(key)}.json"


def _ignored(path: Path, why: str) -> None:
    said = why if str(path) in why else f"cache entry {path} ignored ({why})"
    warnings.warn(f"{' '.join(said.split())}; computing it again", CacheEntryWarning,
                  stacklevel=3)


def read_cached(kind: str, key: Mapping[str, Any],
                check: Callable[[Any], None] | None = None) -> CachedDocument | None:
    """The document cached under ``key``, or None.

    The entry is read through :func:`~fixedtime_robot.files.inputs.read_bytes` (a regular file
    of at most :data:`MAX_CACHE_BYTES`), parsed with finite numbers only, and must be
    ``{"key", "key_sha256", "doc", "sha256"}`` with this key, the key's digest and the
    document's digest. ``check`` then validates the document (the same schema code as a user's
    file).

    Args:
        kind: the cache's subdirectory.
        key: what the document was computed from.
        check: raises :class:`~fixedtime_robot.exceptions.FixedTimeRobotError` on a document
            that is not of its schema.

    Returns:
        The :class:`CachedDocument` (``hit=True``), or None when absent, or ignored (said in
        one line, a :class:`CacheEntryWarning`): unreadable, not a regular file, too large,
        stored under another key, a digest that does not match, or refused by ``check``.
    """
    path = _path(kind, key)
    if path is None:
        return None
    try:
        os.lstat(path)
    except OSError:
        return None  # absent: nothing to say
    try:
        data = read_bytes(path, "cache entry", max_bytes=MAX_CACHE_BYTES)
        stored = parse_document(decode_text(data, f"cache entry {path}"), f"cache entry {path}")
    except FixedTimeRobotError as exc:
        _ignored(path, f"{exc}: ignored")
        return None
    wanted = to_jsonable(dict(key))
    if not isinstance(stored, dict) or set(stored) != _ENTRY_KEYS:
        _ignored(path, "not a cache entry: expected the keys key, key_sha256, doc, sha256")
        return None
    if stored["key"] != wanted:
        _ignored(path, "stored under another key")
        return None
    if stored["key_sha256"] != cache_key(wanted) or stored["sha256"] != \
            content_digest(stored["doc"]):
        _ignored(path, "its digest does not match its content")
        return None
    if check is not None:
        try:
            check(stored["doc"])
        except FixedTimeRobotError as exc:
            _ignored(path, str(exc))
            return None
    return CachedDocument(path, stored["doc"], True)


def write_cached(kind: str, key: Mapping[str, Any], doc: Any) -> CachedDocument | None:
    """Store ``doc`` under ``key`` (atomically), with the digests of the key and of the
    document; a cache that cannot be written is skipped.

    Args:
        kind: the cache's subdirectory.
        key: what the document was computed from.
        doc: a JSON-ready document.

    Returns:
        The :class:`CachedDocument` (``hit=False``), or None when the cache is not writable.
    """
    path = _path(kind, key)
    plain_key, plain_doc = to_jsonable(dict(key)), json.loads(json.dumps(to_jsonable(doc)))
    entry = {"key": plain_key, "key_sha256": cache_key(plain_key), "doc": plain_doc,
             "sha256": content_digest(plain_doc)}
    if path is None:
        return None
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(entry) + "\n")
    except OSError:
        return None
    return CachedDocument(path, plain_doc, False)
