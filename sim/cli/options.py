"""Argument types of ``exodyn`` and the options several commands share, each defined once.

argparse turns an :class:`argparse.ArgumentTypeError` into ``argument --x: message`` (exit 2).
"""

from __future__ import annotations

import argparse
import math

from arc.controller_set import CONTROLLER_NAMES, parse_controller_name
from exodyn.errors import ExodynError, ParameterError
from exodyn.hydraulics import load_hydraulic_params
from exodyn.interface import INTERFACE_PRESETS
from exodyn.leg import load_leg
from sim import report
from sim.cli.errors import UsageError
from sim.loop.integrator import DEFAULT_INTEGRATOR
from sim.loop.integrator import INTEGRATORS as _INTEGRATORS
from sim.model.scenario import MAX_DURATION, PACKAGED_SCENARIOS, load_scenario
from sim.model.setup import check_run_size

__all__ = [
    "BACKENDS",
    "INTEGRATORS",
    "add_engine_options",
    "add_jobs_options",
    "budget_arg",
    "scheduler_arg",
    "add_interface_option",
    "add_model_options",
    "add_run_options",
    "add_scenario_option",
    "add_sensors_option",
    "check_duration",
    "controller_arg",
    "controller_list_arg",
    "duration_arg",
    "gains_arg",
    "hydraulics_arg",
    "jobs_arg",
    "leg_arg",
    "positive_arg",
    "scenario_arg",
    "sensors_arg",
    "set_list_arg",
]

BACKENDS: tuple[str, ...] = ("python", "native")
INTEGRATORS: tuple[str, ...] = _INTEGRATORS


# --------------------------------------------------------------------------------------------
# Argument types
# --------------------------------------------------------------------------------------------


def duration_arg(text: str) -> float:
    """A simulated duration in s: a finite number in (0, 1e5] (a scenario file's range)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid duration {text!r}: expected a number of seconds > 0"
        ) from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(
            f"invalid duration {text!r}: expected a finite number of seconds > 0"
        )
    if value > MAX_DURATION:
        raise argparse.ArgumentTypeError(
            f"invalid duration {text!r}: at most {MAX_DURATION:g} s (the longest run a scenario "
            f"file may ask for)"
        )
    return value


def controller_arg(text: str) -> str:
    """A controller-set name (``farc-c2-l1``, or a plant family's set such as ``walk-farc-c2``);
    an unknown one lists the valid names."""
    from sim.model.families import family_controllers

    if text in family_controllers():
        return text
    try:
        return "-".join(parse_controller_name(text))
    except ParameterError as exc:
        others = ", ".join(f"{c} ({f})" for c, f in family_controllers().items())
        raise argparse.ArgumentTypeError(f"{exc}; of the plant families: {others}") from None


def controller_list_arg(text: str) -> tuple[str, ...]:
    """A comma-separated list of controller-set names, without repeats."""
    names: list[str] = []
    for part in text.split(","):
        if not part.strip():
            continue
        name = controller_arg(part.strip())
        if name not in names:
            names.append(name)
    if not names:
        raise argparse.ArgumentTypeError(
            f"expected one or more controller names separated by commas; valid names: "
            f"{', '.join(CONTROLLER_NAMES)}"
        )
    return tuple(names)


def scenario_arg(text: str) -> str:
    """A packaged scenario name (set1..set4) or a scenario TOML file, loaded to validate it."""
    try:
        load_scenario(text)
    except ExodynError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def sensors_arg(text: str) -> str:
    """A sensor preset (ideal, realistic) or a sensor TOML file, loaded to validate it."""
    from sim.model.sensors import load_sensors

    try:
        load_sensors(text)
    except ExodynError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def leg_arg(text: str) -> str:
    """A leg: a URDF file of one's own (or a packaged leg name where exodyn.leg knows them),
    loaded to validate it."""
    try:
        load_leg(text)
    except ExodynError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def hydraulics_arg(text: str) -> str:
    """Hydraulic parameters: a TOML file with the tables [hydraulics], [knee], [hip] (or a
    preset name where exodyn.hydraulics knows them), loaded to validate it."""
    try:
        load_hydraulic_params(text)
    except ExodynError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def gains_arg(text: str) -> str:
    """A gains file (arc.gains_file: the design inputs of the rule of Eq. 34, the format of
    arc/params/gains.toml and of ``exodyn tune --out``), read and checked."""
    from arc.gains_file import design_inputs

    try:
        design_inputs(text)
    except ExodynError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def set_list_arg(text: str) -> tuple[str, ...]:
    """A comma-separated list of the paper's sets (set1..set4), in table order."""
    names = {part.strip().lower() for part in text.split(",") if part.strip()}
    unknown = sorted(names - set(report.PAPER_SETS))
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown set(s) {', '.join(unknown) or repr(text)}; valid: "
            f"{', '.join(report.PAPER_SETS)}"
        )
    return tuple(s for s in report.PAPER_SETS if s in names)


