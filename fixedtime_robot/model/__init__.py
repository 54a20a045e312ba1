"""The plant:

- :mod:`~fixedtime_robot.model.catalogue`: the arms known by name;
- :mod:`~fixedtime_robot.model.urdf_checks`: the checks of a URDF;
- :mod:`~fixedtime_robot.model.robots`: the loader and the Robot, the true plant;
- :mod:`~fixedtime_robot.model.dynamics`: M, C q̇ + g, ABA, RNEA in generalized coordinates;
- :mod:`~fixedtime_robot.model.uncertainty`: the nominal model with perturbed inertias;
- :mod:`~fixedtime_robot.model.payload`: a payload at a frame, and the range the bounds cover;
- :mod:`~fixedtime_robot.model.disturbances`: the disturbances d(t);
- :mod:`~fixedtime_robot.model.mujoco_plant`: the same URDF in MuJoCo;
- :mod:`~fixedtime_robot.model.taskspace`: poses of the tool (task-space references);
- :mod:`~fixedtime_robot.model.ik`: poses turned into a feasible joint reference.
"""
