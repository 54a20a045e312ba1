"""The package's cache directory, and a small store of JSON documents kept there by key.

Everything the package caches lives under one directory, :func:`cache_dir`:
``$FIXEDTIME_ROBOT_CACHE`` if set, else ``$XDG_CACHE_HOME/fixedtime-robot``, else
``~/.cache/fixedtime-robot``, one subdirectory per kind (``meshes``: the simplified playback
meshes; ``bounds``: estimated bounds). Deleting it, or any file in it, is always safe: what is
missing is computed again.

A cached document is found by the SHA-256 of its key (any JSON-ready mapping: what the
document was computed from), stored beside it, and written atomically, so a reader sees a
whole document or none. A document whose stored key differs from the one asked for (a hash
collision, or a hand-edited file) or that no longer parses is treated as absent.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .outputs import atomic_write_text
from .serialization import to_jsonable

__all__ = ["cache_dir", "cache_key", "CachedDocument", "read_cached", "write_cached"]


def cache_dir(kind: str | None = None) -> Path:
    """The package's cache directory, or its subdirectory for ``kind``.

    Args:
        kind: a subdirectory (``"meshes"``, ``"bounds"``), or None for the top.

    Returns:
        ``$FIXEDTIME_ROBOT_CACHE[/kind]``, else ``$XDG_CACHE_HOME/fixedtime-robot[/kind]``, else
        ``~/.cache/fixedtime-robot[/kind]`` (the temporary directory without a home). Not
        created here.
    """
    env = os.environ.get("FIXEDTIME_ROBOT_CACHE")
    if env:
        top = Path(env).expanduser()
    else:
        base = os.environ.get("XDG_CACHE_HOME")
        if not base:
            try:
                base = str(Path.home() / ".cache")
            except RuntimeError:  # no home directory
                base = tempfile.gettempdir()
        top = Path(base) / "fixedtime-robot"
    return top if kind is None else top / kind


def cache_key(key: Mapping[str, Any]) -> str:
    """The SHA-256 of ``key`` as canonical JSON (sorted keys, numbers as Python prints them).

    Args:
        key: a JSON-ready mapping (numpy values are converted).

    Returns:
        Hex digest.
    """
    text = json.dumps(to_jsonable(dict(key)), sort_keys=True, separators=(",", ":"))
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


def _path(kind: str, key: Mapping[str, Any]) -> Path:
    return cache_dir(kind) / f"{cache_key(key)}.json"


def read_cached(kind: str, key: Mapping[str, Any]) -> CachedDocument | None:
    """The document cached under ``key``, or None.

    Args:
        kind: the cache's subdirectory.
        key: what the document was computed from.

    Returns:
        The :class:`CachedDocument` (``hit=True``), or None when absent, unreadable or stored
        under another key.
    """
    path = _path(kind, key)
    try:
        stored = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(stored, dict) or stored.get("key") != to_jsonable(dict(key)) \
            or "doc" not in stored:
        return None
    return CachedDocument(path, stored["doc"], True)


def write_cached(kind: str, key: Mapping[str, Any], doc: Any) -> CachedDocument | None:
    """Store ``doc`` under ``key`` (atomically); a cache that cannot be written is skipped.

    Args:
        kind: the cache's subdirectory.
        key: what the document was computed from.
        doc: a JSON-ready document.

    Returns:
        The :class:`CachedDocument` (``hit=False``), or None when the cache is not writable.
    """
    path = _path(kind, key)
    text = json.dumps({"key": to_jsonable(dict(key)), "doc": to_jsonable(doc)}) + "\n"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)
    except OSError:
        return None
    return CachedDocument(path, json.loads(text)["doc"], False)
