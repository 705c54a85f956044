"""Tests of sim.view: the drawn geometry, the HTML replay (its embedded animation, a real browser
rendering it offline) and the live Meshcat scene (a loopback server, its scene tree, shutdown).

The browser tests need Chromium (Debian: ``apt-get install -y chromium``) and are skipped, with
the reason, where it is absent. Set ``EXODYN_VIEW_ARTIFACTS=<folder>`` to keep the screenshot.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from view_helpers import AMPLITUDE, Q0, P, animation_of, synthetic_result  # noqa: F401

from exodyn import Cylinder, load_hydraulic_params
from exodyn.errors import ParameterError
from sim import view
from sim.results.result import SimulationResult


@pytest.fixture(scope="module")
def result() -> SimulationResult:
    return synthetic_result()


@pytest.fixture(scope="module")
def html_file(result, tmp_path_factory) -> Path:
    return view.write_html(result, tmp_path_factory.mktemp("view") / "replay.html")


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------


def test_mount_distance_is_the_cylinder_length():
    """The drawn mount-to-mount distance equals Cylinder.length(q) over the joint ranges."""
    scene = view.LegScene()
    h = load_hydraulic_params()
    cylinders = {"knee": Cylinder(h.knee, h), "hip": Cylinder(h.hip, h)}
    rng = np.random.default_rng(1)
    lo, hi = np.array([0.2, 0.02, -2.6]), np.array([2.9, 2.6, 1.2])  # URDF joint limits
    for q in rng.uniform(lo, hi, size=(300, 3)):
        mounts = scene.mount_points(q)
        frame = scene.frame(q)
        for name, index in (("knee", 1), ("hip", 2)):
            a, b = mounts[name]
            expected = cylinders[name].length(q[index])
            assert np.linalg.norm(a - b) == pytest.approx(expected, abs=1e-12)
            # what is drawn: the barrel's origin at b, the rod's at a, both pointing at the other
            barrel = frame.poses[f"cylinders/{name}/barrel"]
            rod = frame.poses[f"cylinders/{name}/rod"]
            assert np.linalg.norm(barrel[:3, 3] - rod[:3, 3]) == pytest.approx(expected, abs=1e-12)
            axis = (a - b) / expected
            np.testing.assert_allclose(barrel[:3, 1], axis, atol=1e-12)
            np.testing.assert_allclose(rod[:3, 1], -axis, atol=1e-12)
            # rigid transforms (rotation part orthonormal, det +1)
            np.testing.assert_allclose(barrel[:3, :3].T @ barrel[:3, :3], np.eye(3), atol=1e-12)
            assert np.linalg.det(barrel[:3, :3]) == pytest.approx(1.0)


def test_mounts_are_fixed_to_their_links():
    """The b mount is b from the joint on the link below it, the a mount a from the joint."""
    scene = view.LegScene()
    h = load_hydraulic_params()
    for q in (Q0, Q0 + 0.3, np.array([1.0, 2.0, -1.0])):
        scene.forward_kinematics(q)
        joints = {n: scene.data.oMi[scene.model.getJointId(n)].translation for n in ("knee", "hip")}
        below = {"knee": scene.data.oMi[1].translation, "hip": joints["knee"]}
        for name, (a, b) in scene.mount_points(q).items():
            mount = getattr(h, name)
            j = joints[name]
            assert np.linalg.norm((a - j)[:2]) == pytest.approx(mount.a, abs=1e-12)
            assert np.linalg.norm((b - j)[:2]) == pytest.approx(mount.b, abs=1e-12)
            # b lies on the segment from the joint to the joint below (the link's axis)
            u, v = (b - j)[:2], (below[name] - j)[:2]
            assert abs(u[0] * v[1] - u[1] * v[0]) < 1e-12 and float(u @ v) > 0


def test_rod_slides_with_the_piston():
    """The rod (fixed to the a mount) ends at the piston, x_L + clearance from the barrel's
    closed end, inside the barrel over the whole stroke."""
    scene = view.LegScene()
    h = load_hydraulic_params()
    for name, index in (("knee", 1), ("hip", 2)):
        c = scene.cylinders[name]
        cyl = Cylinder(getattr(h, name), h)
        mid = getattr(h, name).q_mid
        clearances = []
        for dq in np.linspace(-0.6, 0.6, 41):
            q = Q0.copy()
            q[index] = mid + dq
            x_L = cyl.piston_position(q[index])
            if not 0.0 <= x_L <= h.stroke:
                continue
            a, b = scene.mount_points(q)[name]
            axis = (b - a) / np.linalg.norm(b - a)
            piston = a + c.rod_length * axis
            depth = np.linalg.norm(piston - b)  # from the barrel's closed end at b
            assert 0.0 < depth < c.barrel_length
            clearances.append(depth - x_L)
        assert len(clearances) > 10
        np.testing.assert_allclose(clearances, clearances[0], atol=1e-12)


def test_scales_are_chosen_from_the_peaks():
    scene = view.LegScene(force_peak=1.35e-4, torque_peak=5.0)
    # the peak is drawn at most _ARROW_PEAK long, with a 1-2-5 reference
    assert scene.force_reference == pytest.approx(1e-4)
    assert 1.35e-4 * scene.force_scale <= view.scene._ARROW_PEAK
    assert scene.torque_reference == pytest.approx(5.0)
    assert any("10 cm = 0.0001 N" in line for line in scene.legend())
    blank = view.LegScene()
    assert blank.force_scale == 0.0 and "not drawn" in " ".join(blank.legend())


# ---------------------------------------------------------------------------------------------
# HTML replay: content
# ---------------------------------------------------------------------------------------------


def test_html_holds_the_scene_and_its_animation(result, html_file):
    commands = view.decode_html_commands(html_file.read_text(encoding="utf-8"))
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    for path in (
        "leg/universe/foot_0",
        "leg/ankle/shank_0",
        "leg/knee/thigh_0",
        "leg/hip/back_0",
        "leg/hip/payload_0",
        "cylinders/knee/barrel/body",
        "cylinders/knee/rod/body",
        "cylinders/hip/barrel/body",
        "cylinders/hip/rod/piston",
        "human_target",
        "force/shaft/body",
        "force/head/cone",
        "torque/bar/box",
    ):
        assert P + path in objects, path
    # the leg's boxes have the URDF's sizes
    shank = next(c for c in commands if c["path"] == P + "leg/ankle/shank_0" and "object" in c)
    box = shank["object"]["geometries"][0]
    assert (box["type"], box["width"], box["height"]) == (
        "BoxGeometry",
        pytest.approx(0.43),
        pytest.approx(0.04),
    )

    anim = animation_of(commands)
    t, q = result["t"], result["q"]
    frames = np.arange(0.0, t[-1] + 1e-9, 1.0 / view.HTML_FPS)
    for path in (
        "leg/ankle",
        "leg/knee",
        "leg/hip",
        "cylinders/knee/barrel",
        "cylinders/knee/rod",
        "cylinders/hip/barrel",
        "cylinders/hip/rod",
        "human_target",
        "force",
    ):
        tracks = anim[P + path]
        assert set(tracks) == {".position", ".quaternion"}, path
        assert len(tracks[".position"]) == len(frames), path
    for path in ("force/shaft", "force/head", "torque/bar"):
        assert len(anim[P + path][".scale"]) == len(frames), path

    # every frame is the run at its time: joint frames rotate by q1, q1 + q2, q1 + q2 + q3 ...
    h = load_hydraulic_params()
    cylinders = {"knee": (Cylinder(h.knee, h), 1), "hip": (Cylinder(h.hip, h), 2)}
    scene = view.LegScene(force_peak=float(np.max(np.hypot(*result["F_hm"].T))))
    for k, tk in enumerate(frames):
        qk = np.array([np.interp(tk, t, q[:, i]) for i in range(3)])
        for j, path in enumerate(("leg/ankle", "leg/knee", "leg/hip")):
            time_k, (x, y, z, w) = anim[P + path][".quaternion"][k]
            assert time_k == pytest.approx(tk)
            angle = 2.0 * math.atan2(z, w)
            assert math.remainder(angle - qk[: j + 1].sum(), 2 * math.pi) == pytest.approx(
                0, abs=1e-6
            )
            assert abs(x) + abs(y) < 1e-6
        for name, (cyl, i) in cylinders.items():
            barrel = np.array(anim[P + f"cylinders/{name}/barrel"][".position"][k][1])
            rod = np.array(anim[P + f"cylinders/{name}/rod"][".position"][k][1])
            assert np.linalg.norm(barrel - rod) == pytest.approx(cyl.length(qk[i]), abs=2e-6)
        # the arrow is |F_hm| long (shaft + head), at the scale of the legend
        F = np.array([np.interp(tk, t, result["F_hm"][:, i]) for i in range(2)])
        shaft = anim[P + "force/shaft"][".scale"][k][1][1]
        head = anim[P + "force/head"][".scale"][k][1][1] * scene._arrow_head
        assert shaft + head == pytest.approx(
            np.linalg.norm(F) * scene.force_scale, rel=1e-4, abs=1e-8
        )
        tau = np.interp(tk, t, result["tau_ez"])
        assert anim[P + "torque/bar"][".scale"][k][1][1] == pytest.approx(tau * 0.1 / 5.0, abs=1e-6)


def test_html_shows_time_and_scales(html_file):
    text = html_file.read_text(encoding="utf-8")
    scene = json.loads(
        re.search(
            r'<script id="exodyn-scene" type="application/json">(.*?)</script>', text, re.S
        ).group(1)
    )
    assert scene["t0"] == 0.0 and scene["t_end"] == pytest.approx(0.4)
    legend = " ".join(scene["legend"])
    assert "F_hm, 10 cm = 5e-05 N (peak 0.0001 N)" in legend  # peak 1e-4 N: arrow 20 cm
    assert "tau_ez, 10 cm = 5 N m" in legend
    assert 'id="exodyn-time"' in text


def test_html_needs_no_network_static(html_file):
    """No external resource: no src/href to a URL, no <link>, and the only URL strings in the
    page are XML namespace names (never fetched); the page never connects to a server."""
    text = html_file.read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|wss?:|//)""", text, re.I)
    assert "<link" not in text.lower()
    assert re.search(r"<script[^>]*\ssrc=", text, re.I) is None
    urls = set(re.findall(r"""(?:https?|wss?)://[^\s"'<>`)\\]+""", text))
    # namespace names, and the template of Viewer.connect()'s websocket, which is never called
    allowed = {"ws://${location.host}"}
    assert all(u.startswith("http://www.w3.org/") or u in allowed for u in urls), urls
    own_script = text.split("<script>")[-1]
    assert "fetch(" not in own_script and ".connect(" not in own_script


