"""Many runs read together:

- :mod:`~fixedtime_robot.analysis.comparison`: laws side by side on one plant;
- :mod:`~fixedtime_robot.analysis.tables`: Markdown and CSV tables;
- :mod:`~fixedtime_robot.analysis.campaign`: settling time against initial error;
- :mod:`~fixedtime_robot.analysis.executor`: local processes or a Dask cluster;
- :mod:`~fixedtime_robot.analysis.reproduction`: the paper's runs A-E, X and its claims;
- :mod:`~fixedtime_robot.analysis.hardware_replay`: the paper's experiment under realism.
"""
