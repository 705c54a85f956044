"""The scene of a run: the leg from its URDF, the hydraulic cylinders between their mounts, the
back target, the force arrow and the torque bar, with their scales; one frame per sample.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from exodyn.errors import ModelError
from exodyn.hydraulics import Cylinder, CylinderMount, HydraulicParams, load_hydraulic_params
from exodyn.leg import CONTACT_FRAME, JOINT_NAMES, StanceLeg, default_urdf_path, load_leg
from sim.view.leg_visuals import PRIMITIVE_COLOR, LinkPrimitive, leg_visuals

__all__ = [
    "ASPECT",
    "CYLINDER_JOINTS",
    "FOV",
    "LegScene",
    "ROOT",
    "SceneFrame",
    "send_frame",
    "text_object",
    "translation",
    "visual_shape",
]

#: Joints driven by a cylinder, and for each the link that carries the ``b`` mount
#: ("child" or "parent" of the joint): the link below the joint, so the knee cylinder lies
#: along the shank and the hip cylinder along the thigh.
CYLINDER_JOINTS: dict[str, str] = {"knee": "parent", "hip": "parent"}

ROOT = "exodyn"  # every object of the scene lives under /meshcat/exodyn

_FORCE_COLOR = 0xD62728
_TARGET_COLOR = 0x2CA02C
_TORQUE_COLOR = 0x9467BD
_BARREL_COLOR = 0x4A5A6A
_ROD_COLOR = 0xC0C4C8
_PIN_COLOR = 0x202020
_ARROW_PEAK = 0.25  # m, longest arrow (peak force)
_BAR_PEAK = 0.20  # m, longest torque bar (peak |tau_ez|)
_REFERENCE = 0.10  # m, the length the legend quotes ("10 cm = ...")
FOV = 30.0  # deg, vertical field of view of the camera
ASPECT = 4.0 / 3.0  # width / height of the window the view is framed for
_EPS_SCALE = 1e-9  # scale of an object drawn with zero size (a zero scale is singular)


# ---------------------------------------------------------------------------------------------
# Small geometry helpers
# ---------------------------------------------------------------------------------------------


def translation(p: Iterable[float]) -> np.ndarray:
    """The 4x4 rigid transform translating by ``p`` (m; its first three entries)."""
    T = np.eye(4)
    T[:3, 3] = np.asarray(list(p), dtype=float)[:3]
    return T


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def rotation_x(angle: float) -> np.ndarray:
    """The 4x4 rotation by ``angle`` (rad) about x."""
    c, s = math.cos(angle), math.sin(angle)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def y_towards(origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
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


def text_object(text: str, width: float, font_size: int = 40) -> mg.Mesh:
    """A text label: a square plane with meshcat's ``_text`` canvas texture (black on clear)."""
    texture = mg.GenericTexture(
        {"type": "_text", "text": text, "font_size": font_size, "font_face": "sans-serif"}
    )
    material = mg.MeshBasicMaterial(map=texture, transparent=True, color=0xFFFFFF)
    return mg.Mesh(_Plane(width, width), material)


