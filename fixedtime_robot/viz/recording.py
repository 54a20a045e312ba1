"""What a view reads from a run: the records of :mod:`fixedtime_robot.sim` and
:mod:`fixedtime_robot.analysis` satisfy these protocols, and the views read them by duck typing
(python-control's arrangement: ``TimeResponseData.plot()`` calls ``time_response_plot``, which
knows no response class). A record's ``plot()`` and ``play()`` call the views; the views never
import a record.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = ["Recording", "CampaignCell", "CampaignRecord"]

Array = NDArray[np.float64]


@runtime_checkable
class Recording(Protocol):
    """One recorded run (:class:`~fixedtime_robot.sim.results.SimulationResult` is one).

    Attributes:
        t: sample times [s], ``(N,)``.
        q: positions [rad], ``(N, n)``.
        q_des: desired positions [rad], ``(N, n)``.
        e: tracking error :math:`q - q_d` [rad], ``(N, n)``.
        tau: applied torque [N m], ``(N, n)``.
        tau_max: torque limits [N m], ``(n,)`` (``inf``: none).
        status: how the run ended (``"settled"``, ``"not-settled"``, ``"diverged"``, ...).
        meta: what the run recorded: ``robot`` (its ``describe()``: name, source, urdf,
            package_dirs, joints, locked_joints, armature, gravity), ``controller``,
            ``scenario``, ...

    A record may also have ``verdict`` (a :class:`~fixedtime_robot.sim.verdict.Verdict`: the
    figure's title says it) and ``tool_error`` (a
    :class:`~fixedtime_robot.model.taskspace.ToolError` or None: the frame's position and
    orientation error of a task-space reference); the views read it with ``getattr``.
    """

    t: Array
    q: Array
    q_des: Array
    e: Array
    tau: Array
    tau_max: Array
    status: str
    meta: dict[str, Any]

    @property
    def error_norm(self) -> Array:
        """:math:`\\|e(t)\\|` [rad], ``(N,)``."""


class CampaignCell(Protocol):
    """One cell of a campaign: one law, one saturation setting, one ``||e(0)||``.

    Attributes:
        controller: the law's registry name.
        saturation: with the torque limits or without.
        scale: ``||e(0)||`` [rad].
        median: median settling time [s].
        max: largest settling time [s] (``inf`` when some did not settle).
        n_unsettled: trajectories that did not settle.
        n_diverged: trajectories that diverged.
    """

    controller: str
    saturation: bool
    scale: float
    median: float
    max: float
    n_unsettled: int
    n_diverged: int


class CampaignRecord(Protocol):
    """A campaign (:class:`~fixedtime_robot.analysis.campaign.CampaignResult` is one).

    Attributes:
        cells: the cells.
        T: Theorem 1's T of the first law with one [s], or None.
        delta: the settling band [rad].
        realism: the realism's one-line description, or None (ideal).
    """

    cells: Sequence[CampaignCell]
    T: float | None
    delta: float
    realism: str | None


#: several runs by label (a comparison)
Recordings = Mapping[str, Recording]