def jobs_arg(text: str) -> int:
    """A number of worker processes: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(
            f"invalid number of jobs {text!r}: expected an integer >= 1"
        )
    return value


def budget_arg(text: str) -> int:
    """A budget of candidates (``optimise --budget``): an integer >= 2 (the rule's reference
    runs are not counted; CMA-ES needs two candidates to compare)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid budget {text!r}: expected a whole number of candidates >= 2"
        ) from None
    if value < 2:
        raise argparse.ArgumentTypeError(
            f"invalid budget {text!r}: expected a whole number of candidates >= 2 (CMA-ES "
            f"compares candidates)"
        )
    return value


def scheduler_arg(text: str) -> str:
    """A Dask scheduler address, ``tcp://host:port`` (checked, not yet connected)."""
    from sim.batch.engine import check_scheduler_address

    try:
        return check_scheduler_address(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_jobs_options(parser: argparse.ArgumentParser) -> None:
    """``--jobs N`` and ``--scheduler ADDRESS`` (``paper``, ``compare``, ``study``: the runs on
    :class:`sim.batch.engine.Engine`, in this process, on a local cluster or on a scheduler's
    workers)."""
    parser.add_argument(
        "--jobs",
        type=jobs_arg,
        default=1,
        metavar="N",
        help="worker processes of a local Dask cluster; 1 runs in this process, in order "
        "(default: 1)",
    )
    parser.add_argument(
        "--scheduler",
        type=scheduler_arg,
        default=None,
        metavar="ADDRESS",
        help="run on the workers of an existing Dask scheduler, e.g. tcp://host:8786 (instead "
        "of --jobs local worker processes)",
    )


def add_engine_options(parser: argparse.ArgumentParser) -> None:
    """``--workers N``, ``--scheduler ADDRESS`` and ``--dashboard`` (``sweep``, ``optimise``:
    :class:`sim.batch.engine.Engine`)."""
    from sim.batch.engine import CONNECT_TIMEOUT, default_workers

    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--workers",
        type=jobs_arg,
        default=None,
        metavar="N",
        help=f"worker processes of a local Dask cluster (on 127.0.0.1); 1 runs in this process, "
        f"in order, no cluster (default: the machine's cores, {default_workers()} here)",
    )
    group.add_argument(
        "--scheduler",
        type=scheduler_arg,
        default=None,
        metavar="ADDRESS",
        help=f"address of an existing Dask scheduler, e.g. tcp://host:8786 (it must answer "
        f"within {CONNECT_TIMEOUT:g} s)",
    )
    parser.add_argument(
        "--dashboard",
        action="store_true",
        help="start the local cluster's Dask dashboard (on 127.0.0.1; off by default)",
    )


def positive_arg(text: str) -> float:
    """A finite float > 0."""
    try:
        number = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}") from None
    if not math.isfinite(number) or number <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0 and finite, got {text!r}")
    return number


def check_duration(scenario: str, duration: float | None, backend: str | None = None) -> float:
    """The duration a run of ``scenario`` will have: at least one control period, a whole
    number of them; with ``backend``, a run that fits (:func:`sim.loop.check_run_size`)."""
    sc = load_scenario(scenario)
    value = sc.duration if duration is None else duration
    if int(round(value / sc.dt)) < 1:
        raise UsageError(
            f"argument --duration: {value:g} s is shorter than one control period "
            f"({sc.dt:g} s) of scenario {sc.name}; give at least {sc.dt:g} s"
        )
    try:
        if duration is not None:
            sc = sc.with_duration(duration)
        if backend is not None:
            check_run_size(sc, backend)
    except ParameterError as exc:
        raise UsageError(f"argument --duration: {exc}") from None
    return value


