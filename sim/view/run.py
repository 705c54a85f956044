"""A run prepared for drawing: the signals the view uses, sampled at any time, and its Meshcat
animation.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import meshcat
import meshcat.animation as mc_animation
import numpy as np

from exodyn.errors import ParameterError
from exodyn.hydraulics import CylinderMount, HydraulicParams, load_hydraulic_params
from exodyn.leg import JOINT_NAMES, default_urdf_path
from sim.results.result import SimulationResult
from sim.view.primitives import PrimitiveScene
from sim.view.scene import ASPECT, FOV, ROOT, LegScene, SceneFrame
from sim.view.urdf_scene import UrdfRun

__all__ = [
    "Run",
    "animation",
    "as_result",
]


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


class Run:
    """The signals of a result that the view uses, cut at the first non-finite sample of the
    signals that place the scene: for a family drawn from its own URDF
    (:attr:`exodyn.family.PlantFamily.urdf_scene`, :mod:`sim.view.urdf_scene`) those its
    configuration reads, for a family with a primitive scene
    (:attr:`exodyn.family.PlantFamily.scene`) the signals its bodies follow, else (the stance
    leg, drawn from its URDF) the joint angles q."""

    def __init__(self, result: SimulationResult) -> None:
        if not isinstance(result, SimulationResult):
            raise ParameterError(
                f"expected a SimulationResult (or a saved result folder), got "
                f"{type(result).__name__}"
            )
        self.title = _title(result)
        family = result.family
        self.urdf_run: UrdfRun | None = None
        if family.urdf_scene is not None:
            self._init_urdf(result, family.urdf_scene, family.name)
            return
        if family.scene is not None:
            self._init_primitive(result, family.scene, family.name)
            return
        self.primitive: dict[str, np.ndarray] | None = None
        self.cut_signal = "q"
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
        self.center, self.half_height, self.half_width = self._extent()

    def _init_urdf(self, result: SimulationResult, spec: Any, family: str) -> None:
        run = UrdfRun(result, spec, family)
        self.urdf_run, self.primitive, self.scene = run, None, run.scene
        self.t, self.truncated, self.cut_signal = run.t, run.truncated, run.cut_signal
        self.center, self.half_height, self.half_width = run.center, run.half_height, run.half_width

    def _init_primitive(self, result: SimulationResult, bodies: tuple, family: str) -> None:
        scene = PrimitiveScene(bodies, family)
        t = np.asarray(result["t"], dtype=float)
        values = {}
        for name in scene.signals:
            if name not in result:
                raise ParameterError(
                    f"the result has no signal {name!r}: the {family} scene needs it"
                )
            values[name] = np.asarray(result[name], dtype=float).reshape(len(t), -1)[:, 0]
        finite = np.all([np.isfinite(v) for v in values.values()], axis=0) if values else None
        n = len(t) if finite is None or finite.all() else int(np.argmin(finite))
        if n == 0:
            raise ParameterError(
                f"the first sample of {', '.join(values)} is not finite: nothing to draw"
            )
        self.truncated = n < len(t)
        self.cut_signal = ", ".join(values) or "t"
        self.t = t[:n]
        self.primitive = {k: v[:n] for k, v in values.items()}
        self.scene = scene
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
        if self.urdf_run is not None:
            return self.urdf_run.sample(tau)
        if self.primitive is not None:
            return self.scene.frame(
                {k: float(np.interp(tau, t, v)) for k, v in self.primitive.items()}
            )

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
        if self.primitive is not None:
            p = np.vstack(
                [self.scene.points({k: v[i] for k, v in self.primitive.items()}) for i in idx]
            )
            lo, hi = p.min(axis=0) - 0.1, p.max(axis=0) + np.array([0.1, 0.3])
            center = (lo + hi) / 2.0
            return center, float(hi[1] - lo[1]) / 2.0, float(hi[0] - lo[0]) / 2.0
        points = [np.array([[0.0, 0.0]])]
        for k in idx:
            self.scene.forward_kinematics(self.q[k])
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

    def camera_distance(self, aspect: float = ASPECT) -> float:
        half = max(self.half_height, self.half_width / aspect)
        return half / math.tan(math.radians(FOV) / 2.0)


def _title(result: SimulationResult) -> str:
    name = result.scenario.get("name") if isinstance(result.scenario, dict) else None
    parts = [str(name)] if name else []
    parts.append(result.controller)
    if result.status != "complete":
        parts.append(result.status)
    return " / ".join(parts)


def as_result(folder_or_result: SimulationResult | str | os.PathLike[str]) -> SimulationResult:
    """The result itself, or the one saved in the folder ``folder_or_result``."""
    if isinstance(folder_or_result, SimulationResult):
        return folder_or_result
    if isinstance(folder_or_result, str | os.PathLike):
        return SimulationResult.load(folder_or_result)
    raise ParameterError(
        f"expected a SimulationResult or the folder of a saved one, got "
        f"{type(folder_or_result).__name__}"
    )


def animation(run: Run, fps: float) -> mc_animation.Animation:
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
