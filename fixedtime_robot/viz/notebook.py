"""Inline playback in Jupyter: the same self-contained meshcat page as ``play --html``.

:class:`Playback` wraps the page in an ``<iframe srcdoc=...>``, so a notebook shows it with no
server running and the saved notebook keeps it. ``result.play()``, ``comparison.play()`` and
``campaign.play()`` return one.
"""

from __future__ import annotations

import html as _html
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from ..files.outputs import atomic_write_text
from .recording import Recording

__all__ = ["Playback", "playback"]


@dataclass(frozen=True)
class Playback:
    """One or more playback pages, shown inline by Jupyter through :meth:`_repr_html_`.

    Attributes:
        pages: title -> self-contained meshcat HTML page.
        height: height of each inline viewer [px].
    """

    pages: dict[str, str]
    height: int = 480

    @property
    def html(self) -> str:
        """The first (or only) page."""
        return next(iter(self.pages.values()))

    def _repr_html_(self) -> str:
        parts = []
        for title, page in self.pages.items():
            head = f"<div><b>{_html.escape(title)}</b></div>" if len(self.pages) > 1 else ""
            parts.append(f'{head}<iframe srcdoc="{_html.escape(page, quote=True)}" '
                         f'style="width: 100%; height: {int(self.height)}px; border: none" '
                         'sandbox="allow-scripts"></iframe>')
        return "\n".join(parts)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the first page as an HTML file (as ``play --html`` does).

        Args:
            path: the file.

        Returns:
            The path.
        """
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write_text(p, self.html)


def playback(results: Recording | Mapping[str, Recording], *, fps: float = 30.0,
             meshes: str | None = None, ghost: bool = True, height: int = 480) -> Playback:
    """Build the inline playback of one run, or of several (one viewer each).

    Args:
        results: a run, or label -> run.
        fps: frames per second.
        meshes: see :func:`~fixedtime_robot.viz.playback.load_scene` (default: its default).
        ghost: draw the desired motion too.
        height: viewer height [px].

    Returns:
        The :class:`Playback`.
    """
    from .playback import playback_html

    runs = {"": results} if isinstance(results, Recording) else dict(results)
    kw = {} if meshes is None else {"meshes": meshes}
    pages = {label: playback_html(r, fps=fps, ghost=ghost, **kw) for label, r in runs.items()}
    return Playback(pages, height)
