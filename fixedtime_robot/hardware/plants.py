r"""Two backends without a robot: the package's own plant (``sim``) and MuJoCo (``mujoco``).

``sim`` is :func:`~fixedtime_robot.sim.simulator.simulate`'s plant behind the backend
protocol: the URDF's dynamics integrated by RK4 over each held period, with a realism profile
between plant and law (:mod:`~fixedtime_robot.sim.realism`: encoders, velocity estimation,
delay, DAC, actuator lag, friction, payload). With the ideal profile and the same law, reference
and start, a run through it repeats ``simulate``'s samples.

``mujoco`` is the same URDF compiled by MuJoCo (:func:`~fixedtime_robot.model.mujoco_plant.
mujoco_model`: RK4 at the period, the torque through ``qfrc_applied``), an engine that shares
no code with the package's plant (``pip install -e ".[bench]"``).

Neither adds anything to the torque (no gravity, no friction compensation): the law's torque
is applied as it is. Both hold (a brake: the velocity is zeroed and the pose kept) before
:meth:`start` and after :meth:`hold`. Their time is the simulated time, ``k dt``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidArgumentError
from ..model.dynamics import Dynamics
from ..model.robots import Robot
from ..sim.realism import Realism
from ..sim.sensing import start_realism
from ..sim.simulator import rk4_hold, rk4_stage
from .backend import Compensation, RobotLimits, RobotState

if TYPE_CHECKING:
    from ..sim.build import Run

__all__ = ["SimBackend", "MujocoBackend", "sim_from_run", "mujoco_from_run"]

Array = NDArray[np.float64]


class _Plant:
    """What both plants share: the start, the limits, the brake."""

    name = "plant"
    paced = False
    adds = Compensation(note="a simulated plant: the law's torque is applied as it is")

    def __init__(self, robot: Robot, dt: float, q0: ArrayLike | None,
                 v0: ArrayLike | None) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise InvalidArgumentError(f"dt (control period) must be > 0 s, got {dt}")
        self.robot, self.n, self.period = robot, robot.n, float(dt)
        lo, hi = robot.position_limits
        self.q0 = np.clip(np.zeros(self.n), lo, hi) if q0 is None else \
            np.array(q0, dtype=float).reshape(-1)
        self.v0 = np.zeros(self.n) if v0 is None else np.array(v0, dtype=float).reshape(-1)
        if self.q0.shape != (self.n,) or self.v0.shape != (self.n,):
            raise InvalidArgumentError(f"q0 and v0 must have {self.n} entries, got "
                                       f"{self.q0.size} and {self.v0.size}")
        self.limits = RobotLimits(robot.effort_limit, np.full(self.n, np.inf))
        self.active = False
        self.k = 0

    def start(self) -> None:
        """Release the brake: torque control."""
        self.active = True

    def hold(self) -> None:
        """The brake: zero velocity, the pose kept."""
        self.active = False
        self._brake()

    def close(self) -> None:
        """Nothing to release."""
        self.active = False

    def describe(self) -> dict[str, Any]:
        """Name, period, what it adds."""
        return {"name": self.name, "period": self.period, "adds": self.adds.to_dict()}

    def _brake(self) -> None:
        raise NotImplementedError


class SimBackend(_Plant):
    """The package's plant at the period ``dt``, with an optional realism profile.

    Args:
        robot: the true plant.
        dt: control period [s].
        q0: initial positions ``(n,)`` (default: 0 clipped into the limits).
        v0: initial velocities ``(n,)`` (default 0).
        realism: a :class:`~fixedtime_robot.sim.realism.Realism`, a profile name, or None.
        substeps: RK4 steps per period.
    """

    name = "sim"

    def __init__(self, robot: Robot, dt: float = 1e-3, *, q0: ArrayLike | None = None,
                 v0: ArrayLike | None = None, realism: Realism | str | None = None,
                 substeps: int = 1) -> None:
        super().__init__(robot, dt, q0, v0)
        self.realism, self.substeps = realism, int(substeps)

    def connect(self) -> None:
        """Build the plant and the realism state at ``q0, v0``."""
        dyn = Dynamics(self.robot.model)

        def fresh() -> Any:
            return start_realism(self.realism, self.n, self.period, model=dyn.model,
                                 tau_max=self.limits.tau_max, substeps=self.substeps,
                                 q0=self.q0, v0=self.v0)

        self.rs = fresh()
        if self.rs is not None:  # load the realism's kernels now, not in the first cycle
            # (~60 ms: past the run loop's deadline), then start it again from its seed
            self.rs.plant(dyn)
            self.rs.sense(0, self.q0.copy(), self.v0.copy())
            self.rs.actuate(0, np.zeros(self.n))
            if self.rs.implicit:
                self.rs.friction_step(self.q0, self.v0, self.q0.copy(), self.v0.copy())
            self.rs = fresh()
            dyn, self.fwd = self.rs.plant(dyn)  # payload; the smooth friction, if chosen
        else:
            self.fwd = dyn.forward_dynamics
        self.q, self.v, self.k = self.q0.copy(), self.v0.copy(), 0
        self.applied = np.zeros(self.n)
        # simulate's lean RK4 (Pinocchio's ABA, the stage sums in one kernel: the same bits),
        # as simulate: also under a realism whose plant is frictionless in the RK4
        self.lean = (self.rs is None or self.rs.frictionless_plant) and self.substeps == 1 \
            and dyn._identity
        self._pin = (dyn.model, dyn.data, np.empty((4, self.n)))
        if self.lean:  # load the RK4 kernel now, not in the first cycle
            self._lean_step(np.zeros(self.n))
            self.q, self.v = self.q0.copy(), self.v0.copy()

    def read_state(self) -> RobotState:
        """The state at ``k dt``, as the realism's sensors see it."""
        sensed = self.rs is not None and self.active  # before the start: the true state
        qm, vm = self.rs.sense(self.k, self.q, self.v) if sensed else (self.q, self.v)
        return RobotState(self.k * self.period, np.array(qm, float), np.array(vm, float))

    def true_state(self) -> tuple[Array, Array]:
        """The plant's true ``(q, v)`` (what the result records beside the measured state)."""
        return self.q.copy(), self.v.copy()

    def write_torque(self, tau: Array) -> None:
        """Hold ``tau`` over one period (through the realism's actuators), integrate by RK4,
        then the realism's implicit friction over the period."""
        if self.active:
            tau = np.asarray(tau, dtype=float)
            if self.rs is not None:
                tau = self.rs.actuate(self.k, tau.copy())
            self.applied = tau
            q, v = self.q, self.v
            if self.lean:
                self._lean_step(np.ascontiguousarray(tau, dtype=float))
            else:
                self.q, self.v = rk4_hold(self.fwd, self.q, self.v, tau,
                                          self.period / self.substeps, self.substeps)
            if self.rs is not None and self.rs.implicit and \
                    np.isfinite(self.q.sum() + self.v.sum()):
                self.q, self.v = self.rs.friction_step(q, v, self.q, self.v)
        self.k += 1

    def applied_torque(self) -> Array:
        """The torque the plant got over the last period [N m] ``(n,)``: after the realism's
        delay, DAC, lag and noise (what ``simulate`` records as ``tau``)."""
        return self.applied

    def _lean_step(self, tau: Array) -> None:
        (model, data, (qs, vs, aq, av)), h = self._pin, self.period
        q, v = self.q, self.v
        q1, v1 = np.empty(self.n), np.empty(self.n)
        rk4_stage(0, h, q, v, pin.aba(model, data, q, v, tau), qs, vs, aq, av, q1, v1)
        rk4_stage(1, h, q, v, pin.aba(model, data, qs, vs, tau), qs, vs, aq, av, q1, v1)
        rk4_stage(2, h, q, v, pin.aba(model, data, qs, vs, tau), qs, vs, aq, av, q1, v1)
        rk4_stage(3, h, q, v, pin.aba(model, data, qs, vs, tau), qs, vs, aq, av, q1, v1)
        self.q, self.v = q1, v1

    def _brake(self) -> None:
        self.v = np.zeros(self.n)

    def describe(self) -> dict[str, Any]:
        """Name, period, what it adds, the realism."""
        out = super().describe()
        if self.rs is not None:
            out["realism"] = self.rs.to_dict()
        return out


