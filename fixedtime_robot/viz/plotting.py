"""Matplotlib figures of results: tracking errors and torques, single or overlaid.

Figures are built as :class:`matplotlib.figure.Figure` objects, never through ``pyplot``, so
nothing here selects a backend or registers a figure with pyplot: in Jupyter a returned figure
shows inline, and writing a PNG (:func:`save_figure`) needs no display. Legends name the URDF's
joints (``result.meta["robot"]["joints"]``), limit lines are labelled, overlaid runs differ in
line style and width so that none hides another, and log axes stop at the data's own floor
(:func:`log_floor`) instead of 1e-12.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from ..files.outputs import atomic_write
from .recording import CampaignRecord, Recording

__all__ = ["InlineFigure", "result_figure", "comparison_figure", "save_figure", "plot_result",
           "plot_comparison", "joint_labels", "log_floor", "semilog_floored", "STYLES"]

#: line styles of overlaid runs, in order (drawn thick-under-thin so that equal lines show)
STYLES = ("-", "--", "-.", ":")
LIMIT_STYLE = dict(color="k", lw=0.8, ls=(0, (6, 3)), alpha=0.7)


class InlineFigure(Figure):
    """A :class:`~matplotlib.figure.Figure` that Jupyter shows as a PNG even when ``pyplot``
    (and so matplotlib's inline backend) was never imported."""

    def _repr_png_(self) -> bytes:
        import io

        buf = io.BytesIO()
        self.savefig(buf, format="png", dpi=90)
        return buf.getvalue()


def joint_labels(result: Recording) -> list[str]:
    """The joint names of the run's robot (``joint 1`` ... where the result does not say).

    Args:
        result: the run.

    Returns:
        ``n`` labels, in the order of ``q``.
    """
    n = result.e.shape[1]
    names = (result.meta.get("robot") or {}).get("joints") or []
    return [str(x) for x in names] if len(names) == n else [f"joint {i + 1}" for i in range(n)]


def log_floor(*series: ArrayLike) -> float:
    """The lowest value worth showing on a log axis: half the 1st percentile of the positive
    values (at least 1e-12), so a run that starts at zero error does not stretch the axis.

    Args:
        *series: the values to be plotted.

    Returns:
        The floor (1e-12 when nothing is positive).
    """
    values = np.concatenate([np.ravel(np.asarray(s, float)) for s in series])
    pos = values[np.isfinite(values) & (values > 0)]
    return float(max(1e-12, 0.5 * np.percentile(pos, 1))) if pos.size else 1e-12


def semilog_floored(ax: Axes, t: ArrayLike, y: ArrayLike, floor: float, **kw: object) -> None:
    """Plot ``y`` on a log axis with values below ``floor`` drawn at the floor."""
    ax.semilogy(t, np.maximum(np.asarray(y, float), floor), **kw)  # type: ignore[arg-type]
    ax.set_ylim(bottom=floor)


def _run_style(k: int, runs: int) -> dict[str, object]:
    """Run ``k`` of ``runs``: its own dash pattern, earlier runs wider and underneath."""
    return dict(ls=STYLES[k % len(STYLES)], lw=1.0 + 1.2 * (runs - 1 - k) / max(runs - 1, 1),
                zorder=2 + k, alpha=0.9)


def _limit_lines(ax: Axes, limit: float, label: str | None) -> None:
    if np.isfinite(limit):
        ax.axhline(limit, label=label, **LIMIT_STYLE)  # type: ignore[arg-type]
        ax.axhline(-limit, **LIMIT_STYLE)  # type: ignore[arg-type]


def result_figure(result: Recording, *, title: str | None = None) -> Figure:
    """Errors per joint, ||e|| on a log scale, and applied torques with their limits; for a
    task-space reference also the tool frame's position error on a log scale (the record's
    ``tool_error``, when it has one).

    Args:
        result: the run.
        title: figure title (default: robot, controller, scenario, status).

    Returns:
        A new :class:`~matplotlib.figure.Figure` (shown inline in Jupyter; save it with
        :func:`save_figure`).
    """
    names = joint_labels(result)
    n = len(names)
    tool = getattr(result, "tool_error", None)
    fig = InlineFigure(figsize=(8, 8 if tool is None else 10), layout="constrained")
    ax = fig.subplots(3 if tool is None else 4, 1, sharex=True)
    t = result.t
    colors = [f"C{i % 10}" for i in range(n)]
    for i, name in enumerate(names):
        style = STYLES[(i // 10) % len(STYLES)]  # beyond 10 joints the colours repeat
        ax[0].plot(t, result.e[:, i], lw=1, ls=style, color=colors[i], label=name)
        ax[2].plot(t, result.tau[:, i], lw=0.9, ls=style, color=colors[i], label=name)
    ax[0].set_ylabel("e [rad]")
    ax[0].legend(loc="upper right", ncol=min(4, n), fontsize=7)
    norm = result.error_norm
    semilog_floored(ax[1], t, norm, log_floor(norm), lw=1, color="k")
    ax[1].set_ylabel("||e|| [rad]")
    ax[1].grid(True, which="both", alpha=0.3)
    finite = result.tau_max[np.isfinite(result.tau_max)]
    if finite.size and np.allclose(finite, finite[0]) and finite.size == n:
        _limit_lines(ax[2], float(finite[0]), f"limit ±{finite[0]:g} N m")
    else:  # one dashed pair per joint, in the joint's colour
        for i in range(n):
            if np.isfinite(result.tau_max[i]):
                ax[2].axhline(result.tau_max[i], color=colors[i], lw=0.7, ls=(0, (6, 3)))
                ax[2].axhline(-result.tau_max[i], color=colors[i], lw=0.7, ls=(0, (6, 3)))
        if finite.size:
            ax[2].plot([], [], label="limits (dashed, joint colour)", **LIMIT_STYLE)
            # frame the torques and the lowest limit; the others may lie outside
            span = 1.15 * max(float(np.abs(result.tau).max(initial=0.0)), float(finite.min()))
            ax[2].set_ylim(-span, span)
    ax[2].set_ylabel("tau [N m]")
    ax[-1].set_xlabel("t [s]")
    ax[2].legend(loc="upper right", ncol=min(4, n + 1), fontsize=7)
    if tool is not None:
        mm = 1e3 * np.asarray(tool.position)
        semilog_floored(ax[3], t, mm, log_floor(mm), lw=1, color="k")
        ax[3].set_ylabel(f"{tool.frame}\nposition error [mm]")
        ax[3].grid(True, which="both", alpha=0.3)
    robot = result.meta.get("robot", {}).get("name", "")
    ax[0].set_title(title or f"{robot} - {result.meta.get('controller', '')} - "
                    f"{result.meta.get('scenario', '')} ({result.status})")
    return fig


def comparison_figure(results: Mapping[str, Recording], *, quantity: str = "error",
                      title: str = "", joints: Sequence[int] | None = None) -> Figure:
    """Overlay several runs, one panel per joint.

    Args:
        results: label -> run (on the same robot).
        quantity: ``"error"`` (||e|| log scale and e per joint) or ``"torque"`` (torque per
            joint with its limits).
        title: figure title.
        joints: joint indices to show (default all, up to 4).

    Returns:
        A new :class:`~matplotlib.figure.Figure`.

    Raises:
        ValueError: an unknown ``quantity`` or no results.
    """
    if quantity not in ("error", "torque"):
        raise ValueError(f"quantity must be 'error' or 'torque', got {quantity!r}")
    if not results:
        raise ValueError("no results to plot")
    first = next(iter(results.values()))
    names = joint_labels(first)
    joints = list(joints) if joints is not None else list(range(min(len(names), 4)))
    rows = len(joints) + (1 if quantity == "error" else 0)
    fig = InlineFigure(figsize=(8, 2.2 * rows + 0.6), layout="constrained")
    ax = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    runs = len(results)
    if quantity == "error":
        floor = log_floor(*(r.error_norm for r in results.values()))
        for k, (label, res) in enumerate(results.items()):
            semilog_floored(ax[0], res.t, res.error_norm, floor, label=label,
                            **_run_style(k, runs))
            for row, i in enumerate(joints, start=1):
                ax[row].plot(res.t, res.e[:, i], label=label, **_run_style(k, runs))
        ax[0].set_ylabel("||e|| [rad]")
        ax[0].grid(True, which="both", alpha=0.3)
        for row, i in enumerate(joints, start=1):
            ax[row].set_ylabel(f"e {names[i]} [rad]")
    else:
        for k, (label, res) in enumerate(results.items()):
            for row, i in enumerate(joints):
                ax[row].plot(res.t, res.tau[:, i], label=label, **_run_style(k, runs))
        for row, i in enumerate(joints):
            limit = float(first.tau_max[i])
            _limit_lines(ax[row], limit, f"limit ±{limit:g} N m" if np.isfinite(limit) else None)
            ax[row].set_ylabel(f"tau {names[i]} [N m]")
            if np.isfinite(limit):
                ax[row].legend(loc="upper right", fontsize=7)
    ax[0].legend(loc="upper right", fontsize=8)
    ax[0].set_title(title)
    ax[-1].set_xlabel("t [s]")
    return fig


def save_figure(fig: Figure, path: str | os.PathLike[str], *, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` (PNG, or any format matplotlib knows from the suffix).

    Uses the figure's own canvas (Agg for PNG): no backend is selected, no window opens.

    Args:
        fig: the figure.
        path: the file to write; its directory is created.
        dpi: resolution.

    Returns:
        The path.
    """
    p = Path(path)
    fmt = p.suffix[1:].lower() or "png"
    return atomic_write(p, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi))


def plot_result(result: Recording, path: str | os.PathLike[str], *,
                title: str | None = None) -> Path:
    """Write :func:`result_figure` as a PNG.

    Args:
        result: the run.
        path: the PNG to write.
        title: figure title.

    Returns:
        The PNG path.
    """
    return save_figure(result_figure(result, title=title), path)


def plot_comparison(results: Mapping[str, Recording], path: str | os.PathLike[str], *,
                    quantity: str = "error", title: str = "",
                    joints: Sequence[int] | None = None) -> Path:
    """Write :func:`comparison_figure` as a PNG.

    Args:
        results: label -> run.
        path: the PNG to write.
        quantity: ``"error"`` or ``"torque"``.
        title: figure title.
        joints: joints to show (default all, up to 4).

    Returns:
        The PNG path.
    """
    return save_figure(comparison_figure(results, quantity=quantity, title=title,
                                         joints=joints), path)


def campaign_figure(result: CampaignRecord) -> Figure:
    """Median and maximum settling time against ||e(0)||, one panel per saturation setting.

    Args:
        result: the campaign.

    Returns:
        A new :class:`~matplotlib.figure.Figure`.
    """
    from .plotting import InlineFigure

    sats = sorted({c.saturation for c in result.cells})
    fig = InlineFigure(figsize=(6 * len(sats), 4), layout="constrained")
    axes = fig.subplots(1, len(sats), squeeze=False, sharey=True)
    for ax, sat in zip(axes[0], sats):
        for ctrl in dict.fromkeys(c.controller for c in result.cells):
            cells = [c for c in result.cells if c.controller == ctrl and c.saturation == sat]
            x = [c.scale for c in cells]
            line, = ax.semilogx(x, [c.max if np.isfinite(c.max) else np.nan for c in cells],
                                "o-", label=f"{ctrl} max")
            ax.semilogx(x, [c.median for c in cells], "s--", color=line.get_color(), alpha=0.6,
                        label=f"{ctrl} median")
            bad = [c for c in cells if not np.isfinite(c.max)]
            for c in bad:
                ax.annotate(f"{c.n_unsettled + c.n_diverged} not settled", (c.scale, 0),
                            fontsize=7, color=line.get_color())
        if result.T is not None:
            ax.axhline(result.T, color="k", ls=":", label=f"Theorem 1 T = {result.T:.1f} s")
        ax.set_xlabel("||e(0)|| [rad]")
        ax.set_title(("with torque saturation" if sat else "without saturation (Theorem 1)")
                     if result.realism is None else
                     ("with saturation" if sat else "without saturation") + ", realism "
                     "(outside Theorem 1)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel(f"time to ||e|| <= {result.delta:g} [s]")
    axes[0, -1].legend(fontsize=7)
    return fig


def plot_campaign(result: CampaignRecord, path: Path) -> Path:
    """Write :func:`campaign_figure` as a PNG."""
    from .plotting import save_figure

    return save_figure(campaign_figure(result), path, dpi=100)
