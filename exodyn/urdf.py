"""Validation of a stance-leg URDF, read with the standard library's XML parser.

The checks run before Pinocchio builds the model (docs/design.md §1-2: a planar chain ankle ->
knee -> hip -> back contact, every joint about +z, every link along its +x axis), and they
import nothing beyond the standard library and numpy: a run that loads a leg imports no mesh
library (such a library may swallow a Ctrl-C during its own imports). A file over
:data:`exodyn.config.MAX_INPUT_BYTES` is refused with its size before it is parsed.

The meshes of the links' ``<visual>`` elements are checked once here: a mesh that is missing,
unreadable or not a mesh file of a format the view draws (:data:`MESH_FORMATS`) gives a
:class:`MeshWarning` naming it; the dynamics never read meshes, so the leg loads, and the view
draws those links as primitives (:attr:`exodyn.StanceLeg.links_without_mesh`).
"""

from __future__ import annotations

import math
import os
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .checks import inertia_problem
from .config import MAX_INPUT_BYTES, not_a_file
from .errors import ModelError

__all__ = [
    "JOINT_NAMES",
    "CONTACT_FRAME",
    "MESH_FORMATS",
    "MeshFile",
    "MeshWarning",
    "LegUrdf",
    "validate_leg_urdf",
    "check_urdf",
    "check_meshes",
    "usable_visual_urdf",
]

JOINT_NAMES = ("ankle", "knee", "hip")
CONTACT_FRAME = "back_contact"
#: Mesh file formats the view draws (meshcat's STL, OBJ and COLLADA loaders).
MESH_FORMATS = (".stl", ".obj", ".dae")
_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


class MeshWarning(UserWarning):
    """A link's visual mesh cannot be used (missing, unreadable, not a mesh file): the leg
    loads (the dynamics do not use meshes) and the view draws that link as a primitive."""


@dataclass(frozen=True)
class MeshFile:
    """One ``<visual><geometry><mesh filename=...>`` of a link, checked.

    ``path``: the file it resolves to (None when it resolves to nothing); ``problem``: None for
    a usable mesh, else what is wrong (``"was not found (looked for /x.stl)"``)."""

    link: str
    filename: str
    path: Path | None
    problem: str | None

    @property
    def usable(self) -> bool:
        return self.problem is None


class LegUrdf(NamedTuple):
    """What :func:`validate_leg_urdf` found: the link lengths (l1, l2, l3) in m and the
    visual meshes, in file order."""

    link_lengths: tuple[float, float, float]
    meshes: tuple[MeshFile, ...]


class _Joint(NamedTuple):
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) homogeneous transform parent -> joint frame
    axis: np.ndarray  # (3,)


def validate_leg_urdf(path: Path) -> LegUrdf:
    """Validate a leg URDF (joints, chain, geometry, physical numbers, meshes); return the
    link lengths and the meshes. Errors are :class:`ModelError` naming the file."""
    root = _parse(path)
    # urdfdom (behind Pinocchio) reads a NaN mass as 0 and accepts any inertia: check the
    # numbers of the file itself before any parser interprets them.
    _check_physical_numbers(path, root)
    joints, links = _joints_and_links(path, root)
    lengths = _leg_geometry(path, joints, links)
    return LegUrdf(lengths, check_meshes(path, root))


def check_urdf(path: Path) -> tuple[dict[str, str], set[str]]:
    """The standard-library checks of any URDF file (well-formed XML with a <robot>, joints
    whose parents and children exist, physical numbers: finite, masses > 0, valid inertias):
    ModelError naming the file and the element. Returns (joint name -> joint type, the link
    names)."""
    path = Path(path)
    root = _parse(path)
    joints, links = _joints_and_links(path, root)
    _check_physical_numbers(path, root)
    return {name: j.type for name, j in joints.items()}, set(links)


