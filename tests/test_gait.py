"""The wearer's gait (exodyn.gait, docs/gait.md): derivatives against finite differences,
periodicity, the contact schedule, closed-form knee angle, forward-kinematics closure of the
joint angles, the refusals, and the normative angles against the CSV read independently."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from exodyn.errors import ParameterError
from exodyn.gait import (
    DEFAULT_NORMATIVE_FILE,
    FEET,
    Gait,
    GaitError,
    GaitParams,
    NormativeAngles,
    load_gait,
    load_normative_angles,
)

LEANING = GaitParams(back_angle_amplitude=0.05, back_oscillation=0.02)
#: within reach (d <= 0.8584 m < 0.86 m) but the knee below 10 deg (7.35 deg at t = 0)
STRAIGHT = GaitParams(hip_height=0.858, step_length=0.05, back_oscillation=0.0)


def _e(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def _signals(s) -> list[np.ndarray]:
    """(pose, rate, acc) blocks of every signal of a sample, one (3, n) array each."""
    return [s.back] + [s.sole[f] for f in FEET] + [s.ankle[f] for f in FEET]


def _times(gait: Gait, n: int, seed: int, margin: float = 1e-3) -> np.ndarray:
    """Seeded random times over two strides, away from the schedule's events."""
    rng = np.random.default_rng(seed)
    events = np.array([e[0] for e in gait.events(3 * gait.period)])
    out = []
    while len(out) < n:
        t = rng.uniform(0.0, 2.0 * gait.period)
        if np.min(np.abs(events - t)) > margin:
            out.append(t)
    return np.array(out)


@pytest.mark.parametrize("params", [GaitParams(), LEANING], ids=["default", "leaning"])
def test_rates_and_accelerations_match_finite_differences(params):
    gait = Gait(params)
    h = 1e-5
    for t in _times(gait, 40, seed=1):
        mid, lo, hi = gait.sample(t), gait.sample(t - h), gait.sample(t + h)
        for m, a, b in zip(_signals(mid), _signals(lo), _signals(hi), strict=True):
            for row in (0, 1):  # rate = d pose / dt, acc = d rate / dt
                fd = (b[row] - a[row]) / (2 * h)
                scale = max(1.0, float(np.max(np.abs(m[row + 1]))))
                assert np.allclose(fd, m[row + 1], rtol=0, atol=1e-6 * scale), (t, row)


def test_c2_across_every_event():
    """Pose, rate and acceleration are continuous at the lift-offs and touch-downs."""
    gait = Gait(LEANING)
    eps = 1e-9
    for time, _, _ in gait.events(2 * gait.period)[1:]:
        a, b = gait.sample(time - eps), gait.sample(time + eps)
        for x, y in zip(_signals(a), _signals(b), strict=True):
            assert np.allclose(x, y, atol=1e-6)


def test_periodic_with_a_stride_of_2L():
    gait = Gait(LEANING)
    T, L = gait.period, gait.params.step_length
    for t in _times(gait, 10, seed=2):
        a, b = gait.sample(t), gait.sample(t + T)
        for x, y in zip(_signals(a), _signals(b), strict=True):
            shift = np.zeros_like(x)
            shift[0, 0] = 2 * L
            assert np.allclose(y, x + shift, atol=1e-12)
        assert a.on_ground == b.on_ground and a.mode == b.mode
    assert gait.speed == pytest.approx(2 * L / T)
    # the back advances at 2L/T on average
    assert (gait.sample(3 * T).back[0, 0] - gait.sample(0.0).back[0, 0]) / (3 * T) == (
        pytest.approx(2 * L / T)
    )


def test_schedule_events_and_modes():
    gait = Gait()
    T, d = gait.period, gait.params.duty_factor
    expected = [
        (0.0, "touch-down", "right"),
        ((d - 0.5) * T, "lift-off", "left"),
        (0.5 * T, "touch-down", "left"),
        (d * T, "lift-off", "right"),
        (T, "touch-down", "right"),
    ]
    got = gait.events(T)
    assert [(k, f) for _, k, f in got] == [(k, f) for _, k, f in expected]
    assert np.allclose([e[0] for e in got], [e[0] for e in expected], atol=1e-12)
    for time, kind, foot in gait.events(2 * T)[1:]:
        before, after = gait.sample(time - 1e-6), gait.sample(time + 1e-6)
        assert before.on_ground[foot] == (kind == "lift-off")
        assert after.on_ground[foot] == (kind == "touch-down")
    modes = {0.05 * T: 0, 0.3 * T: 2, 0.55 * T: 0, 0.8 * T: 1}
    for t, mode in modes.items():
        s = gait.sample(t)
        assert s.mode == mode
        assert s.on_ground == {"left": mode in (0, 1), "right": mode in (0, 2)}


