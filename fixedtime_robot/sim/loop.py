r"""The controller in your own loop (simulation or hardware).

Build the tuned law from a controller file (written by ``fixedtime-robot design``), call it
once per sample with the measured state and the desired motion, and get a torque already
saturated to the arm's effort limits:

>>> from fixedtime_robot.sim.loop import load_controller
>>> ctrl = load_controller("controller.json")               # doctest: +SKIP
>>> tau = ctrl(t, q, v, q_d, v_d, a_d)                      # doctest: +SKIP
>>> ctrl.diagnostics()["saturated_calls"]                    # doctest: +SKIP

The law itself never saturates (:mod:`~fixedtime_robot.controllers.base`); :func:`saturate`
is the helper the loop applies, element-wise :math:`\tau_i \mapsto
\operatorname{clip}(\tau_i, -\tau_{\max,i}, \tau_{\max,i})`. Call the controller at the
period the file was designed for (:attr:`LoopController.dt`): the sampling-aware layer and the
hold limits ``design`` respects assume it.

**Pinocchio's q.** ``q`` and ``q_d`` may be joint angles ``(n,)`` or Pinocchio's own
configuration ``(nq,)`` (``pin.neutral(model)``, ``pin.integrate``: a continuous joint as its
``(cos, sin)`` pair), so a loop written with Pinocchio's calls (``pin.aba(model, data, q, v,
tau)``) passes its ``q`` as it is. A continuous joint's angle is then read on the branch nearest
the other argument's, so its error is Pinocchio's ``difference(q_d, q)``, in
:math:`(-\pi, \pi]` (:mod:`~fixedtime_robot.model.configuration`). ``v``, ``v_d``, ``a_d``
have ``nv = n`` entries in both. :meth:`LoopController.diagnostics` says which form each had.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..controllers import Controller
from ..controllers.controller_file import ControllerFile
from ..exceptions import InvalidArgumentError
from ..model.configuration import PINOCCHIO, to_angles
from ..trajectories import Reference
from .simulator import saturate as clip_torque

__all__ = ["LoopController", "load_controller", "saturate"]

Array = NDArray[np.float64]


def _finite(name: str, x: ArrayLike, shape: tuple[int, ...] | None = None) -> Array:
    """``x`` as a float array of ``shape`` (any shape if None) whose entries are all finite."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"{name} must be numbers, got {x!r}") from None
    if shape is not None and a.shape != shape:
        raise InvalidArgumentError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.isfinite(a.ravel()))
        hint = "" if name == "tau" else "; check the sensor before calling the law"
        raise InvalidArgumentError(f"{name} must be finite, got {a.ravel()[bad[0]]} at index "
                                   f"{int(bad[0])}{hint}")
    return a


def saturate(tau: ArrayLike, tau_max: ArrayLike) -> Array:
    """Clip a torque to the effort limits, element-wise (``inf`` = no limit): the simulator's
    own saturation (:func:`~fixedtime_robot.sim.simulator.saturate`), row by row.

    Args:
        tau: torque [N m], ``(n,)`` or ``(B, n)``, finite.
        tau_max: limits [N m] > 0 (``inf`` for none), ``(n,)`` or one for every joint.

    Returns:
        A new array, ``|tau_i| <= tau_max_i``.

    Raises:
        InvalidArgumentError: a non-finite torque, or a limit that is not > 0 (NaN, 0, < 0).
    """
    tau = _finite("tau", tau)
    if tau.ndim not in (1, 2):
        raise InvalidArgumentError(f"tau must be (n,) or (B, n), got shape {tau.shape}")
    try:
        lim = np.ascontiguousarray(np.broadcast_to(np.asarray(tau_max, float), tau.shape[-1:]))
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"tau_max must be one number or {tau.shape[-1]} numbers "
                                   f"[N m], got {tau_max!r}") from None
    if not np.all(lim > 0):  # NaN fails too
        raise InvalidArgumentError(f"tau_max must be > 0 (inf for no limit), got "
                                   f"{lim.tolist()}")
    out = np.empty(tau.shape)
    for row, clipped in zip(np.atleast_2d(tau), np.atleast_2d(out)):
        clip_torque(np.ascontiguousarray(row), lim, clipped)
    return out


