"""The robot models of the degrees-of-freedom scaling table (docs/benchmarks.md, item 7): the
exodyn leg and example-robot-data's URDF files, found inside the installed package."""

from __future__ import annotations

import importlib.metadata as _md
import sysconfig
from pathlib import Path

from exodyn.leg import default_urdf_path

__all__ = ["ERD_MODELS", "robots_dir", "dof_models"]

#: example-robot-data models for the scaling with the degrees of freedom (path under robots/);
#: the exodyn leg (3 DOF) is added from the package.
ERD_MODELS = (
    "asr_twodof_description/urdf/TwoDofs.urdf",
    "ur_description/urdf/ur5_robot.urdf",
    "panda_description/urdf/panda.urdf",
    "solo_description/robots/solo12.urdf",
    "allegro_hand_description/urdf/allegro_right_hand.urdf",
    "baxter_description/urdf/baxter.urdf",
    "g1_description/urdf/g1_29dof_rev_1_0.urdf",
    "talos_data/robots/talos_reduced.urdf",
    "human_description/robots/human.urdf",
    "centauro_description/urdf/centauro.urdf",
    "talos_data/robots/talos_full_v2.urdf",
)


def robots_dir() -> Path | None:
    """example-robot-data's robots/ folder inside the installed package (it has no loader)."""
    try:
        dist = _md.distribution("example-robot-data")
        for f in dist.files or ():
            s = str(f).replace("\\", "/")
            if "/share/example-robot-data/robots/" in s:
                p = Path(dist.locate_file(f))
                return Path(str(p).split("/share/example-robot-data/robots/")[0]) / (
                    "share/example-robot-data/robots"
                )
    except _md.PackageNotFoundError:
        pass
    cand = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"
    return cand if cand.is_dir() else None


def dof_models() -> list[tuple[str, Path]]:
    """(name, URDF path) of the models of the scaling table; missing ones are skipped."""
    out = [("exodyn stance_leg", Path(default_urdf_path()))]
    robots = robots_dir()
    for rel in ERD_MODELS:
        if robots is not None and (robots / rel).is_file():
            out.append((Path(rel).stem, robots / rel))
    return out