def visual_shape(g: Any) -> tuple[mg.Geometry, float, np.ndarray] | None:
    """(meshcat geometry, half depth along z, intrinsic transform) of a Pinocchio visual
    (box, sphere, cylinder, capsule, STL/OBJ/DAE mesh), or None."""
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
        return mg.Cylinder(h, r), h / 2.0, rotation_x(math.pi / 2)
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
        urdf: The leg: a loaded :class:`exodyn.StanceLeg` or its URDF, loaded with
            :func:`exodyn.load_leg` (default: :func:`exodyn.default_urdf_path`).
        hydraulics: Cylinder geometry (default: the packaged hydraulics.toml).
        force_peak: Peak |F_hm| of the run, N (sets the arrow scale; 0: no arrow).
        torque_peak: Peak |tau_ez| of the run, N m (sets the bar scale; 0: no bar).

    The visuals are those of :meth:`StanceLeg.visual_urdf` (no mesh the leg's check refused);
    a link left without one is drawn as a grey bar along it (:attr:`primitives`,
    :mod:`sim.view.leg_visuals`).

    Paths (under ``/meshcat/exodyn``): ``leg/<joint>/<visual>``, ``leg/<joint>/<link>_primitive``,
    ``cylinders/<joint>/barrel``
    and ``.../rod``, ``human_target``, ``force``, ``force/shaft``, ``force/head``,
    ``torque``, ``torque/bar``, ``labels/...``.
    """

    def __init__(
        self,
        urdf: StanceLeg | str | os.PathLike[str] | None = None,
        hydraulics: HydraulicParams | None = None,
        *,
        force_peak: float = 0.0,
        torque_peak: float = 0.0,
    ) -> None:
        if isinstance(urdf, StanceLeg):
            leg = urdf
        else:
            path = Path(urdf) if urdf is not None else default_urdf_path()
            if not path.is_file():
                raise FileNotFoundError(f"the leg's URDF {path} does not exist")
            leg = load_leg(path)  # checks the meshes, once: a MeshWarning per unusable one
        self.urdf_path = leg.urdf_path
        self.hydraulics = hydraulics if hydraulics is not None else load_hydraulic_params()
        self.model = leg.model  # read only: the view places frames in its own data
        self.primitives: tuple[LinkPrimitive, ...]
        self.visual, self.primitives = leg_visuals(leg, self.model)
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
        for p in self.primitives:
            front = max(front, abs(p.placement[2, 3]) + p.half_depth)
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
        return visual_shape(g)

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

    def forward_kinematics(self, q: np.ndarray) -> None:
        """Place the joints and frames of ``self.data`` at the joint angles ``q`` (rad)."""
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(self.model, self.data)

    def mount_points(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World (URDF base frame) positions (a mount, b mount) of each cylinder at ``q``."""
        self.forward_kinematics(q)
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
        self.forward_kinematics(q)
        poses: dict[str, np.ndarray] = {}
        scales: dict[str, np.ndarray] = {}
        for j in range(1, self.model.njoints):
            poses[f"leg/{self.joint_names[j]}"] = self.data.oMi[j].homogeneous.copy()
        for name, c in self.cylinders.items():
            A, B = self._mounts(c)
            poses[f"cylinders/{name}/barrel"] = y_towards(B, A - B)
            poses[f"cylinders/{name}/rod"] = y_towards(A, B - A)
        contact = self.data.oMf[self.contact_frame]
        p_c = contact.translation.copy()
        p_c[2] = self.z_front
        if x_h is not None:
            poses["human_target"] = translation([x_h[0], x_h[1], self.z_front])
        if self.force_scale > 0.0 and force is not None:
            f = np.array([force[0], force[1], 0.0])
            length = float(np.linalg.norm(f)) * self.force_scale
            if length > 0.0:
                self._last_force_dir = f / np.linalg.norm(f)
            poses["force"] = y_towards(p_c, self._last_force_dir)
            head = self._arrow_head
            shaft = max(length - head, _EPS_SCALE)
            k = max(min(1.0, length / head), _EPS_SCALE)
            scales["force/shaft"] = np.array([1.0, shaft, 1.0])
            poses["force/head"] = translation([0.0, shaft if length > head else 0.0, 0.0])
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
        root.set_transform(rotation_x(math.pi / 2) @ translation([-center[0], -center[1], 0.0]))
        camera = vis["/Cameras/default/rotated/<object>"]
        camera.set_property("position", [0.0, 0.0, float(distance)])
        camera.set_property("fov", FOV)
        # no background texture: the page's white shows through the transparent canvas
        vis["/Background"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        # the grid as the floor, under the foot
        floor = self._floor_height()
        vis["/Grid"].set_transform(translation([0.0, 0.0, floor - center[1]]))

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
        for p in self.primitives:
            node = root[f"leg/{self.joint_names[p.joint]}/{p.link}_primitive"]
            node.set_object(mg.Box(list(p.size)), mg.MeshPhongMaterial(color=PRIMITIVE_COLOR))
            node.set_transform(p.placement)

        pin_material = mg.MeshPhongMaterial(color=_PIN_COLOR)
        for name, c in self.cylinders.items():
            for which, joint, local in (("a", c.a_joint, c.a_local), ("b", c.b_joint, c.b_local)):
                # a pin from the link (z = 0) out to the cylinder's plane
                pin_node = root[f"leg/{self.joint_names[joint]}/{name}_mount_{which}"]
                pin_node.set_object(mg.Cylinder(self.z_cylinder + 0.015, 0.006), pin_material)
                pin_node.set_transform(
                    translation([local[0], local[1], local[2] / 2.0]) @ rotation_x(math.pi / 2)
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
                translation([*(origin[:2] + v / 2.0), self.z_cylinder - 0.02])
                @ _rot_z(math.atan2(v[1], v[0]))
            )
            barrel = root[f"cylinders/{name}/barrel"]
            body = barrel["body"]
            body.set_object(
                mg.Cylinder(c.barrel_length, c.barrel_radius),
                mg.MeshPhongMaterial(color=_BARREL_COLOR, opacity=0.45),
            )
            body.set_transform(translation([0.0, c.barrel_length / 2.0, 0.0]))
            rod = root[f"cylinders/{name}/rod"]
            rod["body"].set_object(
                mg.Cylinder(c.rod_length, c.rod_radius), mg.MeshPhongMaterial(color=_ROD_COLOR)
            )
            rod["body"].set_transform(translation([0.0, c.rod_length / 2.0, 0.0]))
            rod["piston"].set_object(
                mg.Cylinder(0.012, c.piston_radius), mg.MeshPhongMaterial(color=_ROD_COLOR)
            )
            rod["piston"].set_transform(translation([0.0, c.rod_length, 0.0]))

        root["human_target"].set_object(mg.Sphere(0.02), mg.MeshPhongMaterial(color=_TARGET_COLOR))
        if self.force_scale > 0.0:
            red = mg.MeshPhongMaterial(color=_FORCE_COLOR)
            root["force/shaft/body"].set_object(mg.Cylinder(1.0, 0.008), red)
            root["force/shaft/body"].set_transform(translation([0.0, 0.5, 0.0]))
            head = self._arrow_head
            root["force/head/cone"].set_object(
                mg.Cylinder(head, radiusTop=0.0, radiusBottom=0.022), red
            )
            root["force/head/cone"].set_transform(translation([0.0, head / 2.0, 0.0]))
        if self.torque_scale > 0.0:
            root["torque/bar/box"].set_object(
                mg.Box([0.025, 1.0, 0.025]), mg.MeshPhongMaterial(color=_TORQUE_COLOR)
            )
            root["torque/bar/box"].set_transform(translation([0.0, 0.5, 0.0]))

    def _floor_height(self) -> float:
        """Lowest point of the fixed (universe) visuals, m (0 if none)."""
        low = []
        for g, shape in zip(self.visual.geometryObjects, self._shapes, strict=True):
            if g.parentJoint == 0 and shape is not None and type(g.geometry).__name__ == "Box":
                low.append(g.placement.translation[1] - float(g.geometry.halfSide[1]))
        low.extend(float(p.corners()[:, 1].min()) for p in self.primitives if p.joint == 0)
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
        if self.primitives:
            names = ", ".join(p.link for p in self.primitives)
            lines.append(f"grey bars: links drawn without their mesh ({names})")
        return lines


def send_frame(vis: meshcat.Visualizer, frame: SceneFrame) -> None:
    """Send one frame's transforms (pose times scale) to the scene under :data:`ROOT`."""
    root = vis[ROOT]
    for path, matrix in frame.matrices().items():
        root[path].set_transform(matrix)
