"""``exodyn tune --scenario walk``: the walking sets' gains by the rule of Eq. (34) per phase
(:mod:`arc.walking.gains`, docs/walking_control.md).

Prints the bounds of the task inertia over the scenario's gait (per phase and block) and the
gains; ``--json`` prints both as JSON; ``--out FILE.toml`` writes them (a ``[walking.control]``
table, SI units).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict
from typing import Any

from arc.walking import WalkingRuleInputs, double_support_time, phase_bounds, walking_gains
from exodyn.errors import ExodynError
from exodyn.toml_writer import write_toml
from exodyn.walking import WalkingModel
from sim.cli.errors import EXIT_OK, EXIT_USAGE, UsageError, error
from sim.cli.output import check_output_file
from sim.model.walking import strap_stiffness

__all__ = ["tune_walking"]

PROG = "exodyn tune"


def tune_walking(args: argparse.Namespace, scenario: Any) -> int:
    """Print (and with ``--out`` write) the walking sets' gains of ``scenario``."""
    options = scenario.family_options
    try:
        if args.out is not None:
            check_output_file(args.out, args.force)
        model = WalkingModel(options.urdf, payload_mass=options.payload_mass)
        inputs = WalkingRuleInputs()
        bounds = phase_bounds(model, options.gait, inputs.samples)
        kb, kf = strap_stiffness(options)
        gains = walking_gains(bounds, kb, kf, double_support_time(options.gait), inputs)
    except UsageError as exc:
        error(PROG, str(exc))
        return EXIT_USAGE
    except ExodynError as exc:
        error(PROG, str(exc))
        return EXIT_USAGE
    data = {"bounds": asdict(bounds), "inputs": asdict(inputs), "gains": gains.as_dict()}
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        print(
            f"walking gains by the rule of Eq. (34) per phase, scenario {scenario.name} "
            f"(straps K = {kb:g} N/m back, {kf:g} N/m feet; bandwidths "
            f"{', '.join(f'{w:g}' for w in inputs.bandwidth)} rad/s)"
        )
        print("bounds of the task inertia over one stride of the gait (kg):")
        print(f"  single support, back  sup lambda_max  {bounds.single_back:10.3f}")
        print(f"  single support, foot  inf lambda_min  {bounds.single_foot:10.3f}")
        print(f"  double support, back  sup lambda_max  {bounds.double_back:10.3f}")
        print(f"{'gain':<22}{'value':>14}")
        for name, value in gains.as_dict().items():
            print(f"{name:<22}{value:>14.6g}")
    if args.out is not None:
        header = f"walking gains of scenario {scenario.name} (exodyn tune, Eq. 34 per phase)"
        write_toml(
            args.out, {"walking": {"control": gains.as_dict()}, "bounds": asdict(bounds)}, header
        )
        print(f"wrote {args.out}")
    return EXIT_OK
