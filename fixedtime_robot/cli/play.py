"""``fixedtime-robot play RESULT``: 3D playback of a saved result in the browser (meshcat), live
on 127.0.0.1 or as one self-contained HTML file."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..files.manifest import include
from ..files.outputs import check_output_file, reading
from . import common

__all__ = ["add_parser", "play"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``play``: the result, the page or the live server, frames and geometry."""
    p = sub.add_parser("play", help="3D playback of a result in the browser (meshcat)")
    p.add_argument("result_dir", help="a directory written by simulate --out")
    common.add_html(p)
    p.add_argument("--fps", type=common.FPS, default=30.0, help="animation frames per second "
                   "(lowered, with a warning, so that a playback has at most 6000 frames)")
    p.add_argument("--meshes", choices=("visual", "collision", "shapes"), default="visual",
                   help="robot geometry: the URDF's visual meshes with their colours, "
                   "simplified and cached (default), its collision meshes, or simple shapes")
    p.add_argument("--seconds", type=common.TIME, help="stop serving after this long")
    p.add_argument("--controller-file", metavar="FILE.json",
                   help=common.HELP["--controller-file"] + "; the result must come from it")
    p.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                   help=common.HELP["--package-dir"] + "; searched before the result's own")
    common.add_progress(p)
    p.set_defaults(call=lambda a: play(a.result_dir, html=a.html, fps=a.fps, meshes=a.meshes,
                                       seconds=a.seconds, controller_file=a.controller_file,
                                       package_dirs=a.package_dir))


def play(result_dir: str, *, html: str | None = None, fps: float = 30.0,
         meshes: str = "visual", seconds: float | None = None,
         controller_file: str | None = None, package_dirs: Sequence[str] = ()) -> int:
    """Play a saved result: live on 127.0.0.1, or as a self-contained HTML file.

    Args:
        result_dir: a directory written by ``simulate --out``.
        html: the page's path, ``""`` for ``playback.html`` in ``result_dir``, or None to
            serve live.
        fps: frames per second.
        meshes: ``"visual"``, ``"collision"`` or ``"shapes"``.
        seconds: stop serving after this long (None: until Ctrl-C).
        controller_file: a controller file the result must come from.
        package_dirs: directories for ``package://`` mesh URIs, before the result's own.

    Returns:
        0.
    """
    from ..sim.results import SimulationResult
    from ..viz.playback import frame_rate, serve, write_html

    page = None if html is None else Path(html or Path(result_dir) / "playback.html")
    if page is not None:
        check_output_file(page, "--html")
    result = SimulationResult.load(result_dir)
    if controller_file:
        _check_result_file(result, controller_file)
    if page is not None:
        robot = result.meta.get("robot") or {}
        urdf = robot.get("urdf") if isinstance(robot, dict) else None
        with reading([("URDF of the result", urdf if isinstance(urdf, str) else None)]):
            check_output_file(page, "--html")  # the page must not replace the arm
            path = write_html(result, page, fps=fps, meshes=meshes, package_dirs=package_dirs)
        include(result_dir, path)  # the result's page: a re-run into that directory replaces it
        size = path.stat().st_size / 1e6
        print(f"wrote {path} ({size:.2f} MB, {result.t[-1]:.3g} s at "
              f"{frame_rate(result, fps):.3g} fps)")
        return 0

    def ready(url: str) -> None:
        print(f"playing {result_dir} at {url} (Ctrl-C to stop)", flush=True)

    serve(result, fps=fps, meshes=meshes, seconds=seconds, ready=ready,
          package_dirs=package_dirs)
    return 0


def _check_result_file(result: Any, path: str) -> None:
    """The result must come from the controller file's nominal model."""
    from ..controllers.controller_file import ControllerFile, FingerprintMismatchError

    cf = ControllerFile.load(path)
    got = (result.meta.get("nominal") or {}).get("controller_file")
    if got != cf.nominal_sha256:
        raise FingerprintMismatchError(
            f"this result was not made with {path} (its nominal model's fingerprint is "
            f"{(got or 'none')[:12]}..., the file's {cf.nominal_sha256[:12]}...)")
    print(f"{path}: {cf.law} on {cf.robot}, Theorem 1 T = {cf.theorem1.get('T', float('nan')):.4g}"
          " s")
