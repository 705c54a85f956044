"""Tests of sim.view's live Meshcat scene: a loopback server, its scene tree, shutdown."""

from __future__ import annotations

import base64
import re
import sys
import time
from pathlib import Path

import meshcat
import numpy as np
import pytest
import umsgpack
import zmq
from view_helpers import P, animation_of, synthetic_result  # noqa: F401

from sim import view
from sim.results.result import SimulationResult


@pytest.fixture(scope="module")
def result() -> SimulationResult:
    return synthetic_result()


# ---------------------------------------------------------------------------------------------
# Live scene
# ---------------------------------------------------------------------------------------------


def server_scene(vis: meshcat.Visualizer) -> list[dict]:
    """The scene the Meshcat server holds: its static HTML carries every stored command,
    base64-encoded msgpack."""
    html = vis.static_html()
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def listening_addresses(port: int) -> set[str]:
    """Local IPv4 addresses with a TCP socket listening on ``port`` (Linux /proc/net/tcp)."""
    out = set()
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        address, p = local.split(":")
        if state == "0A" and int(p, 16) == port:
            out.add(".".join(str(int(address[i : i + 2], 16)) for i in (6, 4, 2, 0)))
    return out


@pytest.fixture
def meshcat_server():
    """A Meshcat server started by the test on 127.0.0.1, stopped after."""
    vis = view.start_server()
    proc = vis.window.server_proc
    try:
        yield vis
    finally:
        view.close_server(vis)
        assert proc.poll() is not None, "the Meshcat server is still running"


def test_live_scene_tree(result, meshcat_server, capsys):
    vis = meshcat_server
    window = vis.window
    assert window.zmq_url.startswith("tcp://127.0.0.1:")
    assert window.web_url.startswith("http://127.0.0.1:")
    if sys.platform.startswith("linux"):
        for url in (window.zmq_url, window.web_url):
            port = int(re.search(r":(\d+)", url.split("//")[1]).group(1))
            assert listening_addresses(port) == {"127.0.0.1"}, url

    start = time.perf_counter()
    returned = view.view_live(result, speed=4.0, vis=vis)
    elapsed = time.perf_counter() - start
    assert returned is vis
    assert 0.4 / 4.0 <= elapsed < 10.0  # played at x4 (0.1 s), without waiting for a browser
    out = capsys.readouterr().out
    assert window.web_url in out and "F_hm, 10 cm = 5e-05 N" in out

    commands = server_scene(vis)
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    expected = {
        "leg/universe/foot_0",
        "leg/ankle/shank_0",
        "leg/knee/thigh_0",
        "leg/hip/back_0",
        "leg/hip/payload_0",
        "leg/knee/knee_bracket",
        "leg/hip/hip_bracket",
        "cylinders/knee/barrel/body",
        "cylinders/knee/rod/body",
        "cylinders/hip/barrel/body",
        "cylinders/hip/rod/body",
        "human_target",
        "force/shaft/body",
        "force/head/cone",
        "torque/bar/box",
        "labels/time",
    }
    assert {P + p for p in expected} <= objects, sorted({P + p for p in expected} - objects)
    # the time label reads the last time
    label = next(
        c for c in commands if c["path"] == P + "labels/time" and c["type"] == "set_object"
    )
    assert label["object"]["textures"][0]["text"] == "t = 0.40 s"
    # the moving nodes hold the last frame
    transforms = {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }
    last = view.LegScene().frame(result["q"][-1])
    for path in ("leg/ankle", "leg/knee", "leg/hip", "cylinders/knee/barrel", "cylinders/hip/rod"):
        np.testing.assert_allclose(transforms[P + path], last.poses[path], atol=1e-9)
    # and the replay is loaded for browsers that connect later
    anim = animation_of(commands)
    assert P + "cylinders/hip/rod" in anim


def test_live_shared_server_starts_and_stops(result, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    try:
        vis = view.view_live(result, speed=8.0, open_browser=True, replay=False)
        proc = vis.window.server_proc
        assert proc.poll() is None  # the scene stays served after the run has played
        assert view.live_visualizer() is vis  # and is reused
        out = capsys.readouterr().out
        assert f"open {vis.url()} yourself" in out  # no display: no browser, no blocking
    finally:
        view.close_live()
    assert proc.poll() is not None, "close_live left the Meshcat server running"
    assert view.server._LIVE is None


def test_live_view_fails_instead_of_hanging_when_the_server_is_gone(result):
    vis = view.start_server()
    try:
        vis.window.zmq_socket.setsockopt(zmq.RCVTIMEO, 500)
        view.server._kill(vis.window.server_proc)
        start = time.perf_counter()
        with pytest.raises(RuntimeError, match="stopped answering"):
            view.view_live(result, speed=4.0, vis=vis)
        assert time.perf_counter() - start < 10.0
    finally:
        view.close_server(vis)