def test_html_of_a_20_s_run_is_small(tmp_path):
    path = view.write_html(synthetic_result(duration=20.0), tmp_path / "long.html")
    size = path.stat().st_size
    print(f"HTML replay of a 20 s run at {view.HTML_FPS:g} fps: {size / 1e6:.2f} MB")
    assert size < 3e6


def test_diverged_run_is_drawn_up_to_the_first_nan(tmp_path):
    good = synthetic_result(duration=0.2)
    signals = {k: np.array(v, dtype=float) for k, v in good.signals.items()}
    signals["q"][150:] = np.nan
    signals["F_hm"][120:] = np.inf
    bad = SimulationResult(
        signals=signals,
        parameters=good.parameters,
        controller="c",
        backend="python",
        meta={"status": "diverged"},
    )
    text = view.write_html(bad, tmp_path / "diverged.html").read_text(encoding="utf-8")
    anim = animation_of(view.decode_html_commands(text))
    times = [k[0] for k in anim[P + "leg/ankle"][".quaternion"]]
    assert times[-1] == pytest.approx(0.149)
    assert "not finite after t = 0.149" in text


def test_bad_inputs(tmp_path, result):
    with pytest.raises(ParameterError, match="speed"):
        view.view_live(result, speed=0.0)
    with pytest.raises(ParameterError, match="fps"):
        view.write_html(result, tmp_path / "x.html", fps=-1)
    no_q = SimulationResult(
        signals={k: v for k, v in result.signals.items() if k != "q"}, controller="c", backend="b"
    )
    with pytest.raises(ParameterError, match="joint angles 'q'"):
        view.write_html(no_q, tmp_path / "x.html")
    with pytest.raises(ParameterError, match="SimulationResult"):
        view.write_html(42, tmp_path / "x.html")


