"""The self-contained HTML replay of a run (no server, no network) and its notebook display."""

from __future__ import annotations

import base64
import json
import math
import os
from pathlib import Path
from typing import Any

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

from exodyn.errors import ParameterError
from sim.results.result import SimulationResult
from sim.view.run import Run, animation, as_result
from sim.view.scene import SceneFrame, send_frame

__all__ = [
    "HTML_FPS",
    "decode_html_commands",
    "view_result",
    "write_html",
]

#: Frame rate of the HTML replay (frames per second of simulated time).
HTML_FPS = 40.0

_VIEWER_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"


class _RecordingWindow:
    """Stands in for meshcat's ViewerWindow without a server: keeps the scene tree exactly as
    meshcat's server does (latest object, properties, transform per path; the animation)."""

    def __init__(self) -> None:
        self.tree = SceneTree()
        self.animation: bytes | None = None
        self.web_url = "(offline HTML)"

    def send(self, command: Any) -> None:
        data = command.lower()
        packed = umsgpack.packb(data, force_float_precision="single")
        kind = data["type"]
        path = [p for p in data["path"].split("/") if p]
        if kind == "set_animation":
            self.animation = packed
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:  # pragma: no cover - meshcat sends no other commands
            raise ValueError(f"unknown meshcat command {kind!r}")

    def commands(self) -> list[bytes]:
        """The scene as msgpack commands, in the server's order, the animation last."""
        out: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
        if self.animation is not None:
            out.append(self.animation)
        return out


_HTML_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#exodyn-overlay {{ position: absolute; left: 8px; top: 6px; font: 12px/1.3 sans-serif;
  color: #222; background: rgba(255, 255, 255, 0.6); padding: 2px 6px; pointer-events: none; }}
#exodyn-time {{ font-size: 15px; font-weight: bold; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="exodyn-overlay"><div id="exodyn-time">t = </div><div id="exodyn-legend"></div></div>
<script>
{viewer_js}
</script>
<script id="exodyn-scene" type="application/json">{scene_json}</script>
<script>
(function () {{
  var scene = JSON.parse(document.getElementById("exodyn-scene").textContent);
  var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  window.viewer = viewer;
  function bytes(b64) {{
    var s = atob(b64), a = new Uint8Array(s.length);
    for (var i = 0; i < s.length; i++) a[i] = s.charCodeAt(i);
    return a;
  }}
  scene.commands.forEach(function (c) {{ viewer.handle_command_bytearray(bytes(c)); }});
  viewer.animator.mixer.timeScale = scene.speed;
  var legend = document.getElementById("exodyn-legend");
  scene.legend.forEach(function (line) {{
    var d = document.createElement("div"); d.textContent = line; legend.appendChild(d);
  }});
  var label = document.getElementById("exodyn-time");
  function tick() {{
    var a = viewer.animator.actions, t = 0;
    for (var i = 0; i < a.length; i++) t = Math.max(t, a[i].time);
    label.textContent = "t = " + (scene.t0 + t).toFixed(3) + " s / " + scene.t_end.toFixed(3) +
      " s" + (scene.speed !== 1 ? "  (x" + scene.speed + ")" : "");
    requestAnimationFrame(tick);
  }}
  tick();
}})();
</script>
</body>
</html>
"""


def _html(run: Run, *, fps: float, speed: float, loop: bool) -> str:
    window = _RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    run.scene.draw_static(vis, center=run.center, distance=run.camera_distance())
    _draw_frame_static(vis, run.sample(run.t0))
    repetitions = 2**31 - 1 if loop else 1
    vis.set_animation(animation(run, fps=fps), play=True, repetitions=repetitions)
    legend = [run.title, *run.scene.legend()]
    legend.append(
        "drag: rotate, right-drag: pan, wheel: zoom; Open Controls > Animations: "
        "pause, scrub, speed"
    )
    if run.truncated:
        legend.append(
            f"{run.cut_signal} not finite after t = {run.t_end:.6g} s: the replay stops there"
        )
    scene = {
        "commands": [base64.b64encode(c).decode("ascii") for c in window.commands()],
        "legend": legend,
        "t0": run.t0,
        "t_end": run.t_end,
        "speed": speed,
        "fps": fps,
    }
    # "</" cannot appear inside a <script> element; JSON allows the escaped form
    scene_json = json.dumps(scene).replace("</", "<\\/")
    viewer_js = _VIEWER_JS.read_text(encoding="utf-8")
    if "</script" in viewer_js.lower():  # pragma: no cover - true of meshcat 0.3.2
        raise RuntimeError(f"{_VIEWER_JS} contains '</script' and cannot be inlined")
    title = f"exodyn replay: {run.title}".replace("&", "&amp;").replace("<", "&lt;")
    return _HTML_TEMPLATE.format(title=title, viewer_js=viewer_js, scene_json=scene_json)


def _draw_frame_static(vis: meshcat.Visualizer, frame: SceneFrame) -> None:
    """Set the first frame as the nodes' transforms (what shows before the animation plays)."""
    send_frame(vis, frame)


