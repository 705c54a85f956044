"""``exodyn tune``: the gains of the rule of Eq. (34) (:func:`arc.tuning.tune_gains`).

``exodyn tune [--leg] [--scenario NAME|FILE] [--interface paper|cuff] [rule options] [--json]``.
Without ``--leg`` (or ``--scenario``) the defaults are the paper's worked example (Sec. 4.1);
with it, the bounds come from this leg's model over the scenario's workspace (the second entry
point of the rule, :func:`arc.gains.rule_inputs_for_leg`) and the interface preset's stiffness.
An option given on the command line replaces its default either way.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Mapping

from arc.tuning import PAPER_INPUTS, GainRuleWarning, format_table, to_json, tune_gains
from exodyn.errors import ExodynError, ParameterError

from ..scenario import load_scenario
from .errors import EXIT_OK, EXIT_USAGE, error
from .options import add_interface_option, add_scenario_option, positive_arg

__all__ = ["add_parser", "build_tune_parser", "run_tune", "tune_command"]

PROG = "exodyn tune"

#: The scalar inputs of :func:`arc.tuning.tune_gains`, with the help text of their options.
SCALAR_HELP: Mapping[str, str] = {
    "m_ea_max": "sup lambda_max(M_ea), kg",
    "kf_max": "sup lambda_max(K_f), m/N",
    "beta_ratio": "beta_e / beta_emin",
    "phi3_min": "lower bound of lambda_min(phi_3^T phi_3)",
    "yf_min": "lower bound of lambda_min(Y_thetaF Y_thetaF^T)",
    "phi4_min": "lower bound of lambda_min(phi_4^T phi_4)",
}


def merged_defaults(defaults: Mapping[str, object] | None) -> dict[str, object]:
    """The paper's inputs (:data:`arc.tuning.PAPER_INPUTS`) with ``defaults`` in their place."""
    merged = dict(PAPER_INPUTS)
    for key, value in (defaults or {}).items():
        if key not in PAPER_INPUTS:
            known = ", ".join(PAPER_INPUTS)
            raise ParameterError(f"unknown default {key!r} for 'exodyn tune'; known: {known}")
        merged[key] = value
    return merged


def _description(source: str | None) -> str:
    return (
        "Controller gains K1..K4 and adaptation rates Gamma1..Gamma3 from the gain rule of "
        "Eq. (34) (Sec. 3.6). Defaults: "
        + (
            source
            or "the paper's worked example (Sec. 4.1); with --leg [--scenario NAME|FILE] "
            "[--interface paper|cuff] the bounds come from this leg's model"
        )
        + "."
    )


def _fmt(value: object) -> str:
    if isinstance(value, str | bytes):
        return str(value)
    try:
        return " ".join(f"{float(v):g}" for v in value)  # type: ignore[union-attr]
    except TypeError:
        return f"{float(value):g}"  # type: ignore[arg-type]


