"""The README's quick start is itself tested, so that it cannot rot.

README.md starts with two fenced shell commands: the first installs the package and runs
``exodyn simulate``, the second installs it with the test tools and runs the tests. Here the
first one's ``exodyn`` invocation is run for real (on a short duration), the second is checked
to run pytest, and every ``exodyn ...`` line anywhere in the README must parse.

Installing is not repeated here: CI runs the second command itself (``.ci/run``).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from sim import cli

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SHELL_LANGUAGES = ("bash", "sh", "shell", "console")
_FENCE = re.compile(r"^```([A-Za-z0-9_+-]*)[^\n]*\n(.*?)^```", re.MULTILINE | re.DOTALL)
_SEPARATORS = re.compile(r"\s*(?:&&|\|\||;)\s*")


def readme_text() -> str:
    """The README, or a skip (with the reason shown) while it does not exist yet."""
    if not README.is_file():
        pytest.skip(f"{README} does not exist yet; this test checks its commands once it does")
    return README.read_text(encoding="utf-8")


def fenced_blocks(text: str) -> list[tuple[str, str]]:
    """``(language, body)`` of every fenced code block, in order."""
    return [(m.group(1).lower(), m.group(2)) for m in _FENCE.finditer(text)]


def shell_commands(body: str) -> list[list[str]]:
    """The simple commands of a shell block, each as argv: line continuations joined, prompts
    (``$ ``) and comments dropped, split at ``&&``, ``||`` and ``;``."""
    commands = []
    for line in body.replace("\\\n", " ").splitlines():
        line = line.strip()
        if line.startswith("$ "):
            line = line[2:]
        for part in _SEPARATORS.split(line):
            argv = shlex.split(part, comments=True)
            if argv:
                commands.append(argv)
    return commands


def is_install(argv: list[str]) -> bool:
    """``pip install ...``, ``python -m pip install ...``, ``uv pip install ...``."""
    return "install" in argv and any(re.fullmatch(r"(.*/)?pip[0-9.]*", a) for a in argv)


def is_pytest(argv: list[str]) -> bool:
    return argv[0] == "pytest" or argv[:3] in (
        ["python", "-m", "pytest"],
        ["python3", "-m", "pytest"],
    )


def quick_start() -> tuple[list[list[str]], list[list[str]]]:
    """The commands of the README's first two shell blocks; fail if they are not there."""
    text = readme_text()
    blocks = [body for language, body in fenced_blocks(text) if language in SHELL_LANGUAGES]
    if len(blocks) < 2:
        pytest.fail(
            f"{README} must start with two fenced shell commands (```bash): one that installs "
            f"and runs `exodyn simulate`, one that installs and runs the tests; found "
            f"{len(blocks)} shell block(s)"
        )
    return shell_commands(blocks[0]), shell_commands(blocks[1])


def exodyn_command() -> list[str]:
    """How to run ``exodyn``: the installed script next to this Python, else ``python -m``."""
    script = Path(sys.executable).parent / ("exodyn.exe" if os.name == "nt" else "exodyn")
    if script.is_file():
        return [str(script)]
    return [sys.executable, "-m", "sim.cli"]


def test_first_command_installs_and_runs_exodyn_simulate(tmp_path):
    first, _ = quick_start()
    if not any(is_install(argv) for argv in first):
        pytest.fail(f"the first command of {README} does not install the package: {first}")
    runs = [argv for argv in first if argv[0] == "exodyn"]
    if not runs or runs[-1][1:2] != ["simulate"]:
        pytest.fail(f"the first command of {README} does not run `exodyn simulate`: {first}")
    arguments = runs[-1][1:]
    cli.build_parser().parse_args(arguments)  # raises SystemExit if the options are wrong

    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    done = subprocess.run(
        [*exodyn_command(), *arguments, "--duration", "0.01", "--quiet"],
        cwd=tmp_path,
        env=env,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert "[F]_M (N)" in done.stdout and "L2[F] (N)" in done.stdout


def test_second_command_installs_and_runs_the_tests():
    _, second = quick_start()
    if not any(is_install(argv) for argv in second):
        pytest.fail(f"the second command of {README} does not install the package: {second}")
    if not any(is_pytest(argv) for argv in second):
        pytest.fail(f"the second command of {README} does not run pytest: {second}")
    if not any(is_install(argv) and any("test" in a for a in argv) for argv in second):
        pytest.fail(f"the second command of {README} does not install the test extra: {second}")


def test_every_exodyn_command_in_the_readme_parses(capsys, tmp_path, monkeypatch):
    # `tune` lines run for real and may write files (--out): in a directory of their own, so
    # that a second run of the suite (or a file left in the working directory) changes nothing
    monkeypatch.chdir(tmp_path)
    text = readme_text()
    lines = [
        line.strip().removeprefix("$ ")
        for language, body in fenced_blocks(text)
        if language in (*SHELL_LANGUAGES, "text", "")
        for line in body.replace("\\\n", " ").splitlines()
    ]
    commands = [
        argv
        for line in lines
        if "exodyn " in line
        for argv in shell_commands(line[line.index("exodyn ") :])
        if argv[0] == "exodyn"
    ]
    assert commands, f"{README} shows no `exodyn` command"
    for argv in commands:
        if argv[1:2] == ["tune"]:
            assert cli.main(argv[1:]) == 0, argv
            continue
        try:
            cli.build_parser().parse_args(argv[1:])
        except SystemExit as exc:
            pytest.fail(f"`{shlex.join(argv)}` in {README} does not parse: {exc}")
    capsys.readouterr()


def test_a_readme_without_the_two_commands_fails_clearly(tmp_path, monkeypatch):
    readme = tmp_path / "README.md"
    readme.write_text("# exodyn\n\n```bash\npip install . && exodyn simulate\n```\n")
    monkeypatch.setattr(sys.modules[__name__], "README", readme)
    with pytest.raises(pytest.fail.Exception, match="two fenced shell commands"):
        quick_start()
    readme.write_text(
        "```bash\npip install .\n```\n\n```sh\npip install '.[test]' && pytest\n```\n"
    )
    first, second = quick_start()
    assert first == [["pip", "install", "."]]
    assert second == [["pip", "install", ".[test]"], ["pytest"]]
    with pytest.raises(pytest.fail.Exception, match="does not run `exodyn simulate`"):
        test_first_command_installs_and_runs_exodyn_simulate(tmp_path)


def test_python_example_runs(tmp_path, monkeypatch):
    """The README's "From Python" example runs as written (in a scratch folder)."""
    import re

    text = README.read_text()
    match = re.search(r"From Python:\n\n```python\n(.*?)```", text, re.S)
    assert match, "README.md lost its 'From Python' example"
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(match.group(1), "README.md", "exec"), namespace)
    assert (tmp_path / "runs" / "one" / "metrics.json").is_file()
    assert namespace["result"].metrics().x.l2 > 0
