"""Matplotlib figures of results: tracking errors and torques, single or overlaid.

Headless: the Agg backend is selected, nothing opens a window.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .results import SimulationResult  # noqa: E402

__all__ = ["plot_result", "plot_comparison"]


def _finish(fig: plt.Figure, path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def plot_result(result: SimulationResult, path: str | os.PathLike[str], *,
                title: str | None = None) -> Path:
    """Errors per joint, ||e|| on a log scale, and applied torques with their limits.

    Args:
        result: the run.
        path: the PNG to write.
        title: figure title (default: robot, controller, scenario).

    Returns:
        The PNG path.
    """
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    t = result.t
    for i in range(result.e.shape[1]):
        ax[0].plot(t, result.e[:, i], lw=1, label=f"e{i + 1}")
        ax[2].plot(t, result.tau[:, i], lw=0.8, label=f"tau{i + 1}")
    ax[0].set_ylabel("e [rad]")
    ax[0].legend(loc="upper right", ncol=min(4, result.e.shape[1]), fontsize=7)
    ax[1].semilogy(t, np.maximum(result.error_norm, 1e-12), lw=1)
    ax[1].set_ylabel("||e|| [rad]")
    ax[1].grid(True, which="both", alpha=0.3)
    for lim in result.tau_max[np.isfinite(result.tau_max)]:
        ax[2].axhline(lim, color="k", lw=0.5, ls="--")
        ax[2].axhline(-lim, color="k", lw=0.5, ls="--")
    ax[2].set_ylabel("tau [N m]")
    ax[2].set_xlabel("t [s]")
    ax[2].legend(loc="upper right", ncol=min(4, result.e.shape[1]), fontsize=7)
    robot = result.meta.get("robot", {}).get("name", "")
    ax[0].set_title(title or f"{robot} - {result.meta.get('controller', '')} - "
                    f"{result.meta.get('scenario', '')} ({result.status})")
    return _finish(fig, path)


def plot_comparison(results: Mapping[str, SimulationResult], path: str | os.PathLike[str], *,
                    quantity: str = "error", title: str = "",
                    joints: Sequence[int] | None = None) -> Path:
    """Overlay several runs.

    Args:
        results: label -> run.
        path: the PNG to write.
        quantity: ``"error"`` (||e|| log scale and e per joint) or ``"torque"``.
        title: figure title.
        joints: joints to show (default all, up to 4).

    Returns:
        The PNG path.
    """
    first = next(iter(results.values()))
    n = first.e.shape[1]
    joints = list(joints) if joints is not None else list(range(min(n, 4)))
    rows = len(joints) + (1 if quantity == "error" else 0)
    fig, ax = plt.subplots(rows, 1, figsize=(8, 2.2 * rows + 0.6), sharex=True, squeeze=False)
    ax = ax[:, 0]
    for label, res in results.items():
        if quantity == "error":
            ax[0].semilogy(res.t, np.maximum(res.error_norm, 1e-12), lw=1, label=label)
            for k, i in enumerate(joints):
                ax[k + 1].plot(res.t, res.e[:, i], lw=1, label=label)
                ax[k + 1].set_ylabel(f"e{i + 1} [rad]")
        else:
            for k, i in enumerate(joints):
                ax[k].plot(res.t, res.tau[:, i], lw=0.7, label=label)
                ax[k].set_ylabel(f"tau{i + 1} [N m]")
    if quantity == "error":
        ax[0].set_ylabel("||e|| [rad]")
        ax[0].grid(True, which="both", alpha=0.3)
    ax[0].legend(loc="upper right", fontsize=8)
    ax[0].set_title(title)
    ax[-1].set_xlabel("t [s]")
    return _finish(fig, path)
