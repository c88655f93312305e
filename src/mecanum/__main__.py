"""``python -m mecanum``: the command line (see :mod:`mecanum.cli`)."""

import sys

from .cli import console

if __name__ == "__main__":
    sys.exit(console())