def test_stance_foot_fixed_and_flat_and_swing_lands_flat():
    gait = Gait()
    for t in np.linspace(0.0, 2 * gait.period, 241):
        s = gait.sample(t)
        for foot in FEET:
            sole = s.sole[foot]
            if s.on_ground[foot]:
                assert sole[0, 1:] == pytest.approx([0.0, 0.0], abs=1e-15)
                assert np.all(sole[1:] == 0.0)
                assert np.allclose(s.ankle[foot][0], sole[0, :2] + [0.0, 0.08])
            else:
                assert sole[0, 1] >= 0.0  # never below the ground in swing
    for time, kind, foot in gait.events(2 * gait.period):
        if kind != "touch-down":
            continue
        s = gait.sample(time - 1e-12)  # the swing's last instant
        assert s.sole[foot][0, 1:] == pytest.approx([0.0, 0.0], abs=1e-9)
        assert np.allclose(s.sole[foot][1:], 0.0, atol=1e-8)
    # lift-off point + 2L = landing point; peak clearance mid-swing
    s = gait.sample(0.5 * (gait.params.duty_factor + 1.0) * gait.period)
    assert s.sole["right"][0, 1] == pytest.approx(gait.params.clearance)
    assert s.sole["right"][0, 0] == pytest.approx(gait.params.step_length)


def test_knee_at_mid_stance_closed_form():
    p = GaitParams()
    gait = Gait(p)
    t_mid = 0.5 * p.duty_factor * p.stride_period  # mid right single support
    d = p.hip_height
    l1, l2 = p.shank_length, p.thigh_length
    expected = math.acos((d * d - l1 * l1 - l2 * l2) / (2 * l1 * l2))
    q = gait.joint_angles(t_mid)["right"]
    assert q[1] == pytest.approx(expected, abs=1e-12)
    assert math.degrees(expected) == pytest.approx(43.06, abs=0.01)
    # hip straight above the ankle: the shank leans forward by half the knee angle
    assert q[2] == pytest.approx(math.pi / 2 - expected / 2, abs=1e-12)


@pytest.mark.parametrize("params", [GaitParams(), LEANING], ids=["default", "leaning"])
def test_joint_angles_close_the_chain_by_forward_kinematics(params):
    """B = A + l1 e(th1) + l2 e(th2) + l_b e(th3), th1 = q1 + phi, th2 = th1 + q2,
    th3 = th2 + q3 = theta + pi (docs/design.md §1), for both legs."""
    gait = Gait(params)
    p = gait.params
    for t in _times(gait, 25, seed=3, margin=0.0):
        s = gait.sample(t)
        for foot, (q3, q2, q1) in gait.joint_angles(t).items():
            th1 = q1 + s.sole[foot][0, 2]
            th2 = th1 + q2
            th3 = th2 + q3
            b = (
                s.ankle[foot][0]
                + p.shank_length * _e(th1)
                + p.thigh_length * _e(th2)
                + p.back_length * _e(th3)
            )
            assert np.allclose(b, s.back[0, :2], atol=1e-12)
            assert math.remainder(th3 - (s.back[0, 2] + math.pi), 2 * math.pi) == (
                pytest.approx(0.0, abs=1e-12)
            )
            assert q2 > 0.0


def test_joint_rates_match_finite_differences():
    gait = Gait(LEANING)
    h = 1e-6
    for t in _times(gait, 20, seed=4):
        rates = gait.joint_rates(t)
        a, b = gait.joint_angles(t - h), gait.joint_angles(t + h)
        for foot in FEET:
            fd = (b[foot] - a[foot]) / (2 * h)
            assert np.allclose(fd, rates[foot], atol=1e-6 * max(1.0, np.abs(fd).max()))


def test_legs_symmetric_and_joint_range():
    gait = Gait()
    T = gait.period
    for t in np.linspace(0.0, T, 13):
        a, b = gait.joint_angles(t), gait.joint_angles(t + 0.5 * T)
        assert np.allclose(a["left"], b["right"], atol=1e-12)
    rng = gait.joint_range()
    assert set(rng) == {f"{f}.{j}" for f in FEET for j in ("hip", "knee", "ankle")}
    for t in np.linspace(0.0, T, 37):
        for foot, q in gait.joint_angles(t).items():
            for j, name in enumerate(("hip", "knee", "ankle")):
                lo, hi = rng[f"{foot}.{name}"]
                assert lo - 1e-12 <= q[j] <= hi + 1e-12
    assert rng["right.knee"][0] > math.radians(10)


