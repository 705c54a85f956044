"""The normative gait (exodyn.gait.normative_gait, docs/gait.md): the swing's forward path is
the data's ankle path relative to the hip (recomputed here from the CSV with the csv module
and planar forward kinematics), warped to leave and land with zero velocity and acceleration;
C2 in time; the stance as the parametric gait's; the adjustment's size reported and equal to
an independent recomputation."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from exodyn.gait import DEFAULT_NORMATIVE_FILE, Gait, GaitParams, NormativeGait


@pytest.fixture(scope="module")
def gait() -> NormativeGait:
    return NormativeGait(GaitParams())


def _csv_rows() -> dict[str, np.ndarray]:
    with open(DEFAULT_NORMATIVE_FILE, newline="") as fh:
        rows = [r for r in csv.reader(line for line in fh if not line.startswith("#"))]
    head, body = rows[0], np.array(rows[1:], dtype=float)
    return {name: body[:, k] for k, name in enumerate(head)}


def test_swing_follows_the_data_ankle_path(gait):
    """x_S(s) - x_lift = 2 L sigma(m(s)), sigma the data's normalised ankle x relative to the
    hip; at the CSV's own sample instants (no spline needed for the data side)."""
    p = gait.params
    data = _csv_rows()
    deg = math.pi / 180
    d, T, L = p.duty_factor, gait.period, p.step_length
    pct = data["percent"]
    swing = pct >= 100 * d - 1e-9
    th2 = math.pi / 2 + (data["pelvis_tilt"] + data["hip_flexion"]) * deg
    th1 = th2 + data["knee_angle"] * deg  # q2 = -knee_angle: th1 = th2 - q2
    ax = -p.thigh_length * np.cos(th2) - p.shank_length * np.cos(th1)
    a = ax[swing]
    sigma = (a - a[0]) / (a[-1] - a[0])
    s_data = (pct[swing] / 100 - d) / (1 - d)
    # the gait's sole at the times whose warped parameter m(s) equals each data sample's s
    from scipy.optimize import brentq

    lift = d * T  # the right foot's lift-off in the first stride
    x_lift = gait.sample(lift).sole["right"][0, 0]
    for s_k, sig in zip(s_data[1:-1], sigma[1:-1], strict=True):
        s = brentq(lambda s, v=s_k: s**3 * (10 - 15 * s + 6 * s * s) - v, 0.0, 1.0)
        x = gait.sample(lift + s * (1 - d) * T).sole["right"][0, 0]
        assert x - x_lift == pytest.approx(2 * L * sig, abs=2e-3)  # the spline between knots


def test_c2_and_flat_landing(gait):
    T = gait.period
    rng = np.random.default_rng(3)
    h = 1e-5
    for t in rng.uniform(0.0, 2 * T, 40):
        for foot in ("left", "right"):
            a, b, c = (gait.sample(t + k * h).sole[foot] for k in (-1, 0, 1))
            np.testing.assert_allclose((c[0] - a[0]) / (2 * h), b[1], atol=1e-5)
            np.testing.assert_allclose((c[0] - 2 * b[0] + a[0]) / h**2, b[2], atol=5e-2)
    for time, kind, foot in gait.events(2 * T):
        if kind == "touch-down" and time > 0:
            s = gait.sample(time - 1e-9).sole[foot]
            assert abs(s[0, 1]) < 1e-9 and abs(s[0, 2]) == 0.0
            np.testing.assert_allclose(s[1], 0.0, atol=1e-6)


def test_stance_and_back_are_the_parametric_gaits(gait):
    ref = Gait(gait.params)
    for t in np.linspace(0.0, gait.period, 37):
        a, b = gait.sample(t), ref.sample(t)
        np.testing.assert_allclose(a.back, b.back, atol=1e-15)
        for foot in ("left", "right"):
            if a.on_ground[foot]:
                np.testing.assert_allclose(a.sole[foot], b.sole[foot], atol=1e-15)


def test_adjustment_reported(gait):
    """The adjustment is max |q_gait - q_data| per joint over a stride (recomputed here)."""
    worst = {"hip": 0.0, "knee": 0.0, "ankle": 0.0}
    for t in np.arange(0.0, gait.period, 2e-3):
        q, d = gait.joint_angles(t), gait.data.joint_angles(t)
        for foot in ("left", "right"):
            for k, name in enumerate(worst):
                worst[name] = max(worst[name], abs(q[foot][k] - d[foot][k]))
    assert gait.adjustment == pytest.approx(worst, rel=1e-12)
    assert all(v > 0.0 for v in worst.values())


def test_walking_scenario_reports_the_adjustment():
    import tomllib

    from sim.model.scenario import load_scenario, scenario_path
    from sim.model.setup import build_setup

    data = tomllib.loads(scenario_path("walk_slow").read_text())
    data["gait"] = {"source": "normative"}
    setup = build_setup(load_scenario(data), "walk-pd")
    params = setup.plant.parameters()
    assert params["gait_source"] == "normative"
    assert set(params["gait_adjustment"]) == {"hip", "knee", "ankle"}
    with pytest.raises(Exception, match="source"):
        load_scenario({**data, "gait": {"source": "motion-capture"}})
