"""Gains files: the design inputs of the rule of Eq. (34), saved and loaded.

A gains file has the format of the packaged ``arc/params/gains.toml``: the tables ``[rule]``
(bandwidths omega_d1..3 in rad/s, damping ratios xi_d1..3, beta_e/beta_emin, the regressor
bounds), ``[observer]``, ``[farc_c1]``, ``[c1]`` and ``[l1]``. It stores the rule's *inputs*,
never the gains themselves: :func:`load_gains` turns them into every gain of a controller set by
:func:`arc.gains.default_gains` with this leg's sup lambda_max(M_ea) and the interface's
sup lambda_max(K_f), so a file written for one leg or interface stays valid on another and every
gain keeps the structure of Eq. (34) (docs/design.md §9).

:func:`save_gains` writes such a file (what ``exodyn optimise`` writes as ``gains.toml``);
:func:`design_inputs` reads and checks one; :func:`with_rule` replaces the rule's bandwidths and
damping ratios in a set of design inputs.
"""

from __future__ import annotations

import copy
import os
import tempfile
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from exodyn.config import from_mapping
from exodyn.errors import ParameterError
from exodyn.interface import InterfaceParams, load_interface_params
from exodyn.leg import StanceLeg, load_leg
from exodyn.toml_writer import dumps

from .gains import (
    DESIGN_TABLES,
    PAPER_WORKSPACE,
    ControllerGains,
    Workspace,
    default_gains,
    gains_path,
    load_design_inputs,
)
from .tuning import GainRuleWarning

__all__ = [
    "DEFAULT_GAINS_FILE",
    "design_inputs",
    "with_rule",
    "check_design_inputs",
    "save_gains",
    "load_gains",
    "gains_from_design",
]

#: The packaged design inputs (the rule's defaults).
DEFAULT_GAINS_FILE = Path(__file__).parent / "params" / "gains.toml"


def check_design_inputs(design: Mapping[str, Any], source: str = "<design inputs>") -> None:
    """Check design inputs held in memory as :func:`arc.gains.load_design_inputs` checks a file:
    every table of :data:`arc.gains.DESIGN_TABLES` present, every key known and in its range
    (the message names ``source``, the key and the allowed range)."""
    if not isinstance(design, Mapping):
        raise ParameterError(f"{source}: design inputs must be a table, got {design!r}")
    extra = set(design) - set(DESIGN_TABLES)
    if extra:
        raise ParameterError(
            f"{source}: unknown table(s) {sorted(extra)}; allowed: {sorted(DESIGN_TABLES)}"
        )
    for name, cls in DESIGN_TABLES.items():
        if name not in design:
            raise ParameterError(f"{source}: missing table [{name}]")
        from_mapping(cls, design[name], source, name)


def design_inputs(path: str | Path | None = None) -> dict[str, Any]:
    """The design inputs of a gains file (a packaged name, :data:`arc.gains.GAINS_PRESETS`, or
    a path; the packaged ``default`` when ``path`` is None), checked."""
    p = gains_path(path)
    data = load_design_inputs(p)
    check_design_inputs(data, str(p))
    return data


def with_rule(
    design: Mapping[str, Any],
    bandwidth: Sequence[float] | None = None,
    damping: Sequence[float] | None = None,
) -> dict[str, Any]:
    """A copy of ``design`` with the rule's bandwidths (rad/s) and/or damping ratios replaced."""
    out = copy.deepcopy(dict(design))
    out["rule"] = dict(out["rule"])
    if bandwidth is not None:
        out["rule"]["bandwidth"] = [float(v) for v in bandwidth]
    if damping is not None:
        out["rule"]["damping"] = [float(v) for v in damping]
    return out


def save_gains(path: str | Path, design: Mapping[str, Any], header: str = "") -> Path:
    """Write the design inputs ``design`` as a gains file (atomically) and return its path.

    ``header``: comment lines written at the top (e.g. how the values were found)."""
    check_design_inputs(design, str(path))
    p = Path(path)
    text = dumps(design, header)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent if str(p.parent) else ".")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, p)
    return p


def gains_from_design(
    design: Mapping[str, Any],
    leg: StanceLeg | None = None,
    interface: str | InterfaceParams = "paper",
    workspace: Workspace = PAPER_WORKSPACE,
) -> ControllerGains:
    """Every gain of a controller set from design inputs held in memory (Eq. 34)."""
    check_design_inputs(design)
    fd, tmp = tempfile.mkstemp(prefix="exodyn-gains-", suffix=".toml")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(dumps(design))
        return load_gains(tmp, leg, interface, workspace)
    finally:
        os.unlink(tmp)


def load_gains(
    path: str | Path,
    leg: StanceLeg | None = None,
    interface: str | InterfaceParams = "paper",
    workspace: Workspace = PAPER_WORKSPACE,
) -> ControllerGains:
    """Every gain of a controller set from a gains file, by the rule of Eq. (34).

    Args:
        path: A gains file (the format of ``arc/params/gains.toml``).
        leg: The controllers' nominal leg (the packaged leg when None); sets sup lambda_max(M_ea).
        interface: Interface preset or parameters; sets sup lambda_max(K_f) = 1/min(K), m/N.
        workspace: Box of back poses over which sup lambda_max(M_ea) is taken.
    """
    design_inputs(path)
    leg = leg if leg is not None else load_leg()
    itf = load_interface_params(interface) if isinstance(interface, str) else interface
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GainRuleWarning)
        return default_gains(leg, itf, workspace, design_path=path)