class MujocoBackend(_Plant):
    """The same URDF in MuJoCo, RK4 at the period ``dt`` (``pip install -e ".[bench]"``).

    Args:
        robot: the true plant (its armature and gravity are copied).
        dt: control period and MuJoCo time step [s].
        q0: initial positions ``(n,)``.
        v0: initial velocities ``(n,)``.
    """

    name = "mujoco"

    def connect(self) -> None:
        """Compile the model (refuses in one line without MuJoCo)."""
        from ..model.mujoco_plant import mujoco_model

        self.m = mujoco_model(self.robot, dt=self.period)  # refuses without MuJoCo
        import mujoco

        self.mj = mujoco
        self.d = self.mj.MjData(self.m)
        self.d.qpos[:], self.d.qvel[:] = self.q0, self.v0
        self.mj.mj_forward(self.m, self.d)
        self.k = 0

    def read_state(self) -> RobotState:
        """MuJoCo's ``qpos``, ``qvel`` at ``k dt``."""
        return RobotState(self.k * self.period, self.d.qpos.copy(), self.d.qvel.copy())

    def write_torque(self, tau: Array) -> None:
        """``qfrc_applied = tau`` held over one ``mj_step``."""
        if self.active:
            self.d.qfrc_applied[:] = tau
            self.mj.mj_step(self.m, self.d)
        self.k += 1

    def _brake(self) -> None:
        self.d.qvel[:] = 0.0
        self.d.qfrc_applied[:] = 0.0


def sim_from_run(run: Run, realism: Realism | str | None = None) -> SimBackend:
    """The ``sim`` backend of a run: its plant, start, period and realism (or ``realism``)."""
    return SimBackend(run.robot, run.dt, q0=run.q0, v0=run.v0,
                      realism=run.realism if realism is None else realism,
                      substeps=run.substeps)


def mujoco_from_run(run: Run) -> MujocoBackend:
    """The ``mujoco`` backend of a run: its plant, start and period."""
    return MujocoBackend(run.robot, run.dt, q0=run.q0, v0=run.v0)
