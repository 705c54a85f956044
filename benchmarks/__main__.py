"""``python -m benchmarks [--quick] [--out DIR] [--cpu N] [--readme]``: see docs/benchmarks.md."""

from __future__ import annotations

import sys

from benchmarks import run

if __name__ == "__main__":
    sys.exit(run())
