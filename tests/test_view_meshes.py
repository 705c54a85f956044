"""The view of a leg whose visual meshes are bad (missing, /etc/passwd, content coal rejects):
the replay is written (no C++ error), the links without a usable mesh are drawn as a bar along
the link, the rest as the URDF says, and each bad mesh gives one warning.

Oracles: Pinocchio itself (``buildGeomFromUrdf`` on the raw file fails: the error the replay
raised after a save), the packaged leg's URDF boxes (each spans its link from the joint to the
next, as the primitive bar must), the mesh file's bytes, and the replay of the clean leg (the
same run, the same drawing except the replaced links).
"""

from __future__ import annotations

import base64
import os
import re
import struct
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from view_helpers import P, animation_of

from exodyn import LEG_NAMES, MeshWarning, leg_urdf_path, load_leg
from sim import view
from sim.api import simulate
from sim.view.leg_visuals import PRIMITIVE_WIDTH, link_primitive

ROOT = Path(__file__).resolve().parents[1]
BOXES = {  # the packaged leg's visuals replaced by meshes
    "shank": '<geometry><box size="0.43 0.04 0.05"/></geometry>',
    "thigh": '<geometry><box size="0.43 0.045 0.06"/></geometry>',
    "back": '<geometry><box size="0.30 0.06 0.25"/></geometry>',
}
MISSING = "meshes/nowhere.stl"
PASSWD = "/etc/passwd"


def _binary_stl(path: Path) -> bytes:
    """A binary STL tetrahedron (80-byte header, 4 triangles of 50 bytes)."""
    v = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.05, 0], [0, 0, 0.05]], dtype=float)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    body = b"".join(struct.pack("<12fH", 0, 0, 0, *v[list(f)].ravel(), 0) for f in faces)
    data = b"\0" * 80 + struct.pack("<I", len(faces)) + body
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return data


def _leg_with_meshes(folder: Path, meshes: dict[str, str]) -> Path:
    """urdf/stance_leg.urdf copied into ``folder`` with the box of each link of ``meshes``
    replaced by a mesh of that filename."""
    text = leg_urdf_path("stance_leg").read_text()
    for link, filename in meshes.items():
        assert text.count(BOXES[link]) == 1
        text = text.replace(BOXES[link], f'<geometry><mesh filename="{filename}"/></geometry>')
    path = folder / "meshed_leg.urdf"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def bad_leg(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, bytes]:
    """A leg whose shank is a usable STL, thigh a missing file and back /etc/passwd."""
    folder = tmp_path_factory.mktemp("bad_leg")
    stl = _binary_stl(folder / "meshes" / "shank.stl")
    path = _leg_with_meshes(folder, {"shank": "meshes/shank.stl", "thigh": MISSING, "back": PASSWD})
    return path, stl


def _run(leg: str | None) -> object:
    kwargs = {} if leg is None else {"leg": leg}
    return simulate("set1", "farc-c2-l1", duration=0.01, backend="python", **kwargs)


def _objects(commands: list[dict]) -> dict[str, dict]:
    return {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}


def _transforms(commands: list[dict]) -> dict[str, np.ndarray]:
    return {
        c["path"]: np.array(c["matrix"], dtype=float).reshape(4, 4).T
        for c in commands
        if c["type"] == "set_transform"
    }


_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")


def _without_uuids(obj: object) -> object:
    """A meshcat object with its random uuids (and the references to them) blanked."""
    if isinstance(obj, dict):
        return {k: _without_uuids(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_without_uuids(v) for v in obj]
    if isinstance(obj, str) and _UUID.fullmatch(obj):
        return "uuid"
    return obj


def test_pinocchio_cannot_read_the_bad_leg_raw(bad_leg):
    """The failure the view must not meet: coal's loader on the raw URDF (a C++ error)."""
    path, _ = bad_leg
    model = pin.buildModelFromUrdf(str(path))
    with pytest.raises(ValueError, match="shank.stl could not be found"):  # relative: not found
        pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL)
    with pytest.raises(ValueError, match="nowhere.stl"):
        pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.VISUAL, None, [str(path.parent)])


