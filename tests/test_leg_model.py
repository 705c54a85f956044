"""Tests of exodyn.leg's refusals: a singular pose (straight or fully folded knee, det J =
l1 l2 sin q2 = 0) raises the KinematicsError of the inverse kinematics from every form that
inverts J (the motion controllers included); wrong shapes and non-finite inputs; a URDF that
parses but is malformed or physically wrong (non-finite or negative mass, non-finite,
negative, indefinite or non-rigid inertia, non-finite origin) is refused with a ModelError
naming the file, the link and the value (Pinocchio's parser would accept some of them); a
scenario's ``leg`` key. The oracles of the leg's dynamics are in tests/test_leg.py."""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from exodyn.errors import KinematicsError, ModelError, NonFiniteError, ShapeError
from exodyn.leg import LEG_NAMES, SINGULAR_SIN_Q2, StanceLeg, default_urdf_path, load_leg


@pytest.fixture(scope="module", params=list(LEG_NAMES), ids=list(LEG_NAMES))
def leg(request) -> StanceLeg:
    """Each packaged leg, loaded by its name through the public entry point."""
    return load_leg(request.param)


@pytest.fixture(scope="module")
def default_leg() -> StanceLeg:
    return StanceLeg()


def _numbers_after(prefix: str, message: str) -> np.ndarray:
    m = re.search(re.escape(prefix) + r"\s*\[([^\]]*)\]", message)
    assert m is not None, message
    return np.array([float(v) for v in m.group(1).split()])


# ============================================================================ singular poses
SINGULAR_Q = [
    pytest.param(np.array([1.2, 0.0, -0.4]), id="straight knee q2=0"),
    pytest.param(np.array([1.2, 5e-7, -0.4]), id="q2=5e-7"),
    pytest.param(np.array([1.2, -5e-7, -0.4]), id="q2=-5e-7"),
    pytest.param(np.array([0.3, math.pi, 2.0]), id="fully folded q2=pi"),
]
STRAIGHT = r"straight .*knee.*singular"


@pytest.mark.parametrize("q", SINGULAR_Q)
def test_constrained_form_at_a_singular_pose_raises_the_kinematics_error(leg, q):
    """det J = l1 l2 sin q2 = 0: Eq. (3)/(7) need J^-1, so every form that inverts J raises the
    KinematicsError of the inverse kinematics (same class, same wording) naming q, instead of
    numpy's LinAlgError or a huge finite answer."""
    dq = np.array([0.1, -0.2, 0.3])
    calls = {
        "constrained_acceleration": lambda: leg.constrained_acceleration(
            q, dq, np.array([10.0, -5.0]), np.zeros(2), 0.0
        ),
        "constrained_dynamics": lambda: leg.constrained_dynamics(q, dq),
        "cartesian_dynamics": lambda: leg.cartesian_dynamics(q, dq),
        "jacobians": lambda: leg.jacobians(q, dq),
    }
    for name, call in calls.items():
        with pytest.raises(KinematicsError, match=STRAIGHT) as ei:
            call()
        assert not isinstance(ei.value, np.linalg.LinAlgError), name
        np.testing.assert_allclose(_numbers_after("q =", str(ei.value)), q, atol=1e-6)
    # the pose itself is fine: the forward kinematics and J (singular) are still defined
    J = leg.jacobian(q)
    assert abs(np.linalg.det(J)) < 1e-6
    leg.back_pose(q)


def test_singular_bound_is_the_inverse_kinematics_bound(leg):
    """Just outside the bound both the IK and Eq. (7) work; the bound is the same number."""
    assert SINGULAR_SIN_Q2 == 1e-6
    q = np.array([1.2, 2e-6, -0.4])
    ddx, _ = leg.constrained_acceleration(q, np.zeros(3), np.zeros(2), np.zeros(2), 0.0)
    assert np.all(np.isfinite(ddx))
    np.testing.assert_allclose(leg.inverse_kinematics(leg.back_pose(q)), q, atol=1e-6)


