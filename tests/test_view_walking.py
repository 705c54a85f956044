"""Tests of the view of a family drawn from its own URDF (exodyn.family.UrdfScene,
sim/view/urdf_scene.py) on the walking family: the renderer's kinematics against
exodyn.walking.WalkingModel (an independent Pinocchio model and its frame_pose), the markers
at their signals, the arrows' tips at anchor + scale * force, the HTML replay's scene and
animation, and that sim/view names no family.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from view_helpers import animation_of

from exodyn.errors import ParameterError
from exodyn.family import Arrow, LinkStyle, UrdfScene, family_names
from exodyn.walking.family import WALKING
from exodyn.walking.model import FRAMES, WalkingModel, walking_urdf_path
from exodyn.walking.scene import GROUND_FORCE_SCALE, STRAP_FORCE_SCALE, walking_configuration
from sim import view
from sim.results.result import SimulationResult
from sim.view.urdf_scene import UrdfModelScene

ROOT = Path(__file__).resolve().parents[1]
P = "/meshcat/exodyn/"
# a walking posture (the `walk` scenario's first sample): back pose, left and right leg
Q0 = np.array([-0.27005, 1.151366, -1.670796, -0.227806, 0.762056, 0.936546])
Q0 = np.concatenate([Q0, [-0.739370, 0.538213, 1.671953]])


def walking_result(n: int = 41, dt: float = 1e-3, **changes) -> SimulationResult:
    """A walking run made by hand: the back moving forward at 1 m/s and turning, the joints
    swinging; forces of a few hundred N (ground) and tens of N (straps), the right foot off
    the ground for the second half."""
    t = np.arange(n) * dt
    s = np.sin(2 * np.pi * 5 * t)
    q = np.tile(Q0, (n, 1))
    q[:, 0] += t  # 1 m/s
    q[:, 1] += 0.02 * s
    q[:, 2] += 0.3 * s  # the back turns by up to 0.3 rad
    q[:, 3:] += 0.2 * s[:, None]
    s = s[:, None]
    grf_left = np.column_stack([300 + 100 * s[:, 0], 40 * np.cos(7 * t)])
    grf_right = np.column_stack([200 - 50 * s[:, 0], -30 + 0 * t])
    grf_right[n // 2 :] = 0.0
    signals = {
        "t": t,
        "q": q,
        "u": np.zeros((n, 4)),
        "mode": np.where(t < t[n // 2], 0.0, 1.0),
        "F_back": np.column_stack([20 * np.cos(3 * t), -10 + 5 * s[:, 0]]),
        "F_foot_left": np.column_stack([5 + 0 * t, 3 * s[:, 0]]),
        "F_foot_right": np.column_stack([-8 + 0 * t, 2 + s[:, 0]]),
        "grf_left": grf_left,
        "grf_right": grf_right,
        "x_h_back": q[:, :2] + 0.01,
        "x_h_foot_left": q[:, :2] + [0.1, -0.9],
        "x_h_foot_right": q[:, :2] + [-0.2, -0.95],
    }
    signals.update(changes)
    return SimulationResult(
        signals=signals,
        scenario={"name": "synthetic walk", "family": "walking"},
        parameters={"family": "walking", "plant": {"urdf": str(walking_urdf_path())}},
        controller="walk-pd",
        backend="python",
    )


@pytest.fixture(scope="module")
def result() -> SimulationResult:
    return walking_result()


@pytest.fixture(scope="module")
def run(result) -> view.run.Run:
    return view.run.Run(result)


@pytest.fixture(scope="module")
def model() -> WalkingModel:
    return WalkingModel()


def pose_2d(T: np.ndarray) -> np.ndarray:
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


def same_angle(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2 * math.pi))


def test_configuration_is_the_walking_models(result, model):
    """q_pin = [x, y, cos th, sin th, joints] (WalkingModel.configuration), row by row."""
    Q = WALKING.urdf_scene.configuration(result.signals)
    assert Q.shape == (len(result["t"]), model.nq)
    for k in range(0, len(Q), 7):
        qk = result["q"][k]
        np.testing.assert_allclose(Q[k], model.configuration(qk[:3], qk[3:]), atol=0, rtol=0)
    with pytest.raises(ParameterError, match=r"shape \(N, 9\)"):
        walking_configuration({"q": np.zeros((3, 8))})


def test_drawn_frames_are_the_walking_models(result, run, model):
    """The renderer's placements (its own Pinocchio model, built from the recorded URDF) equal
    WalkingModel.frame_pose at every sample: the frames, and the drawn joint nodes moved by
    the followed x."""
    scene = run.scene
    assert isinstance(scene, UrdfModelScene) and scene.model.nq == 10
    worst = 0.0
    for k, tk in enumerate(result["t"]):
        qk = result["q"][k]
        q_pin = model.configuration(qk[:3], qk[3:])
        frame = run.sample(float(tk))
        world = frame.poses["world"]
        np.testing.assert_allclose(world[:3, 3], [-qk[0], 0.0, 0.0], atol=1e-15)
        for name in FRAMES:
            expected = model.frame_pose(q_pin, name)
            got = pose_2d(scene.frame_placement(name))
            worst = max(worst, *np.abs(got[:2] - expected[:2]), same_angle(got[2], expected[2]))
        # what is drawn: each joint node (under the node "world", which slides by -x_b)
        for joint, frame_name in (
            ("left_ankle", "left_ankle"),
            ("right_ankle", "right_ankle"),
            ("left_hip", "hip"),
        ):
            drawn = frame.poses[f"world/model/{joint}"]
            expected = model.frame_pose(q_pin, frame_name)
            assert np.abs(drawn[:2, 3] - expected[:2]).max() < 1e-12
        root = frame.poses["world/model/root_joint"]
        np.testing.assert_allclose(pose_2d(root)[:2], qk[:2], atol=1e-12)
        assert same_angle(pose_2d(root)[2], qk[2]) < 1e-12
    assert worst < 1e-12, worst


def test_sole_visual_sits_on_the_sole_frame(run, result, model):
    """The foot box (URDF: 0.22 x 0.08, centre (0.06, -0.04) in the ankle frame) has its
    bottom edge on the sole frame: its lowest corners lie on the line through the sole frame
    along its x axis."""
    scene = run.scene
    qk = result["q"][10]
    scene.forward_kinematics(model.configuration(qk[:3], qk[3:]))
    g = next(g for g in scene.visual.geometryObjects if g.name.startswith("left_foot"))
    M = scene.data.oMi[g.parentJoint] * g.placement
    sole = model.frame_pose(model.configuration(qk[:3], qk[3:]), "left_sole")
    normal = np.array([-math.sin(sole[2]), math.cos(sole[2])])
    half = np.asarray(g.geometry.halfSide)
    for sx in (-1, 1):
        corner = M.act(np.array([sx * half[0], -half[1], 0.0]))[:2]
        assert abs(float(np.dot(corner - sole[:2], normal))) < 1e-12


def test_markers_are_at_their_signals(result, run):
    for k in (0, 13, 40):
        frame = run.sample(float(result["t"][k]))
        for name in ("x_h_back", "x_h_foot_left", "x_h_foot_right"):
            T = frame.poses[f"world/markers/{name}"]
            np.testing.assert_allclose(T[:2, 3], result[name][k], atol=1e-15)
            assert T[2, 3] == run.scene.z_front


def arrow_tip(frame, name: str, head: float) -> np.ndarray:
    """The drawn tip: the arrow's origin, then its head's offset and scaled length."""
    T = frame.poses[f"world/arrows/{name}"] @ frame.poses[f"world/arrows/{name}/head"]
    k = frame.scales[f"world/arrows/{name}/head"][1]
    return (T @ np.array([0.0, head * k, 0.0, 1.0]))[:2]


def test_arrow_tips_are_anchor_plus_scale_times_force(result, run, model):
    head = run.scene.arrow_head
    cases = {
        "grf_left": ("left_sole", lambda k: result["grf_left"][k][::-1], GROUND_FORCE_SCALE),
        "grf_right": ("right_sole", lambda k: result["grf_right"][k][::-1], GROUND_FORCE_SCALE),
        "F_back": ("back_contact", lambda k: result["F_back"][k], STRAP_FORCE_SCALE),
        "F_foot_left": ("left_ankle", lambda k: result["F_foot_left"][k], STRAP_FORCE_SCALE),
        "F_foot_right": ("right_ankle", lambda k: result["F_foot_right"][k], STRAP_FORCE_SCALE),
    }
    worst = 0.0
    for k, tk in enumerate(result["t"]):
        qk = result["q"][k]
        q_pin = model.configuration(qk[:3], qk[3:])
        frame = run.sample(float(tk))
        for name, (frame_name, force, scale) in cases.items():
            anchor = model.frame_pose(q_pin, frame_name)[:2]
            tip = arrow_tip(frame, name, head)
            expected = anchor + scale * force(k)
            worst = max(worst, float(np.abs(tip - expected).max()))
            assert frame.poses[f"world/arrows/{name}"][2, 3] == run.scene.z_front
    # float64 throughout; the zero-force arrow (right foot in the air) has a 1e-9 m stub
    assert worst < 1e-9, worst
    air = run.sample(float(result["t"][-1]))
    assert air.scales["world/arrows/grf_right/head"][1] <= 1e-9  # hidden
    assert air.scales["world/arrows/grf_right/shaft"][1] <= 1e-9


def test_an_arrow_zero_throughout_is_not_drawn(tmp_path):
    n = 11
    r = walking_result(n, F_foot_right=np.zeros((n, 2)))
    run = view.run.Run(r)
    assert [a.name for a in run.scene.arrows] == ["grf_left", "grf_right", "F_back", "F_foot_left"]
    commands = view.decode_html_commands(view.write_html(r, tmp_path / "w.html").read_text())
    paths = {c["path"] for c in commands if c["type"] == "set_object"}
    assert P + "world/arrows/F_foot_left/shaft/body" in paths
    assert not any("F_foot_right" in p for p in paths)


def test_html_replay_holds_the_model_and_its_animation(result, run, tmp_path):
    path = view.write_html(result, tmp_path / "walk.html")
    text = path.read_text(encoding="utf-8")
    commands = view.decode_html_commands(text)
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    visuals = {p for p in objects if p.startswith(P + "world/model/")}
    assert len(visuals) == 8  # back, payload, 2 thighs, 2 shanks, 2 feet (the URDF's boxes)
    for joint in ("root_joint", "left_hip", "left_knee", "left_ankle", "right_ankle"):
        assert any(p.startswith(f"{P}world/model/{joint}/") for p in visuals), joint
    assert P + "world/ground" in objects
    assert {P + f"world/markers/{m}" for m in ("x_h_back", "x_h_foot_left")} <= objects
    # the left leg in front of the right one, the right one darker (LinkStyle)
    by_path = {c["path"]: c for c in commands if c["type"] == "set_object"}
    left = by_path[next(p for p in visuals if "/left_knee/" in p)]
    right = by_path[next(p for p in visuals if "/right_knee/" in p)]
    assert left["object"]["materials"][0]["color"] > right["object"]["materials"][0]["color"]
    transforms = {c["path"]: c["matrix"] for c in commands if c["type"] == "set_transform"}
    z = {p: np.asarray(transforms[p]).reshape(4, 4).T[2, 3] for p in (left["path"], right["path"])}
    assert z[left["path"]] == pytest.approx(0.09) and z[right["path"]] == pytest.approx(-0.09)
    # the animation: the world slides by -x_back, the back marker follows its signal
    anim = animation_of(commands)
    t0 = float(result["t"][0])
    for time, value in anim[P + "world"][".position"]:
        x_b = np.interp(t0 + time, result["t"], result["q"][:, 0])
        assert value[0] == pytest.approx(-x_b, abs=1e-6)  # float32
    for time, value in anim[P + "world/markers/x_h_back"][".position"]:
        x = np.interp(t0 + time, result["t"], result["x_h_back"][:, 0])
        assert value[0] == pytest.approx(x, abs=1e-6)
    # the legend names the arrow scales
    assert "10 cm = 200 N" in text and "10 cm = 50 N" in text
    # the ground spans the walk, beyond the view's width on both sides
    lo, hi = run.scene.ground_span
    q = result["q"][:, 0]
    assert lo < q.min() + run.center[0] - run.half_width
    assert hi > q.max() + run.center[0] + run.half_width


def test_a_diverged_run_is_drawn_up_to_the_first_nan(tmp_path):
    q = walking_result()["q"].copy()
    q[25:, 4] = np.nan
    run = view.run.Run(walking_result(q=q))
    assert run.truncated and run.t_end == pytest.approx(0.024) and run.cut_signal == "q"
    with pytest.raises(ParameterError, match="first sample of q is not finite"):
        view.run.Run(walking_result(q=np.full_like(q, np.nan)))


def test_the_recorded_urdf_and_its_fallback(tmp_path):
    scene = WALKING.urdf_scene
    assert scene.urdf({"plant": {"urdf": str(walking_urdf_path())}}) == str(walking_urdf_path())
    moved = {"plant": {"urdf": str(tmp_path / "elsewhere.urdf")}}
    assert scene.urdf(moved) == str(walking_urdf_path())  # recorded on another machine
    assert scene.urdf({}) == str(walking_urdf_path())


def test_scene_definitions_are_checked():
    with pytest.raises(ParameterError, match="root must be one of"):
        UrdfScene(urdf=str, configuration=np.asarray, needs=("q",), root="floating")
    with pytest.raises(ParameterError, match="must name the signals it needs"):
        Arrow("a", "hip", lambda s: s["x"], 1e-3)
    with pytest.raises(ParameterError, match="scale must be > 0"):
        Arrow("a", "hip", "F", 0.0)
    with pytest.raises(ParameterError, match="shade must be in"):
        LinkStyle("left_", shade=1.5)


def test_sim_view_names_no_family():
    """The view is generic: no family's name nor a walking signal appears in sim/view."""
    words = [name for name in family_names() if name != "stance"]
    words += ["walking", "grf", "x_h_back", "F_foot", "sole"]
    assert "walking" in words
    for path in sorted((ROOT / "sim" / "view").glob("*.py")):
        text = path.read_text(encoding="utf-8").lower()
        for word in words:
            pattern = rf"\b{re.escape(word.lower())}"
            assert not re.search(pattern, text), f"{path.name} names {word!r}"


