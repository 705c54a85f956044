"""The live player: a run played in the Meshcat scene of the live server, in real time or at a
chosen speed.
"""

from __future__ import annotations

import math
import os
import sys
import time
import webbrowser

import meshcat
import zmq

from exodyn.errors import ParameterError
from sim.results.result import SimulationResult
from sim.view.html import HTML_FPS
from sim.view.run import Run, animation, as_result
from sim.view.scene import ASPECT, ROOT, LegScene, send_frame, text_object, translation
from sim.view.server import live_visualizer

__all__ = [
    "view_live",
]


def _can_open_browser() -> bool:
    """Whether :func:`webbrowser.open` can show a graphical browser (not a console one that
    would take over the terminal)."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return False
    return True


def view_live(
    result: SimulationResult | str | os.PathLike[str],
    speed: float = 1.0,
    open_browser: bool = False,
    *,
    fps: float = 30.0,
    vis: meshcat.Visualizer | None = None,
    wait_for_browser: bool = False,
    replay: bool = True,
) -> meshcat.Visualizer:
    """Play a run in a live Meshcat scene, in real time (``speed=1``) or ``speed`` times faster.

    Starts (or reuses) a Meshcat server bound to 127.0.0.1, prints the URL to open and the
    legend (with the arrow and bar scales), pushes the scene and moves it at ``fps`` frames
    per second of wall-clock time; returns when the run has been played (after
    ``(t_end - t0) / speed`` seconds). Nothing waits for a browser unless
    ``wait_for_browser=True``: without a display or a browser the call still returns, and the
    scene stays served (with the last frame, and with ``replay`` the whole run as a Meshcat
    animation under Open Controls > Animations) until :func:`close_live` or the process exits.

    Args:
        result: The run, or the folder of a saved one.
        speed: Simulated seconds per wall-clock second (> 0).
        open_browser: Try to open the page in a browser (skipped, with a note, without a
            display).
        fps: Frames sent per wall-clock second.
        vis: Draw into this visualizer instead of the shared one (it is left open).
        wait_for_browser: Block until a browser has connected before playing.
        replay: After playing, load the run as a Meshcat animation (paused; the view stays at
            the last frame) that can be replayed under Open Controls > Animations, also by
            browsers that connect later.

    Returns:
        The visualizer drawn into.
    """
    result = as_result(result)
    speed, fps = float(speed), float(fps)
    if not (math.isfinite(speed) and speed > 0.0):
        raise ParameterError(f"speed must be a positive number, got {speed!r}")
    if not (math.isfinite(fps) and fps > 0.0):
        raise ParameterError(f"fps must be a positive number, got {fps!r}")
    run = Run(result)
    if vis is None:
        vis = live_visualizer()
    url = vis.url()
    print(f"exodyn view: Meshcat scene at {url}  (open it in a browser; served from 127.0.0.1)")
    for line in run.scene.legend():
        print(f"  {line}")
    if run.truncated:
        print(f"  {run.cut_signal} not finite after t = {run.t_end:.6g} s: the view stops there")
    try:
        _play_live(vis, run, url, speed, fps, open_browser, wait_for_browser, replay)
    except zmq.Again as exc:
        raise RuntimeError(f"the Meshcat server of {url} stopped answering") from exc
    return vis


def _play_live(
    vis: meshcat.Visualizer,
    run: Run,
    url: str,
    speed: float,
    fps: float,
    open_browser: bool,
    wait_for_browser: bool,
    replay: bool,
) -> None:
    scene = run.scene
    vis[ROOT].delete()
    scene.draw_static(vis, center=run.center, distance=run.camera_distance())
    # labels in the leg's plane (z = 0: no perspective shift), top left, centred text
    labels = vis[ROOT]["labels"]
    width = 0.6
    half_height = max(run.half_height, run.half_width / ASPECT)  # what a 4:3 window shows
    x = run.center[0] - half_height * ASPECT + width / 2.0 + 0.02
    y = run.center[1] + half_height - 0.1
    time_node = labels["time"]
    time_node.set_transform(translation([x, y, 0.0]))
    for i, line in enumerate([run.title, *_short_legend(scene)]):
        node = labels[f"legend_{i}"]
        node.set_object(text_object(line, width, 28))
        node.set_transform(translation([x, y - 0.1 - 0.075 * i, 0.0]))

    if open_browser:
        if _can_open_browser():
            try:
                opened = webbrowser.open(url, new=2)
            except webbrowser.Error:
                opened = False
            if not opened:
                print(f"exodyn view: no browser could be opened; open {url} yourself")
        else:
            print(f"exodyn view: no display to open a browser on; open {url} yourself")
    if wait_for_browser:
        print("exodyn view: waiting for a browser to connect ...")
        socket = vis.window.zmq_socket
        timeout = socket.getsockopt(zmq.RCVTIMEO)
        socket.setsockopt(zmq.RCVTIMEO, -1)  # as long as it takes
        try:
            vis.wait()
        finally:
            socket.setsockopt(zmq.RCVTIMEO, timeout)

    duration = run.t_end - run.t0
    period = 1.0 / fps
    start = time.perf_counter()
    last_label = -math.inf
    tau = run.t0
    while True:
        elapsed = time.perf_counter() - start
        tau = min(run.t0 + elapsed * speed, run.t_end)
        send_frame(vis, run.sample(tau))
        if elapsed - last_label >= 0.1 or tau >= run.t_end:
            time_node.set_object(text_object(f"t = {tau:.2f} s", width, 40))
            last_label = elapsed
        if tau >= run.t_end:
            break
        next_time = start + (math.floor(elapsed / period) + 1) * period
        time.sleep(max(0.0, next_time - time.perf_counter()))
    if replay:
        vis.set_animation(animation(run, fps=HTML_FPS), play=False)
    print(
        f"exodyn view: played {duration:.3g} s of simulated time at x{speed:g}; the scene "
        f"stays at {url} until the process exits"
    )


def _short_legend(scene: LegScene) -> list[str]:
    out = []
    if scene.force_scale > 0.0:
        out.append(f"F_hm: 10 cm = {scene.force_reference:.3g} N")
    if scene.torque_scale > 0.0:
        out.append(f"tau_ez: 10 cm = {scene.torque_reference:.3g} N m")
    return out