def test_refuses_a_straight_knee_with_time_leg_and_pose():
    with pytest.raises(
        GaitError,
        match=r"t = \d+\.\d+ s, (left|right) leg: knee too straight, "
        r"q2 = \d+\.\d+ deg < 10 deg \(hip \(.*\) m, ankle \(.*\) m",
    ):
        Gait(STRAIGHT)
    gait = Gait(STRAIGHT, check=False)  # built unchecked, still refused
    with pytest.raises(GaitError, match="knee too straight"):
        gait.check()


def test_refuses_out_of_reach_with_the_reach():
    with pytest.raises(
        GaitError,
        match=r"out of reach \(hip .* distance 0\.\d+ m; reach "
        r"\[0\.0000, 0\.8600\] m\)",
    ):
        Gait(GaitParams(step_length=0.9))
    assert issubclass(GaitError, ParameterError)


def test_refuses_no_double_support_and_bad_keys(tmp_path):
    with pytest.raises(ParameterError, match=r"duty_factor' = 0\.5 must be > 0\.5: .* no double"):
        GaitParams(duty_factor=0.5)
    with pytest.raises(ParameterError, match=r"gait\.toml.*duty_factor' = 0\.45.*no double"):
        load_gait(overrides={"duty_factor": 0.45})
    bad = tmp_path / "g.toml"
    bad.write_text("[gait]\nstride_period = -1.0\n")
    with pytest.raises(ParameterError, match=r"g\.toml: key 'gait\.stride_period' = -1\.0 is out"):
        load_gait(bad)
    bad.write_text("[gait]\nstep = 0.4\n")
    with pytest.raises(ParameterError, match=r"unknown key 'gait\.step'"):
        load_gait(bad)


def test_packaged_defaults_are_the_dataclass_defaults():
    assert load_gait().params == GaitParams()
    assert load_gait(overrides={"step_length": 0.4}).params.step_length == 0.4


# --- normative angles -----------------------------------------------------------------------


def _csv_rows():
    with open(DEFAULT_NORMATIVE_FILE, encoding="utf-8") as fh:
        rows = [r for r in csv.reader(fh) if r and not r[0].startswith("#")]
    return rows[0], [[float(v) for v in r] for r in rows[1:]]


def test_normative_file_has_its_source_and_maps_to_the_model():
    text = DEFAULT_NORMATIVE_FILE.read_text(encoding="utf-8")
    for needle in ("opensim-models", "normal.mot", "Delp", "2007", "Licence", "CC BY 3.0"):
        assert needle in text
    head, rows = _csv_rows()
    assert head == ["percent", "pelvis_tilt", "hip_flexion", "knee_angle", "ankle_angle"]
    data = load_normative_angles()
    assert np.allclose(data["knee_angle"], [r[3] for r in rows])
    n = NormativeAngles(period=1.2)
    for pc, tilt, f, k, a in rows[:-1]:  # at the knots the spline is the data
        t = pc / 100 * 1.2
        q = n.joint_angles(t)["right"]
        assert np.allclose(q, np.radians([-f, -k, 90.0 - a]), atol=1e-12)
        th1, th2, phi = n.segment_angles(t)["right"]
        assert th2 == pytest.approx(math.radians(90.0 + tilt + f), abs=1e-12)
        assert phi == pytest.approx(math.radians(tilt + f + k + a), abs=1e-12)
        # left leg: the right one delayed by half a stride
        assert np.allclose(n.joint_angles(t + 0.6)["left"], q, atol=1e-12)


def test_normative_rates_match_finite_differences():
    n = NormativeAngles(period=1.1)
    h = 1e-6
    for t in np.random.default_rng(5).uniform(0.0, 2.2, 10):
        for order in (1, 2):
            lo, hi = n.joint_angles(t - h, order - 1), n.joint_angles(t + h, order - 1)
            got = n.joint_angles(t, order)
            for foot in FEET:
                fd = (hi[foot] - lo[foot]) / (2 * h)
                assert np.allclose(fd, got[foot], atol=1e-5 * max(1.0, np.abs(got[foot]).max()))


def test_normative_file_refusals(tmp_path):
    bad = tmp_path / "n.csv"
    bad.write_text("percent,hip\n0,1\n")
    with pytest.raises(ParameterError, match=r"n\.csv: columns \['percent', 'hip'\]"):
        load_normative_angles(bad)
    bad.write_text(
        "percent,pelvis_tilt,hip_flexion,knee_angle,ankle_angle\n0,0,0,0,0\n50,0,0,0,0\n"
    )
    with pytest.raises(ParameterError, match="percent must rise from 0 to 100"):
        load_normative_angles(bad)
    with pytest.raises(ParameterError, match="not found"):
        load_normative_angles(tmp_path / "missing.csv")
