"""Files, the lowest wing but the exceptions:

- :mod:`~fixedtime_robot.files.serialization`: JSON-ready conversion;
- :mod:`~fixedtime_robot.files.outputs`: output paths checked before computing, atomic writes.
"""