@pytest.mark.parametrize("adaptive", [True, False], ids=["C2", "C3"])
def test_motion_controller_at_a_singular_pose_raises_the_kinematics_error(leg, adaptive):
    """The ARC middle level (C2/C3) maps forces through J^-T: at a straight knee it raises the
    same KinematicsError, not LinAlgError."""
    from arc.gains import default_gains
    from arc.middle_level import ARCMotionController
    from exodyn.interface import load_interface_params

    gains = default_gains(StanceLeg(), load_interface_params("paper")).arc
    ctrl = ARCMotionController(leg, gains, 1e-3, adaptive=adaptive)
    q = np.array([1.2, 0.0, -0.4])
    with pytest.raises(KinematicsError, match=STRAIGHT):
        ctrl.step(q, np.zeros(3), leg.back_pose(q)[:2], np.zeros(2), np.zeros(2))


# ============================================================================ input checks
def test_wrong_shapes_and_non_finite_inputs_are_rejected(default_leg):
    leg = default_leg
    q, dq = np.array([1.3, 0.8, -0.7]), np.zeros(3)
    with pytest.raises(ShapeError, match=r"q must have shape \(3,\), got shape \(2,\)"):
        leg.back_pose(np.zeros(2))
    with pytest.raises(NonFiniteError, match=r"q must be finite.*nan"):
        leg.jacobian([np.nan, 0.8, -0.7])
    with pytest.raises(ShapeError, match=r"dq must have shape \(3,\)"):
        leg.joint_dynamics(q, np.zeros((3, 1)))
    with pytest.raises(ShapeError, match=r"force_xy must have shape \(2,\), got shape \(3,\)"):
        leg.constrained_acceleration(q, dq, np.zeros(2), np.zeros(3), 0.0)
    with pytest.raises(NonFiniteError, match=r"ddx_ez must be finite.*inf"):
        leg.constrained_acceleration(q, dq, np.zeros(2), np.zeros(2), math.inf)
    with pytest.raises(NonFiniteError, match=r"x_e must be finite"):
        leg.inverse_kinematics([0.0, np.inf, -1.5])


# ============================================================================ URDF validation
def _variant(tmp_path: Path, name: str, old: str, new: str) -> Path:
    text = default_urdf_path().read_text()
    assert text.count(old) == 1, old
    path = tmp_path / f"{name}.urdf"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(
    ("name", "old", "new", "problem"),
    [
        (
            "missing_joint",
            '<joint name="knee" type="revolute">',
            '<joint name="knee_joint" type="revolute">',
            r"missing joint 'knee'",
        ),
        (
            "axis_y",
            '<axis xyz="0 0 1"/>\n    <limit lower="0.02"',
            '<axis xyz="0 1 0"/>\n    <limit lower="0.02"',
            r"joint 'knee' must turn about \+z, its axis is \[0\.0, 1\.0, 0\.0\]",
        ),
        (
            "prismatic",
            '<joint name="hip" type="revolute">',
            '<joint name="hip" type="prismatic">',
            r"joint 'hip' must be revolute, it is 'prismatic'",
        ),
        (
            "negative_mass",
            '<mass value="3.5"/>',
            '<mass value="-3.5"/>',
            r"link 'thigh' has mass -3\.5 kg; allowed range \[0, inf\) kg",
        ),
        (
            "rotated_origin",
            '<origin xyz="0.43 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n    <limit lower="-2.6"',
            '<origin xyz="0.43 0 0" rpy="0 0 0.3"/>\n    <axis xyz="0 0 1"/>\n    <limit lower="-2.6"',
            r"joint 'hip' has a rotated origin",
        ),
    ],
)
def test_invalid_urdf_raises_model_error_naming_file_and_problem(tmp_path, name, old, new, problem):
    path = _variant(tmp_path, name, old, new)
    with pytest.raises(ModelError, match=re.escape(str(path)) + ": " + problem):
        StanceLeg(path)


@pytest.mark.parametrize("cut", [0.3, 0.4, 0.5, 0.6, 0.8, 0.97, "unclosed tag"])
def test_malformed_urdf_is_reported_as_malformed(tmp_path, cut):
    """A truncated file, or one with an unclosed tag, is not well-formed XML; the error must say
    so, not blame a consequence of yourdfpy's lenient re-parse (e.g. a default knee axis)."""
    text = default_urdf_path().read_text()
    if cut == "unclosed tag":
        bad = text.replace('<mass value="3.5"/>', '<mass value="3.5">')
    else:
        bad = text[: int(len(text) * cut)]
    path = tmp_path / "malformed.urdf"
    path.write_text(bad)
    with pytest.raises(ET.ParseError):
        ET.parse(path)  # the fixture really is malformed
    with pytest.raises(ModelError, match=re.escape(str(path)) + r": malformed URDF"):
        StanceLeg(path)


