"""``python -m nmpc``: the same command line as the ``nmpc`` console script."""

import sys

from .cli import main

sys.exit(main())
