"""Running a law on a plant:

- :mod:`~fixedtime_robot.sim.spec`: the RunSpec, one description of a run;
- :mod:`~fixedtime_robot.sim.scenarios`: the paper's runs and the generic one;
- :mod:`~fixedtime_robot.sim.build`: the run built from a spec;
- :mod:`~fixedtime_robot.sim.simulator`: the sample-and-hold loop, RK4 plant, saturation;
- :mod:`~fixedtime_robot.sim.batch`: B closed loops in lockstep;
- :mod:`~fixedtime_robot.sim.realism`, :mod:`~fixedtime_robot.sim.sensing`,
  :mod:`~fixedtime_robot.sim.noise`: the bench between plant and law;
- :mod:`~fixedtime_robot.sim.results`, :mod:`~fixedtime_robot.sim.metrics`: the record;
- :mod:`~fixedtime_robot.sim.verdict`: settled into its band, not settled, or diverged, and why
  a stated time does not cover the run;
- :mod:`~fixedtime_robot.sim.loop`: the law in your own loop.
"""