def write_html(
    result: SimulationResult | str | os.PathLike[str],
    path: str | os.PathLike[str],
    *,
    fps: float = HTML_FPS,
    speed: float = 1.0,
    loop: bool = True,
) -> Path:
    """Write one self-contained HTML file that replays the run offline (no server, no network).

    The file embeds Meshcat's three.js viewer and the scene with its animation (frames at
    ``fps`` per simulated second, interpolated from the 1 kHz log); it plays at ``speed``
    (change it, pause and scrub under Open Controls > Animations) and shows the time and the
    legend. About 0.05 MB per simulated second at 40 fps plus 0.9 MB for the viewer
    (1.8 MB for a 20 s run).

    Returns:
        The path written.
    """
    result = as_result(result)
    fps, speed = float(fps), float(speed)
    if not (math.isfinite(fps) and fps > 0.0):
        raise ParameterError(f"fps must be a positive number, got {fps!r}")
    if not (math.isfinite(speed) and speed > 0.0):
        raise ParameterError(f"speed must be a positive number, got {speed!r}")
    run = Run(result)
    text = _html(run, fps=fps, speed=speed, loop=loop)
    path = Path(path)
    if path.parent != Path(""):
        path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
    return path


def decode_html_commands(html: str) -> list[dict[str, Any]]:
    """The Meshcat commands embedded in an HTML replay written by :func:`write_html`, decoded
    (``{"type": "set_object", "path": ..., ...}``); for tests and inspection."""
    start_tag = '<script id="exodyn-scene" type="application/json">'
    i = html.find(start_tag)
    if i < 0:
        raise ParameterError("not an exodyn HTML replay: no embedded scene")
    j = html.find("</script>", i)
    scene = json.loads(html[i + len(start_tag) : j])
    return [umsgpack.unpackb(base64.b64decode(c)) for c in scene["commands"]]


def view_result(
    folder_or_result: SimulationResult | str | os.PathLike[str],
    html: str | os.PathLike[str] | None = None,
    *,
    height: int = 480,
) -> Any:
    """View a run from Python or a notebook.

    With ``html``: write the offline replay there (:func:`write_html`) and return its path.
    Without: return an object that a notebook displays as the replay, inline (an iframe of the
    self-contained page; no server), and whose ``.html`` is the page's text.
    """
    result = as_result(folder_or_result)
    if html is not None:
        path = write_html(result, html)
        print(f"exodyn view: replay written to {path} (open it in a browser; works offline)")
        return path
    return _InlineReplay(_html(Run(result), fps=HTML_FPS, speed=1.0, loop=True), height)


class _InlineReplay:
    """A replay page shown inline by Jupyter (``_repr_html_``)."""

    def __init__(self, html: str, height: int) -> None:
        self.html = html
        self.height = height

    def _repr_html_(self) -> str:
        srcdoc = self.html.replace("&", "&amp;").replace('"', "&quot;")
        return (
            f'<div style="height: {self.height}px; width: 100%; resize: both; overflow: auto">'
            f'<iframe srcdoc="{srcdoc}" style="width: 100%; height: 100%; border: none">'
            f"</iframe></div>"
        )

    def __repr__(self) -> str:
        return f"<exodyn replay, {len(self.html) / 1e6:.2f} MB of HTML; display it in a notebook>"
