"""Loading a leg URDF (exodyn.urdf): what a run imports, Ctrl-C during the first run, oversized
files, and the meshes of the links' visuals.

Oracles:
* the validator's link lengths and joint origins against yourdfpy's parse of the same files
  (a second URDF implementation; the tests may import it, a run must not);
* mesh usability against Pinocchio/coal itself: the file that the check refuses is the one that
  ``pinocchio.buildGeomFromUrdf`` cannot load, and the text :meth:`StanceLeg.visual_urdf` gives
  loads with ``pinocchio.buildGeomFromUrdfString``;
* a run's status when a KeyboardInterrupt is raised (SIGALRM) inside its first second, in a fresh
  process, so that the first leg load (and whatever it imports) lies inside that second.
"""

from __future__ import annotations

import os
import re
import struct
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import exodyn.urdf as urdf_module  # its ET, monkeypatched below
from exodyn import MeshWarning, ModelError, StanceLeg
from exodyn.config import MAX_INPUT_BYTES
from exodyn.leg import LEG_NAMES, leg_urdf_path

ROOT = Path(__file__).resolve().parents[1]
BACK_BOX = '<geometry><box size="0.43 0.045 0.06"/></geometry>'  # the thigh's visual


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def _python(script: str, *args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=_env(),
        cwd=ROOT,
    )


# ============================================================================ imports and Ctrl-C
IMPORTS_SCRIPT = """
import sys
import exodyn, arc, sim
from exodyn import load_leg
from sim.model.setup import build_setup
for name in ("stance_leg", "tall_leg"):
    load_leg(name)
build_setup("set1", "farc-c2-l1", "paper")
print(sorted(m for m in sys.modules if m.split(".")[0] in ("trimesh", "yourdfpy")))
"""


def test_loading_a_leg_and_building_a_setup_imports_no_mesh_library():
    """trimesh (behind yourdfpy) wraps imports in ``except BaseException``: imported during a
    run, it swallows a Ctrl-C. Neither may be imported by loading a leg or building a setup."""
    out = _python(IMPORTS_SCRIPT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout


INTERRUPT_SCRIPT = """
import signal, sys
import exodyn, arc, sim
from sim.api import simulate

def interrupt(signum, frame):
    raise KeyboardInterrupt

signal.signal(signal.SIGALRM, interrupt)
signal.setitimer(signal.ITIMER_REAL, float(sys.argv[1]))
try:
    result = simulate("set1", duration=2.0, backend="python")
except KeyboardInterrupt:
    print("STATUS interrupted (before the loop)")
else:
    print("STATUS", result.status, result.meta.get("message", ""))
"""


@pytest.mark.parametrize("delay", [0.05, 0.4, 0.9])
def test_ctrl_c_in_the_first_second_of_the_first_run_interrupts_it(delay):
    """A KeyboardInterrupt raised ``delay`` s after the first run of a process starts (the leg
    is loaded then, for the first time) ends that run as interrupted, never as complete."""
    out = _python(INTERRUPT_SCRIPT, str(delay))
    assert out.returncode == 0, out.stderr
    status = [line for line in out.stdout.splitlines() if line.startswith("STATUS")]
    assert status and status[-1].startswith("STATUS interrupted"), out.stdout + out.stderr


# ============================================================================ the validator vs oracles
@pytest.mark.parametrize("name", LEG_NAMES)
def test_link_lengths_are_yourdfpys(name):
    """l1, l2 (the knee and hip origins) and l3 (hip -> back_contact through the fixed joints)
    read by yourdfpy, a second URDF implementation."""
    yourdfpy = pytest.importorskip("yourdfpy")
    path = leg_urdf_path(name)
    robot = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)
    joints = robot.joint_map
    parent_of = {j.child: j for j in joints.values()}
    link, T = "back_contact", np.eye(4)
    while link != joints["hip"].child:
        j = parent_of[link]
        T = (np.eye(4) if j.origin is None else np.asarray(j.origin)) @ T
        link = j.parent
    expected = (joints["knee"].origin[0, 3], joints["hip"].origin[0, 3], T[0, 3])
    assert StanceLeg(path).link_lengths == pytest.approx(expected, abs=1e-15)


