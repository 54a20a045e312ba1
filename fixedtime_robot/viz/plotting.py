"""Matplotlib figures of results: tracking errors and torques, single or overlaid.

Figures are built as :class:`matplotlib.figure.Figure` objects, never through ``pyplot``, so
nothing here selects a backend or registers a figure with pyplot: in Jupyter a returned figure
shows inline, and writing a PNG (:func:`save_figure`) needs no display. Legends name the URDF's
joints (``result.meta["robot"]["joints"]``) and sit outside the panels, right of them, so they
cover no data. Torque panels are scaled to the torques they show (1.08 times the peak); a limit
is drawn, labelled, where it lies in that view, and a limit above it is named in the legend as
``(above the view)``, so a limit the run does not reach still shows. Overlaid runs differ in
line style and width so that none hides another, and log axes stop at the data's own floor
(:func:`log_floor`) instead of 1e-12.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from numpy.typing import ArrayLike

from ..files.outputs import atomic_write
from .recording import CampaignRecord, Recording

__all__ = ["InlineFigure", "result_figure", "comparison_figure", "save_figure", "plot_result",
           "plot_comparison", "joint_labels", "log_floor", "semilog_floored", "STYLES",
           "MARKERS"]

#: line styles of overlaid runs, in order (drawn thick-under-thin so that equal lines show)
STYLES = ("-", "--", "-.", ":")
LIMIT_STYLE = dict(color="k", lw=0.8, ls=(0, (6, 3)), alpha=0.7)
#: where every legend goes: outside the panel, right of its top edge (constrained layout makes
#: room), so that none covers the data
OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
ABOVE = "(above the view)"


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


#: markers of overlaid runs, in order: at staggered samples, so runs that coincide stay apart
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _run_style(k: int, runs: int, samples: int = 0) -> dict[str, object]:
    """Run ``k`` of ``runs``: its own colour, dash pattern and marker, earlier runs wider and
    underneath. Markers sit every ``samples // 12`` samples, run ``k``'s shifted by ``k / runs``
    of that, so two runs that coincide still show two marker trails."""
    style: dict[str, object] = dict(color=f"C{k % 10}", ls=STYLES[k % len(STYLES)],
                                    lw=1.0 + 1.2 * (runs - 1 - k) / max(runs - 1, 1),
                                    zorder=2 + k, alpha=0.9)
    if runs > 1 and samples >= 24:
        every = samples // 12
        style.update(marker=MARKERS[k % len(MARKERS)], markersize=4, markerfacecolor="none",
                     markevery=(int(every * k / runs), every))
    return style


def _torque_span(ax: Axes, tau: ArrayLike, limits: ArrayLike = ()) -> float:
    """Scale ``ax`` to the torques shown: +-1.08 times their finite peak (without one, all
    zero or NaN, the smallest finite limit, else 1 N m); the span."""
    values = np.abs(np.asarray(tau, float))
    peak = float(values[np.isfinite(values)].max(initial=0.0))
    lims = np.asarray(limits, float)
    lims = lims[np.isfinite(lims) & (lims > 0)]
    span = 1.08 * (peak if peak > 0 else float(lims.min()) if lims.size else 1.0)
    ax.set_ylim(-span, span)
    return span


def _above(label: str) -> list[Any]:
    """Legend entries of a limit above the view: an upward arrow with ``label``, then
    ``(above the view)`` without a handle."""
    return [Line2D([], [], ls="none", marker=r"$\uparrow$", color="k", label=label),
            Line2D([], [], color="none", label=ABOVE)]


def _limit_lines(ax: Axes, limit: float, span: float) -> list[Any]:
    """Dashed lines at +-limit when the limit lies in the view (``limit <= span``); the legend
    entries: the labelled line, or for a limit above the view :func:`_above` (none without a
    limit)."""
    if not np.isfinite(limit):
        return []
    label = f"limit ±{limit:g} N m"
    if limit > span:
        return _above(label)
    line = ax.axhline(limit, label=label, **LIMIT_STYLE)  # type: ignore[arg-type]
    ax.axhline(-limit, **LIMIT_STYLE)  # type: ignore[arg-type]
    return [line]


def _joint_limits(ax: Axes, limits: ArrayLike, span: float, names: Sequence[str],
                  colors: Sequence[str]) -> list[Any]:
    """Per-joint limits: a dashed pair in the joint's colour for each limit in the view; the
    legend entries, the ones above the view named in one label."""
    entries: list[Any] = []
    above: dict[float, list[str]] = {}
    for i, lim in enumerate(np.asarray(limits, float)):
        if np.isfinite(lim) and lim > span:
            above.setdefault(float(lim), []).append(names[i])
        elif np.isfinite(lim):
            for y in (lim, -lim):
                ax.axhline(y, color=colors[i], lw=0.7, ls=(0, (6, 3)))
            if not entries:
                entries.append(Line2D([], [], label="limits (dashed, joint colour)",
                                      **LIMIT_STYLE))  # type: ignore[arg-type]
    if above:
        said = [textwrap.fill(f"±{lim:g} N m: {', '.join(who)}", 34, subsequent_indent="  ")
                for lim, who in sorted(above.items(), reverse=True)]
        entries += _above("limits above the view:\n" + "\n".join(said))[:1]
    return entries


def _handles(ax: Axes, entries: Sequence[Any]) -> list[Any]:
    """The labelled artists of ``ax`` and then those of ``entries`` not among them."""
    own = ax.get_legend_handles_labels()[0]
    return own + [h for h in entries if h not in own]


def _panels(fig: Figure, count: int) -> list[Axes]:
    """``count`` panels sharing the time axis: one column up to 4, else 2 (3 beyond 12)."""
    cols = 1 if count <= 4 else 2 if count <= 12 else 3
    rows = -(-count // cols)
    grid = fig.subplots(rows, cols, sharex=True, squeeze=False)
    axes = [grid[i % rows, i // rows] for i in range(count)]  # down the columns, in order
    for i in range(count, rows * cols):
        grid[i % rows, i // rows].set_visible(False)
    for c in range(cols):  # the time label under the last panel of each column
        last = [grid[r, c] for r in range(rows) if r * 1 + c * rows < count][-1]
        last.set_xlabel("t [s]")
        last.xaxis.set_tick_params(labelbottom=True)
    return axes


def result_figure(result: Recording, *, title: str | None = None) -> Figure:
    """Errors per joint, ||e|| on a log scale, and applied torques scaled to their peak with the
    limits in that view (dashed; one limit for all joints in black, else each joint's in its
    colour, and those above the view named in the legend); for a task-space reference also the
    tool frame's position error on a log scale (the record's ``tool_error``, when it has one).
    The legends sit right of the panels.

    Args:
        result: the run.
        title: figure title (default: robot, controller, scenario, and the record's verdict
            without its reasons, or its status when it has none).

    Returns:
        A new :class:`~matplotlib.figure.Figure` (shown inline in Jupyter; save it with
        :func:`save_figure`).
    """
    names = joint_labels(result)
    n = len(names)
    tool = getattr(result, "tool_error", None)
    fig = InlineFigure(figsize=(9.5, 8 if tool is None else 10), layout="constrained")
    ax = fig.subplots(3 if tool is None else 4, 1, sharex=True)
    t = result.t
    colors = [f"C{i % 10}" for i in range(n)]
    for i, name in enumerate(names):
        style = STYLES[(i // 10) % len(STYLES)]  # beyond 10 joints the colours repeat
        ax[0].plot(t, result.e[:, i], lw=1, ls=style, color=colors[i], label=name)
        ax[2].plot(t, result.tau[:, i], lw=0.9, ls=style, color=colors[i], label=name)
    ax[0].set_ylabel("e [rad]")
    ncol = 1 if n <= 12 else 2
    ax[0].legend(ncol=ncol, fontsize=7, **OUTSIDE)  # type: ignore[arg-type]
    norm = result.error_norm
    semilog_floored(ax[1], t, norm, log_floor(norm), lw=1, color="k")
    ax[1].set_ylabel("||e|| [rad]")
    ax[1].grid(True, which="both", alpha=0.3)
    finite = result.tau_max[np.isfinite(result.tau_max)]
    span = _torque_span(ax[2], result.tau, result.tau_max)
    if finite.size and np.allclose(finite, finite[0]) and finite.size == n:
        limits = _limit_lines(ax[2], float(finite[0]), span)
    else:  # one dashed pair per joint in view, in the joint's colour
        limits = _joint_limits(ax[2], result.tau_max, span, names, colors)
    ax[2].set_ylabel("tau [N m]")
    ax[-1].set_xlabel("t [s]")
    ax[2].legend(handles=_handles(ax[2], limits), ncol=ncol, fontsize=7,
                 **OUTSIDE)  # type: ignore[arg-type]
    if tool is not None:
        mm = 1e3 * np.asarray(tool.position)
        semilog_floored(ax[3], t, mm, log_floor(mm), lw=1, color="k")
        ax[3].set_ylabel(f"{tool.frame}\nposition error [mm]")
        ax[3].grid(True, which="both", alpha=0.3)
    robot = result.meta.get("robot", {}).get("name", "")
    verdict = getattr(result, "verdict", None)  # settled, not settled, diverged: how and when
    said = f"({result.status})" if verdict is None else "\n" + verdict.line(reasons=False)
    ax[0].set_title(title or f"{robot} - {result.meta.get('controller', '')} - "
                    f"{result.meta.get('scenario', '')} {said}",
                    **({} if title or verdict is None else {"fontsize": 9}))
    return fig


def comparison_figure(results: Mapping[str, Recording], *, quantity: str = "error",
                      title: str = "", joints: Sequence[int] | None = None) -> Figure:
    """Overlay several runs, one panel per joint (every joint unless ``joints`` picks some).

    Overlaid runs differ in colour, dash pattern, width (earlier runs wider and underneath) and
    marker (at staggered samples), so two runs that coincide both show. Torque panels are scaled
    to the runs' peak torque on that joint: the effort limit is drawn where it lies in that
    view, else the panel's legend names it ``(above the view)``. The legends (the runs, in the
    first panel, and each panel's limit) sit right of the panels. With more than four panels
    they are laid out in two columns (three beyond twelve); when ``joints`` leaves some out,
    the figure's title says which are shown.

    Args:
        results: label -> run (on the same robot).
        quantity: ``"error"`` (||e|| log scale and e per joint) or ``"torque"`` (torque per
            joint, with its limit where in view).
        title: figure title.
        joints: joint indices to show (default: all of them).

    Returns:
        A new :class:`~matplotlib.figure.Figure`.

    Raises:
        ValueError: an unknown ``quantity``, no results, or a joint index out of range.
    """
    if quantity not in ("error", "torque"):
        raise ValueError(f"quantity must be 'error' or 'torque', got {quantity!r}")
    if not results:
        raise ValueError("no results to plot")
    first = next(iter(results.values()))
    names = joint_labels(first)
    shown = list(range(len(names))) if joints is None else [int(i) for i in joints]
    if not shown or any(not 0 <= i < len(names) for i in shown):
        raise ValueError(f"joints must be indices in [0, {len(names)}), got {joints!r}")
    error = quantity == "error"
    count = len(shown) + error
    cols = 1 if count <= 4 else 2 if count <= 12 else 3
    fig = InlineFigure(figsize=(9 if cols == 1 else 6.8 * cols, 2.1 * -(-count // cols) + 0.7),
                       layout="constrained")
    ax = _panels(fig, count)
    runs = len(results)
    styles = [_run_style(k, runs, r.t.size) for k, r in enumerate(results.values())]
    if error:
        floor = log_floor(*(r.error_norm for r in results.values()))
        for style, (label, res) in zip(styles, results.items()):
            semilog_floored(ax[0], res.t, res.error_norm, floor, label=label, **style)
        ax[0].set_ylabel("||e|| [rad]")
        ax[0].grid(True, which="both", alpha=0.3)
    for row, i in enumerate(shown, start=int(error)):
        for style, (label, res) in zip(styles, results.items()):
            ax[row].plot(res.t, (res.e if error else res.tau)[:, i], label=label, **style)
        if error:
            ax[row].set_ylabel(f"e {names[i]} [rad]")
            continue
        limit = float(first.tau_max[i])
        span = _torque_span(ax[row], np.concatenate([r.tau[:, i] for r in results.values()]),
                            [limit])
        limits = _limit_lines(ax[row], limit, span)
        ax[row].set_ylabel(f"tau {names[i]} [N m]")
        if limits and row > 0:  # the runs are named once, in the first panel
            ax[row].legend(handles=limits, fontsize=7, **OUTSIDE)  # type: ignore[arg-type]
        elif row == 0:
            ax[0].legend(handles=_handles(ax[0], limits), fontsize=8,
                         **OUTSIDE)  # type: ignore[arg-type]
    if error:
        ax[0].legend(fontsize=8, **OUTSIDE)  # type: ignore[arg-type]
    left_out = [names[i] for i in range(len(names)) if i not in shown]
    fig.suptitle(title + (f"{' - ' if title else ''}joints {', '.join(names[i] for i in shown)}"
                          f" of {len(names)} (chosen; not shown: {', '.join(left_out)})"
                          if left_out else ""), fontsize=10)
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
        joints: joints to show (default: all of them).

    Returns:
        The PNG path.
    """
    return save_figure(comparison_figure(results, quantity=quantity, title=title,
                                         joints=joints), path)


