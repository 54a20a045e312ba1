"""``python -m fixedtime_robot``: the same as the ``fixedtime-robot`` command."""

import sys

from .cli.main import main

if __name__ == "__main__":
    sys.exit(main())