def test_the_replay_of_a_leg_with_bad_meshes_draws_them_as_primitives(bad_leg, tmp_path):
    path, stl = bad_leg
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        result = _run(str(path))
        html = view.write_html(result, tmp_path / "bad.html")
    mesh_warnings = [str(w.message) for w in caught if issubclass(w.category, MeshWarning)]
    # one warning per bad mesh, naming it (the run and the view both load the leg)
    assert len(mesh_warnings) == 2, mesh_warnings
    assert f"link 'thigh': mesh '{MISSING}' was not found" in mesh_warnings[0]
    assert f"link 'back': mesh '{PASSWD}' is not a mesh file" in mesh_warnings[1]

    clean = view.write_html(_run(None), tmp_path / "clean.html")
    bad_cmds = view.decode_html_commands(html.read_text())
    clean_cmds = view.decode_html_commands(clean.read_text())
    bad_obj, clean_obj = _objects(bad_cmds), _objects(clean_cmds)
    bad_T, clean_T = _transforms(bad_cmds), _transforms(clean_cmds)
    leg_paths = {p for p in bad_obj if p.startswith(P + "leg/")}

    # the usable mesh: drawn from the file's bytes, where the URDF's visual origin puts it
    shank = bad_obj[P + "leg/ankle/shank_0"]["geometries"][0]
    assert (shank["type"], shank["format"]) == ("_meshfile", "stl")
    assert bytes(shank["data"].data) == stl
    np.testing.assert_allclose(bad_T[P + "leg/ankle/shank_0"][:3, 3], [0.215, 0, 0], atol=1e-7)

    # the refused meshes: no visual of theirs, a bar where the clean leg's box is, as long
    for link, joint in (("thigh", "knee"), ("back", "hip")):
        assert P + f"leg/{joint}/{link}_0" not in leg_paths
        bar_path = P + f"leg/{joint}/{link}_primitive"
        bar = bad_obj[bar_path]["geometries"][0]
        box = clean_obj[P + f"leg/{joint}/{link}_0"]["geometries"][0]
        assert bar["type"] == box["type"] == "BoxGeometry"
        assert bar["width"] == pytest.approx(box["width"], abs=1e-7)  # along the link
        assert (bar["height"], bar["depth"]) == pytest.approx((PRIMITIVE_WIDTH,) * 2)
        np.testing.assert_allclose(bad_T[bar_path], clean_T[P + f"leg/{joint}/{link}_0"], atol=1e-7)

    # everything else on the leg is drawn as for the clean leg
    others = {p.replace("_primitive", "_0") for p in leg_paths} - {P + "leg/ankle/shank_0"}
    assert others == {p for p in clean_obj if p.startswith(P + "leg/")} - {P + "leg/ankle/shank_0"}
    for p in others - {P + "leg/knee/thigh_0", P + "leg/hip/back_0"}:
        assert _without_uuids(bad_obj[p]) == _without_uuids(clean_obj[p]), p
        np.testing.assert_array_equal(bad_T[p], clean_T[p])
    # and it moves as the clean leg: the run is the same (the dynamics read no mesh)
    np.testing.assert_array_equal(result["q"], _run(None)["q"])
    bad_anim, clean_anim = animation_of(bad_cmds), animation_of(clean_cmds)
    for joint in ("ankle", "knee", "hip"):
        assert bad_anim[P + f"leg/{joint}"] == clean_anim[P + f"leg/{joint}"]
    assert "grey bars: links drawn without their mesh (thigh, back)" in html.read_text()


