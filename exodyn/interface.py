"""Human-machine interface at the back (paper Eq. 1 first line; docs/design.md §4).

F_hm,xy = K (x_h - x_e)_xy + D1, the paper's spring with unknown stiffness K, and in Set 4 the
modelling error D1 = B_hm (dx_h/dt - dx_e/dt)_xy (a spring-damper).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import from_mapping, param, read_toml, validate_instance
from .errors import ParameterError

__all__ = ["InterfaceParams", "load_interface_params", "interaction_force", "INTERFACE_PRESETS"]

_PARAMS_DIR = Path(__file__).parent / "params"
INTERFACE_PRESETS = ("paper", "cuff")


@dataclass(frozen=True)
class InterfaceParams:
    """Stiffness K = diag(Kx, Ky) (N/m) and damping B_hm = diag(Bx, By) (N s/m) of the strap."""

    stiffness: tuple[float, float] = param(
        (1.0, 1.0), lo=0.0, hi=1e9, lo_open=True, unit="N/m", size=2
    )
    damping: tuple[float, float] = param((0.0, 0.0), lo=0.0, hi=1e9, unit="N s/m", size=2)

    def __post_init__(self) -> None:
        validate_instance(self, "InterfaceParams")

    def with_damping(self, damping: tuple[float, float]) -> InterfaceParams:
        return InterfaceParams(stiffness=self.stiffness, damping=tuple(damping))  # type: ignore[arg-type]


def load_interface_params(preset: str = "paper", path: str | Path | None = None) -> InterfaceParams:
    """Load an interface preset (``paper``: K = 1 N/m; ``cuff``: K = 1e4 N/m) from TOML."""
    p = Path(path) if path is not None else _PARAMS_DIR / "interface.toml"
    data = read_toml(p)
    if preset not in data:
        raise ParameterError(
            f"{p}: unknown interface preset '{preset}'; available: {', '.join(sorted(data))}"
        )
    return from_mapping(InterfaceParams, data[preset], str(p), preset)


def interaction_force(
    params: InterfaceParams,
    human_position: np.ndarray,
    back_position: np.ndarray,
    human_velocity: np.ndarray,
    back_velocity: np.ndarray,
) -> np.ndarray:
    """F_hm,xy = K (x_h - x_e) + B_hm (dx_h - dx_e), N (Eq. 1 with D1 of Set 4)."""
    K = np.asarray(params.stiffness)
    B = np.asarray(params.damping)
    return K * (np.asarray(human_position) - back_position) + B * (
        np.asarray(human_velocity) - back_velocity
    )
