r"""What a transparent exoskeleton asks of the ground on a gait (docs/design.md §10.1, §10.2;
docs/walking_control.md "What the gait asks of the ground").

An interaction-force controller aims at zero strap forces: the exoskeleton then moves exactly on
the wearer's pose and carries itself. The only other external forces on it are the ground's on
its soles and the wearer's held-angle torques, which are pure moments (rheonomic angle
constraints: no net force). The momentum balance of the whole exoskeleton (mass M, centre of
mass c(t) on the gait's pose by inverse kinematics) then fixes the total ground force

.. math::

    G(t) = M \left(\ddot c(t) + g\,e_y\right), \qquad
    r(t) = \frac{|G_x(t)|}{G_y(t)},

with \ddot c by the central second difference of c over the gait (step dt). In single support
G is the stance sole's force, so r is the friction ratio every controller that achieves zero
interaction force must get from that sole; in double support it is the least friction ratio both
soles can work at (the allocation's friction row shares it so). A gait whose r exceeds the
contact's mu cannot be walked transparently; below mu, the margin mu - r is what a controller's
deviations from the wearer's motion may spend before a sole slips.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["TransparentDemand", "transparency_line", "transparent_demand"]

GRAVITY = 9.81  # m/s^2, the walking model's (exodyn.walking.model)


@dataclass(frozen=True)
class TransparentDemand:
    """:func:`transparent_demand`: the times ``t`` (s), the contact ``mode`` of the gait (0
    double, 1 left, 2 right support), the total ground force ``force`` (n, 2: tangential,
    normal; N), the friction ratio ``ratio``; ``ratio_max`` and its time ``t_max`` (s); the
    exoskeleton's ``mass`` (kg)."""

    t: np.ndarray
    mode: np.ndarray
    force: np.ndarray
    ratio: np.ndarray
    ratio_max: float
    t_max: float
    mass: float


def centre_of_mass_path(model: Any, gait: Any, times: np.ndarray) -> np.ndarray:
    """c(t) (n, 2, m) of the exoskeleton on the gait's pose at ``times`` (s)."""
    out = np.empty((len(times), 2))
    for k, t in enumerate(times):
        g = gait.sample(float(t))
        q = model.inverse_kinematics(g.back[0], g.sole["left"][0], g.sole["right"][0])
        out[k] = model.center_of_mass(q)[:2]
    return out


def transparent_demand(
    model: Any, gait: Any, t_end: float, dt: float = 1e-3, t_start: float = 0.0
) -> TransparentDemand:
    """G(t) and r(t) (module docstring) over [t_start, t_end] (s) at step ``dt`` (s), for the
    walking ``model`` (:class:`exodyn.walking.WalkingModel`) on ``gait``."""
    if not (dt > 0.0 and t_end - t_start > 2.0 * dt):
        from exodyn.errors import ParameterError

        raise ParameterError(
            f"transparent_demand: need dt > 0 and t_end - t_start > 2 dt (dt = {dt} s, "
            f"t_start = {t_start} s, t_end = {t_end} s)"
        )
    times = t_start + dt * np.arange(int(np.floor((t_end - t_start) / dt)) + 1)
    c = centre_of_mass_path(model, gait, np.concatenate(([times[0] - dt], times, [times[-1] + dt])))
    acc = (c[2:] - 2.0 * c[1:-1] + c[:-2]) / (dt * dt)
    mass = float(model.total_mass())
    G = mass * (acc + np.array([0.0, GRAVITY]))
    ratio = np.abs(G[:, 0]) / G[:, 1]
    k = int(np.argmax(ratio))
    mode = np.array([int(gait.sample(float(t)).mode) for t in times])
    return TransparentDemand(
        t=times,
        mode=mode,
        force=G,
        ratio=ratio,
        ratio_max=float(ratio[k]),
        t_max=float(times[k]),
        mass=mass,
    )


def transparency_line(scenario: Any) -> str:
    """One line for a walking scenario's report: the friction ratio a transparent exoskeleton
    needs over one stride of its gait, against the contact's mu."""
    from exodyn.walking import WalkingModel

    options = scenario.family_options
    gait = options.gait
    model = WalkingModel(options.urdf, payload_mass=options.payload_mass)
    period = float(gait.period)
    d = transparent_demand(model, gait, 2.0 * period, t_start=period)  # the second stride
    mu = float(options.friction_limit)
    verdict = "within" if d.ratio_max <= mu else "beyond"
    return (
        f"transparency: with zero strap forces the ground must give up to |G_x|/G_y = "
        f"{d.ratio_max:.3f} (t = {d.t_max:.3f} s, M = {d.mass:.1f} kg), {verdict} mu = {mu:g}: "
        f"a margin of {mu - d.ratio_max:.3f} for the sets' deviations from the wearer's motion"
    )
