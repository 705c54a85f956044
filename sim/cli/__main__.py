"""``python -m sim.cli``: the ``exodyn`` command line."""

import sys

from sim.cli.main import main

sys.exit(main())