def test_missing_urdf_file(tmp_path):
    path = tmp_path / "nowhere.urdf"
    with pytest.raises(ModelError, match=r"URDF file not found: " + re.escape(str(path))):
        StanceLeg(path)


# ============================================================================ physical URDF numbers
THIGH_INERTIA = (
    '<inertia ixx="0.0007" ixy="0" ixz="0" iyy="0.0539291666667" iyz="0" izz="0.0539291666667"/>'
)


@pytest.mark.parametrize(
    ("name", "old", "new", "problem"),
    [
        (
            "nan_mass",
            '<mass value="3.5"/>',
            '<mass value="nan"/>',
            r"link 'thigh' has mass nan kg; a mass must be finite, allowed range \[0, inf\) kg",
        ),
        (
            "inf_mass",
            '<mass value="8.0"/>',
            '<mass value="inf"/>',
            r"link 'back' has mass inf kg; a mass must be finite",
        ),
        (
            "text_mass",
            '<mass value="3.5"/>',
            '<mass value="heavy"/>',
            r"link 'thigh' mass value = 'heavy' is not a number",
        ),
        (
            "nan_inertia",
            THIGH_INERTIA,
            THIGH_INERTIA.replace('izz="0.0539291666667"', 'izz="NaN"'),
            r"link 'thigh' has inertia izz = nan kg m\^2; an inertia must be finite",
        ),
        (
            "negative_inertia",
            THIGH_INERTIA,
            THIGH_INERTIA.replace('izz="0.0539291666667"', 'izz="-0.05"'),
            r"link 'thigh' has a negative inertia izz = -0\.05 kg m\^2",
        ),
        (
            # positive diagonal, eigenvalues 0.0539 +- 0.1: indefinite
            "indefinite_inertia",
            THIGH_INERTIA,
            THIGH_INERTIA.replace('iyz="0"', 'iyz="0.1"'),
            r"link 'thigh' has an inertia that is not positive semi-definite: principal moments "
            r"\[-0\.046\d* +0\.0007 +0\.1539\d*\] kg m\^2",
        ),
        (
            # positive definite, but Izz > Ixx + Iyy: no mass distribution has it
            "triangle_inertia",
            THIGH_INERTIA,
            THIGH_INERTIA.replace('iyy="0.0539291666667"', 'iyy="0.01"'),
            r"link 'thigh' has an inertia that breaks the triangle inequality I3 <= I1 \+ I2",
        ),
        (
            "nan_length",
            '<origin xyz="0.43 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n    <limit lower="-2.6"',
            '<origin xyz="nan 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>\n    <limit lower="-2.6"',
            r"joint 'hip' origin xyz = 'nan 0 0' m is not finite",
        ),
        (
            "inf_com",
            '<origin xyz="0.15 0 0" rpy="0 0 0"/>\n      <mass value="8.0"/>',
            '<origin xyz="inf 0 0" rpy="0 0 0"/>\n      <mass value="8.0"/>',
            r"link 'back' inertial origin xyz = 'inf 0 0' m is not finite",
        ),
    ],
)
def test_physically_wrong_urdf_raises_model_error_naming_link_and_value(
    tmp_path, name, old, new, problem
):
    path = _variant(tmp_path, name, old, new)
    with pytest.raises(ModelError, match=re.escape(str(path)) + ": " + problem):
        load_leg(path)


def test_pinocchio_alone_would_turn_a_nan_mass_into_zero(tmp_path):
    """Why the XML is read by exodyn itself: urdfdom (behind pin.buildModelFromUrdf) reports the
    NaN on stderr and builds the model with a massless thigh."""
    path = _variant(tmp_path, "nan_mass", '<mass value="3.5"/>', '<mass value="nan"/>')
    model = pin.buildModelFromUrdf(str(path))
    assert model.inertias[model.getJointId("knee")].mass == 0.0  # the thigh's body
    with pytest.raises(ModelError, match=r"link 'thigh' has mass nan kg"):
        StanceLeg(path)


