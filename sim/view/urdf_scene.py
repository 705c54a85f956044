"""The scene of a plant family drawn from its own URDF (:class:`exodyn.family.UrdfScene`): the
URDF's visual geometry placed by Pinocchio forward kinematics of every logged configuration,
points drawn as spheres (markers), forces drawn as arrows at URDF frames, and the ground.

Kinematics (docs/design.md §1, §10.1): the model is ``pinocchio.buildModelFromUrdf(urdf,
JointModelPlanar())`` for a planar root, ``buildModelFromUrdf(urdf)`` for a fixed one; at a
configuration q every joint's placement ``oMi`` and frame's ``oMf`` (world, m) come from
``forwardKinematics`` and ``updateFramePlacements``. A visual is drawn at ``oMi[j] M_g`` (its
URDF placement ``M_g`` in the frame of its joint j), an arrow from a frame's origin ``p`` to
``p + s F`` (``s`` m/N, ``F`` the world force, N), a marker at its signal's (x, y) (m).

With a planar root the view follows the root's x: every moving object lives under the node
``world``, translated by ``-x_root(t)``, so the model stays in the middle of the view and the
ground (a strip at y <= 0 with a mark every :data:`GROUND_MARK_STEP` m) slides by.

Paths (under ``/meshcat/exodyn``): ``world/model/<joint>/<visual>``, ``world/ground``,
``world/ground_marks/<k>``, ``world/markers/<name>``, ``world/arrows/<name>`` with
``shaft/body`` and ``head/cone``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

from exodyn.errors import ModelError, ParameterError
from exodyn.family import Arrow, LinkStyle, Marker, UrdfScene
from sim.results.result import SimulationResult
from sim.view.leg_visuals import PRIMITIVE_COLOR, link_primitive
from sim.view.scene import (
    FOV,
    ROOT,
    SceneFrame,
    rotation_x,
    translation,
    visual_shape,
    y_towards,
)

__all__ = ["GROUND_MARK_STEP", "UrdfModelScene", "UrdfRun"]

#: Spacing of the marks on the ground (m): they make the sliding ground visible.
GROUND_MARK_STEP = 0.5
_GROUND_COLOR = 0xB8B0A0
_MARK_COLOR = 0x505050
_EPS_SCALE = 1e-9  # scale of an object drawn with zero size (a zero scale is singular)
_REFERENCE = 0.10  # m, the arrow length the legend quotes ("10 cm = ... N")


def _rgba_to_hex(rgba) -> tuple[int, float]:
    r, g, b, a = (float(c) for c in list(rgba)[:4])
    to8 = [max(0, min(255, round(255 * c))) for c in (r, g, b)]
    return (to8[0] << 16) | (to8[1] << 8) | to8[2], a


class UrdfModelScene:
    """A URDF model, its markers, force arrows and the ground, placed from one sample.

    Args:
        spec: What the family draws (:class:`exodyn.family.UrdfScene`).
        urdf: The model file.
        family: The family's name (legend).
        markers, arrows: The markers and arrows of ``spec`` the run can draw (default all).

    ``force_scale`` and ``torque_scale`` are 0 (the stance leg's single arrow and bar scales;
    this scene's arrows carry their own, :attr:`exodyn.family.Arrow.scale`).
    """

    force_scale = 0.0
    torque_scale = 0.0
    arrow_head = 0.04  # m, length of an arrowhead

    def __init__(
        self,
        spec: UrdfScene,
        urdf: str | Path,
        family: str,
        *,
        markers: tuple[Marker, ...] | None = None,
        arrows: tuple[Arrow, ...] | None = None,
    ) -> None:
        self.spec, self.family = spec, family
        self.urdf_path = Path(urdf)
        if not self.urdf_path.is_file():
            raise ModelError(f"the {family} scene's URDF {self.urdf_path} does not exist")
        path = str(self.urdf_path)
        try:
            if spec.root == "planar":
                self.model = pin.buildModelFromUrdf(path, pin.JointModelPlanar())
            else:
                self.model = pin.buildModelFromUrdf(path)
        except Exception as exc:  # Pinocchio's parser: a C++ message
            raise ModelError(f"{path}: Pinocchio could not build the model: {exc}") from None
        self.data = self.model.createData()
        self.markers = spec.markers if markers is None else markers
        self.arrows = spec.arrows if arrows is None else arrows
        for a in self.arrows:
            if not self.model.existFrame(a.frame):
                raise ModelError(f"{path}: arrow {a.name!r}: no frame {a.frame!r}")
        self._arrow_frames = {a.name: self.model.getFrameId(a.frame) for a in self.arrows}
        self._last_dir = {a.name: np.array([0.0, 1.0]) for a in self.arrows}
        self.visual, self.primitives = self._visuals()
        self._shapes = [visual_shape(g) for g in self.visual.geometryObjects]
        front = 0.0
        for g, shape in zip(self.visual.geometryObjects, self._shapes, strict=True):
            if shape is not None:
                depth = self.style(self._link(g)).depth
                front = max(front, abs(g.placement.translation[2] + depth) + shape[1])
        for p in self.primitives:
            front = max(front, abs(p.placement[2, 3]) + p.half_depth)
        self.z_front = front + 0.04  # m: markers and arrows in front of every visual
        self.ground_span = (-1.0, 1.0)  # m, x range of the ground (set by the run)

    # --- construction -------------------------------------------------------------------------

    def _visuals(self):
        try:
            visual = pin.buildGeomFromUrdf(
                self.model,
                str(self.urdf_path),
                pin.GeometryType.VISUAL,
                package_dirs=[str(self.urdf_path.parent)],
            )
            return visual, ()
        except Exception as exc:  # a mesh coal's loader rejects: every link a primitive
            first = next((ln for ln in str(exc).splitlines() if ln.strip()), type(exc).__name__)
            print(
                f"exodyn view: {self.urdf_path}: the visual geometry could not be loaded "
                f"({first.strip()}); the links are drawn as primitives",
                file=sys.stderr,
            )
        links = [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]
        prims = (link_primitive(self.model, link) for link in links)
        return pin.GeometryModel(), tuple(p for p in prims if p is not None)

    def _link(self, g) -> str:
        return self.model.frames[g.parentFrame].name

    def style(self, link: str) -> LinkStyle:
        """The first :class:`LinkStyle` whose prefix starts ``link`` (default: none)."""
        for s in self.spec.link_styles:
            if link.startswith(s.prefix):
                return s
        return LinkStyle("")

    # --- kinematics ---------------------------------------------------------------------------

    def forward_kinematics(self, q: np.ndarray) -> None:
        """Place the joints and frames of :attr:`data` at the configuration ``q`` (nq,)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise ParameterError(f"configuration must have shape ({self.model.nq},), got {q.shape}")
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def frame_placement(self, name: str) -> np.ndarray:
        """4x4 world placement of the frame ``name`` at the last configuration placed."""
        if not self.model.existFrame(name):
            raise ModelError(f"{self.urdf_path}: no frame {name!r}")
        return self.data.oMf[self.model.getFrameId(name)].homogeneous.copy()

    @property
    def following(self) -> bool:
        """Whether the view follows the root's x (a planar root and ``spec.follow``)."""
        return self.spec.root == "planar" and self.spec.follow

    def follow_x(self, q: np.ndarray) -> float:
        """The x (m) the view follows at ``q``: the planar root's (0 when not following)."""
        return float(q[0]) if self.following else 0.0

    def _arrow_geometry(
        self, name: str, force: np.ndarray, scale: float, poses: dict, scales: dict
    ) -> None:
        """Pose the arrow ``name``: from its frame's origin, length scale |force|."""
        anchor = self.data.oMf[self._arrow_frames[name]].translation
        f = np.asarray(force, dtype=float)[:2]
        length = float(np.hypot(f[0], f[1])) * scale
        if length > 0.0:
            self._last_dir[name] = f / np.hypot(f[0], f[1])
        path = f"world/arrows/{name}"
        poses[path] = y_towards(
            np.array([anchor[0], anchor[1], self.z_front]), np.append(self._last_dir[name], 0.0)
        )
        head = self.arrow_head
        shaft = max(length - head, _EPS_SCALE)
        k = max(min(1.0, length / head), _EPS_SCALE)
        scales[f"{path}/shaft"] = np.array([1.0, shaft, 1.0])
        poses[f"{path}/head"] = translation([0.0, shaft if length > head else 0.0, 0.0])
        scales[f"{path}/head"] = np.array([k, k, k])

    def frame(
        self,
        q: np.ndarray,
        markers: Mapping[str, np.ndarray] | None = None,
        forces: Mapping[str, np.ndarray] | None = None,
    ) -> SceneFrame:
        """Poses and scales of every moving node for one sample: the configuration ``q``
        (nq,), each marker's (x, y) (m) and each arrow's world force (N)."""
        self.forward_kinematics(q)
        poses: dict[str, np.ndarray] = {"world": translation([-self.follow_x(q), 0.0, 0.0])}
        scales: dict[str, np.ndarray] = {}
        for j in range(1, self.model.njoints):
            poses[f"world/model/{self.model.names[j]}"] = self.data.oMi[j].homogeneous.copy()
        for m in self.markers:
            if markers is not None and m.name in markers:
                x, y = markers[m.name][:2]
                poses[f"world/markers/{m.name}"] = translation([x, y, self.z_front])
        for a in self.arrows:
            if forces is not None and a.name in forces:
                self._arrow_geometry(a.name, forces[a.name], a.scale, poses, scales)
        return SceneFrame(poses, scales)

    def points(
        self, q: np.ndarray, markers: Mapping[str, np.ndarray], forces: Mapping[str, np.ndarray]
    ) -> np.ndarray:
        """(k, 2) x-y points of one sample (frames, the visual boxes' corners, markers, arrow
        tips), m, relative to the followed x (for the camera's framing)."""
        self.forward_kinematics(q)
        # the frames that move (with a followed root, the world's own would spread the extent
        # over the whole run)
        pts = [
            self.data.oMf[i].translation[:2]
            for i, f in enumerate(self.model.frames)
            if f.parentJoint > 0 or not self.following
        ]
        for g in self.visual.geometryObjects:  # the visuals' boxes (their corners)
            M = self.data.oMi[g.parentJoint] * g.placement
            half = np.asarray(getattr(g.geometry, "halfSide", np.zeros(3)), dtype=float)
            corners = np.array([[sx, sy, 0.0] for sx in (-1, 1) for sy in (-1, 1)]) * half
            pts.extend((corners @ M.rotation.T + M.translation)[:, :2])
        pts.extend(np.asarray(v, dtype=float)[:2] for v in markers.values())
        for a in self.arrows:
            if a.name in forces:
                p = self.data.oMf[self._arrow_frames[a.name]].translation[:2]
                pts.append(p + a.scale * np.asarray(forces[a.name], dtype=float)[:2])
        return np.array(pts) - np.array([self.follow_x(q), 0.0])

    # --- drawing ------------------------------------------------------------------------------

    def draw_static(self, vis: meshcat.Visualizer, *, center: np.ndarray, distance: float) -> None:
        """Create every object (once), the camera and the background, as the leg's scene does;
        ``center`` (2,) is the point put in the middle of the view (relative to the followed x)."""
        root = vis[ROOT]
        root.set_transform(rotation_x(math.pi / 2) @ translation([-center[0], -center[1], 0.0]))
        camera = vis["/Cameras/default/rotated/<object>"]
        camera.set_property("position", [0.0, 0.0, float(distance)])
        camera.set_property("fov", FOV)
        vis["/Background"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Grid"].set_property("visible", False)  # fixed in the world: it would not follow
        world = root["world"]
        for g, shape in zip(self.visual.geometryObjects, self._shapes, strict=True):
            if shape is None:
                print(
                    f"exodyn view: visual {g.name!r} ({type(g.geometry).__name__}) is not drawn",
                    file=sys.stderr,
                )
                continue
            geometry, _, intrinsic = shape
            style = self.style(self._link(g))
            color, opacity = _rgba_to_hex(np.asarray(g.meshColor) * [*[style.shade] * 3, 1.0])
            node = world[f"model/{self.model.names[g.parentJoint]}/{g.name}"]
            node.set_object(geometry, mg.MeshPhongMaterial(color=color, opacity=opacity))
            node.set_transform(
                translation([0.0, 0.0, style.depth]) @ g.placement.homogeneous @ intrinsic
            )
        for p in self.primitives:
            node = world[f"model/{self.model.names[p.joint]}/{p.link}_primitive"]
            node.set_object(mg.Box(list(p.size)), mg.MeshPhongMaterial(color=PRIMITIVE_COLOR))
            node.set_transform(p.placement)
        if self.spec.ground:
            self._draw_ground(world)
        for m in self.markers:
            world[f"markers/{m.name}"].set_object(
                mg.Sphere(m.radius), mg.MeshPhongMaterial(color=m.color)
            )
        for a in self.arrows:
            material = mg.MeshPhongMaterial(color=a.color)
            node = world[f"arrows/{a.name}"]
            node["shaft/body"].set_object(mg.Cylinder(1.0, 0.007), material)
            node["shaft/body"].set_transform(translation([0.0, 0.5, 0.0]))
            head = self.arrow_head
            node["head/cone"].set_object(
                mg.Cylinder(head, radiusTop=0.0, radiusBottom=0.018), material
            )
            node["head/cone"].set_transform(translation([0.0, head / 2.0, 0.0]))

    def _draw_ground(self, world: meshcat.Visualizer) -> None:
        """A strip 2 cm thick with its top at y = 0 over :attr:`ground_span`, and its marks."""
        lo, hi = self.ground_span
        depth = 2.0 * self.z_front + 0.2
        world["ground"].set_object(
            mg.Box([hi - lo, 0.02, depth]), mg.MeshPhongMaterial(color=_GROUND_COLOR)
        )
        world["ground"].set_transform(translation([(lo + hi) / 2.0, -0.01, 0.0]))
        mark = mg.Box([0.02, 0.022, depth + 0.002])
        material = mg.MeshPhongMaterial(color=_MARK_COLOR)
        first = math.ceil(lo / GROUND_MARK_STEP)
        for k in range(first, math.floor(hi / GROUND_MARK_STEP) + 1):
            node = world[f"ground_marks/{k - first}"]
            node.set_object(mark, material)
            node.set_transform(translation([k * GROUND_MARK_STEP, -0.01, 0.0]))

    def legend(self) -> list[str]:
        """Lines explaining what is drawn and the arrows' scales."""
        lines = [self.spec.description or f"{self.family}: drawn from its URDF"]
        lines.append(f"model: {self.urdf_path.name} (x forward, y up)")
        seen: dict[str, list[str]] = {}
        for m in self.markers:
            seen.setdefault(m.label or f"spheres: {m.name}", []).append(m.name)
        lines.extend(f"{label} ({', '.join(names)})" for label, names in seen.items())
        arrows: dict[tuple[str, float], list[str]] = {}
        for a in self.arrows:
            arrows.setdefault((a.label or f"arrow {a.name}", a.scale), []).append(a.name)
        for (label, scale), names in arrows.items():
            lines.append(
                f"{label} ({', '.join(names)}): {_REFERENCE * 100:.0f} cm = "
                f"{_REFERENCE / scale:.3g} N"
            )
        if self.spec.ground:
            lines.append(f"ground y = 0, a mark every {GROUND_MARK_STEP:g} m")
        if self.following:
            lines.append("the view follows the root's x")
        return lines


class UrdfRun:
    """The samples of a run that a :class:`UrdfModelScene` draws: configurations (N, nq),
    marker positions and arrow forces (N, 2 each), cut at the first sample whose configuration
    is not finite; :meth:`sample` interpolates between them (``pinocchio.interpolate`` for q,
    linearly for the rest)."""

    def __init__(self, result: SimulationResult, spec: UrdfScene, family: str) -> None:
        t = np.asarray(result["t"], dtype=float)
        for name in spec.needs:
            if name not in result:
                raise ParameterError(
                    f"the result has no signal {name!r}: the {family} scene needs it"
                )
        signals = {name: np.asarray(result[name]) for name in spec.needs}
        signals["t"] = t
        markers = tuple(m for m in spec.markers if self._present(result, (m.signal,), m.name))
        arrows = tuple(a for a in spec.arrows if self._present(result, a.signals, a.name))
        for name in {m.signal for m in markers} | {s for a in arrows for s in a.signals}:
            signals[name] = np.asarray(result[name], dtype=float)
        Q = np.asarray(spec.configuration(signals), dtype=float)
        if Q.ndim != 2 or Q.shape[0] != len(t):
            raise ModelError(
                f"the {family} scene's configuration has shape {Q.shape}, expected ({len(t)}, nq)"
            )
        finite = np.all(np.isfinite(Q), axis=1)
        n = len(t) if finite.all() else int(np.argmin(finite))
        if n == 0:
            raise ParameterError(
                f"the first sample of {', '.join(spec.needs)} is not finite: nothing to draw"
            )
        self.truncated = n < len(t)
        self.cut_signal = ", ".join(spec.needs)
        self.t, self.Q = t[:n], Q[:n]

        def clean(v: np.ndarray) -> np.ndarray:
            return np.nan_to_num(v[:n], nan=0.0, posinf=0.0, neginf=0.0)

        self.markers = {m.name: clean(m.positions(signals)) for m in markers}
        forces = {a.name: clean(a.vectors(signals)) for a in arrows}
        # an arrow whose force is zero throughout is not drawn at all
        self.forces = {k: v for k, v in forces.items() if np.any(v != 0.0)}
        self.scene = UrdfModelScene(
            spec,
            spec.urdf(result.parameters),
            family,
            markers=markers,
            arrows=tuple(a for a in arrows if a.name in self.forces),
        )
        if Q.shape[1] != self.scene.model.nq:
            raise ModelError(
                f"the {family} scene's configuration has {Q.shape[1]} columns, the model "
                f"{self.scene.urdf_path.name} has nq = {self.scene.model.nq}"
            )
        self.center, self.half_height, self.half_width = self._extent()

    @staticmethod
    def _present(result: SimulationResult, names: tuple[str, ...], what: str) -> bool:
        missing = [n for n in names if n not in result]
        if missing:
            print(
                f"exodyn view: no signal {missing[0]!r} in the result: {what} not drawn",
                file=sys.stderr,
            )
        return not missing

    def values(self, k: int) -> tuple[np.ndarray, dict, dict]:
        """(q, markers, forces) of sample ``k``."""
        return (
            self.Q[k],
            {name: v[k] for name, v in self.markers.items()},
            {name: v[k] for name, v in self.forces.items()},
        )

    def sample(self, tau: float) -> SceneFrame:
        """The scene at time ``tau`` (s), interpolated between the logged samples."""
        t = self.t
        k = int(np.clip(np.searchsorted(t, tau, side="right") - 1, 0, len(t) - 1))
        if k + 1 < len(t) and t[k + 1] > t[k]:
            alpha = float(np.clip((tau - t[k]) / (t[k + 1] - t[k]), 0.0, 1.0))
        else:
            alpha = 0.0
        if alpha == 0.0:
            q, markers, forces = self.values(k)
        else:
            q = pin.interpolate(self.scene.model, self.Q[k], self.Q[k + 1], alpha)
            markers = {n: (1 - alpha) * v[k] + alpha * v[k + 1] for n, v in self.markers.items()}
            forces = {n: (1 - alpha) * v[k] + alpha * v[k + 1] for n, v in self.forces.items()}
        return self.scene.frame(q, markers, forces)

    def _extent(self) -> tuple[np.ndarray, float, float]:
        """Centre (2,) and half height/width (m) of what the run draws (relative to the
        followed x), with a margin; sets the ground's span to the whole run."""
        idx = np.unique(np.linspace(0, len(self.t) - 1, min(len(self.t), 200)).astype(int))
        p = np.vstack([self.scene.points(*self.values(k)) for k in idx])
        if self.scene.spec.ground:
            p = np.vstack([p, [[p[0, 0], -0.05]]])
        lo, hi = p.min(axis=0) - 0.2, p.max(axis=0) + np.array([0.2, 0.45])
        center = (lo + hi) / 2.0
        half_height, half_width = float(hi[1] - lo[1]) / 2.0, float(hi[0] - lo[0]) / 2.0
        follow = np.array([self.scene.follow_x(q) for q in self.Q])
        reach = 2.0 * max(half_width, half_height) + 1.0
        self.scene.ground_span = (
            float(follow.min() + center[0] - reach),
            float(follow.max() + center[0] + reach),
        )
        return center, half_height, half_width
