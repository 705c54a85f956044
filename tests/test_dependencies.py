"""Every third-party module the packages import (or the scripts they run import) is a declared
dependency (pyproject.toml)."""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OWN = {"exodyn", "arc", "sim", "benchmarks"}
#: import name -> distribution where the installed metadata does not say (cmeel prefix install)
KNOWN = {"pinocchio": "pin"}


def _declared() -> dict[str, str]:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    out = {}
    for d in deps:
        name = re.split(r"[<>=!~;\[ ]", d, maxsplit=1)[0]
        out[name.lower().replace("_", "-")] = d
    return out


def _trees(path: Path) -> list[ast.AST]:
    """The module, and the Python scripts it runs in a subprocess (``*_SCRIPT`` strings)."""
    tree = ast.parse(path.read_text())
    out = [tree]
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Assign)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
            and any(isinstance(t, ast.Name) and t.id.endswith("_SCRIPT") for t in node.targets)
        ):
            out.append(ast.parse(node.value.value))
    return out


def _imported() -> dict[str, str]:
    found: dict[str, str] = {}
    for pkg in sorted(OWN):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            for node in (n for tree in _trees(path) for n in ast.walk(tree)):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                else:
                    continue
                for n in names:
                    top = n.split(".")[0]
                    if top not in OWN and top not in sys.stdlib_module_names:
                        found.setdefault(top, str(path.relative_to(ROOT)))
    return found


def test_every_third_party_import_is_declared():
    declared = _declared()
    dists = packages_distributions()
    missing = {}
    for module, where in _imported().items():
        names = [KNOWN[module]] if module in KNOWN else dists.get(module, [module])
        if not any(n.lower().replace("_", "-") in declared for n in names):
            missing[module] = (where, names)
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"


@pytest.mark.parametrize("name, spec", [("numpy", "numpy>=2"), ("meshcat", "meshcat>=0.3.2,<0.4")])
def test_version_constraints_the_code_relies_on(name, spec):
    assert _declared()[name] == spec
