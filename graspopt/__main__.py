"""``python -m graspopt``: the command line (:mod:`graspopt.cli`)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
