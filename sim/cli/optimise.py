"""``exodyn optimise``: CMA-ES over the design inputs of the gain rule (:mod:`sim.batch.optimise`).

``exodyn optimise --scenario S [--scenario S2 ...] --controller NAME --budget N --out DIR
[--duration S] [--interface paper|cuff] [--workers N | --scheduler ADDRESS] [--seed K]``.
Writes ``DIR/gains.toml`` (read by :func:`arc.gains_file.load_gains`), ``DIR/history.csv`` and
``DIR/convergence.png``, and prints the best cost against the rule's (1 by definition).
``history.csv`` grows as candidates finish; Ctrl-C or SIGTERM writes the best design inputs so
far to ``gains.toml`` (its header says the search was interrupted) and exits 130 / 143.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sim.cli.errors import EXIT_OK, note
from sim.cli.options import (
    BACKENDS,
    add_engine_options,
    add_interface_option,
    budget_arg,
    controller_arg,
    duration_arg,
    positive_arg,
    scenario_arg,
)

__all__ = ["add_parser", "optimise_command"]

PROG = "exodyn optimise"


def _seed_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"invalid seed {text!r}: expected an integer >= 0")
    return value


def _popsize_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 2:
        raise argparse.ArgumentTypeError(f"invalid popsize {text!r}: expected an integer >= 2")
    return value


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``optimise`` command to the subparsers ``sub``."""
    p = sub.add_parser(
        "optimise",
        help="search the gain rule's design inputs with CMA-ES over one or more scenarios",
        description="CMA-ES (package cma) over the bandwidths and damping ratios of the gain "
        "rule of Eq. (34), in log space; cost = mean over the scenarios of L2[F] (both axes) "
        "relative to the rule's packaged inputs, with a large penalty for a diverged run or a "
        "saturated valve. Writes gains.toml, history.csv and convergence.png into DIR.",
    )
    p.add_argument(
        "--scenario",
        type=scenario_arg,
        action="append",
        required=True,
        metavar="NAME|FILE",
        help="a scenario (packaged name or TOML file); repeat for several",
    )
    p.add_argument("--controller", type=controller_arg, required=True, metavar="NAME")
    p.add_argument(
        "--budget",
        type=budget_arg,
        required=True,
        metavar="N",
        help="candidates to evaluate (>= 2; generations of --popsize, the last one cut to the "
        "budget)",
    )
    p.add_argument("--out", type=Path, metavar="DIR", required=True, help="output folder")
    p.add_argument("--duration", type=duration_arg, metavar="S", help="duration of each run, s")
    add_interface_option(p)
    add_engine_options(p)
    p.add_argument("--seed", type=_seed_arg, default=0, metavar="K", help="seed (default 0)")
    p.add_argument(
        "--sigma0",
        type=positive_arg,
        default=0.3,
        metavar="S",
        help="initial CMA-ES step in log space (default 0.3)",
    )
    p.add_argument("--popsize", type=_popsize_arg, default=None, metavar="N", help="per generation")
    p.add_argument("--backend", choices=BACKENDS, default=None, help="simulation backend")
    p.add_argument("--force", action="store_true", help="write into a non-empty DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=optimise_command, integrator="rk4")


def optimise_command(args: argparse.Namespace) -> int:
    """``exodyn optimise``: run the search, write its files, print the best cost."""
    from sim.batch.optimise import optimise

    r = optimise(
        args.scenario,
        args.controller,
        args.budget,
        args.out,
        duration=args.duration,
        interface=args.interface,
        workers=args.workers,
        scheduler=args.scheduler,
        seed=args.seed,
        backend=args.backend,
        sigma0=args.sigma0,
        popsize=args.popsize,
        quiet=args.quiet,
        force=args.force,
        dashboard=args.dashboard,
    )
    if not args.quiet:
        note(PROG, f"{r.engine}; {r.evaluations} candidate(s) in {r.wall_time:.1f} s")
    inputs = ", ".join(f"{k} = {v:.4g}" for k, v in r.best_inputs.items())
    print(f"best cost {r.best_cost:.6g} (the rule's gains: {r.rule_cost:.6g}); {inputs}")
    print(f"written to {args.out} (gains.toml, history.csv, convergence.png)")
    return EXIT_OK
