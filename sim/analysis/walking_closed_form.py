r"""The high level's closed form for the walking sets' back force (docs/design.md §6, §10.3;
docs/walking_control.md).

With the back following the inferred intent (x_e = x_m: the middle and low levels fast), the
back strap's force is set by the high level alone, as on the stance leg
(:mod:`sim.analysis.closed_forms`). A walking run starts with the wearer moving, and the FARC
starts in its steady state for that motion (x_m = x_e, d Delta_1an_hat/dt = the measured
velocity), so the prediction is driven by the back's acceleration from rest:

.. math::

    F_\mathrm{FARC} = \frac{K}{s^2 + K K_1 s + K \Gamma_1} \ddot x_h, \qquad
    F_\mathrm{FSMC} = \frac{K}{s + K K_1} \dot x_h,

(the forms K s^2 x_h / (...) and K s x_h / (...) of §6 with zero initial states), per axis, K
the back strap's stiffness, K1 and Gamma1 the walking gains of the back
(:class:`arc.walking.WalkingGains`), x_h the wearer's back contact point from the gait
(:meth:`exodyn.gait.Gait.sample`). :func:`walking_back_prediction` compares it with a run's
measured back force over the run's single supports.

The swing foot's strap obeys the same form with the foot's gains and the wearer's ankle point,
each single support from rest at the exoskeleton's lift-off (its loop starts there in the
steady state of the measured foot velocity, about zero): for a swing acceleration a the force
is about a / Gamma1 = a K / omega_d1^2, which is why a swing of tens of m/s^2 gives the strap
forces of a hundred newtons and more that docs/walking_control.md reports.
:func:`walking_foot_prediction` gives its measured and predicted RMS.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["predicted_back_force", "walking_back_prediction", "walking_foot_prediction"]


def predicted_back_force(
    t: np.ndarray,
    motion: np.ndarray,
    *,
    stiffness: float,
    K1: float,
    Gamma1: float,
    adaptive: bool,
) -> np.ndarray:
    """F (N, 2) of the module docstring: ``motion`` (N, 2) is the back's acceleration (m/s^2,
    FARC) or velocity (m/s, FSMC) at the uniform times ``t`` (N,), s."""
    from scipy import signal

    k = float(stiffness)
    den = [1.0, k * K1, k * Gamma1] if adaptive else [1.0, k * K1]
    out = np.empty_like(np.asarray(motion, dtype=float))
    for j in range(2):
        _, y, _ = signal.lsim(([k], den), motion[:, j], t)
        out[:, j] = y
    return out


def _set_setup(result: Any, scenario: Any) -> tuple | None:
    """(options, gains, K_back, K_foot, adaptive) of a run of a walking set; None for
    another controller."""
    from arc.walking import WALKING_SETS
    from sim.model.walking import strap_stiffness, walking_set_gains

    name = str(result.controller)
    if name not in WALKING_SETS:
        return None
    options = scenario.family_options
    kb, kf = strap_stiffness(options)
    return options, walking_set_gains(options), kb, kf, WALKING_SETS[name][0] == "farc"


def _rms(force: np.ndarray, mask: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(force[mask] ** 2, axis=1)))) if mask.any() else float("nan")


def walking_back_prediction(result: Any, scenario: Any) -> dict[str, float] | None:
    """``{"measured", "predicted", "ratio", "samples"}``: the RMS of |F_b| (N) over the run's
    single-support samples, measured and by the closed form, and their ratio; None for a
    controller that is not a walking FARC/FSMC set or a run without single support."""
    setup = _set_setup(result, scenario)
    if setup is None:
        return None
    options, gains, kb, kf, adaptive = setup
    t = np.asarray(result.time, dtype=float)
    row = 2 if adaptive else 1
    motion = np.array([options.gait.sample(ti).back[row, :2] for ti in t])
    force = predicted_back_force(
        t, motion, stiffness=kb, K1=gains.K1_back, Gamma1=gains.Gamma1_back, adaptive=adaptive
    )
    single = np.asarray(result["mode"], dtype=float).reshape(t.size) != 0.0
    if not single.any():
        return None
    measured = _rms(np.asarray(result["F_back"], dtype=float).reshape(t.size, 2), single)
    predicted = _rms(force, single)
    return {
        "measured": measured,
        "predicted": predicted,
        "ratio": measured / predicted if predicted > 0.0 else float("nan"),
        "samples": int(single.sum()),
    }


def walking_foot_prediction(result: Any, scenario: Any) -> dict[str, float] | None:
    """``{"measured", "predicted", "ratio", "samples"}`` of the swing foot's strap force (RMS
    of |F_f| over the single supports, N; module docstring); None as
    :func:`walking_back_prediction`."""
    setup = _set_setup(result, scenario)
    if setup is None:
        return None
    options, gains, kb, kf, adaptive = setup
    t = np.asarray(result.time, dtype=float)
    mode = np.asarray(result["mode"], dtype=float).reshape(t.size).astype(int)
    measured, predicted = [], []
    k = 0
    while k < t.size:
        if mode[k] == 0:
            k += 1
            continue
        end = k
        while end < t.size and mode[end] == mode[k]:
            end += 1
        swing = "right" if mode[k] == 1 else "left"
        seg = slice(k, end)
        if end - k >= 2:
            row = 2 if adaptive else 1
            motion = np.array([options.gait.sample(ti).ankle[swing][row] for ti in t[seg]])
            if not adaptive:
                motion = motion - motion[0]
            force = predicted_back_force(
                t[seg] - t[k],
                motion,
                stiffness=kf,
                K1=gains.K1_foot,
                Gamma1=gains.Gamma1_foot,
                adaptive=adaptive,
            )
            measured.append(
                np.asarray(result[f"F_foot_{swing}"], dtype=float).reshape(t.size, 2)[seg]
            )
            predicted.append(force)
        k = end
    if not measured:
        return None
    fm, fp = np.vstack(measured), np.vstack(predicted)
    every = np.ones(fm.shape[0], dtype=bool)
    m, p = _rms(fm, every), _rms(fp, every)
    return {
        "measured": m,
        "predicted": p,
        "ratio": m / p if p > 0.0 else float("nan"),
        "samples": int(fm.shape[0]),
    }