def test_a_fixed_root_scene_on_the_stance_leg():
    """The renderer is generic: a fixed-root UrdfScene on the stance leg's URDF places the back
    contact where exodyn.StanceLeg.back_pose puts it, does not follow, and has no ground."""
    from exodyn.leg import CONTACT_FRAME, default_urdf_path, load_leg

    leg = load_leg()
    spec = UrdfScene(
        urdf=lambda parameters: str(default_urdf_path()),
        configuration=lambda s: np.asarray(s["q"]),
        needs=("q",),
        root="fixed",
        arrows=(Arrow("F_hm", CONTACT_FRAME, "F_hm", 1e-2),),
    )
    scene = UrdfModelScene(spec, default_urdf_path(), "test")
    rng = np.random.default_rng(3)
    for q in rng.uniform([0.2, 0.02, -2.6], [2.9, 2.6, 1.2], size=(20, 3)):
        frame = scene.frame(q, forces={"F_hm": np.array([3.0, -4.0])})
        np.testing.assert_allclose(frame.poses["world"], np.eye(4), atol=0)
        x_e = leg.back_pose(q)
        contact = pose_2d(scene.frame_placement(CONTACT_FRAME))
        assert np.abs(contact[:2] - x_e[:2]).max() < 1e-12
        tip = arrow_tip(frame, "F_hm", scene.arrow_head)
        np.testing.assert_allclose(tip, x_e[:2] + 1e-2 * np.array([3.0, -4.0]), atol=1e-12)
    assert not scene.following and "ground" not in " ".join(scene.legend())


def test_live_view_of_a_walking_run(result, capsys):
    """The live player draws the same scene into a loopback Meshcat server: the model's
    visuals, the ground, and the last frame's pose of the sliding world (-x_b at t_end)."""
    import base64

    import umsgpack

    vis = view.start_server()
    try:
        view.view_live(result, speed=1.0, vis=vis, replay=False)
        html = vis.static_html()
    finally:
        view.close_server(vis)
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    commands = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert len({p for p in objects if p.startswith(P + "world/model/")}) == 8
    assert P + "world/ground" in objects
    world = [
        c["matrix"] for c in commands if c["type"] == "set_transform" and c["path"] == P + "world"
    ]
    assert world and world[-1][12] == pytest.approx(-result["q"][-1, 0], abs=1e-6)
    assert "10 cm = 200 N" in capsys.readouterr().out
