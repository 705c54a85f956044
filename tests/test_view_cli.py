"""`exodyn view RESULT_DIR --html FILE`: the 3-D replay of a saved result."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim.api import simulate
from sim.cli import main
from sim.view import decode_html_commands


def test_view_of_a_saved_result_writes_a_replay(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    simulate("set1", "farc-c2-l1", duration=0.1).save(tmp_path / "run")
    html = tmp_path / "replay.html"
    assert main(["view", str(tmp_path / "run"), "--html", str(html)]) == 0
    assert "3-D replay" in capsys.readouterr().out
    text = html.read_text()
    assert "http://" not in text.replace("http://www.w3.org", "")
    commands = decode_html_commands(text)
    assert any(c.get("type") == "set_animation" for c in commands)
    # refuses to overwrite without --force
    assert main(["view", str(tmp_path / "run"), "--html", str(html)]) == 2
    assert main(["view", str(tmp_path / "run"), "--html", str(html), "--force"]) == 0


def test_view_of_a_folder_that_is_not_a_result(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["view", str(tmp_path), "--html", str(tmp_path / "x.html")]) == 2
    assert "not a saved exodyn result" in capsys.readouterr().err
