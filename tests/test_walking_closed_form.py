"""The walking sets' back-force closed form (sim.analysis.walking_closed_form, docs/design.md
§6, §10.3): against the controller's own discrete high level with x_e = x_m, and against a
walking run's measured back force in single support."""

from __future__ import annotations

import numpy as np
import pytest

from arc.high_level import ForceIntentController, HighLevelGains
from sim.analysis.walking_closed_form import predicted_back_force, walking_back_prediction


@pytest.mark.parametrize("adaptive", [True, False])
def test_closed_form_equals_the_discrete_high_level_on_an_ideal_back(adaptive):
    """The high level stepped at 1 ms with the back on its output (x_e = x_m, F = K (x_h -
    x_m), one sample of delay) on a wearer moving at 1 m/s with a 2 Hz bob of 15 mm, started
    as a walking set starts it: after the start's transient (0.5 s) the force is the closed
    form's within 3 % of its peak and its RMS within 1 %."""
    K, K1, G1, dt = 1e4, 8e-3, 0.16, 1e-3
    t = np.arange(0.0, 1.5, dt)
    w = 4.0 * np.pi
    xh = np.column_stack([1.0 * t, 0.9 + 0.015 * np.sin(w * t)])
    vel = np.column_stack([np.ones_like(t), 0.015 * w * np.cos(w * t)])
    acc = np.column_stack([np.zeros_like(t), -0.015 * w * w * np.sin(w * t)])
    gains = HighLevelGains(K1=(K1, K1), Gamma1=(0.0, 0.0, G1, G1), delta_range=100.0)
    hl = ForceIntentController(gains, np.array([K, K]), dt, adaptive=adaptive)
    x_m = hl.initialise(np.zeros(2), xh[0], vel[0] if adaptive else None)
    force = np.zeros_like(xh)
    for k in range(1, t.size):
        force[k] = K * (xh[k] - x_m)
        x_m = hl.step(force[k])
    predicted = predicted_back_force(
        t, acc if adaptive else vel, stiffness=K, K1=K1, Gamma1=G1, adaptive=adaptive
    )
    late = t > 0.5
    axis = 1  # the bob (FARC's forward force is zero for a steady walk)
    peak = np.abs(predicted[late, axis]).max()
    assert peak > 5.0
    assert np.abs(force[late, axis] - predicted[late, axis]).max() < 0.03 * peak
    rms = np.sqrt(np.mean(force[late, axis] ** 2) / np.mean(predicted[late, axis] ** 2))
    assert abs(rms - 1.0) < 0.01
    if not adaptive:  # FSMC's standing forward force v / K1
        assert force[-1, 0] == pytest.approx(1.0 / K1, rel=1e-6)


def test_walking_run_back_force_is_the_closed_forms():
    """walk_slow with walk-farc-c2 (native plant, 0.6 s: one single support): the back force's
    RMS over the single support is the closed form's within 2 %."""
    import sim
    from sim.model.scenario import load_scenario

    try:
        result = sim.simulate(
            "walk_slow", controller="walk-farc-c2", duration=0.6, backend="native"
        )
    except Exception as exc:  # a stop keeps the partial result
        result = exc.result  # type: ignore[attr-defined]
    cf = walking_back_prediction(result, load_scenario("walk_slow"))
    assert cf is not None and cf["samples"] > 200
    assert cf["predicted"] > 1.0
    assert abs(cf["ratio"] - 1.0) < 0.02


def test_walking_run_swing_foot_force_is_the_closed_forms():
    """The swing strap's force in the same run is the closed form of the wearer's ankle
    acceleration from the lift-off within 8 % (RMS): the strap force is the high level's
    response to the swing, not a fault of the lower levels."""
    import sim
    from sim.analysis.walking_closed_form import walking_foot_prediction
    from sim.model.scenario import load_scenario

    try:
        result = sim.simulate(
            "walk_slow", controller="walk-farc-c2", duration=0.6, backend="native"
        )
    except Exception as exc:  # a stop keeps the partial result
        result = exc.result  # type: ignore[attr-defined]
    cf = walking_foot_prediction(result, load_scenario("walk_slow"))
    assert cf is not None and cf["predicted"] > 20.0
    assert abs(cf["ratio"] - 1.0) < 0.08
