"""``python -m sim.zn_experiment``: the command-line entry of the Ziegler-Nichols experiment
(:mod:`sim.batch.zn_experiment`)."""

from __future__ import annotations

from sim.batch.zn_experiment import main

if __name__ == "__main__":
    raise SystemExit(main())
