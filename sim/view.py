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

Entry points: :func:`view_live` (a Meshcat server on 127.0.0.1, played in real time or at a
chosen speed), :func:`write_html` (one HTML file that replays the run offline: no server, no
network) and :func:`view_result` (notebooks). See docs/view.md.
"""

from __future__ import annotations

import atexit
import base64
import contextlib
import io
import json
import math
import os
import sys
import time
import webbrowser
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import meshcat
import meshcat.animation as mc_animation
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack
import zmq
from meshcat.servers.tree import SceneTree, find_node, walk

from exodyn.errors import ModelError, ParameterError
from exodyn.hydraulics import Cylinder, CylinderMount, HydraulicParams, load_hydraulic_params
from exodyn.leg import CONTACT_FRAME, JOINT_NAMES, default_urdf_path

from .result import SimulationResult

__all__ = [
    "CYLINDER_JOINTS",
    "HTML_FPS",
    "LegScene",
    "SceneFrame",
    "close_live",
    "close_server",
    "decode_html_commands",
    "live_visualizer",
    "start_server",
    "view_live",
    "view_result",
    "write_html",
]

#: Joints driven by a cylinder, and for each the link that carries the ``b`` mount
#: ("child" or "parent" of the joint): the link below the joint, so the knee cylinder lies
#: along the shank and the hip cylinder along the thigh.
CYLINDER_JOINTS: dict[str, str] = {"knee": "parent", "hip": "parent"}

#: Frame rate of the HTML replay (frames per second of simulated time).
HTML_FPS = 40.0

ROOT = "exodyn"  # every object of the scene lives under /meshcat/exodyn

_VIEWER_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
_FORCE_COLOR = 0xD62728
_TARGET_COLOR = 0x2CA02C
_TORQUE_COLOR = 0x9467BD
_BARREL_COLOR = 0x4A5A6A
_ROD_COLOR = 0xC0C4C8
_PIN_COLOR = 0x202020
_ARROW_PEAK = 0.25  # m, longest arrow (peak force)
_BAR_PEAK = 0.20  # m, longest torque bar (peak |tau_ez|)
_REFERENCE = 0.10  # m, the length the legend quotes ("10 cm = ...")
_FOV = 30.0  # deg, vertical field of view of the camera
_ASPECT = 4.0 / 3.0  # width / height of the window the view is framed for
_SERVER_TIMEOUT_MS = 15000  # a live server that takes longer to answer a command is gone
_EPS_SCALE = 1e-9  # scale of an object drawn with zero size (a zero scale is singular)


# ---------------------------------------------------------------------------------------------
# Small geometry helpers
# ---------------------------------------------------------------------------------------------


def _translation(p: Iterable[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = np.asarray(list(p), dtype=float)[:3]
    return T


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def _y_towards(origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Rigid transform at ``origin`` whose local +y axis points along ``direction``."""
    d = np.asarray(direction, dtype=float)
    n = float(np.linalg.norm(d))
    T = np.eye(4)
    T[:3, 3] = origin
    if n < 1e-15:
        return T
    y = d / n
    # any unit vector not parallel to y gives the x axis by Gram-Schmidt
    helper = np.array([0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(y, helper)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, y, z
    return T


def _nice_up(x: float) -> float:
    """The smallest of 1, 2, 5 times a power of ten that is >= x (x > 0)."""
    exponent = math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        v = m * 10.0**exponent
        if v >= x * (1 - 1e-12):
            return v
    return 10.0 ** (exponent + 1)  # pragma: no cover - the loop always returns


def _rgba_to_hex(rgba: Iterable[float]) -> tuple[int, float]:
    r, g, b, a = (float(c) for c in list(rgba)[:4])
    to8 = [max(0, min(255, round(255 * c))) for c in (r, g, b)]
    return (to8[0] << 16) | (to8[1] << 8) | to8[2], a


class _Plane(mg.Geometry):
    """three.js PlaneGeometry (meshcat-python 0.3 has none): a w x h rectangle in local x-y."""

    def __init__(self, width: float, height: float) -> None:
        super().__init__()
        self.width, self.height = width, height

    def lower(self, object_data: dict) -> dict:
        return {
            "uuid": self.uuid,
            "type": "PlaneGeometry",
            "width": self.width,
            "height": self.height,
            "widthSegments": 1,
            "heightSegments": 1,
        }


def _text_object(text: str, width: float, font_size: int = 40) -> mg.Mesh:
    """A text label: a square plane with meshcat's ``_text`` canvas texture (black on clear)."""
    texture = mg.GenericTexture(
        {"type": "_text", "text": text, "font_size": font_size, "font_face": "sans-serif"}
    )
    material = mg.MeshBasicMaterial(map=texture, transparent=True, color=0xFFFFFF)
    return mg.Mesh(_Plane(width, width), material)


# ---------------------------------------------------------------------------------------------
# The scene: geometry of the leg and the cylinders, one frame per sample
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _CylinderDrawing:
    """Where one cylinder is mounted and how long its barrel and rod are (m)."""

    name: str
    cylinder: Cylinder
    a_joint: int  # Pinocchio joint whose frame carries the a mount (bracket)
    a_local: np.ndarray  # (3,) a mount in that joint frame, z = drawing offset
    b_joint: int
    b_local: np.ndarray
    barrel_length: float
    rod_length: float
    barrel_radius: float
    rod_radius: float
    piston_radius: float


@dataclass(frozen=True)
class SceneFrame:
    """The moving part of the scene at one instant.

    ``poses`` maps a path under :data:`ROOT` to a rigid 4x4 transform (parent frame),
    ``scales`` a path to the (3,) scale applied on top of its pose.
    """

    poses: dict[str, np.ndarray]
    scales: dict[str, np.ndarray]

    def matrices(self) -> dict[str, np.ndarray]:
        """Pose times scale of every moving node (what ``set_transform`` sends live)."""
        out = {}
        for path, T in self.poses.items():
            s = self.scales.get(path)
            out[path] = T if s is None else T @ np.diag([*s, 1.0])
        for path, s in self.scales.items():
            if path not in self.poses:
                out[path] = np.diag([*s, 1.0])
        return out


class LegScene:
    """The exoskeleton drawn from a URDF and its cylinder mounts, for one run's signals.

    Args:
        urdf: The leg's URDF (default: :func:`exodyn.default_urdf_path`).
        hydraulics: Cylinder geometry (default: the packaged hydraulics.toml).
        force_peak: Peak |F_hm| of the run, N (sets the arrow scale; 0: no arrow).
        torque_peak: Peak |tau_ez| of the run, N m (sets the bar scale; 0: no bar).

    Paths (under ``/meshcat/exodyn``): ``leg/<joint>/<visual>``, ``cylinders/<joint>/barrel``
    and ``.../rod``, ``human_target``, ``force``, ``force/shaft``, ``force/head``,
    ``torque``, ``torque/bar``, ``labels/...``.
    """

    def __init__(
        self,
        urdf: str | os.PathLike[str] | None = None,
        hydraulics: HydraulicParams | None = None,
        *,
        force_peak: float = 0.0,
        torque_peak: float = 0.0,
    ) -> None:
        self.urdf_path = Path(urdf) if urdf is not None else default_urdf_path()
        if not self.urdf_path.is_file():
            raise FileNotFoundError(f"the leg's URDF {self.urdf_path} does not exist")
        self.hydraulics = hydraulics if hydraulics is not None else load_hydraulic_params()
        try:
            self.model = pin.buildModelFromUrdf(str(self.urdf_path))
            self.visual = pin.buildGeomFromUrdf(
                self.model, str(self.urdf_path), pin.GeometryType.VISUAL
            )
        except Exception as exc:
            raise ModelError(f"{self.urdf_path}: Pinocchio could not load it: {exc}") from exc
        self.data = self.model.createData()
        names = list(self.model.names)
        if self.model.nq != len(JOINT_NAMES) or names[1:] != list(JOINT_NAMES):
            raise ModelError(
                f"{self.urdf_path}: the view expects the joints {JOINT_NAMES} in a chain, "
                f"found {names[1:]}"
            )
        for j in range(1, self.model.njoints):
            if self.model.joints[j].shortname() != "JointModelRZ":
                raise ModelError(
                    f"{self.urdf_path}: joint {names[j]!r} is not a revolute joint about +z "
                    f"({self.model.joints[j].shortname()}); the view draws a planar leg"
                )
        if not self.model.existFrame(CONTACT_FRAME):
            raise ModelError(f"{self.urdf_path}: no frame {CONTACT_FRAME!r}")
        self.contact_frame = self.model.getFrameId(CONTACT_FRAME)
        self.joint_names = names

        # depth of the drawing: objects in front of every visual (+z of the URDF = towards
        # the camera), the cylinders just in front of the thin links
        self._shapes = [self._shape(g) for g in self.visual.geometryObjects]
        front = 0.0
        for g, shape in zip(self.visual.geometryObjects, self._shapes, strict=True):
            if shape is not None:
                front = max(front, abs(g.placement.translation[2]) + shape[1])
        self.z_front = front + 0.02
        self.z_cylinder = 0.06
        self.cylinders = {name: self._cylinder(name) for name in CYLINDER_JOINTS}

        self.force_scale = 0.0  # m per N
        self.force_reference = 0.0  # N drawn as _REFERENCE m
        if force_peak > 0.0 and math.isfinite(force_peak):
            self.force_reference = _nice_up(force_peak * _REFERENCE / _ARROW_PEAK)
            self.force_scale = _REFERENCE / self.force_reference
        self.torque_scale = 0.0  # m per N m
        self.torque_reference = 0.0
        if torque_peak > 0.0 and math.isfinite(torque_peak):
            self.torque_reference = _nice_up(torque_peak * _REFERENCE / _BAR_PEAK)
            self.torque_scale = _REFERENCE / self.torque_reference
        self.force_peak, self.torque_peak = force_peak, torque_peak
        self._arrow_head = 0.05  # m, length of the arrowhead
        self._last_force_dir = np.array([0.0, 1.0, 0.0])

    # --- construction ------------------------------------------------------------------------

    @staticmethod
    def _shape(g: Any) -> tuple[mg.Geometry, float, np.ndarray] | None:
        """(meshcat geometry, half depth along z, intrinsic transform) of a visual, or None."""
        geom = g.geometry
        kind = type(geom).__name__
        if kind == "Box":
            half = np.asarray(geom.halfSide, dtype=float)
            return mg.Box(list(2.0 * half)), float(half[2]), np.eye(4)
        if kind == "Sphere":
            return mg.Sphere(float(geom.radius)), float(geom.radius), np.eye(4)
        if kind in ("Cylinder", "Capsule"):
            # coal's cylinder is along z, three.js's along y
            r, h = float(geom.radius), 2.0 * float(geom.halfLength)
            return mg.Cylinder(h, r), h / 2.0, _rot_x(math.pi / 2)
        path = str(getattr(g, "meshPath", "") or "")
        suffix = Path(path).suffix.lower()
        loaders = {
            ".stl": mg.StlMeshGeometry,
            ".obj": mg.ObjMeshGeometry,
            ".dae": mg.DaeMeshGeometry,
        }
        if suffix in loaders and Path(path).is_file():
            scale = np.asarray(getattr(g, "meshScale", np.ones(3)), dtype=float)
            S = np.diag([*scale, 1.0])
            return loaders[suffix].from_file(path), 0.0, S
        return None

    def _joint_axis_angles(self, j: int) -> tuple[float, float]:
        """Angles (rad, in joint j's frame at q = 0) of the parent link's axis (from the joint
        back to the parent joint) and of the child link's axis (to the next joint or the back
        contact)."""
        M = self.model.jointPlacements[j]
        back = -M.rotation.T @ M.translation
        children = [k for k in range(1, self.model.njoints) if self.model.parents[k] == j]
        if children:
            ahead = self.model.jointPlacements[children[0]].translation
        else:
            frame = self.model.frames[self.contact_frame]
            if frame.parentJoint != j:
                raise ModelError(
                    f"{self.urdf_path}: the last joint {self.joint_names[j]!r} does not carry "
                    f"{CONTACT_FRAME!r}"
                )
            ahead = frame.placement.translation
        for v, what in ((back, "parent"), (ahead, "child")):
            if math.hypot(v[0], v[1]) < 1e-9:
                raise ModelError(
                    f"{self.urdf_path}: the {what} link of joint {self.joint_names[j]!r} has "
                    f"zero length in the x-y plane; cannot place its cylinder mount"
                )
        return math.atan2(back[1], back[0]), math.atan2(ahead[1], ahead[0])

    def _cylinder(self, name: str) -> _CylinderDrawing:
        h = self.hydraulics
        mount: CylinderMount = getattr(h, name)
        cyl = Cylinder(mount, h, name)
        j = self.model.getJointId(name)
        parent = int(self.model.parents[j])
        psi_parent, psi_child = self._joint_axis_angles(j)
        # In joint j's frame (before its rotation) a child-fixed direction at angle beta shows at
        # beta + q; the enclosed angle is (child mount angle + q) - (parent mount angle), which
        # must equal q + phi0 for the mount distance to be l(q) = sqrt(a²+b²-2ab cos(q+phi0)).
        if CYLINDER_JOINTS[name] == "child":
            beta_b = psi_child
            alpha_a = beta_b - mount.phi0
            a_dir_joint = alpha_a  # a mount on the parent, in joint j's (pre-rotation) frame
            a_on_parent = True
        else:
            alpha_b = psi_parent
            beta_a = alpha_b + mount.phi0
            a_dir_joint = beta_a  # a mount on the child, in joint j's frame
            a_on_parent = False
        z = self.z_cylinder
        M = self.model.jointPlacements[j]  # joint j in its parent's frame, at q = 0

        def on_parent(angle: float, r: float) -> np.ndarray:
            p = M.translation + M.rotation @ np.array([r * math.cos(angle), r * math.sin(angle), 0])
            return np.array([p[0], p[1], z])

        def on_child(angle: float, r: float) -> np.ndarray:
            return np.array([r * math.cos(angle), r * math.sin(angle), z])

        if a_on_parent:
            a_joint, a_local = parent, on_parent(a_dir_joint, mount.a)
            b_joint, b_local = j, on_child(psi_child, mount.b)
        else:
            a_joint, a_local = j, on_child(a_dir_joint, mount.a)
            b_joint, b_local = parent, on_parent(psi_parent, mount.b)
        l_r, stroke = cyl.l_retracted, h.stroke
        dead = min(0.01, 0.05 * l_r)  # cap-end clearance of the piston at x_L = 0
        return _CylinderDrawing(
            name=name,
            cylinder=cyl,
            a_joint=a_joint,
            a_local=a_local,
            b_joint=b_joint,
            b_local=b_local,
            barrel_length=dead + stroke + 0.01,
            rod_length=l_r - dead,
            barrel_radius=0.7 * h.bore_diameter,
            rod_radius=h.rod_diameter / 2.0,
            piston_radius=0.45 * h.bore_diameter,
        )

    # --- kinematics ----------------------------------------------------------------------------

    def _fk(self, q: np.ndarray) -> None:
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(self.model, self.data)

    def mount_points(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World (URDF base frame) positions (a mount, b mount) of each cylinder at ``q``."""
        self._fk(q)
        return {name: self._mounts(c) for name, c in self.cylinders.items()}

    def _mounts(self, c: _CylinderDrawing) -> tuple[np.ndarray, np.ndarray]:
        oA, oB = self.data.oMi[c.a_joint], self.data.oMi[c.b_joint]
        return oA.act(c.a_local), oB.act(c.b_local)

    def frame(
        self,
        q: np.ndarray,
        x_h: np.ndarray | None = None,
        force: np.ndarray | None = None,
        tau_ez: float | None = None,
    ) -> SceneFrame:
        """Poses and scales of every moving node for one sample."""
        self._fk(q)
        poses: dict[str, np.ndarray] = {}
        scales: dict[str, np.ndarray] = {}
        for j in range(1, self.model.njoints):
            poses[f"leg/{self.joint_names[j]}"] = self.data.oMi[j].homogeneous.copy()
        for name, c in self.cylinders.items():
            A, B = self._mounts(c)
            poses[f"cylinders/{name}/barrel"] = _y_towards(B, A - B)
            poses[f"cylinders/{name}/rod"] = _y_towards(A, B - A)
        contact = self.data.oMf[self.contact_frame]
        p_c = contact.translation.copy()
        p_c[2] = self.z_front
        if x_h is not None:
            poses["human_target"] = _translation([x_h[0], x_h[1], self.z_front])
        if self.force_scale > 0.0 and force is not None:
            f = np.array([force[0], force[1], 0.0])
            length = float(np.linalg.norm(f)) * self.force_scale
            if length > 0.0:
                self._last_force_dir = f / np.linalg.norm(f)
            poses["force"] = _y_towards(p_c, self._last_force_dir)
            head = self._arrow_head
            shaft = max(length - head, _EPS_SCALE)
            k = max(min(1.0, length / head), _EPS_SCALE)
            scales["force/shaft"] = np.array([1.0, shaft, 1.0])
            poses["force/head"] = _translation([0.0, shaft if length > head else 0.0, 0.0])
            scales["force/head"] = np.array([k, k, k])
        if self.torque_scale > 0.0 and tau_ez is not None:
            hip = self.model.njoints - 1
            mid = self.data.oMi[hip].act(
                0.5 * self.model.frames[self.contact_frame].placement.translation
            )
            T = self.data.oMi[hip].homogeneous.copy()
            T[:3, 3] = [mid[0], mid[1], self.z_front]
            poses["torque"] = T
            s = float(tau_ez) * self.torque_scale
            if abs(s) < _EPS_SCALE:
                s = _EPS_SCALE
            scales["torque/bar"] = np.array([1.0, s, 1.0])
        return SceneFrame(poses, scales)

    # --- drawing -------------------------------------------------------------------------------

    def draw_static(self, vis: meshcat.Visualizer, *, center: np.ndarray, distance: float) -> None:
        """Create every object (once) and the fixed transforms, camera and background.

        ``center`` (2,) is the point of the URDF x-y plane put at the middle of the view,
        ``distance`` the camera's distance, m.
        """
        root = vis[ROOT]
        # URDF (y up) -> meshcat world (z up): rotate +90 deg about x, the centre at the origin,
        # where the camera's orbit controls look
        root.set_transform(_rot_x(math.pi / 2) @ _translation([-center[0], -center[1], 0.0]))
        camera = vis["/Cameras/default/rotated/<object>"]
        camera.set_property("position", [0.0, 0.0, float(distance)])
        camera.set_property("fov", _FOV)
        # no background texture: the page's white shows through the transparent canvas
        vis["/Background"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        # the grid as the floor, under the foot
        floor = self._floor_height()
        vis["/Grid"].set_transform(_translation([0.0, 0.0, floor - center[1]]))

        for g, shape in zip(self.visual.geometryObjects, self._shapes, strict=True):
            if shape is None:
                print(
                    f"exodyn view: visual {g.name!r} ({type(g.geometry).__name__}) is not drawn",
                    file=sys.stderr,
                )
                continue
            geometry, _, intrinsic = shape
            color, opacity = _rgba_to_hex(g.meshColor)
            node = root[f"leg/{self.joint_names[g.parentJoint]}/{g.name}"]
            node.set_object(geometry, mg.MeshPhongMaterial(color=color, opacity=opacity))
            node.set_transform(g.placement.homogeneous @ intrinsic)

        pin_material = mg.MeshPhongMaterial(color=_PIN_COLOR)
        for name, c in self.cylinders.items():
            for which, joint, local in (("a", c.a_joint, c.a_local), ("b", c.b_joint, c.b_local)):
                # a pin from the link (z = 0) out to the cylinder's plane
                pin_node = root[f"leg/{self.joint_names[joint]}/{name}_mount_{which}"]
                pin_node.set_object(mg.Cylinder(self.z_cylinder + 0.015, 0.006), pin_material)
                pin_node.set_transform(
                    _translation([local[0], local[1], local[2] / 2.0]) @ _rot_x(math.pi / 2)
                )
            # the bracket: a plate from the joint to the a mount, on the a link
            j = self.model.getJointId(name)
            origin = np.zeros(3) if c.a_joint == j else self.model.jointPlacements[j].translation
            v = c.a_local[:2] - origin[:2]
            bracket = root[f"leg/{self.joint_names[c.a_joint]}/{name}_bracket"]
            bracket.set_object(
                mg.Box([float(np.linalg.norm(v)), 0.018, 0.01]),
                mg.MeshPhongMaterial(color=_PIN_COLOR),
            )
            bracket.set_transform(
                _translation([*(origin[:2] + v / 2.0), self.z_cylinder - 0.02])
                @ _rot_z(math.atan2(v[1], v[0]))
            )
            barrel = root[f"cylinders/{name}/barrel"]
            body = barrel["body"]
            body.set_object(
                mg.Cylinder(c.barrel_length, c.barrel_radius),
                mg.MeshPhongMaterial(color=_BARREL_COLOR, opacity=0.45),
            )
            body.set_transform(_translation([0.0, c.barrel_length / 2.0, 0.0]))
            rod = root[f"cylinders/{name}/rod"]
            rod["body"].set_object(
                mg.Cylinder(c.rod_length, c.rod_radius), mg.MeshPhongMaterial(color=_ROD_COLOR)
            )
            rod["body"].set_transform(_translation([0.0, c.rod_length / 2.0, 0.0]))
            rod["piston"].set_object(
                mg.Cylinder(0.012, c.piston_radius), mg.MeshPhongMaterial(color=_ROD_COLOR)
            )
            rod["piston"].set_transform(_translation([0.0, c.rod_length, 0.0]))

        root["human_target"].set_object(mg.Sphere(0.02), mg.MeshPhongMaterial(color=_TARGET_COLOR))
        if self.force_scale > 0.0:
            red = mg.MeshPhongMaterial(color=_FORCE_COLOR)
            root["force/shaft/body"].set_object(mg.Cylinder(1.0, 0.008), red)
            root["force/shaft/body"].set_transform(_translation([0.0, 0.5, 0.0]))
            head = self._arrow_head
            root["force/head/cone"].set_object(
                mg.Cylinder(head, radiusTop=0.0, radiusBottom=0.022), red
            )
            root["force/head/cone"].set_transform(_translation([0.0, head / 2.0, 0.0]))
        if self.torque_scale > 0.0:
            root["torque/bar/box"].set_object(
                mg.Box([0.025, 1.0, 0.025]), mg.MeshPhongMaterial(color=_TORQUE_COLOR)
            )
            root["torque/bar/box"].set_transform(_translation([0.0, 0.5, 0.0]))

    def _floor_height(self) -> float:
        """Lowest point of the fixed (universe) visuals, m (0 if none)."""
        low = []
        for g, shape in zip(self.visual.geometryObjects, self._shapes, strict=True):
            if g.parentJoint == 0 and shape is not None and type(g.geometry).__name__ == "Box":
                low.append(g.placement.translation[1] - float(g.geometry.halfSide[1]))
        return min(low) if low else 0.0

    def legend(self) -> list[str]:
        """Lines explaining the glyphs and their scales."""
        lines = ["green sphere: human back target x_h"]
        ref = f"{_REFERENCE * 100:.0f} cm"
        if self.force_scale > 0.0:
            lines.append(
                f"red arrow: interaction force F_hm, {ref} = {self.force_reference:.3g} N "
                f"(peak {self.force_peak:.3g} N)"
            )
        else:
            lines.append("red arrow: interaction force F_hm (zero or not logged: not drawn)")
        if self.torque_scale > 0.0:
            lines.append(
                f"purple bar: wearer torque tau_ez, {ref} = {self.torque_reference:.3g} N m "
                f"(peak {self.torque_peak:.3g} N m; towards the back's +y for tau_ez > 0)"
            )
        else:
            lines.append("purple bar: wearer torque tau_ez (zero or not logged: not drawn)")
        lines.append("cylinders: barrel on the link below the joint, rod on the bracket above")
        return lines


# ---------------------------------------------------------------------------------------------
# A run prepared for drawing
# ---------------------------------------------------------------------------------------------


def _hydraulics_from(params: Mapping[str, Any] | None) -> HydraulicParams:
    if not params:
        return load_hydraulic_params()
    names = {f.name for f in fields(HydraulicParams)}
    unknown = set(params) - names
    if unknown:  # a run saved by another version: draw with what this version knows
        print(
            f"exodyn view: ignoring unknown hydraulics parameters {sorted(unknown)}",
            file=sys.stderr,
        )
    values = {k: v for k, v in params.items() if k in names and k not in ("knee", "hip")}
    for joint in ("knee", "hip"):
        if joint in params:
            values[joint] = CylinderMount(**params[joint])
    return HydraulicParams(**values)


class _Run:
    """The signals of a result that the view uses, cut at the first non-finite q."""

    def __init__(self, result: SimulationResult) -> None:
        if not isinstance(result, SimulationResult):
            raise ParameterError(
                f"expected a SimulationResult (or a saved result folder), got "
                f"{type(result).__name__}"
            )
        if "q" not in result:
            raise ParameterError(
                "the result has no joint angles 'q' (N, 3): the view needs them to draw the leg"
            )
        t = np.asarray(result["t"], dtype=float)
        q = np.asarray(result["q"], dtype=float)
        if q.ndim != 2 or q.shape[1] != len(JOINT_NAMES):
            raise ParameterError(f"signal 'q' must have shape (N, 3), got {q.shape}")
        finite = np.all(np.isfinite(q), axis=1)
        n = int(np.argmin(finite)) if not finite.all() else len(t)
        if n == 0:
            raise ParameterError("the first sample of 'q' is not finite: nothing to draw")
        self.truncated = n < len(t)
        self.t = t[:n]
        self.q = q[:n]

        def optional(name: str, cols: int) -> np.ndarray | None:
            if name not in result:
                return None
            v = np.asarray(result[name], dtype=float)[:n].reshape(n, -1)
            if v.shape[1] != cols:
                raise ParameterError(f"signal {name!r} must have {cols} column(s), got {v.shape}")
            return np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0)

        self.x_h = optional("x_h", 2)
        self.force = optional("F_hm", 2)
        self.tau = optional("tau_ez", 1)
        plant = result.parameters.get("plant", {}) if isinstance(result.parameters, dict) else {}
        urdf = plant.get("urdf") if isinstance(plant, dict) else None
        if urdf is not None and not Path(urdf).is_file():
            print(
                f"exodyn view: the run's URDF {urdf} does not exist here; drawing the default "
                f"leg {default_urdf_path()}",
                file=sys.stderr,
            )
            urdf = None
        force_peak = float(np.max(np.hypot(*self.force.T))) if self.force is not None else 0.0
        torque_peak = float(np.max(np.abs(self.tau))) if self.tau is not None else 0.0
        self.scene = LegScene(
            urdf,
            _hydraulics_from(plant.get("hydraulics") if isinstance(plant, dict) else None),
            force_peak=force_peak,
            torque_peak=torque_peak,
        )
        self.title = _title(result)
        self.center, self.half_height, self.half_width = self._extent()

    @property
    def t0(self) -> float:
        return float(self.t[0])

    @property
    def t_end(self) -> float:
        return float(self.t[-1])

    def sample(self, tau: float) -> SceneFrame:
        """The scene at time ``tau`` (linear interpolation between the logged samples)."""
        t = self.t

        def at(v: np.ndarray | None) -> np.ndarray | None:
            if v is None:
                return None
            return np.array([np.interp(tau, t, v[:, i]) for i in range(v.shape[1])])

        tau_ez = at(self.tau)
        return self.scene.frame(
            at(self.q), at(self.x_h), at(self.force), None if tau_ez is None else tau_ez[0]
        )

    def times(self, fps: float) -> np.ndarray:
        """Frame times t0, t0 + 1/fps, ... and the last sample."""
        n = int(math.floor((self.t_end - self.t0) * fps + 1e-9))
        ts = self.t0 + np.arange(n + 1) / fps
        if self.t_end - ts[-1] > 1e-9:
            ts = np.append(ts, self.t_end)
        return ts

    def _extent(self) -> tuple[np.ndarray, float, float]:
        """Centre (2,) and half height/width (m) of what the run draws, with a margin."""
        idx = np.unique(np.linspace(0, len(self.t) - 1, min(len(self.t), 200)).astype(int))
        points = [np.array([[0.0, 0.0]])]
        for k in idx:
            self.scene._fk(self.q[k])
            pts = [self.scene.data.oMi[j].translation[:2] for j in range(self.scene.model.njoints)]
            pts.append(self.scene.data.oMf[self.scene.contact_frame].translation[:2])
            points.append(np.array(pts))
        if self.x_h is not None:
            points.append(self.x_h[idx])
        p = np.vstack(points)
        lo, hi = p.min(axis=0), p.max(axis=0)
        # room for the boxes and the arrow, and above the leg for the time and legend
        lo, hi = lo - 0.2, hi + np.array([0.2, 0.45])
        center = (lo + hi) / 2.0
        return center, float(hi[1] - lo[1]) / 2.0, float(hi[0] - lo[0]) / 2.0

    def camera_distance(self, aspect: float = _ASPECT) -> float:
        half = max(self.half_height, self.half_width / aspect)
        return half / math.tan(math.radians(_FOV) / 2.0)


def _title(result: SimulationResult) -> str:
    name = result.scenario.get("name") if isinstance(result.scenario, dict) else None
    parts = [str(name)] if name else []
    parts.append(result.controller)
    if result.status != "complete":
        parts.append(result.status)
    return " / ".join(parts)


def _as_result(folder_or_result: SimulationResult | str | os.PathLike[str]) -> SimulationResult:
    if isinstance(folder_or_result, SimulationResult):
        return folder_or_result
    if isinstance(folder_or_result, str | os.PathLike):
        return SimulationResult.load(folder_or_result)
    raise ParameterError(
        f"expected a SimulationResult or the folder of a saved one, got "
        f"{type(folder_or_result).__name__}"
    )


# ---------------------------------------------------------------------------------------------
# Live viewer
# ---------------------------------------------------------------------------------------------

_LIVE: meshcat.Visualizer | None = None

# meshcat's server (meshcat.servers.zmqserver) binds ZeroMQ to 127.0.0.1 but its web server
# (tornado's Application.listen without an address) to every interface; this runs it with the
# web server on 127.0.0.1 too.
_SERVER_SCRIPT = """
import sys
import tornado.web
_listen = tornado.web.Application.listen
def _loopback_listen(self, port, address=None, **kwargs):
    return _listen(self, port, "127.0.0.1", **kwargs)
tornado.web.Application.listen = _loopback_listen
from meshcat.servers import zmqserver
sys.argv = ["meshcat-server"]
zmqserver.main()
"""


def start_server(timeout: float = 30.0) -> meshcat.Visualizer:
    """Start a Meshcat server on 127.0.0.1 only and return a visualizer connected to it.

    The server is a subprocess (meshcat's ``meshcat.servers.zmqserver``, with its web server
    bound to 127.0.0.1 instead of every interface): ZeroMQ on tcp://127.0.0.1:6000 or the next
    free port, the page on http://127.0.0.1:7000/static/ or the next free port. Stop it with
    :func:`close_server` (:func:`close_live` for the shared one); it is killed at exit too.
    """
    import select
    import subprocess
    import tempfile

    stderr = tempfile.TemporaryFile()
    env = dict(os.environ)
    meshcat_root = str(Path(meshcat.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (meshcat_root, env.get("PYTHONPATH")) if p)
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", _SERVER_SCRIPT],
        bufsize=0,  # unbuffered: select() then sees every line that readline() has not read
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=stderr,
        env=env,
        start_new_session=True,  # not stopped by a Ctrl-C meant for the caller
    )
    atexit.register(_kill, proc)
    urls: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while len(urls) < 2:
        remaining = deadline - time.monotonic()
        ready = (
            select.select([proc.stdout], [], [], max(remaining, 0.0))[0] if remaining > 0 else []
        )
        line = proc.stdout.readline().decode("utf-8", "replace").strip() if ready else ""
        if "=" in line and line.split("=", 1)[0] in ("zmq_url", "web_url"):
            key, value = line.split("=", 1)
            urls[key] = value
        elif not ready or (not line and proc.poll() is not None):
            _kill(proc)
            stderr.seek(0)
            message = stderr.read().decode("utf-8", "replace")[-2000:]
            raise RuntimeError(
                "the Meshcat server did not start"
                + (" in time" if not ready else f" (exit code {proc.returncode})")
                + (f":\n{message}" if message else "")
            )
    stderr.close()
    if not (
        urls["zmq_url"].startswith("tcp://127.0.0.1:")
        and urls["web_url"].startswith("http://127.0.0.1:")
    ):
        _kill(proc)
        raise RuntimeError(f"the Meshcat server is not on loopback: {urls}; not serving the view")
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL; view_live does
        vis = meshcat.Visualizer(zmq_url=urls["zmq_url"])
    vis.window.server_proc = proc
    # a server that stops answering makes a command fail (zmq.Again) instead of hanging
    vis.window.zmq_socket.setsockopt(zmq.RCVTIMEO, _SERVER_TIMEOUT_MS)
    return vis


def _kill(proc: Any) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)
    if proc.stdout is not None:
        proc.stdout.close()


def live_visualizer() -> meshcat.Visualizer:
    """The shared live Meshcat visualizer, starting its server (:func:`start_server`, on
    127.0.0.1 only) on first use; it stops with :func:`close_live` or when the process exits.
    """
    global _LIVE
    if _LIVE is not None:
        proc = getattr(_LIVE.window, "server_proc", None)
        if proc is not None and proc.poll() is None:
            return _LIVE
        close_server(_LIVE)
        _LIVE = None
    _LIVE = start_server()
    return _LIVE


def close_server(vis: meshcat.Visualizer) -> None:
    """Close the ZeroMQ socket and stop the server process if this visualizer started it."""
    window = vis.window
    socket = getattr(window, "zmq_socket", None)
    if socket is not None:
        socket.close(linger=0)
    proc = getattr(window, "server_proc", None)
    if proc is not None:
        _kill(proc)
        if proc.stderr is not None:
            proc.stderr.close()


def close_live() -> None:
    """Stop the shared live Meshcat server started by :func:`view_live` (if any)."""
    global _LIVE
    if _LIVE is not None:
        close_server(_LIVE)
        _LIVE = None


atexit.register(close_live)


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
    result = _as_result(result)
    speed, fps = float(speed), float(fps)
    if not (math.isfinite(speed) and speed > 0.0):
        raise ParameterError(f"speed must be a positive number, got {speed!r}")
    if not (math.isfinite(fps) and fps > 0.0):
        raise ParameterError(f"fps must be a positive number, got {fps!r}")
    run = _Run(result)
    if vis is None:
        vis = live_visualizer()
    url = vis.url()
    print(f"exodyn view: Meshcat scene at {url}  (open it in a browser; served from 127.0.0.1)")
    for line in run.scene.legend():
        print(f"  {line}")
    if run.truncated:
        print(f"  q is not finite after t = {run.t_end:.6g} s: the view stops there")
    try:
        _play_live(vis, run, url, speed, fps, open_browser, wait_for_browser, replay)
    except zmq.Again as exc:
        raise RuntimeError(f"the Meshcat server of {url} stopped answering") from exc
    return vis


def _play_live(
    vis: meshcat.Visualizer,
    run: _Run,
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
    half_height = max(run.half_height, run.half_width / _ASPECT)  # what a 4:3 window shows
    x = run.center[0] - half_height * _ASPECT + width / 2.0 + 0.02
    y = run.center[1] + half_height - 0.1
    time_node = labels["time"]
    time_node.set_transform(_translation([x, y, 0.0]))
    for i, line in enumerate([run.title, *_short_legend(scene)]):
        node = labels[f"legend_{i}"]
        node.set_object(_text_object(line, width, 28))
        node.set_transform(_translation([x, y - 0.1 - 0.075 * i, 0.0]))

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
        _send_frame(vis, run.sample(tau))
        if elapsed - last_label >= 0.1 or tau >= run.t_end:
            time_node.set_object(_text_object(f"t = {tau:.2f} s", width, 40))
            last_label = elapsed
        if tau >= run.t_end:
            break
        next_time = start + (math.floor(elapsed / period) + 1) * period
        time.sleep(max(0.0, next_time - time.perf_counter()))
    if replay:
        vis.set_animation(_animation(run, fps=HTML_FPS), play=False)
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


def _send_frame(vis: meshcat.Visualizer, frame: SceneFrame) -> None:
    root = vis[ROOT]
    for path, matrix in frame.matrices().items():
        root[path].set_transform(matrix)


# ---------------------------------------------------------------------------------------------
# Offline HTML replay
# ---------------------------------------------------------------------------------------------


def _animation(run: _Run, fps: float) -> mc_animation.Animation:
    """The run as a Meshcat animation: one key per frame at ``fps`` frames per simulated s."""
    anim = mc_animation.Animation(default_framerate=fps)
    prefix = meshcat.path.Path(("meshcat", ROOT))
    for t in run.times(fps):
        frame_no = float((t - run.t0) * fps)
        frame = run.sample(float(t))
        for path, T in frame.poses.items():
            node = mc_animation.AnimationFrameVisualizer(anim, prefix.append(path), frame_no)
            node.set_transform(T)
        for path, s in frame.scales.items():
            node = mc_animation.AnimationFrameVisualizer(anim, prefix.append(path), frame_no)
            node.set_property("scale", "vector3", [float(x) for x in s])
    return anim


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


def _html(run: _Run, *, fps: float, speed: float, loop: bool) -> str:
    window = _RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    run.scene.draw_static(vis, center=run.center, distance=run.camera_distance())
    _draw_frame_static(vis, run.sample(run.t0))
    repetitions = 2**31 - 1 if loop else 1
    vis.set_animation(_animation(run, fps=fps), play=True, repetitions=repetitions)
    legend = [run.title, *run.scene.legend()]
    legend.append(
        "drag: rotate, right-drag: pan, wheel: zoom; Open Controls > Animations: "
        "pause, scrub, speed"
    )
    if run.truncated:
        legend.append(f"q is not finite after t = {run.t_end:.6g} s: the replay stops there")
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
    _send_frame(vis, frame)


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
    result = _as_result(result)
    fps, speed = float(fps), float(speed)
    if not (math.isfinite(fps) and fps > 0.0):
        raise ParameterError(f"fps must be a positive number, got {fps!r}")
    if not (math.isfinite(speed) and speed > 0.0):
        raise ParameterError(f"speed must be a positive number, got {speed!r}")
    run = _Run(result)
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
    result = _as_result(folder_or_result)
    if html is not None:
        path = write_html(result, html)
        print(f"exodyn view: replay written to {path} (open it in a browser; works offline)")
        return path
    return _InlineReplay(_html(_Run(result), fps=HTML_FPS, speed=1.0, loop=True), height)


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