def _parse(path: Path) -> ET.Element:
    if not path.is_file():
        raise ModelError(not_a_file(path, "a URDF file") or f"URDF file not found: {path}")
    size = path.stat().st_size
    if size > MAX_INPUT_BYTES:
        raise ModelError(
            f"{path}: {size / 1e6:.1f} MB, larger than the {MAX_INPUT_BYTES / 1e6:.0f} MB a leg "
            "URDF may have; not parsed"
        )
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"{path}: malformed URDF (not well-formed XML): {exc}") from exc
    except OSError as exc:
        raise ModelError(f"{path}: cannot be read: {exc.strerror or exc}") from exc
    if root.tag != "robot":
        raise ModelError(f"{path}: malformed URDF: the root element is <{root.tag}>, not <robot>")
    return root


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _origin(path: Path, where: str, el: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if el is None:
        return T
    xyz = _floats(path, f"{where} origin xyz", el.get("xyz", "0 0 0"), 3)
    rpy = _floats(path, f"{where} origin rpy", el.get("rpy", "0 0 0"), 3)
    T[:3, :3] = _rpy_matrix(*rpy)
    T[:3, 3] = xyz
    return T


def _joints_and_links(path: Path, root: ET.Element) -> tuple[dict[str, _Joint], set[str]]:
    links: set[str] = set()
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise ModelError(f"{path}: malformed URDF: a <link> has no name")
        if name in links:
            raise ModelError(f"{path}: malformed URDF: link '{name}' is defined twice")
        links.add(name)
    joints: dict[str, _Joint] = {}
    for el in root.findall("joint"):
        name = el.get("name")
        if not name:
            raise ModelError(f"{path}: malformed URDF: a <joint> has no name")
        if name in joints:
            raise ModelError(f"{path}: malformed URDF: joint '{name}' is defined twice")
        kind = el.get("type")
        if kind not in _JOINT_TYPES:
            raise ModelError(
                f"{path}: malformed URDF: joint '{name}' has type {kind!r}; URDF joint types "
                f"are {', '.join(_JOINT_TYPES)}"
            )
        ends = {}
        for end in ("parent", "child"):
            e = el.find(end)
            link = e.get("link") if e is not None else None
            if not link:
                raise ModelError(f"{path}: malformed URDF: joint '{name}' has no <{end} link=...>")
            if link not in links:
                raise ModelError(
                    f"{path}: malformed URDF: joint '{name}' names {end} link '{link}', which "
                    "is not defined"
                )
            ends[end] = link
        axis_el = el.find("axis")
        axis_text = axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0"
        axis = np.array(_floats(path, f"joint '{name}' axis xyz", axis_text, 3))
        origin = _origin(path, f"joint '{name}'", el.find("origin"))
        joints[name] = _Joint(name, kind, ends["parent"], ends["child"], origin, axis)
    return joints, links


def _leg_geometry(
    path: Path, joints: dict[str, _Joint], links: set[str]
) -> tuple[float, float, float]:
    """The chain ankle -> knee -> hip -> back_contact and its link lengths (docs/design.md §1)."""
    for name in JOINT_NAMES:
        if name not in joints:
            raise ModelError(
                f"{path}: missing joint '{name}'; a stance leg needs revolute joints {JOINT_NAMES}"
            )
        j = joints[name]
        if j.type != "revolute":
            raise ModelError(f"{path}: joint '{name}' must be revolute, it is '{j.type}'")
        axis = j.axis
        if not np.allclose(axis / max(np.linalg.norm(axis), 1e-300), [0.0, 0.0, 1.0], atol=1e-9):
            raise ModelError(
                f"{path}: joint '{name}' must turn about +z, its axis is {axis.tolist()}"
            )
    other = [n for n, j in joints.items() if n not in JOINT_NAMES and j.type != "fixed"]
    if other:
        raise ModelError(
            f"{path}: unexpected movable joint(s) {other}; only {JOINT_NAMES} may move"
        )
    if CONTACT_FRAME not in links:
        raise ModelError(f"{path}: missing link '{CONTACT_FRAME}' (the back contact frame)")
    # chain: ankle -> knee -> hip -> ... -> back_contact, planar along the link x axes
    chain = [joints[n] for n in JOINT_NAMES]
    if chain[1].parent != chain[0].child or chain[2].parent != chain[1].child:
        raise ModelError(f"{path}: joints ankle, knee, hip must form a serial chain")
    for j in chain:
        if not np.allclose(j.origin[:3, :3], np.eye(3), atol=1e-9):
            raise ModelError(
                f"{path}: joint '{j.name}' has a rotated origin; the analytic inverse kinematics "
                "needs every joint frame aligned with its link (rpy = 0)"
            )
    l1_vec = chain[1].origin[:3, 3]
    l2_vec = chain[2].origin[:3, 3]
    # hip -> back_contact through fixed joints
    link, offset = CONTACT_FRAME, np.eye(4)
    parent_of = {j.child: j for j in joints.values()}
    seen: set[str] = set()
    while link != chain[2].child:
        if link not in parent_of or link in seen:
            raise ModelError(f"{path}: link '{CONTACT_FRAME}' is not attached below the hip joint")
        seen.add(link)
        j = parent_of[link]
        offset = j.origin @ offset
        link = j.parent
    l3_vec = offset[:3, 3]
    for name, vec in (("shank", l1_vec), ("thigh", l2_vec), ("back", l3_vec)):
        if abs(vec[1]) > 1e-9 or abs(vec[2]) > 1e-9 or vec[0] <= 0.0:
            raise ModelError(
                f"{path}: the {name} segment must lie along its link's +x axis, found offset "
                f"{vec.tolist()} m"
            )
    if not np.allclose(offset[:3, :3], np.eye(3), atol=1e-9):
        raise ModelError(
            f"{path}: the back contact frame must not be rotated relative to the back link"
        )
    return float(l1_vec[0]), float(l2_vec[0]), float(l3_vec[0])


# ---------------------------------------------------------------------------- physical numbers
def _floats(path: Path, where: str, text: str | None, count: int) -> list[float]:
    """``count`` numbers (NaN and inf included) from an attribute's text, or a ModelError."""
    if text is None:
        raise ModelError(f"{path}: {where} is missing")
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise ModelError(f"{path}: {where} = '{text}' is not a number") from None
    if len(values) != count:
        raise ModelError(f"{path}: {where} = '{text}' must hold {count} number(s)")
    return values


def _check_origin(path: Path, where: str, origin: ET.Element | None) -> None:
    if origin is None:
        return
    for key, unit in (("xyz", "m"), ("rpy", "rad")):
        text = origin.get(key)
        if text is not None and not all(map(math.isfinite, _floats(path, where, text, 3))):
            raise ModelError(f"{path}: {where} {key} = '{text}' {unit} is not finite")


def _check_physical_numbers(path: Path, root: ET.Element) -> None:
    """Every link's mass (finite, >= 0) and inertia (finite, >= 0 on the diagonal, positive
    semi-definite, triangle inequality: exodyn.checks.inertia_problem) and every origin
    (finite), read from the XML itself."""
    for joint in root.iter("joint"):
        _check_origin(path, f"joint '{joint.get('name')}' origin", joint.find("origin"))
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"link '{link.get('name')}'"
        _check_origin(path, f"{where} inertial origin", inertial.find("origin"))
        mass_el = inertial.find("mass")
        if mass_el is not None:
            (mass,) = _floats(path, f"{where} mass value", mass_el.get("value"), 1)
            if not math.isfinite(mass):
                raise ModelError(
                    f"{path}: {where} has mass {mass} kg; a mass must be finite, "
                    "allowed range [0, inf) kg"
                )
            if mass < 0.0:
                raise ModelError(f"{path}: {where} has mass {mass:g} kg; allowed range [0, inf) kg")
        inertia_el = inertial.find("inertia")
        if inertia_el is None:
            continue
        v = {}
        for key in _INERTIA_KEYS:
            (v[key],) = _floats(path, f"{where} inertia {key}", inertia_el.get(key), 1)
            if not math.isfinite(v[key]):
                raise ModelError(
                    f"{path}: {where} has inertia {key} = {v[key]} kg m^2; an inertia must be "
                    "finite"
                )
        for key in ("ixx", "iyy", "izz"):
            if v[key] < 0.0:
                raise ModelError(
                    f"{path}: {where} has a negative inertia {key} = {v[key]:g} kg m^2; a "
                    "moment of inertia is >= 0"
                )
        matrix = np.array(
            [
                [v["ixx"], v["ixy"], v["ixz"]],
                [v["ixy"], v["iyy"], v["iyz"]],
                [v["ixz"], v["iyz"], v["izz"]],
            ]
        )
        problem = inertia_problem(matrix)
        if problem is not None:
            raise ModelError(f"{path}: {where} has an inertia that {problem}")


# ---------------------------------------------------------------------------- meshes
def _visual_meshes(root: ET.Element) -> list[tuple[ET.Element, ET.Element, ET.Element]]:
    """(link, visual, mesh) of every ``<link><visual><geometry><mesh>``, in file order."""
    out = []
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is not None:
                out.append((link, visual, mesh))
    return out


def _resolve_mesh(urdf: Path, filename: str) -> tuple[Path | None, str | None]:
    """The file a mesh filename names: ``package://PKG/rest`` looked up in ROS_PACKAGE_PATH
    and the folders above the URDF, ``file://`` stripped, a relative path taken relative to
    the URDF's folder. (path, None) or (None, what went wrong)."""
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://") :].partition("/")
        roots = [Path(d) for d in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if d]
        roots += list(urdf.resolve().parents)
        for root in roots:
            for cand in (root / pkg / rest, root / rest if root.name == pkg else None):
                if cand is not None and os.path.lexists(cand):
                    return cand, None
        return None, (
            f"was not found (package '{pkg}' is in no folder of ROS_PACKAGE_PATH nor above "
            "the URDF)"
        )
    name = filename[len("file://") :] if filename.startswith("file://") else filename
    p = Path(name)
    return (p if p.is_absolute() else urdf.parent / p), None


def _mesh_problem(p: Path) -> str | None:
    """None for a usable mesh file, else what is wrong with it."""
    if not os.path.lexists(p):
        return f"was not found (looked for {p})"
    if not p.exists():
        return f"is a broken link ({p})"
    reason = not_a_file(p, "a mesh file")
    if reason is not None:
        return f"is {reason[len(str(p)) + 2 :]} ({p})"
    suffix = p.suffix.lower()
    if suffix not in MESH_FORMATS:
        return f"is not a mesh file of a format the view draws ({', '.join(MESH_FORMATS)}): {p}"
    try:
        with p.open("rb") as fh:
            head = fh.read(65536)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc}): {p}"
    content = _content_problem(p, suffix, head)
    return None if content is None else f"is not a valid {suffix[1:].upper()} mesh ({content}): {p}"


