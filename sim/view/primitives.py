"""The scene of a plant family without a URDF: the primitive bodies its
:attr:`~exodyn.family.PlantFamily.scene` declares (:class:`~exodyn.family.SceneBody`), each
fixed, moved along x by a logged signal, or stretched along x to it (docs/architecture.md).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import meshcat
import meshcat.geometry as mg
import numpy as np

from exodyn.errors import ParameterError
from exodyn.family import SceneBody
from sim.view.scene import FOV, ROOT, SceneFrame, rotation_x, translation

__all__ = ["PrimitiveScene"]

_EPS_SCALE = 1e-9


class PrimitiveScene:
    """Boxes and spheres in the view's x-y plane, placed from one sample's signal values.

    Paths (under ``/meshcat/exodyn``): ``bodies/<name>``. ``force_scale`` and
    ``torque_scale`` are 0: this scene draws no force arrow nor torque bar."""

    force_scale = 0.0
    torque_scale = 0.0

    def __init__(self, bodies: tuple[SceneBody, ...], family: str) -> None:
        for b in bodies:
            if b.shape not in ("box", "sphere"):
                raise ParameterError(f"scene body {b.name!r}: shape must be box or sphere")
        self.bodies = bodies
        self.family = family

    @property
    def signals(self) -> tuple[str, ...]:
        """The scalar signals the scene follows."""
        names = [b.moves_with or b.stretches_to for b in self.bodies]
        return tuple(dict.fromkeys(n for n in names if n))

    def _placement(self, b: SceneBody, values: Mapping[str, float]) -> tuple[np.ndarray, float]:
        """(pose, x scale) of body ``b``."""
        x, y, z = b.origin
        if b.moves_with is not None:
            return translation([x + values[b.moves_with], y, z]), 1.0
        if b.stretches_to is not None:
            left = x - b.size[0] / 2.0
            length = max(b.size[0] + values[b.stretches_to], _EPS_SCALE)
            return translation([left + length / 2.0, y, z]), length / b.size[0]
        return translation([x, y, z]), 1.0

    def frame(self, values: Mapping[str, float]) -> SceneFrame:
        """Poses and scales of the moving bodies for one sample."""
        poses: dict[str, np.ndarray] = {}
        scales: dict[str, np.ndarray] = {}
        for b in self.bodies:
            if b.moves_with is None and b.stretches_to is None:
                continue
            T, sx = self._placement(b, values)
            poses[f"bodies/{b.name}"] = T
            if b.stretches_to is not None:
                scales[f"bodies/{b.name}"] = np.array([sx, 1.0, 1.0])
        return SceneFrame(poses, scales)

    def points(self, values: Mapping[str, float]) -> np.ndarray:
        """The x-y extreme points of every body for one sample (for the camera's framing)."""
        pts = []
        for b in self.bodies:
            T, sx = self._placement(b, values)
            c = T[:2, 3]
            half = np.array([b.size[0] * sx, b.size[1]]) / 2.0 if b.shape == "box" else b.size[0]
            pts.extend([c - half, c + half])
        return np.array(pts)

    def draw_static(self, vis: meshcat.Visualizer, *, center: np.ndarray, distance: float) -> None:
        """Create every body, the camera and the background (as the leg's scene does)."""
        root = vis[ROOT]
        root.set_transform(rotation_x(math.pi / 2) @ translation([-center[0], -center[1], 0.0]))
        camera = vis["/Cameras/default/rotated/<object>"]
        camera.set_property("position", [0.0, 0.0, float(distance)])
        camera.set_property("fov", FOV)
        vis["/Background"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        zero = dict.fromkeys(self.signals, 0.0)
        for b in self.bodies:
            geometry = mg.Box(list(b.size)) if b.shape == "box" else mg.Sphere(b.size[0])
            node = root[f"bodies/{b.name}"]
            node.set_object(geometry, mg.MeshPhongMaterial(color=b.color, opacity=b.opacity))
            T, sx = self._placement(b, zero)
            node.set_transform(T @ np.diag([sx, 1.0, 1.0, 1.0]))

    def legend(self) -> list[str]:
        """Lines explaining the bodies."""
        lines = [f"{self.family}: primitive scene (no URDF), x to the right"]
        for b in self.bodies:
            if b.moves_with is not None:
                lines.append(f"{b.name}: moves with {b.moves_with} (m)")
            elif b.stretches_to is not None:
                lines.append(f"{b.name}: stretches with {b.stretches_to} (m)")
        return lines
