"""What the test modules share: the backend-equivalence rule, the ``slow`` marker's meaning and a
cache of Python reference runs.

The equivalence rule (docs/native_backend.md, tests/test_native.py's docstring): two runs of
the same setup on two backends (or two implementations of one controller) agree when every
logged signal s satisfies ``max|s_other - s_ref| <= 1e-9 * scale(s)`` with
``scale(s) = max|s_ref|``, except

* the loop errors z2 = x_2a - x_m, z3 = x_3a - dx_r and z4 = F_L - F_Ld, differences of nearly
  equal quantities whose absolute difference is set by the rounding of their operands: their
  scale is at least the peak of the operands (x_e[:, :2], dx_m, F_L for a closed-loop run;
  x_m, dx_m, F_Ld for a controller stepped on recorded measurements);
* the valve command u, u_cmd and the spool position x_v (which follows the command): their
  scale is at least the valve's full scale u_max (``valve_limit``, V), the scale on which
  :attr:`exodyn.plant.Plant.error_scale_floor` measures the spool's states.

Test modules import it: ``from conftest import assert_backends_equivalent, signal_differences``
(pytest puts this folder on ``sys.path``; the module is the one pytest loaded).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

#: Every signal of two equivalent runs within this fraction of its scale.
EQUIVALENCE_TOL = 1e-9

Signals = Mapping[str, np.ndarray]

#: The loop errors of a closed-loop run and the quantities they are the difference of.
LOOP_OPERANDS: dict[str, Callable[[Signals], np.ndarray]] = {
    "z2": lambda s: s["x_e"][:, :2],
    "z3": lambda s: s["dx_m"],
    "z4": lambda s: s["F_L"],
}
#: The same for a controller set's own signals (stepped on recorded measurements, no plant).
CONTROLLER_OPERANDS: dict[str, Callable[[Signals], np.ndarray]] = {
    "z2": lambda s: s["x_m"],
    "z3": lambda s: s["dx_m"],
    "z4": lambda s: s["F_Ld"],
}
#: Signals on the valve's full scale: the command and the spool that follows it.
VALVE_SIGNALS = ("u", "u_cmd", "x_v")


def packaged_valve_limit() -> float:
    """u_max of the packaged hydraulics (V), for signals that carry no ``meta``."""
    from exodyn.hydraulics import load_hydraulic_params

    return float(load_hydraulic_params().valve_limit)


def equivalence_scale(
    name: str,
    signals: Signals,
    valve_limit: float,
    operands: Mapping[str, Callable[[Signals], np.ndarray]] = LOOP_OPERANDS,
) -> float:
    """The scale of signal ``name`` of the reference run (see the module docstring)."""
    scale = float(np.max(np.abs(signals[name])))
    if name in operands:
        scale = max(scale, float(np.max(np.abs(operands[name](signals)))))
    if name in VALVE_SIGNALS:
        scale = max(scale, float(valve_limit))
    return scale


def signal_differences(
    ref: Signals,
    other: Signals,
    valve_limit: float | None = None,
    operands: Mapping[str, Callable[[Signals], np.ndarray]] = LOOP_OPERANDS,
) -> dict[str, float]:
    """max|other - ref| / scale per signal of ``ref`` (0 for an empty signal); the two must
    have the same signals with the same shapes. ``valve_limit`` None: the packaged u_max."""
    assert set(other) == set(ref), sorted(set(other) ^ set(ref))
    limit = packaged_valve_limit() if valve_limit is None else valve_limit
    out = {}
    for name, a in ref.items():
        a, b = np.asarray(a), np.asarray(other[name])
        assert a.shape == b.shape, (name, a.shape, b.shape)
        if a.size == 0:
            out[name] = 0.0
            continue
        scale = equivalence_scale(name, ref, limit, operands)
        out[name] = float(np.max(np.abs(a - b))) / max(scale, 1e-300)
    return out


def assert_backends_equivalent(ref, other, tol: float = EQUIVALENCE_TOL) -> dict[str, float]:
    """Assert two :class:`sim.SimulationResult` of one setup are equivalent: the same status,
    the same time base and every signal within ``tol`` of its scale, u_max read from the
    reference's ``meta["valve_limit"]``. Returns the differences (printed, worst first)."""
    assert other.status == ref.status, (ref.status, other.status)
    np.testing.assert_array_equal(other.signals["t"], ref.signals["t"])
    limit = ref.meta.get("valve_limit")
    diff = signal_differences(ref.signals, other.signals, None if limit is None else float(limit))
    bad = {k: v for k, v in diff.items() if not v <= tol}
    assert not bad, f"signals beyond {tol:g} of their scale: {bad}"
    worst = sorted(diff, key=diff.get, reverse=True)[:3]
    print("equivalence, worst: " + ", ".join(f"{k} {diff[k]:.1e}" for k in worst))
    return diff
