"""The leg's visual geometry for the view: Pinocchio's visual model built from the URDF text
that holds only the meshes the leg's check accepted (:meth:`exodyn.StanceLeg.visual_urdf`),
and a primitive bar for every link left without a visual (:attr:`StanceLeg.links_without_mesh`).

The meshes are checked once, when the leg is loaded (:func:`exodyn.load_leg`, one
:class:`exodyn.MeshWarning` per unusable mesh); nothing here opens a file the check refused.
Should Pinocchio still fail to build the visual model (a mesh file changed or whose content
its loader rejects), every link of the chain is drawn as a primitive, with one note on stderr:
the view never fails because of a visual.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from exodyn.leg import StanceLeg

__all__ = ["LinkPrimitive", "PRIMITIVE_COLOR", "PRIMITIVE_WIDTH", "leg_visuals", "link_primitive"]

#: Colour (0xRRGGBB) of a link drawn as a primitive.
PRIMITIVE_COLOR = 0x9A9A9A
#: Width and depth (m) of a link's primitive bar; also the side of the cube drawn for a link of
#: zero length (one that carries no further joint, such as the foot at the ankle).
PRIMITIVE_WIDTH = 0.04


@dataclass(frozen=True)
class LinkPrimitive:
    """A link drawn as a box: ``size`` (3,) m, placed by ``placement`` (4x4) in the frame of
    Pinocchio joint ``joint`` (0: the fixed universe). The box's x axis runs along the link."""

    link: str
    joint: int
    placement: np.ndarray
    size: tuple[float, float, float]

    @property
    def half_depth(self) -> float:
        """Half the box's extent along the joint frame's z (m; towards the camera)."""
        return 0.5 * float(np.abs(self.placement[:3, :3]) @ np.asarray(self.size) @ [0, 0, 1])

    def corners(self) -> np.ndarray:
        """(8, 3) corners of the box in the joint's frame (m)."""
        half = 0.5 * np.asarray(self.size)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        local = signs * half
        return local @ self.placement[:3, :3].T + self.placement[:3, 3]


def _x_towards(origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Rigid transform at ``origin`` whose local +x axis points along ``direction`` (unit)."""
    x = direction
    helper = np.array([0.0, 0.0, 1.0]) if abs(x[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    y = np.cross(helper, x)
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    return T


def link_primitive(model: pin.Model, link: str) -> LinkPrimitive | None:
    """The bar that stands for ``link``: from the link's frame to the joint (movable or fixed)
    that the link carries first, in the frame of the joint the link moves with; a cube at the
    link's frame when it carries no joint at a distance. None when the model has no such link.
    """
    if not model.existFrame(link, pin.FrameType.BODY):
        return None
    f = model.getFrameId(link, pin.FrameType.BODY)
    body = model.frames[f]
    start = np.asarray(body.placement.translation, dtype=float)
    end = None
    for child in model.frames:
        if child.parentFrame != f or child.name == link:
            continue
        if child.type == pin.FrameType.JOINT:
            # the joint's own frame; where it sits on this link is its joint placement
            end = np.asarray(model.jointPlacements[child.parentJoint].translation, dtype=float)
            break
        if child.type == pin.FrameType.FIXED_JOINT:
            end = np.asarray(child.placement.translation, dtype=float)
            break
    w = PRIMITIVE_WIDTH
    length = float(np.linalg.norm(end - start)) if end is not None else 0.0
    if end is None or length < w:
        return LinkPrimitive(
            link, int(body.parentJoint), _x_towards(start, np.eye(3)[0]), (w, w, w)
        )
    T = _x_towards(0.5 * (start + end), (end - start) / length)
    return LinkPrimitive(link, int(body.parentJoint), T, (length, w, w))


def _chain_links(model: pin.Model) -> tuple[str, ...]:
    """The links moved by the movable joints (the body frame right after each joint)."""
    joint_frames = {i for i, fr in enumerate(model.frames) if fr.type == pin.FrameType.JOINT}
    return tuple(
        fr.name
        for fr in model.frames
        if fr.type == pin.FrameType.BODY and fr.parentFrame in joint_frames
    )


def _one_line(exc: BaseException) -> str:
    """The line of an exception's text that says what went wrong (coal's errors span six)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    for line in lines:
        if line.startswith("message:"):
            return line[len("message:") :].strip()
    return lines[0] if lines else type(exc).__name__


def _without_meshes(text: str) -> tuple[str, list[str]]:
    """The URDF text with every ``<visual>`` holding a mesh removed, and the links it touched."""
    root = ET.fromstring(text)
    touched = []
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            if visual.find("geometry/mesh") is not None:
                link.remove(visual)
                touched.append(str(link.get("name")))
    return ET.tostring(root, encoding="unicode"), touched


def leg_visuals(
    leg: StanceLeg, model: pin.Model
) -> tuple[pin.GeometryModel, tuple[LinkPrimitive, ...]]:
    """The visual model of ``leg`` on ``model`` (its kinematic tree) and the primitives of the
    links left without a visual: :attr:`StanceLeg.links_without_mesh`, except a link that still
    has another visual (a box beside a refused mesh), which that visual draws.

    When Pinocchio cannot build it (coal's loader rejects a mesh the check accepted), the
    meshes are left out too, and when even that fails (the URDF changed since the leg was
    loaded) every link of the chain is a primitive; one note on stderr says so."""
    bare = list(leg.links_without_mesh)
    try:
        text = leg.visual_urdf()
    except Exception as exc:  # the URDF changed or went since the leg was loaded
        text, problem = None, exc
    else:
        try:
            visual = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL)
        except Exception as exc:  # coal's mesh loader (a six-line C++ message)
            problem = exc
        else:
            return visual, _primitives(model, visual, bare)
    fallback = "the links are drawn as primitives"
    visual = pin.GeometryModel()
    if text is not None:
        try:
            stripped, touched = _without_meshes(text)
            visual = pin.buildGeomFromUrdfString(model, stripped, pin.GeometryType.VISUAL)
            bare += touched
            fallback = f"the links with a mesh are drawn as primitives ({', '.join(touched)})"
        except Exception:  # the URDF text itself: no visual at all
            pass
    if not visual.ngeoms:
        bare += _chain_links(model)
    print(
        f"exodyn view: {leg.urdf_path}: the visual geometry could not be loaded "
        f"({_one_line(problem)}); {fallback}",
        file=sys.stderr,
    )
    return visual, _primitives(model, visual, bare)


def _primitives(
    model: pin.Model, visual: pin.GeometryModel, links: list[str]
) -> tuple[LinkPrimitive, ...]:
    """The primitives of ``links`` that ``visual`` does not draw, each once, in order."""
    drawn = {model.frames[g.parentFrame].name for g in visual.geometryObjects}
    out = []
    for link in dict.fromkeys(links):
        p = None if link in drawn else link_primitive(model, link)
        if p is not None:
            out.append(p)
    return tuple(out)
