"""Files, the lowest wing but the exceptions: every input file is read, and every output
written, here.

- :mod:`~fixedtime_robot.files.inputs`: the one reader (regular files only, size caps, one
  decoding, JSON/TOML with bounded depth and a schema check, CSV tables);
- :mod:`~fixedtime_robot.files.outputs`: the one writer (output paths checked before
  computing, nothing but regular files written over, atomic writes, stale temporary files
  removed);
- :mod:`~fixedtime_robot.files.serialization`: JSON-ready conversion.
"""
