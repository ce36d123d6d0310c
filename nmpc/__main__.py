"""``python -m nmpc``: the same command line as the ``nmpc`` console script."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
