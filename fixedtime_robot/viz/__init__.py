"""Views of a run, which read records by duck typing:

- :mod:`~fixedtime_robot.viz.recording`: the Protocols a view reads;
- :mod:`~fixedtime_robot.viz.plotting`: matplotlib Figure objects (no pyplot);
- :mod:`~fixedtime_robot.viz.playback`: 3D playback in the browser, live or static HTML;
- :mod:`~fixedtime_robot.viz.meshes`: the URDF's visual meshes, simplified and cached;
- :mod:`~fixedtime_robot.viz.meshcat_server`: the loopback-only meshcat server;
- :mod:`~fixedtime_robot.viz.notebook`: inline playback in Jupyter.
"""