def add_tune_options(parser: argparse.ArgumentParser, defaults: Mapping[str, object]) -> None:
    """The options of ``exodyn tune``; ``defaults`` are the rule inputs shown in the help.

    The rule options default to None: :func:`run_tune` fills them in from the defaults in force
    (the paper's, the caller's, or this leg's with ``--leg``).
    """
    parser.add_argument(
        "--leg",
        action="store_true",
        help="take the bounds from this leg's model over the workspace of the paper's Sets 1-4 "
        "(or of --scenario), K from --interface, the design inputs from arc/params/gains.toml",
    )
    add_scenario_option(
        parser,
        default=None,
        help="with the leg's bounds (implies --leg): the workspace of this packaged scenario "
        "or scenario TOML file (default: the paper's Sets 1-4)",
    )
    add_interface_option(parser)
    parser.add_argument(
        "--bandwidth",
        nargs=3,
        type=positive_arg,
        metavar=("W1", "W2", "W3"),
        default=None,
        help=f"outer, middle, inner loop bandwidths, rad/s (default: {_fmt(defaults['bandwidth'])})",
    )
    parser.add_argument(
        "--damping",
        nargs=3,
        type=positive_arg,
        metavar=("X1", "X2", "X3"),
        default=None,
        help=f"damping ratios of the three loops (default: {_fmt(defaults['damping'])})",
    )
    for name, text in SCALAR_HELP.items():
        parser.add_argument(
            "--" + name.replace("_", "-"),
            dest=name,
            type=positive_arg,
            metavar="VALUE",
            default=None,
            help=f"{text} (default: {_fmt(defaults[name])})",
        )
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``tune`` command to the subparsers ``sub``."""
    p = sub.add_parser(
        "tune",
        help="print the gains of the rule of Eq. (34)",
        description=_description(None),
    )
    add_tune_options(p, PAPER_INPUTS)
    p.set_defaults(handler=tune_handler)


def build_tune_parser(
    defaults: Mapping[str, object], source: str | None = None
) -> argparse.ArgumentParser:
    """A stand-alone parser of the ``exodyn tune`` options (see :func:`tune_command`)."""
    parser = argparse.ArgumentParser(prog=PROG, description=_description(source))
    add_tune_options(parser, defaults)
    return parser


def _bad_defaults(exc: Exception) -> int:
    print(f"{PROG}: error: bad defaults: {exc}", file=sys.stderr)
    return EXIT_USAGE


def run_tune(args: argparse.Namespace, defaults: Mapping[str, object] = PAPER_INPUTS) -> int:
    """Print the gains of Eq. (34) for the parsed options ``args``.

    Options not given take their value from ``defaults``, or with ``--leg``/``--scenario`` from
    this leg's model (:func:`arc.gains.rule_inputs_for_leg`).

    Returns:
        0 on success, 2 for a bad value (one line on stderr). Ordering warnings go to stderr,
        with the numbers.
    """
    if args.leg or args.scenario is not None:
        from arc.gains import PAPER_WORKSPACE, rule_inputs_for_leg, workspace_from_scenario
        from exodyn import load_interface_params, load_leg

        try:
            workspace = (
                workspace_from_scenario(load_scenario(args.scenario))
                if args.scenario is not None
                else PAPER_WORKSPACE
            )
            leg_defaults = rule_inputs_for_leg(
                load_leg(), load_interface_params(args.interface), workspace
            )
        except ExodynError as exc:
            error(PROG, str(exc))
            return EXIT_USAGE
        try:
            defaults = merged_defaults(leg_defaults)
        except (ParameterError, TypeError, ValueError) as exc:
            return _bad_defaults(exc)
    values = {
        name: defaults[name] if getattr(args, name) is None else getattr(args, name)
        for name in ("bandwidth", "damping", *SCALAR_HELP)
    }
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", GainRuleWarning)
            gains = tune_gains(**values)  # type: ignore[arg-type]
    except ParameterError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(to_json(gains) if args.json else format_table(gains))
    for message in gains.warnings:
        print(f"warning: {message}", file=sys.stderr)
    return EXIT_OK


def tune_handler(args: argparse.Namespace) -> int:
    """Handler of ``exodyn tune`` in the ``exodyn`` parser: :func:`run_tune` with the paper's
    defaults."""
    return run_tune(args)


def tune_command(
    argv: list[str] | None = None,
    *,
    defaults: Mapping[str, object] | None = None,
    defaults_source: str | None = None,
) -> int:
    """``exodyn tune`` on its own: parse ``argv`` and print the gains of Eq. (34).

    Args:
        argv: arguments after ``tune`` (``sys.argv[1:]`` if None).
        defaults: values that replace the paper's inputs (:data:`arc.tuning.PAPER_INPUTS`) as
            the defaults of the options, keyed like the arguments of
            :func:`arc.tuning.tune_gains`; the hook for bounds derived from a leg model.
        defaults_source: where ``defaults`` come from, for the help text.

    Returns:
        0 on success, 2 if ``defaults`` holds a bad value (argparse exits with 2 on bad
        options). Ordering warnings go to stderr, with the numbers.
    """
    try:
        merged = merged_defaults(defaults)
        parser = build_tune_parser(merged, defaults_source)
    except (ParameterError, TypeError, ValueError) as exc:
        return _bad_defaults(exc)
    args = parser.parse_args(argv)
    return run_tune(args, merged)