def _cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONWARNINGS"}
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run(
        [sys.executable, "-m", "sim.cli", *argv],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_simulate_html_and_view_of_a_leg_with_bad_meshes_exit_0(bad_leg, tmp_path):
    path, _ = bad_leg
    html, out = tmp_path / "x.html", tmp_path / "run"
    sim = _cli(
        "simulate", "--leg", str(path), "--duration", "0.01", "--html", str(html), "--out",
        str(out), cwd=tmp_path,
    )  # fmt: skip
    replay = tmp_path / "again.html"
    again = _cli("view", str(out), "--html", str(replay), cwd=tmp_path)
    for proc, written in ((sim, html), (again, replay)):
        assert proc.returncode == 0, proc.stderr
        err = proc.stderr
        for needle in ("Traceback", "error:", "coal", "assimp", "Could not load resource"):
            assert needle not in err, err
        # one warning line per bad mesh, naming it
        for filename in (MISSING, PASSWD):
            lines = [line for line in err.splitlines() if f"mesh '{filename}'" in line]
            assert len(lines) == 1, err
            assert "MeshWarning" in lines[0]
        assert len([line for line in err.splitlines() if "MeshWarning" in line]) == 2, err
        objects = _objects(view.decode_html_commands(written.read_text()))
        assert {P + "leg/knee/thigh_primitive", P + "leg/hip/back_primitive"} <= set(objects)
        assert P + "leg/ankle/shank_0" in objects
    assert (out / "meta.json").is_file()


@pytest.mark.parametrize("name", LEG_NAMES)
def test_a_link_primitive_spans_its_link_like_the_packaged_box(name):
    """The bar of each moving link runs from its joint to the next joint (fixed or movable),
    which is where the packaged leg's box lies: the same centre, direction and length."""
    leg = load_leg(name)
    assert leg.meshes == () and leg.links_without_mesh == ()
    scene = view.LegScene(leg)
    assert scene.primitives == ()
    boxes = {scene.model.frames[g.parentFrame].name: g for g in scene.visual.geometryObjects}
    for link, length in zip(("shank", "thigh", "back"), leg.link_lengths, strict=True):
        bar = link_primitive(scene.model, link)
        box = boxes[link]
        assert bar.size[0] == pytest.approx(2.0 * box.geometry.halfSide[0], abs=1e-12)
        assert bar.size[0] == pytest.approx(length, abs=1e-12)
        np.testing.assert_allclose(bar.placement, box.placement.homogeneous, atol=1e-12)
        assert bar.joint == box.parentJoint
    # a link that carries no joint at a distance (the foot at the ankle): a cube at its frame
    foot = link_primitive(scene.model, "foot")
    assert foot.joint == 0 and foot.size == (PRIMITIVE_WIDTH,) * 3
    np.testing.assert_array_equal(foot.placement, np.eye(4))
    assert link_primitive(scene.model, "no_such_link") is None


def test_a_mesh_coal_rejects_is_left_out_with_one_note(tmp_path, capsys):
    """A DAE that passes the leg's check (a <COLLADA> root) but that coal cannot read: the
    scene is built, every mesh left out, those links drawn as bars, one note on stderr."""
    (tmp_path / "fake.dae").write_text(
        '<?xml version="1.0"?>\n<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" '
        'version="1.4.1"><garbage/></COLLADA>\n'
    )
    stl = tmp_path / "thigh.stl"
    _binary_stl(stl)
    path = _leg_with_meshes(tmp_path, {"shank": "fake.dae", "thigh": str(stl)})
    leg = load_leg(path)
    assert leg.links_without_mesh == ()  # the check accepts both
    with pytest.raises(ValueError):  # the oracle: Pinocchio cannot build them
        pin.buildGeomFromUrdfString(leg.model, leg.visual_urdf(), pin.GeometryType.VISUAL)
    scene = view.LegScene(leg)
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "fake.dae" in err and "drawn as primitives (shank, thigh)" in err
    assert [p.link for p in scene.primitives] == ["shank", "thigh"]
    names = sorted(g.name for g in scene.visual.geometryObjects)
    assert names == ["back_0", "foot_0", "payload_0"]


def test_a_link_with_a_box_beside_a_refused_mesh_is_drawn_by_its_box(tmp_path):
    text = leg_urdf_path("stance_leg").read_text()
    extra = f'<visual><geometry><mesh filename="{PASSWD}"/></geometry></visual>\n  </link>'
    start = text.index('<link name="thigh">')
    end = text.index("</link>", start)
    path = tmp_path / "leg.urdf"
    path.write_text(text[:end] + extra + text[end + len("</link>") :])
    with pytest.warns(MeshWarning, match="passwd"):
        leg = load_leg(path)
    assert leg.links_without_mesh == ("thigh",)
    scene = view.LegScene(leg)
    assert scene.primitives == ()
    assert "thigh_0" in [g.name for g in scene.visual.geometryObjects]


def test_a_foot_without_its_mesh_is_a_cube_on_the_floor(tmp_path):
    text = leg_urdf_path("stance_leg").read_text()
    foot = '<geometry><box size="0.26 0.05 0.10"/></geometry>'
    assert text.count(foot) == 1
    path = tmp_path / "leg.urdf"
    path.write_text(text.replace(foot, f'<geometry><mesh filename="{MISSING}"/></geometry>'))
    with pytest.warns(MeshWarning, match="nowhere"):
        scene = view.LegScene(path)
    assert [p.link for p in scene.primitives] == ["foot"]
    assert scene._floor_height() == pytest.approx(-PRIMITIVE_WIDTH / 2.0)


def test_the_live_view_of_a_leg_with_bad_meshes(bad_leg, capsys):
    """The live scene (a Meshcat server on 127.0.0.1) holds the same bars and mesh."""
    path, _ = bad_leg
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        result = _run(str(path))
    vis = view.start_server()
    try:
        view.view_live(result, speed=100.0, vis=vis, replay=False)
        html = vis.static_html()
    finally:
        view.close_server(vis)
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    scene = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
    objects = _objects(scene)
    assert {P + "leg/knee/thigh_primitive", P + "leg/hip/back_primitive"} <= set(objects)
    assert objects[P + "leg/ankle/shank_0"]["geometries"][0]["type"] == "_meshfile"
    assert "grey bars: links drawn without their mesh (thigh, back)" in capsys.readouterr().out