class LoopController:
    """A controller for a hand-written loop: ``tau = ctrl(t, q, v, q_d, v_d, a_d)``.

    Args:
        controller: the law (built from the nominal model and the bounds).
        tau_max: effort limits [N m] ``(n,)``; None (or ``saturate=False``) returns the raw
            request.
        dt: the control period the law was designed for [s].
        saturate: clip the torque to ``tau_max``.
        robot: the arm the law runs on (the true plant :func:`load_controller` loaded), or
            None.

    Attributes:
        controller: the law.
        n: number of joints.
        tau_max: the limits used.
        dt: the design period [s].
        robot: the arm (its ``model`` is the one to integrate in a simulated loop), or None.
        forms: what the last call's ``q`` and ``q_d`` were: ``{"q": text, "q_d": text}``
            (joint angles, or Pinocchio's configuration; empty before the first call).
    """

    def __init__(self, controller: Controller, tau_max: ArrayLike | None, dt: float,
                 saturate: bool = True, robot: Any = None) -> None:
        self.controller = controller
        self.robot = robot
        self.n = controller.n
        self._model = controller.nominal.model  # its joints are the arm's: the forms of q
        self.tau_max = None if tau_max is None else np.asarray(tau_max, float).copy()
        if self.tau_max is not None and (self.tau_max.shape != (self.n,)
                                         or not np.all(self.tau_max > 0)):
            raise InvalidArgumentError(f"tau_max must be {self.n} limits > 0 [N m] (inf for "
                                       f"none), got {self.tau_max.tolist()}")
        self.dt = float(dt)
        self._saturate = saturate and self.tau_max is not None
        controller.set_torque_limits(self.tau_max if self._saturate else np.inf)
        self.reset()

    def __call__(self, t: float, q: ArrayLike, v: ArrayLike, q_d: ArrayLike, v_d: ArrayLike,
                 a_d: ArrayLike) -> Array:
        """The torque for one sample.

        Args:
            t: time [s].
            q: measured positions: joint angles [rad] ``(n,)`` or Pinocchio's configuration
                ``(nq,)`` (module docstring).
            v: measured velocities [rad/s], ``(n,)``.
            q_d: desired positions, ``(n,)`` or ``(nq,)``.
            v_d: desired velocities, ``(n,)``.
            a_d: desired accelerations, ``(n,)``.

        Returns:
            Torque [N m] ``(n,)``, finite, saturated to :attr:`tau_max` unless disabled.

        Raises:
            InvalidArgumentError: wrong shapes (the message names both accepted sizes of q
                where they differ), a non-finite input (NaN or inf from a sensor), or a law
                that produced a non-finite torque from finite input; never a NaN torque.
        """
        shape = (self.n,)
        t_ = float(_finite("t", t, ()))
        q_, q_d_ = self._angles(_finite("q", q), _finite("q_d", q_d))
        q_, q_d_ = _finite("q", q_, shape), _finite("q_d", q_d_, shape)
        v_ = _finite("v", v, shape)
        ref = Reference(q_d_, _finite("v_d", v_d, shape), _finite("a_d", a_d, shape))
        tau = self.controller.compute_torque(t_, q_, v_, ref)
        self._calls += 1
        if not np.all(np.isfinite(tau)):
            self._nonfinite += 1
            raise InvalidArgumentError(f"the law gave a non-finite torque {np.asarray(tau)} at "
                                       f"t = {t_:g} s from q = {q_.tolist()}, v = "
                                       f"{v_.tolist()}; check the state and the gains")
        if self._saturate:
            out = saturate(tau, self.tau_max)
            if np.any(out != tau):
                self._saturated += 1
            tau = out
        self._last_tau = tau
        return tau

    def _angles(self, q: ArrayLike, q_d: ArrayLike) -> tuple[Array, Array]:
        """Both as joint angles: a continuous joint given as a (cos, sin) pair on the branch
        nearest the other's angle (both pairs: q near q_d)."""
        m = self._model
        if m.nq == m.nv:  # one form: nothing to read (the hot case of most arms)
            return np.asarray(q, float), np.asarray(q_d, float)
        got_d = to_angles(m, q_d, what="q_d")
        got = to_angles(m, q, near=got_d.q, what="q")
        if got.form != PINOCCHIO and got_d.form == PINOCCHIO:
            got_d = to_angles(m, q_d, near=got.q, what="q_d")
        self.forms = {"q": got.text, "q_d": got_d.text}
        return got.q, got_d.q

    def diagnostics(self) -> dict[str, Any]:
        """Calls so far, how many were saturated, the last sliding variable and torque, and
        the law's own figures (e.g. the sampled-data layer gain).

        Returns:
            A JSON-ready dict.
        """
        out: dict[str, Any] = {"law": self.controller.name, "calls": self._calls,
                               "saturated_calls": self._saturated,
                               "nonfinite_calls": self._nonfinite, "forms": dict(self.forms),
                               "s": np.asarray(self.controller.s).tolist(),
                               "tau": None if self._last_tau is None
                               else np.asarray(self._last_tau).tolist()}
        if hasattr(self.controller, "convergence_time"):
            out["theorem1"] = self.controller.convergence_time()._asdict()
        out.update(self.controller.diagnostics())
        return out

    def reset(self) -> None:
        """Forget the counters and the law's run-time state (before a new run)."""
        self.controller.reset()
        self._calls = self._saturated = self._nonfinite = 0
        self._last_tau: Array | None = None
        m = self._model
        same = f"joint angles (n = nq = {m.nv})"
        self.forms: dict[str, str] = {"q": same, "q_d": same} if m.nq == m.nv else {}