def _content_problem(p: Path, suffix: str, head: bytes) -> str | None:
    if not head:
        return "the file is empty"
    if suffix == ".stl":
        size = p.stat().st_size
        if size >= 84 and 84 + 50 * struct.unpack_from("<I", head, 80)[0] == size:
            return None  # binary STL: 80-byte header, triangle count, 50 bytes per triangle
        text = head.lstrip()
        if text[:5].lower() == b"solid" and b"facet" in text:
            return None  # ASCII STL
        return "neither a binary STL (84 + 50 n bytes) nor an ASCII STL (solid ... facet)"
    if suffix == ".obj":
        try:
            text = head.decode("utf-8")
        except UnicodeDecodeError:
            return "not a text file"
        if any(line.lstrip().startswith("v ") for line in text.splitlines()):
            return None
        return "no vertex line 'v x y z'"
    try:  # .dae: COLLADA XML
        for _, el in ET.iterparse(p, events=("start",)):
            tag = el.tag.rsplit("}", 1)[-1]
            return None if tag == "COLLADA" else f"the root element is <{tag}>, not <COLLADA>"
    except ET.ParseError as exc:
        return f"not well-formed XML: {exc}"
    return "no XML element"  # pragma: no cover - a non-empty well-formed file has a root


def check_meshes(path: Path, root: ET.Element) -> tuple[MeshFile, ...]:
    """Every visual mesh of the URDF, resolved and checked (no warning issued here)."""
    out = []
    for link, _visual, mesh in _visual_meshes(root):
        filename = mesh.get("filename") or ""
        if not filename:
            out.append(MeshFile(str(link.get("name")), filename, None, "has no filename"))
            continue
        resolved, problem = _resolve_mesh(path, filename)
        if resolved is not None:
            problem = _mesh_problem(resolved)
        out.append(MeshFile(str(link.get("name")), filename, resolved, problem))
    return tuple(out)


def usable_visual_urdf(path: Path, meshes: tuple[MeshFile, ...]) -> str:
    """The URDF's text with every unusable visual mesh removed (its ``<visual>`` dropped) and
    every usable mesh's filename made absolute: for ``pinocchio.buildGeomFromUrdfString``,
    which then loads no file that :func:`check_meshes` refused."""
    root = _parse(path)
    found = _visual_meshes(root)
    if len(found) != len(meshes):
        raise ModelError(f"{path}: the URDF changed since it was loaded")
    for (link, visual, mesh), checked in zip(found, meshes, strict=True):
        if checked.usable and checked.path is not None:
            mesh.set("filename", str(checked.path.resolve()))
        else:
            link.remove(visual)
    return ET.tostring(root, encoding="unicode")
