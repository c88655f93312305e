"""``python -m mecanum``: the command line (see :mod:`mecanum.cli`)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