def test_rotated_fixed_joints_compose_with_urdfs_rpy_convention(tmp_path):
    """A back segment split into two fixed joints, the first rotated by an arbitrary rpy and the
    second undoing it (its rpy from Pinocchio's matrixToRpy): the composition is the 0.30 m
    unrotated back of the default leg, and Pinocchio's forward kinematics of that file agrees
    with the analytic inverse kinematics built on the validator's lengths."""
    R1 = pin.rpy.rpyToMatrix(0.3, -0.2, 0.7)
    xyz2 = R1.T @ np.array([0.2, 0.0, 0.0])
    rpy2 = pin.rpy.matrixToRpy(R1.T)
    text = leg_urdf_path("stance_leg").read_text()
    old1 = '<child link="payload"/>\n    <origin xyz="0.30 0 0" rpy="0 0 0"/>'
    old2 = '<child link="back_contact"/>\n    <origin xyz="0 0 0" rpy="0 0 0"/>'
    assert text.count(old1) == text.count(old2) == 1
    text = text.replace(
        old1, '<child link="payload"/>\n    <origin xyz="0.1 0 0" rpy="0.3 -0.2 0.7"/>'
    )
    fmt = " ".join
    text = text.replace(
        old2,
        f'<child link="back_contact"/>\n    <origin xyz="{fmt(map(repr, xyz2.tolist()))}" '
        f'rpy="{fmt(map(repr, rpy2.tolist()))}"/>',
    )
    path = tmp_path / "rotated_back.urdf"
    path.write_text(text)
    leg = StanceLeg(path)
    assert leg.link_lengths == pytest.approx((0.43, 0.43, 0.30), abs=1e-12)
    for q in ([0.9, 1.1, -0.7], [1.4, 0.5, 0.3], [0.5, 2.0, -1.9]):
        q = np.array(q)
        np.testing.assert_allclose(leg.inverse_kinematics(leg.back_pose(q)), q, atol=1e-9)
    # the same file with the second rpy left out is refused: the back contact is rotated
    path.write_text(text.replace(f'rpy="{fmt(map(repr, rpy2.tolist()))}"', 'rpy="0 0 0"'))
    with pytest.raises(ModelError, match=r"the back segment must lie along|must not be rotated"):
        StanceLeg(path)


# ============================================================================ oversized files
def _padded_leg(tmp_path: Path, total_bytes: int) -> Path:
    """The default leg followed by a comment that brings the file to ``total_bytes``."""
    text = leg_urdf_path("stance_leg").read_text()
    pad = total_bytes - len(text.encode()) - len("<!--  -->\n")
    path = tmp_path / "padded.urdf"
    path.write_text(text + "<!-- " + "x" * pad + " -->\n")
    assert path.stat().st_size == total_bytes
    return path


def test_an_oversized_urdf_is_refused_with_its_size_before_it_is_parsed(tmp_path, monkeypatch):
    path = _padded_leg(tmp_path, MAX_INPUT_BYTES + 1_500_000)

    def no_parse(*args, **kwargs):
        raise AssertionError("the oversized file was parsed")

    monkeypatch.setattr(urdf_module.ET, "parse", no_parse)
    with pytest.raises(
        ModelError, match=re.escape(str(path)) + r": 11\.5 MB, larger than the 10 MB"
    ):
        StanceLeg(path)


def test_a_urdf_just_under_the_limit_loads(tmp_path):
    path = _padded_leg(tmp_path, MAX_INPUT_BYTES)
    assert StanceLeg(path).link_lengths == StanceLeg().link_lengths


# ============================================================================ meshes
def _binary_stl(path: Path, triangles: int = 2) -> Path:
    rng = np.random.default_rng(0)
    body = b"".join(
        struct.pack("<12fH", *rng.uniform(-0.05, 0.05, 12).tolist(), 0) for _ in range(triangles)
    )
    path.write_bytes(b"\0" * 80 + struct.pack("<I", triangles) + body)
    return path


def _meshed_leg(tmp_path: Path, filename: str) -> Path:
    text = leg_urdf_path("stance_leg").read_text()
    assert text.count(BACK_BOX) == 1
    path = tmp_path / "meshed_leg.urdf"
    path.write_text(text.replace(BACK_BOX, f'<geometry><mesh filename="{filename}"/></geometry>'))
    return path


