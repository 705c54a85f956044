"""The executor (sim.batch.engine): scheduler addresses, what a local cluster listens on."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path

import pytest

from exodyn.errors import ParameterError
from sim.batch.engine import Engine, check_scheduler_address


def _tree(pid: int) -> set[int]:
    """``pid`` and its descendants, from /proc/<pid>/task/*/children."""
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        out.add(p)
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                todo += [int(c) for c in (task / "children").read_text().split()]
            except OSError:
                pass
    return out


def _listening(pids: set[int]) -> list[str]:
    """Local addresses of the TCP sockets in LISTEN state owned by ``pids``, read from
    /proc/net/tcp and tcp6 (state 0A) and the processes' fd links (socket:[inode])."""
    inodes = set()
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").glob("*"):
            try:
                link = os.readlink(fd)
            except OSError:
                continue
            if link.startswith("socket:["):
                inodes.add(link[8:-1])
    found = []
    for table, family in (("/proc/net/tcp", socket.AF_INET), ("/proc/net/tcp6", socket.AF_INET6)):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] != "0A" or f[9] not in inodes:
                continue
            hexaddr, hexport = f[1].split(":")
            raw = bytes.fromhex(hexaddr)
            # /proc prints each 32-bit word in host (little-endian) order
            raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
            found.append(f"{socket.inet_ntop(family, raw)}:{int(hexport, 16)}")
    return found


def _loopback(address: str) -> bool:
    host = address.rsplit(":", 1)[0]
    return host.startswith("127.") or host in ("::1", "::ffff:127.0.0.1")


def test_the_oracle_sees_a_socket_on_every_interface():
    """The socket listing is checked on a socket of this test's own on 0.0.0.0."""
    s = socket.socket()
    s.bind(("0.0.0.0", 0))
    s.listen()
    try:
        port = s.getsockname()[1]
        assert f"0.0.0.0:{port}" in _listening({os.getpid()})
    finally:
        s.close()


def test_a_running_sweep_listens_on_loopback_only(tmp_path, monkeypatch):
    """Scheduler, nannies, workers of the sweep's local cluster: 127.0.0.1 only, no dashboard
    (docs/sweeps.md)."""
    from sim.batch import sweep
    from sim.batch.sweep import run as sweep_run

    seen: list[list[str]] = []
    row = sweep_run.record_row

    def spy(*args, **kwargs):
        if not seen:
            seen.append(_listening(_tree(os.getpid())))
        return row(*args, **kwargs)

    monkeypatch.setattr(sweep_run, "record_row", spy)
    spec = sweep.load_spec(
        {"scenario": "set1", "duration": 0.05, "grid": {"human.omega": [1.0, 2.0]}}
    )
    sweep.run_sweep(spec, tmp_path / "s", workers=2, quiet=True, figures=False)
    (addresses,) = seen
    assert len(addresses) >= 5  # scheduler (+ its HTTP port), 2 nannies, 2 workers
    assert all(_loopback(a) for a in addresses), addresses


@pytest.mark.parametrize(
    ("address", "reason"),
    [
        ("not a url::", r"'not a url::' is not an address; expected tcp://host:port"),
        ("ftp://host:21", r"scheme 'ftp' is not a Dask scheduler's"),
        ("tcp://127.0.0.1:0", r"port 0 is out of range; allowed \[1, 65535\]"),
        ("tcp://127.0.0.1:70000", r"port 70000 is out of range"),
        ("tcp://host", r"is not an address"),
        ("   ", r"scheduler address is empty"),
    ],
)
def test_bad_scheduler_addresses_are_refused_before_connecting(address, reason):
    with pytest.raises(ParameterError, match=reason):
        Engine(scheduler=address)


def test_scheduler_address_forms():
    assert check_scheduler_address(" tcp://h:8786 ") == "tcp://h:8786"
    assert check_scheduler_address("h:8786") == "tcp://h:8786"
    assert check_scheduler_address("tls://[::1]:8786") == "tls://[::1]:8786"


def test_a_scheduler_that_does_not_answer_is_one_error_within_the_timeout():
    from sim.batch.engine import CONNECT_TIMEOUT

    s = socket.socket()
    s.bind(("127.0.0.1", 0))  # a port nobody listens on
    port = s.getsockname()[1]
    s.close()
    t0 = time.perf_counter()
    with pytest.raises(ParameterError, match=rf"scheduler 'tcp://127.0.0.1:{port}': cannot connect"):
        Engine(scheduler=f"tcp://127.0.0.1:{port}").start()
    assert time.perf_counter() - t0 < CONNECT_TIMEOUT + 10.0
