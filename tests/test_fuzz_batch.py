"""Fuzzed numbers of a sweep spec and of ``exodyn optimise``'s arguments (tests/test_fuzz.py
for the files and command lines): NaN, infinite, negative or absurd (a point count or budget of
1e9) values are refused before any run (the batch engine is stubbed to fail the test if it
starts), with exit 2 and one ``error:`` line naming the key or the option."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from sim.backends import native_available

pytestmark = pytest.mark.skipif(not native_available()[0], reason="needs the native backend")

#: Control periods of each run a spec would start.
PERIODS = 4


def write(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


class RunStarted(BaseException):
    """Raised by the engine stub: the refusal did not come before the runs."""


@pytest.fixture
def no_engine(monkeypatch):
    """The batch engine made to refuse to start (a bad value must be refused before it)."""
    from sim.batch import engine

    def refuse(self, *args, **kwargs):
        raise RunStarted("the engine started although a value must be refused")

    monkeypatch.setattr(engine.Engine, "__init__", refuse)


def sweep_spec(
    duration: object = PERIODS * 1e-3, grid: object = "[0.0, 1.0]", random: str = ""
) -> str:
    return f"""
scenario = "set1"
controllers = ["farc-c2-l1"]
duration = {duration}
backend = "native"
[grid]
"plant.added_payload_mass" = {grid}
{random}
"""


#: (the key the error must name, spec text): NaN, infinite, negative and absurd numbers.
SWEEP_CASES = [
    *[("duration", sweep_spec(duration=v)) for v in ("nan", "inf", "-1.0", "1e300", "0.0")],
    *[
        ("added_payload_mass", sweep_spec(grid=v))
        for v in ("[nan]", "[inf]", "[-1.0]", "[1e300]", "[0.0, -inf]")
    ],
    *[
        ("n", sweep_spec(random=f"[random]\nn = {v}\nseed = 1\n" + BULK))
        for v in ("-1", "0", "nan", "1000000000")
        for BULK in ['"plant.bulk_modulus" = {loguniform = [5e8, 9e8]}']
    ],
    *[
        ("seed", sweep_spec(random=f"[random]\nn = 2\nseed = {v}\n" + BULK))
        for v in ("-1", "nan", "1e300")
        for BULK in ['"plant.bulk_modulus" = {loguniform = [5e8, 9e8]}']
    ],
    *[
        ("bulk_modulus", sweep_spec(random=f'[random]\nn = 2\n"plant.bulk_modulus" = {v}'))
        for v in (
            "{loguniform = [nan, 9e8]}",
            "{loguniform = [5e8, inf]}",
            "{loguniform = [-1.0, 9e8]}",
            "{loguniform = [5e8, 1e300]}",
        )
    ],
]


@pytest.mark.parametrize(
    ("key", "text"), SWEEP_CASES, ids=[f"{k}-{i}" for i, (k, _) in enumerate(SWEEP_CASES)]
)
def test_bad_sweep_numbers_are_refused_naming_the_key(tmp_path, monkeypatch, no_engine, key, text):
    """Through the command line (``exodyn sweep SPEC``): exit 2, one ``error:`` line naming the
    key, before the engine starts and before the points are expanded (a spec of 1e9 points is
    refused from its count)."""
    from sim.batch import sweep
    from sim.cli import main

    expand = sweep.expand_points

    def bounded_expand(spec, *args, **kwargs):
        assert spec.n_points <= 10**5, f"expanding {spec.n_points} points"
        return expand(spec, *args, **kwargs)

    monkeypatch.setattr(sweep, "expand_points", bounded_expand)
    path = write(tmp_path, "spec.toml", text.encode())
    stderr = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(stderr):
        try:
            code = main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet"])
        except RunStarted:
            pytest.fail(f"{key}: the sweep started its runs")
    errors = [line for line in stderr.getvalue().splitlines() if "error:" in line]
    assert code == 2 and len(errors) == 1, (code, stderr.getvalue())
    assert key in errors[0], errors[0]


OPTIMISE_CASES = (
    [("budget", ["--budget", v]) for v in ("nan", "inf", "-5", "0", "2.5", "1000000000")]
    + [("duration", ["--budget", "2", "--duration", v]) for v in ("nan", "inf", "-1", "1e300")]
    + [("seed", ["--budget", "2", "--seed", v]) for v in ("nan", "-1", "1e300")]
    + [("sigma0", ["--budget", "2", "--sigma0", v]) for v in ("nan", "inf", "-0.3", "0", "1e300")]
    + [("popsize", ["--budget", "2", "--popsize", v]) for v in ("nan", "-1", "0", "1000000000")]
)


@pytest.mark.parametrize(
    ("option", "args"), OPTIMISE_CASES, ids=[f"{o}-{a[-1]}" for o, a in OPTIMISE_CASES]
)
def test_bad_optimise_numbers_are_refused_naming_the_option(tmp_path, no_engine, option, args):
    """``exodyn optimise`` with a NaN, infinite, negative or absurd number: exit 2, one
    ``error:`` line naming the option, before the engine starts."""
    from sim.cli import main

    argv = ["optimise", "--scenario", "set1", "--controller", "farc-c2-l1", "--quiet"]
    argv += ["--out", str(tmp_path / "out"), "--workers", "1", *args]
    stderr = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(stderr):
        try:
            code = main(argv)
        except RunStarted:
            pytest.fail(f"{args}: the optimisation started its runs")
    errors = [line for line in stderr.getvalue().splitlines() if "error:" in line]
    assert code == 2 and len(errors) == 1, (code, stderr.getvalue())
    assert option in errors[0], errors[0]
