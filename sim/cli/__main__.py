"""``python -m sim.cli``: the ``exodyn`` command line."""

import sys

from .main import main

sys.exit(main())
