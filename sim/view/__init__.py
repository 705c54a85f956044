"""3-D view of a simulation run: a live Meshcat scene and a self-contained HTML replay.

What is drawn (URDF frame: x forward, y up, joints about +z, ankle at the origin):

* the leg, from the URDF's visual geometry (Pinocchio visual model, placed by forward
  kinematics of the logged joint angles ``q``);
* both hydraulic cylinders between their mount points. The cylinder of joint ``i`` spans a
  triangle with sides ``a`` and ``b`` about the joint enclosing the angle ``q_i + phi0``
  (:class:`exodyn.hydraulics.Cylinder`): the ``b`` mount lies on the axis of the link below
  the joint, ``b`` from the joint (shank for the knee, thigh for the hip); the ``a`` mount sits
  on a bracket, ``a`` from the joint, on the link above (thigh, back), at the angle that makes
  the drawn mount-to-mount distance equal ``Cylinder.length(q_i)`` exactly. The barrel hangs
  from the ``b`` mount, the rod (with its piston, seen through the translucent barrel) from
  the bracket, so the rod
  slides in the barrel by the piston position ``x_L = l(q) - l_retracted``. The cylinders are
  drawn a few centimetres in front of the links (out of the plane) so that the links do not
  hide them; the offset is the same at both mounts and does not change their distance;
* the human's back target ``x_h`` (green sphere);
* the interaction force ``F_hm`` as a red arrow at the back contact, scaled automatically from
  the run's peak force (the scale is printed and shown: ``10 cm = ... N``);
* the wearer torque ``tau_ez`` as a purple bar across the back, its signed length
  proportional to ``tau_ez`` (positive, counter-clockwise: towards the back frame's +y);
* the simulated time.

A plant family without a URDF (:attr:`exodyn.family.PlantFamily.scene`) is drawn as the
primitive bodies it declares instead (:class:`~sim.view.primitives.PrimitiveScene`): boxes and
spheres fixed, moved along x by a logged signal, or stretched to it. A family with a URDF of
its own (:attr:`exodyn.family.PlantFamily.urdf_scene`) is drawn from it by
:class:`~sim.view.urdf_scene.UrdfModelScene`: the URDF's visuals placed by Pinocchio forward
kinematics of each sample's configuration, the markers, force arrows at URDF frames and the
ground, the view following a planar root.

Entry points: :func:`view_live` (a Meshcat server on 127.0.0.1, played in real time or at a
chosen speed), :func:`write_html` (one HTML file that replays the run offline: no server, no
network) and :func:`view_result` (notebooks). See docs/view.md.
"""

from __future__ import annotations

from sim.view.html import HTML_FPS, decode_html_commands, view_result, write_html
from sim.view.live import view_live
from sim.view.scene import CYLINDER_JOINTS, LegScene, SceneFrame
from sim.view.scene import ROOT as ROOT  # every object of the scene lives under /meshcat/ROOT
from sim.view.server import close_live, close_server, live_visualizer, start_server
from sim.view.urdf_scene import UrdfModelScene

__all__ = [
    "CYLINDER_JOINTS",
    "HTML_FPS",
    "LegScene",
    "SceneFrame",
    "UrdfModelScene",
    "close_live",
    "close_server",
    "decode_html_commands",
    "live_visualizer",
    "start_server",
    "view_live",
    "view_result",
    "write_html",
]