def test_view_result(tmp_path, result, capsys):
    folder = result.save(tmp_path / "run")
    path = view.view_result(folder, html=tmp_path / "out" / "replay.html")
    assert path == tmp_path / "out" / "replay.html" and path.stat().st_size > 8e5
    assert "replay written to" in capsys.readouterr().out
    inline = view.view_result(result)
    page = inline._repr_html_()
    assert page.startswith("<div") and "<iframe srcdoc=" in page and "&quot;" in page
    assert "exodyn replay" in repr(inline)


# ---------------------------------------------------------------------------------------------
# HTML replay: a real browser (headless Chromium), offline
# ---------------------------------------------------------------------------------------------

CHROMIUM = (
    shutil.which("chromium")
    or shutil.which("chromium-browser")
    or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
)
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None,
    reason="Chromium not installed (Debian: apt-get install -y chromium); CI installs it",
)
# WebGL without a GPU: SwiftShader, spelled as each Chromium version wants it
GL_FLAGS = (
    ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"],
    ["--use-gl=swiftshader"],
    ["--enable-unsafe-swiftshader"],
    [],
)


def chromium_screenshot(
    url: str, png: Path, tmp: Path, gl: list[str], net_log: Path | None = None
) -> None:
    args = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp / 'profile'}",
        f"--screenshot={png}",
        "--window-size=800,600",
        "--virtual-time-budget=3000",
        "--hide-scrollbars",
        *gl,
    ]
    if net_log is not None:
        args.append(f"--log-net-log={net_log}")
    args.append(url)
    shutil.rmtree(tmp / "profile", ignore_errors=True)
    proc = subprocess.run(
        args, capture_output=True, text=True, timeout=180, stdin=subprocess.DEVNULL
    )
    assert png.is_file(), (
        f"chromium wrote no screenshot (exit {proc.returncode}):\n{proc.stderr[-3000:]}"
    )