def test_point_mass_and_rod_inertias_are_physical():
    """The boundary cases the packaged legs use pass the rigid-body check: a point mass (zero
    inertia) and a thin rod (I1 ~ 0, I2 = I3: the triangle inequality with equality)."""
    from exodyn.checks import inertia_problem

    assert inertia_problem(np.zeros((3, 3))) is None
    assert inertia_problem(np.diag([0.0, 0.0625, 0.0625])) is None
    assert "triangle" in inertia_problem(np.diag([0.0, 0.0625, 0.07]))
    assert "not symmetric" in inertia_problem(np.array([[1.0, 0.1, 0], [0, 1.0, 0], [0, 0, 1.0]]))


# ============================================================================ a leg named by a scenario
def _scenario(tmp_path: Path, leg_line: str) -> Path:
    path = tmp_path / "scenario.toml"
    path.write_text(
        f"{leg_line}\n[human]\noffset = [-0.0499, 1.0869]\n[posture]\noffset = [-1.759]\n"
    )
    return path


def test_scenario_leg_key_names_a_packaged_leg_or_a_file(tmp_path):
    from exodyn.leg import leg_urdf_path
    from sim.model.scenario import load_scenario
    from sim.model.setup import build_setup

    assert load_scenario("set1").leg is None  # the paper's sets: the default leg
    sc = load_scenario(_scenario(tmp_path, 'leg = "tall_leg"'))
    assert sc.leg == str(leg_urdf_path("tall_leg"))
    sub = tmp_path / "legs"
    sub.mkdir()
    (sub / "mine.urdf").write_text(leg_urdf_path("tall_leg").read_text())
    sc = load_scenario(_scenario(tmp_path, 'leg = "legs/mine.urdf"'))  # relative to the file
    assert sc.leg == str(sub / "mine.urdf")
    assert build_setup(sc).nominal_leg.urdf_path == sub / "mine.urdf"
    # an explicit leg wins over the scenario's
    assert build_setup(sc, leg="stance_leg").nominal_leg.urdf_path == default_urdf_path()
    assert build_setup("set1", leg=StanceLeg("tall_leg")).plant.leg.link_lengths == (
        0.50,
        0.48,
        0.35,
    )


@pytest.mark.parametrize(
    ("line", "problem"),
    [
        (
            "leg = 3",
            r"key 'leg': expected a non-empty text string \(a packaged leg, stance_leg, tall_leg, or a "
            r"URDF path\), got 3",
        ),
        ('leg = ""', r"key 'leg': expected a non-empty text string \(a packaged leg"),
        (
            'leg = "long_leg"',
            r"key 'leg' = 'long_leg': not a packaged leg \(stance_leg, tall_leg\) nor an existing file",
        ),
    ],
)
def test_scenario_leg_key_is_validated_naming_file_and_key(tmp_path, line, problem):
    from exodyn.errors import ParameterError
    from sim.model.scenario import load_scenario

    path = _scenario(tmp_path, line)
    with pytest.raises(ParameterError, match=re.escape(str(path)) + ": " + problem):
        load_scenario(path)


def test_a_physically_wrong_leg_named_by_a_scenario_is_refused(tmp_path):
    from sim.model.scenario import load_scenario
    from sim.model.setup import build_setup

    bad = _variant(tmp_path, "nan_mass", '<mass value="8.0"/>', '<mass value="nan"/>')
    sc = load_scenario(_scenario(tmp_path, f'leg = "{bad.name}"'))
    with pytest.raises(ModelError, match=re.escape(str(bad)) + r": link 'back' has mass nan kg"):
        build_setup(sc)


def test_pid_motion_controller_at_a_singular_pose_raises_the_kinematics_error(leg):
    """C1 (Eq. 35) maps its force through B_ea = (J^-T)[0:2, 1:3]: at a straight knee it raises
    the KinematicsError of the inverse kinematics instead of numpy's inverse of a singular J
    (which returns huge finite numbers or LinAlgError)."""
    from arc.gains import default_gains
    from arc.middle_level import PIDMotionController
    from exodyn.interface import load_interface_params

    gains = default_gains(StanceLeg(), load_interface_params("paper")).pid
    ctrl = PIDMotionController(leg, gains, 1e-3)
    q_ok = np.array([1.2, 0.8, -0.6])
    ctrl.initialise(q_ok, np.zeros(3))
    q = np.array([1.2, 0.0, -0.4])
    with pytest.raises(KinematicsError, match=STRAIGHT):
        ctrl.step(q, np.zeros(3), leg.back_pose(q)[:2], np.zeros(2), np.zeros(2))