# --------------------------------------------------------------------------------------------
# Shared options
# --------------------------------------------------------------------------------------------


def add_scenario_option(
    parser: argparse.ArgumentParser, default: str | None = "set1", help: str | None = None
) -> None:
    """``--scenario NAME|FILE``: a packaged scenario or a scenario TOML file."""
    parser.add_argument(
        "--scenario",
        type=scenario_arg,
        default=default,
        metavar="NAME|FILE",
        help=help
        or f"packaged scenario ({', '.join(PACKAGED_SCENARIOS)}) or a scenario TOML file "
        f"(default: {default})",
    )


def add_sensors_option(parser: argparse.ArgumentParser) -> None:
    """``--sensors NAME|FILE``: the sensors (docs/design.md §8) in place of the scenario's."""
    from sim.model.sensors import SENSOR_PRESETS

    parser.add_argument(
        "--sensors",
        type=sensors_arg,
        default=None,
        metavar="NAME|FILE",
        help=f"sensors: a preset ({', '.join(SENSOR_PRESETS)}) or a TOML file with a [sensors] "
        "table (bias, noise, resolution, delay per quantity); replaces the scenario's [noise] "
        "and [sensors] (default: the scenario's)",
    )


def add_interface_option(parser: argparse.ArgumentParser) -> None:
    """``--interface paper|cuff``: the interface stiffness preset."""
    parser.add_argument(
        "--interface",
        choices=INTERFACE_PRESETS,
        default="paper",
        help="interface stiffness preset: paper (K = 1 N/m, the paper's magnitudes) or cuff "
        "(K = 1e4 N/m) (default: paper)",
    )


def add_model_options(parser: argparse.ArgumentParser, hydraulics: bool = True) -> None:
    """``--leg FILE``, ``--hydraulics FILE`` and ``--gains FILE``: the model of one's own (the
    plant and the controllers' nominal model; the scenario's differences still apply to the
    plant only)."""
    parser.add_argument(
        "--leg",
        type=leg_arg,
        default=None,
        metavar="NAME|FILE.urdf",
        help="the leg: a URDF file of your own (joints ankle, knee, hip and a frame "
        "back_contact, as urdf/stance_leg.urdf) or a packaged leg name (default: the packaged "
        "stance_leg)",
    )
    if hydraulics:
        parser.add_argument(
            "--hydraulics",
            type=hydraulics_arg,
            default=None,
            metavar="NAME|FILE.toml",
            help="hydraulic parameters: a TOML file with the tables [hydraulics], [knee], [hip] "
            "as exodyn/params/hydraulics.toml, or a preset name (default: the packaged file)",
        )
    parser.add_argument(
        "--gains",
        type=gains_arg,
        default=None,
        metavar="FILE.toml",
        help="the design inputs of the gain rule of Eq. (34) (the format of "
        "arc/params/gains.toml, written by 'exodyn tune --out'); they replace the packaged "
        "ones, and the gains follow by the rule for this leg and interface",
    )


def add_run_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by simulate, compare and paper."""
    parser.add_argument(
        "--duration",
        type=duration_arg,
        metavar="S",
        help="simulated duration in s (default: the scenario's, 10 s for the paper's sets)",
    )
    add_interface_option(parser)
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default=None,
        help="simulation backend: native (the C++ step loop) or python (the reference) "
        "(default: native when it is built, else python; python with --integrator radau)",
    )
    parser.add_argument(
        "--integrator",
        choices=INTEGRATORS,
        default=DEFAULT_INTEGRATOR,
        help="plant integrator: rk45 (error-controlled Dormand-Prince 5(4) inside each control "
        "period), rk4 (fixed step, the scenario's substeps per period), or radau (scipy "
        f"solve_ivp, tight tolerances, slow, python only) (default: {DEFAULT_INTEGRATOR})",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="replace an existing output folder (only one that holds earlier exodyn output)",
    )
    parser.add_argument(
        "--quiet", action="store_true", help="no progress bar and no per-run messages"
    )
