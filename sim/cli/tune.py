"""``exodyn tune``: the gains of the rule of Eq. (34) (:func:`arc.tuning.tune_gains`).

``exodyn tune [--from-leg] [--leg NAME|FILE.urdf] [--scenario NAME|FILE] [--interface
paper|cuff] [--gains FILE.toml] [--hydraulics NAME|FILE.toml] [rule options] [--json]
[--out FILE.toml]``.
Without ``--from-leg`` (or ``--leg``, ``--scenario``) the defaults are the paper's worked
example (Sec. 4.1); with it, the bounds come from the leg's model (the packaged leg, or
``--leg``) over the scenario's workspace (the second entry point of the rule,
:func:`arc.gains.rule_inputs_for_leg`) and the interface preset's stiffness. ``--gains FILE``
takes the rule's design inputs from a gains file instead of arc/params/gains.toml. An option
given on the command line replaces its default either way. The first line printed says which
gains these are. ``--out FILE.toml`` writes the design inputs in force as a gains file
(:func:`arc.gains_file.save_gains`, the format ``--gains`` reads in simulate, compare and tune);
a gains file is for runs, so ``--out`` takes the bounds from the leg as ``--from-leg`` does (the
paper's worked example is no run's): without other options the file gives a run the packaged
gains. The hydraulic parameters do not enter the
rule (beta_e / beta_emin is a design input); ``--hydraulics NAME|FILE`` checks the rule's L1
assumptions on them (:mod:`sim.analysis.rule_hydraulics`: the bulk modulus bound with entrained air,
the linear L1 loop behind the spool) and prints what it finds after the gains, with a remedy
for what does not hold; the gains themselves are the same with or without it.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path

from arc.tuning import PAPER_INPUTS, GainRuleWarning, format_table, tune_gains
from exodyn.errors import ExodynError, ParameterError
from sim.cli.errors import EXIT_OK, EXIT_USAGE, UsageError, error
from sim.cli.options import (
    add_interface_option,
    add_scenario_option,
    gains_arg,
    hydraulics_arg,
    leg_arg,
    positive_arg,
)
from sim.cli.output import check_output_file
from sim.model.scenario import load_scenario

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
            or "the paper's worked example (Sec. 4.1); with --from-leg (or --leg FILE.urdf, "
            "--scenario NAME|FILE) [--interface paper|cuff] the bounds come from the leg's "
            "model"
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
        "--from-leg",
        action="store_true",
        help="take the bounds from the leg's model over the workspace of the paper's Sets 1-4 "
        "(or of --scenario), K from --interface, the design inputs from arc/params/gains.toml "
        "(or --gains)",
    )
    parser.add_argument(
        "--leg",
        type=leg_arg,
        default=None,
        metavar="NAME|FILE.urdf",
        help="the leg whose model gives the bounds (implies --from-leg): a URDF file of your "
        "own or a packaged leg name (default: the packaged stance_leg)",
    )
    add_scenario_option(
        parser,
        default=None,
        help="with the leg's bounds (implies --from-leg): the workspace a run of this packaged "
        "scenario or scenario TOML file takes them over (arc.gains.gain_workspace: the paper's "
        "box for a scenario inside it, else its own box + 10 mm) (default: the paper's Sets 1-4)",
    )
    parser.add_argument(
        "--gains",
        type=gains_arg,
        default=None,
        metavar="FILE.toml",
        help="take the rule's design inputs (bandwidths, damping ratios, beta_e/beta_emin, the "
        "regressor bounds) from this gains file instead of arc/params/gains.toml",
    )
    parser.add_argument(
        "--hydraulics",
        type=hydraulics_arg,
        default=None,
        metavar="NAME|FILE.toml",
        help="check the rule's L1 assumptions on these hydraulic parameters (a preset name, "
        "ideal or realistic, or a TOML file as exodyn/params/hydraulics.toml): the lowest "
        "effective bulk modulus with entrained air against beta_emin, and the linear L1 loop "
        "behind the spool (stability, margin, the slowest spool it tolerates); the gains are "
        "not changed",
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
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="FILE.toml",
        help="also write the design inputs in force (implies --from-leg: the gains printed "
        "are those a run of the file has) (bandwidths, damping ratios, "
        "beta_e/beta_emin, regressor bounds; the other tables from --gains or "
        "arc/params/gains.toml) as a gains file, the format --gains reads; sup "
        "lambda_max(M_ea) and sup lambda_max(K_f) are not stored: they follow from the leg and "
        "interface of the run that loads it",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing --out file")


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
    # a scenario brings its leg and its gains file (keys leg, gains), as for a run of it;
    # --leg and --gains replace them
    paper = dict(defaults) == dict(PAPER_INPUTS)  # the worked example (Sec. 4.1), no run's
    scenario = None
    if args.scenario is not None:
        try:
            scenario = load_scenario(args.scenario)
        except ExodynError as exc:
            error(PROG, str(exc))
            return EXIT_USAGE
        if scenario.family == "walking":
            from sim.cli.tune_walking import tune_walking

            return tune_walking(args, scenario)
    gains_file = args.gains if args.gains is not None or scenario is None else scenario.gains
    leg_file = args.leg if args.leg is not None or scenario is None else scenario.leg
    if gains_file is not None:
        from arc.gains_file import design_inputs

        rule = design_inputs(gains_file)["rule"]
        try:
            defaults = merged_defaults(
                {
                    **{k: defaults[k] for k in ("m_ea_max", "kf_max")},
                    **{k: rule[k] for k in (*RULE_KEYS, "bandwidth", "damping")},
                }
            )
        except (ParameterError, TypeError, ValueError) as exc:
            return _bad_defaults(exc)
    # a gains file is for runs: --out takes the bounds from the leg, as a run does, so that the
    # gains printed are those a run of the file has (the paper's worked example is no run's)
    implied = args.out is not None and paper
    from_leg = args.from_leg or args.leg is not None or args.scenario is not None or implied
    if from_leg:
        from arc.gains import PAPER_WORKSPACE, gain_workspace, rule_inputs_for_leg
        from exodyn import load_interface_params, load_leg

        try:
            # the box a run of the scenario takes the bounds over (build_setup), so that a
            # gains file written here gives that run these gains
            workspace = gain_workspace(scenario) if scenario is not None else PAPER_WORKSPACE
            leg_defaults = rule_inputs_for_leg(
                load_leg(leg_file), load_interface_params(args.interface), workspace, gains_file
            )
        except ExodynError as exc:
            error(PROG, str(exc))
            return EXIT_USAGE
        try:
            defaults = merged_defaults(leg_defaults)
        except (ParameterError, TypeError, ValueError) as exc:
            return _bad_defaults(exc)
    if args.out is not None:
        try:
            check_output_file(args.out, args.force)
        except UsageError as exc:
            error(PROG, str(exc))
            return EXIT_USAGE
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
    check = None
    if args.hydraulics is not None:
        from exodyn.hydraulics import load_hydraulic_params
        from sim.analysis.rule_hydraulics import check_rule_on_hydraulics

        dt = scenario.dt if scenario is not None else 1e-3
        try:
            check = check_rule_on_hydraulics(gains, load_hydraulic_params(args.hydraulics), dt)
        except ExodynError as exc:
            error(PROG, str(exc))
            return EXIT_USAGE
    if args.json:
        out = gains.as_dict()
        if check is not None:
            out["hydraulics"] = {"source": args.hydraulics, **check.as_dict()}
        print(json.dumps(out, indent=2))
    else:
        print(gains_source(args, from_leg, paper, gains_file, leg_file))
        print(format_table(gains))
        if check is not None:
            from sim.analysis.rule_hydraulics import format_hydraulic_check

            print(format_hydraulic_check(check, args.hydraulics))
    for message in (*gains.warnings, *(check.warnings if check is not None else ())):
        print(f"warning: {message}", file=sys.stderr)
    if args.out is not None:
        try:
            write_gains_file(args.out, values, gains_file)
        except (ExodynError, OSError) as exc:
            error(PROG, f"cannot write {args.out}: {exc}")
            return EXIT_USAGE
        print(f"gains file: {args.out}", file=sys.stderr)
    return EXIT_OK


def gains_source(
    args: argparse.Namespace,
    from_leg: bool,
    paper_defaults: bool,
    gains_file: str | None,
    leg_file: str | None,
) -> str:
    """The first line ``exodyn tune`` prints: which gains these are (the paper's worked
    example, which no packaged run uses, or the gains of a run), and the options that change
    them."""
    given = [
        "--" + name.replace("_", "-")
        for name in ("bandwidth", "damping", *SCALAR_HELP)
        if getattr(args, name) is not None
    ]
    changed = f", changed by {', '.join(given)}" if given else ""
    design = (
        f"design inputs of {gains_file}" if gains_file is not None else "packaged design inputs"
    )
    if not from_leg:
        if not paper_defaults:
            return f"gains: the rule of Eq. (34) with the caller's defaults{changed}."
        if gains_file is not None:
            return (
                f"gains: the rule of Eq. (34) with the {design} and the paper's bounds "
                f"m_ea_max = {PAPER_INPUTS['m_ea_max']:g} kg, kf_max = "
                f"{PAPER_INPUTS['kf_max']:g} m/N (Sec. 4.1){changed}; a run's bounds come from "
                f"its leg: add --from-leg or --scenario NAME."
            )
        return (
            f"gains: the paper's worked example (Sec. 4.1: m_ea_max = "
            f"{PAPER_INPUTS['m_ea_max']:g} kg, phi3_min = {PAPER_INPUTS['phi3_min']:g}){changed}; "
            f"no packaged run uses them: 'exodyn tune --from-leg' gives the gains of the packaged "
            f"sets, --scenario NAME those of a scenario's runs."
        )
    interface = f"interface {args.interface}"
    if args.scenario is not None:
        return (
            f"gains: those of a run of scenario {args.scenario} ({interface}, leg "
            f"{leg_file or 'stance_leg'}, {design}){changed}."
        )
    if leg_file is not None:
        return (
            f"gains: the rule of Eq. (34) for the leg {leg_file} over the paper's Sets 1-4 "
            f"workspace ({interface}, {design}){changed}."
        )
    runs = f"exodyn simulate --scenario set1..set4 --interface {args.interface}"
    implied = (
        "; --out takes them from the leg" if args.out is not None and not args.from_leg else ""
    )
    extra = f", {design}" if gains_file is not None else ""
    return f"gains: those of a run of the packaged sets 1-4 ({runs}{extra}){changed}{implied}."


#: The scalar design inputs of [rule] in a gains file (besides bandwidth and damping).
RULE_KEYS = ("beta_ratio", "phi3_min", "yf_min", "phi4_min")


def write_gains_file(path: Path, values: Mapping[str, object], base: str | None = None) -> Path:
    """Write the rule's design inputs ``values`` (bandwidth, damping, beta_ratio, phi3_min,
    yf_min, phi4_min) as a gains file (:func:`arc.gains_file.save_gains`); the other tables
    (observer, farc_c1, c1, l1) come from the gains file ``base`` (default: the packaged)."""
    from arc.gains_file import design_inputs, save_gains

    design = design_inputs(base)
    rule = dict(design["rule"])
    rule["bandwidth"] = [float(v) for v in values["bandwidth"]]  # type: ignore[union-attr]
    rule["damping"] = [float(v) for v in values["damping"]]  # type: ignore[union-attr]
    for key in RULE_KEYS:
        rule[key] = float(values[key])  # type: ignore[arg-type]
    design["rule"] = rule
    header = (
        "Design inputs of the gain rule of Eq. (34), written by 'exodyn tune --out'.\n"
        "sup lambda_max(M_ea) and sup lambda_max(K_f) are not stored: they follow from the leg\n"
        "and the interface of the run that loads this file (exodyn simulate --gains FILE)."
    )
    return save_gains(path, design, header)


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
