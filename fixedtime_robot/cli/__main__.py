"""``python -m fixedtime_robot.cli``: the same as the ``fixedtime-robot`` command."""

import sys

from .main import main

if __name__ == "__main__":
    sys.exit(main())