def load_controller(path: str | os.PathLike[str] | ControllerFile, robot: Any = None, *,
                    saturate: bool = True, package_dirs: list[str] | None = None,
                    lock_joints: list[str] | None = None,
                    armature: float | list[float] | None = None) -> LoopController:
    """Build the controller of a controller file for one's own loop.

    The nominal model, bounds and gains come from the file through the same path every
    command uses (:func:`~fixedtime_robot.sim.build.build_run`), with the same fingerprint
    checks.

    Args:
        path: the controller file.
        robot: the arm (bundled name, URDF path or loaded robot); default the file's.
        saturate: clip the torque to the URDF's effort limits.
        package_dirs: directories for ``package://`` URIs (default: the file's).
        lock_joints: joints to lock (default: the file's, when it records them).
        armature: rotor inertia replacing the URDF's (must match the file's; default: the
            file's, when it was given to the design).

    Returns:
        The :class:`LoopController` (its ``robot`` is the arm loaded here).

    Raises:
        FingerprintMismatchError: the file was made for another arm or nominal model.
    """
    from ..model.robots import load_robot
    from .build import build_run

    cf = ControllerFile.load(path)
    if robot is None:
        robot = cf.source or cf.robot
    if not hasattr(robot, "model"):
        robot = load_robot(  # the arm as the file built it, unless told otherwise
            robot, package_dirs=cf.package_dirs if package_dirs is None else package_dirs,
            lock_joints=cf.locked_joints if lock_joints is None else lock_joints,
            armature=cf.armature_given if armature is None else armature,
            balance_inertia=cf.balance_inertia)
    run = build_run(robot, controller_file=cf, dt=cf.dt)
    return LoopController(run.controller, run.tau_max, cf.dt, saturate=saturate,
                          robot=run.robot)
