"""``python -m warp_mas``: the same command line as ``warp-mas``."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