def leg_pixels(png: Path) -> dict[str, int]:
    """Pixel counts of the leg's colours in the central part of a screenshot."""
    from PIL import Image

    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    h, w, _ = rgb.shape
    background = rgb[h - 3, 3]  # bottom-left corner: the page behind the transparent canvas
    central = rgb[h // 8 :, w // 4 : 3 * w // 4]
    r, g, b = central[..., 0], central[..., 1], central[..., 2]
    return {
        "background_is_white": int(np.all(background >= 250)),
        "non_background": int(np.sum(np.max(np.abs(central - background), axis=-1) > 40)),
        "orange_payload": int(np.sum((r > 170) & (g > 90) & (g < 190) & (b < 110))),
        "blue_back": int(np.sum((b > 120) & (b > r + 60) & (b > g + 20))),
        "dark_foot_and_pins": int(np.sum((r < 110) & (g < 110) & (b < 120))),
    }


def page_requests(net_log: Path) -> list[str]:
    """URLs that the page (not the browser itself) asked the network for, from Chromium's
    net log: requests with an initiator; the browser's own (update checks ...) have
    'not an origin'."""
    log = json.loads(net_log.read_text(encoding="utf-8"))
    names = {v: k for k, v in log["constants"]["logEventTypes"].items()}
    out = []
    for event in log["events"]:
        params = event.get("params", {})
        if names.get(event["type"]) == "URL_REQUEST_START_JOB" and "url" in params:
            if params.get("initiator") != "not an origin":
                out.append(params["url"])
    return out


@needs_chromium
def test_chromium_renders_the_leg_offline(html_file, tmp_path):
    png = tmp_path / "replay.png"
    net_log = tmp_path / "net.json"
    counts = {}
    for gl in GL_FLAGS:
        chromium_screenshot(html_file.as_uri(), png, tmp_path, gl, net_log)
        counts = leg_pixels(png)
        if counts["orange_payload"] > 300:
            break
    keep = os.environ.get("EXODYN_VIEW_ARTIFACTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(png, Path(keep) / "replay.png")
    print(f"screenshot {png}: {counts} (flags {gl})")
    assert counts["background_is_white"], counts
    assert counts["orange_payload"] > 300, f"no payload box drawn (WebGL?): {counts}"
    assert counts["blue_back"] > 150, counts
    assert counts["dark_foot_and_pins"] > 300, counts
    assert counts["non_background"] > 5000, counts
    requests = [u for u in page_requests(net_log) if not u.startswith(("data:", "file:", "blob:"))]
    assert requests == [], f"the replay asked the network for {requests}"


@needs_chromium
def test_net_log_check_sees_page_requests(tmp_path):
    """The check above is not vacuous: a page that loads from the network is caught."""
    page = tmp_path / "online.html"
    page.write_text(
        '<!DOCTYPE html><html><body><img src="http://example.invalid/x.png">'
        '<script>fetch("https://example.invalid/d.json").catch(function () {});</script>'
        "</body></html>",
        encoding="utf-8",
    )
    net_log = tmp_path / "net.json"
    chromium_screenshot(page.as_uri(), tmp_path / "online.png", tmp_path, [], net_log)
    requests = page_requests(net_log)
    assert "http://example.invalid/x.png" in requests
    assert "https://example.invalid/d.json" in requests
    # and a blank page has no leg
    counts = leg_pixels(tmp_path / "online.png")
    assert counts["orange_payload"] == 0 and counts["blue_back"] == 0


# ------------------------------------------------------------------ a family without a URDF
@pytest.fixture(scope="module")
def cylinder_result() -> SimulationResult:
    from sim.api import simulate

    return simulate("cylinder_mass", duration=0.5, backend="python")


def test_primitive_scene_follows_the_logged_signal(cylinder_result):
    """The cylinder_mass scene (exodyn.family.SceneBody): the mass and the rod move with x_p,
    the spring spans from the wall to the mass's face, the rod stays in the barrel."""
    from exodyn.cylinder_mass import CYLINDER_MASS

    run = view.run.Run(cylinder_result)
    bodies = {b.name: b for b in CYLINDER_MASS.scene}
    mass, spring, rod, barrel, wall = (
        bodies[k] for k in ("mass", "spring", "rod", "barrel", "wall")
    )
    t, x_p = cylinder_result["t"], cylinder_result["x_p"]
    assert run.t_end == t[-1] and not run.truncated
    for k in range(0, len(t), 37):
        frame = run.sample(float(t[k]))
        m = frame.poses["bodies/mass"][:3, 3]
        assert m[0] == pytest.approx(mass.origin[0] + x_p[k], abs=1e-15)
        spring_pose = frame.poses["bodies/spring"][:3, 3]
        length = spring.size[0] * frame.scales["bodies/spring"][0]
        assert spring_pose[0] - length / 2 == pytest.approx(wall.origin[0] + wall.size[0] / 2)
        assert spring_pose[0] + length / 2 == pytest.approx(m[0] - mass.size[0] / 2, abs=1e-12)
        r = frame.poses["bodies/rod"][:3, 3]
        assert r[0] - rod.size[0] / 2 == pytest.approx(m[0] + mass.size[0] / 2, abs=1e-12)
        assert barrel.origin[0] - barrel.size[0] / 2 < r[0] + rod.size[0] / 2
        assert r[0] + rod.size[0] / 2 < barrel.origin[0] + barrel.size[0] / 2
    assert any("moves with x_p" in line for line in run.scene.legend())


def test_primitive_scene_html_replay(cylinder_result, tmp_path):
    path = view.write_html(cylinder_result, tmp_path / "cm.html")
    commands = decode(path.read_text())
    objects = [c["path"] for c in commands if c["type"] == "set_object"]
    assert sorted(objects) == sorted(
        f"/meshcat/exodyn/bodies/{b}" for b in ("wall", "spring", "mass", "rod", "barrel")
    )
    anim = [c for c in commands if c["type"] == "set_animation"]
    assert len(anim) == 1
    # a diverged run is drawn up to its first non-finite sample
    signals = dict(cylinder_result.signals)
    x_p = signals["x_p"].copy()
    x_p[300:] = np.nan
    signals["x_p"] = x_p
    bad = SimulationResult(
        signals=signals,
        scenario=cylinder_result.scenario,
        parameters=cylinder_result.parameters,
        controller=cylinder_result.controller,
        backend="python",
        meta={**cylinder_result.meta, "status": "diverged"},
    )
    run = view.run.Run(bad)
    assert run.truncated and run.t_end == pytest.approx(cylinder_result["t"][299])


def decode(html: str) -> list[dict]:
    return view.decode_html_commands(html)
