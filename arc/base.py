"""Common interface of the discrete-time controllers (sampling time t_s, zero-order hold).

Every controller is initialised from a first measurement and then stepped once per sample from
a measurement to a command; internal signals (estimates, errors) are exposed for logging.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from exodyn.errors import NonFiniteError

__all__ = ["Measurement", "check_measurement"]


class Measurement(NamedTuple):
    """What the sensors give the controller at one sample (DESIGN section 5), SI units.

    force_xy: F_hm,xy from the back F/T sensor (N); tau_ez: wearer torque (N m);
    q, dq: joint encoders (rad, rad/s); p1, p2: chamber pressures [knee, hip] (Pa).
    """

    t: float
    force_xy: np.ndarray
    tau_ez: float
    q: np.ndarray
    dq: np.ndarray
    p1: np.ndarray
    p2: np.ndarray


def check_measurement(m: Measurement) -> None:
    """Raise :class:`NonFiniteError` naming the first non-finite measured quantity."""
    if not np.isfinite(m.t):
        raise NonFiniteError(f"measurement t = {m.t} s is not finite")
    for name in ("force_xy", "q", "dq", "p1", "p2"):
        arr = np.asarray(getattr(m, name), dtype=float)
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(
                f"measurement {name} = {arr.tolist()} at t = {m.t} s is not finite"
            )
    if not np.isfinite(m.tau_ez):
        raise NonFiniteError(f"measurement tau_ez = {m.tau_ez} at t = {m.t} s is not finite")
