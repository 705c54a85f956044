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


def test_view_of_an_incomplete_result_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    simulate("set1", "farc-c2-l1", duration=0.01, backend="python").save(tmp_path / "run")
    (tmp_path / "run" / "signals.npz").unlink()
    assert main(["view", str(tmp_path / "run"), "--html", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a complete saved simulation result: signals.npz is missing" in err
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x.html").exists()


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("view") / "run"
    simulate("set1", "farc-c2-l1", duration=0.01, backend="python").save(folder)
    return folder


def test_force_never_replaces_a_device_or_fifo(
    saved_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import os
    import stat

    assert main(["view", str(saved_run), "--html", "/dev/null", "--force"]) == 2
    assert "not a regular file" in capsys.readouterr().err
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert main(["view", str(saved_run), "--html", str(fifo), "--force"]) == 2
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert main(["simulate", "--duration", "0.01", "--backend", "python", "--html", str(fifo),
                 "--force", "--quiet"]) == 2  # fmt: skip
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_force_never_writes_inside_a_result_folder(
    saved_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    meta = (saved_run / "meta.json").read_bytes()
    assert main(["view", str(saved_run), "--html", str(saved_run / "meta.json"), "--force"]) == 2
    assert "inside the saved result folder" in capsys.readouterr().err
    assert (saved_run / "meta.json").read_bytes() == meta
    assert main(["view", str(saved_run), "--html", str(saved_run / "new.html")]) == 2
    assert not (saved_run / "new.html").exists()
    out = tmp_path / "out"
    args = ["simulate", "--duration", "0.01", "--backend", "python", "--quiet", "--out", str(out)]
    assert main([*args, "--html", str(out / "replay.html")]) == 2
    assert not out.exists()
    assert main([*args, "--plot", "--force", "--html", str(saved_run / "scenario.json")]) == 2
    assert not out.exists()


def test_simulate_view_stays_open_until_ctrl_c(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import time

    import sim.cli.simulate as simulate_cli

    shown = []

    class FakeView:
        @staticmethod
        def view_live(result, open_browser=False):
            shown.append(result)

    waits = []

    def sleep(seconds: float) -> None:
        waits.append(seconds)
        if len(waits) == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(simulate_cli, "load_view", lambda: FakeView)
    monkeypatch.setattr(time, "sleep", sleep)
    code = main(["simulate", "--duration", "0.01", "--backend", "python", "--quiet", "--view"])
    assert code == 0 and len(shown) == 1 and len(waits) == 3
    assert "stays open; press Ctrl-C to close it" in capsys.readouterr().out