def campaign_figure(result: CampaignRecord) -> Figure:
    """Median and maximum settling time against ||e(0)||, one panel per saturation setting;
    a cell with a trajectory that diverged or did not settle (no maximum) is an ``x`` at the
    top of its panel, in its law's colour (legend entry ``diverged/unsettled``), with how many.

    Args:
        result: the campaign.

    Returns:
        A new :class:`~matplotlib.figure.Figure`.
    """
    sats = sorted({c.saturation for c in result.cells})
    fig = InlineFigure(figsize=(6 * len(sats) + 1.5, 4), layout="constrained")
    axes = fig.subplots(1, len(sats), squeeze=False, sharey=True)
    for ax, sat in zip(axes[0], sats):
        marked = False
        for i, ctrl in enumerate(dict.fromkeys(c.controller for c in result.cells)):
            cells = [c for c in result.cells if c.controller == ctrl and c.saturation == sat]
            x = [c.scale for c in cells]
            line, = ax.semilogx(x, [c.max if np.isfinite(c.max) else np.nan for c in cells],
                                "o-", label=f"{ctrl} max")
            ax.semilogx(x, [c.median for c in cells], "s--", color=line.get_color(), alpha=0.6,
                        label=f"{ctrl} median")
            bad = [c for c in cells if not np.isfinite(c.max)]
            if bad:  # a diverged or unsettled cell has no max: marked at the top, not dropped
                y = 0.97 - 0.05 * i  # axes fraction, one row per law
                ax.plot([c.scale for c in bad], [y] * len(bad), "x", ms=8, mew=2,
                        color=line.get_color(), transform=ax.get_xaxis_transform(),
                        label="diverged/unsettled" if not marked else "_nolegend_",
                        gid=f"unsettled:{ctrl}")
                marked = True
            for c in bad:
                ax.annotate(f"{c.n_unsettled + c.n_diverged} not settled"
                            + (f" ({c.n_diverged} diverged)" if c.n_diverged else ""),
                            (c.scale, 0.97 - 0.05 * i), xycoords=ax.get_xaxis_transform(),
                            xytext=(4, -3), textcoords="offset points", fontsize=7,
                            color=line.get_color(), va="top")
        if result.T is not None:
            ax.axhline(result.T, color="k", ls=":", label=f"Theorem 1 T = {result.T:.1f} s")
        ax.set_xlabel("||e(0)|| [rad]")
        ax.set_title(("with torque saturation" if sat else "without saturation (Theorem 1)")
                     if result.realism is None else
                     ("with saturation" if sat else "without saturation") + ", realism "
                     "(outside Theorem 1)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel(f"time to ||e|| <= {result.delta:g} [s]")
    axes[0, -1].legend(fontsize=7, **OUTSIDE)  # type: ignore[arg-type]
    return fig


def plot_campaign(result: CampaignRecord, path: Path) -> Path:
    """Write :func:`campaign_figure` as a PNG."""
    return save_figure(campaign_figure(result), path, dpi=100)