def _load(path: Path) -> tuple[StanceLeg, list[warnings.WarningMessage]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        leg = StanceLeg(path)
    return leg, [w for w in caught if issubclass(w.category, MeshWarning)]


def _unusable_cases(tmp_path: Path) -> dict[str, tuple[str, str]]:
    (tmp_path / "folder.stl").mkdir()
    (tmp_path / "garbage.stl").write_bytes(b"\x01\x02" * 100)
    (tmp_path / "text.obj").write_text("hello\nworld\n")
    (tmp_path / "empty.dae").write_bytes(b"")
    (tmp_path / "html.dae").write_text("<html><body/></html>")
    return {
        "missing": (str(tmp_path / "nowhere.stl"), r"was not found \(looked for "),
        "passwd": ("/etc/passwd", r"is not a mesh file of a format the view draws"),
        "folder": ("folder.stl", r"is a folder, not a mesh file"),
        "garbage_stl": ("garbage.stl", r"is not a valid STL mesh"),
        "text_obj": ("text.obj", r"is not a valid OBJ mesh \(no vertex line"),
        "empty_dae": ("empty.dae", r"is not a valid DAE mesh \(the file is empty\)"),
        "html_dae": ("html.dae", r"is not a valid DAE mesh \(the root element is <html>"),
        "package": ("package://no_such_pkg/x.stl", r"package 'no_such_pkg' is in no folder"),
    }


UNUSABLE = [
    "missing",
    "passwd",
    "folder",
    "garbage_stl",
    "text_obj",
    "empty_dae",
    "html_dae",
    "package",
]


@pytest.mark.parametrize("case", UNUSABLE)
def test_an_unusable_mesh_warns_once_naming_it_and_the_leg_loads(tmp_path, case):
    filename, problem = _unusable_cases(tmp_path)[case]
    path = _meshed_leg(tmp_path, filename)
    leg, caught = _load(path)
    assert len(caught) == 1
    message = str(caught[0].message)
    assert message.startswith(f"{path}: link 'thigh': mesh '{filename}' "), message
    assert re.search(problem, message), message
    assert leg.links_without_mesh == ("thigh",)
    assert [(m.link, m.filename, m.usable) for m in leg.meshes] == [("thigh", filename, False)]
    # the dynamics do not read meshes: the same mass matrix as the packaged leg
    q = np.array([0.9, 1.1, -0.7])
    np.testing.assert_array_equal(
        leg.joint_dynamics(q, np.zeros(3))[0], StanceLeg().joint_dynamics(q, np.zeros(3))[0]
    )
    # the visual text without the refused mesh loads with Pinocchio: the other links' boxes
    geom = pin.buildGeomFromUrdfString(leg.model, leg.visual_urdf(), pin.GeometryType.VISUAL)
    reference = pin.buildGeomFromUrdf(
        StanceLeg().model, str(leg_urdf_path("stance_leg")), pin.GeometryType.VISUAL
    )
    assert geom.ngeoms == reference.ngeoms - 1


@pytest.mark.parametrize("case", ["missing", "passwd", "garbage_stl"])
def test_pinocchio_cannot_load_what_the_check_refuses(tmp_path, case):
    """The oracle of the check: coal's mesh loader fails on the raw file (the error the replay
    raised after a save)."""
    filename, _ = _unusable_cases(tmp_path)[case]
    path = _meshed_leg(tmp_path, filename)
    model = pin.buildModelFromUrdf(str(path))
    with pytest.raises(ValueError):
        pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL)


def _usable_cases(tmp_path: Path) -> dict[str, str]:
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    _binary_stl(meshes / "binary.stl")
    (meshes / "ascii.stl").write_text(
        "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 0.1 0 0\n"
        "   vertex 0 0.1 0\n  endloop\n endfacet\nendsolid t\n"
    )
    (meshes / "tri.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n")
    return {
        "binary_stl": "meshes/binary.stl",
        "ascii_stl": "meshes/ascii.stl",
        "obj": "meshes/tri.obj",
        "absolute": str(meshes / "binary.stl"),
        "file_url": "file://" + str(meshes / "binary.stl"),
        "package": f"package://{tmp_path.name}/meshes/binary.stl",
    }


@pytest.mark.parametrize(
    "case", ["binary_stl", "ascii_stl", "obj", "absolute", "file_url", "package"]
)
def test_a_usable_mesh_loads_without_warning_and_pinocchio_reads_it(tmp_path, case):
    filename = _usable_cases(tmp_path)[case]
    path = _meshed_leg(tmp_path, filename)
    leg, caught = _load(path)
    assert caught == []
    assert leg.links_without_mesh == ()
    (mesh,) = leg.meshes
    assert mesh.usable and mesh.path is not None
    assert mesh.path.resolve() == (tmp_path / _usable_cases_target(case)).resolve()
    geom = pin.buildGeomFromUrdfString(leg.model, leg.visual_urdf(), pin.GeometryType.VISUAL)
    files = [Path(g.meshPath) for g in geom.geometryObjects]
    assert [f.resolve() for f in files if f.suffix in (".stl", ".obj")] == [mesh.path.resolve()]
    assert geom.ngeoms == 5  # foot, shank, thigh (the mesh), back, payload


def _usable_cases_target(case: str) -> str:
    return {"ascii_stl": "meshes/ascii.stl", "obj": "meshes/tri.obj"}.get(case, "meshes/binary.stl")
