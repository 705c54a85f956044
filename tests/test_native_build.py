"""Stage-1 check of the native backend: exodyn._native builds, links Pinocchio from the `pin`
wheel, and computes the same joint-space dynamics as Pinocchio's Python bindings."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest

pinocchio = pytest.importorskip("pinocchio")

try:
    # pinocchio is imported first (above): it loads libpinocchio_default.so into the process.
    _native = importlib.import_module("exodyn._native")
except ImportError as exc:  # not built (e.g. source tree without an editable/native build)
    pytest.skip(
        f"exodyn._native is not importable ({exc}); build it with `pip install .` or "
        "`pip install --no-build-isolation -e .` (see docs/native_build.md)",
        allow_module_level=True,
    )

URDF = Path(__file__).resolve().parent.parent / "urdf" / "stance_leg.urdf"
GRAVITY = np.array([0.0, -9.81, 0.0])


@pytest.fixture(scope="module")
def py_model():
    model = pinocchio.buildModelFromUrdf(str(URDF))
    model.gravity.linear = GRAVITY
    return model


def test_build_info_reports_pinned_pinocchio():
    info = _native.build_info()
    assert isinstance(info, dict)
    assert info["pinocchio_version"] == "4.1.0"
    # Compiled-against headers and the Python-side library must agree (pin is pinned exactly).
    assert info["pinocchio_version"] == pinocchio.__version__


def test_joint_space_dynamics_matches_python_pinocchio(py_model):
    data = py_model.createData()
    rng = np.random.default_rng(20240613)
    for _ in range(5):
        q = rng.uniform(py_model.lowerPositionLimit, py_model.upperPositionLimit)
        v = rng.normal(scale=2.0, size=py_model.nv)

        M, C, G = _native.joint_space_dynamics(str(URDF), q, v)

        M_ref = pinocchio.crba(py_model, data, q).copy()
        M_ref = np.triu(M_ref) + np.triu(M_ref, 1).T  # symmetric, whatever the binding returns
        C_ref = pinocchio.computeCoriolisMatrix(py_model, data, q, v).copy()
        G_ref = pinocchio.computeGeneralizedGravity(py_model, data, q).copy()

        assert M.shape == (py_model.nv, py_model.nv)
        assert C.shape == (py_model.nv, py_model.nv)
        assert G.shape == (py_model.nv,)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=0)
        np.testing.assert_allclose(M, M_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(C, C_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(G, G_ref, rtol=0, atol=1e-12)


def test_joint_space_dynamics_rejects_bad_sizes(py_model):
    q = np.zeros(py_model.nq + 1)
    v = np.zeros(py_model.nv)
    with pytest.raises(ValueError, match="nq"):
        _native.joint_space_dynamics(str(URDF), q, v)


def test_joint_space_dynamics_rejects_missing_urdf(tmp_path):
    with pytest.raises(ValueError, match="URDF"):
        _native.joint_space_dynamics(str(tmp_path / "missing.urdf"), np.zeros(3), np.zeros(3))
