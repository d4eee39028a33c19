"""`darlei evolve --executor/--ray-address`: the refusals, each one line before any run exists.

No Ray instance is started here (the evolutions through Ray are in tests/test_ray_evolution.py).
"""

from __future__ import annotations

import contextlib
import http.server
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from darlei.cli import main
from darlei.errors import RunError
from darlei.execution.ray_executor import check_address


def refused(args: list[str], capsys: pytest.CaptureFixture) -> str:
    assert main(["evolve", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("darlei: error: ") and "\n" not in err, err
    return err


def test_bad_executor_options_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    run = tmp_path / "run"
    assert "one of local, ray" in refused(["--run-dir", str(run), "--executor", "slurm"], capsys)
    assert "needs --executor ray" in refused(
        ["--run-dir", str(run), "--ray-address", "auto"], capsys)
    assert "--workers-per-gpu" in refused(
        ["--run-dir", str(run), "--executor", "ray", "--gpus", "0"], capsys)
    assert "HOST:PORT" in refused(
        ["--run-dir", str(run), "--executor", "ray", "--ray-address", "headnode"], capsys)
    assert not run.exists()


def test_an_address_where_nothing_listens(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("ray", reason="the Ray executor needs the ray extra")
    with socket.socket() as s:  # a free port on the loopback, closed again: nothing listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    run = tmp_path / "run"
    err = refused(["--run-dir", str(run), "--executor", "ray", "--ray-address",
                   f"127.0.0.1:{port}"], capsys)
    assert f"no Ray cluster answers at 127.0.0.1:{port}" in err
    assert not run.exists()  # refused before the run directory is made
    with socket.socket() as s:  # something that listens and says nothing: refused, bounded
        s.bind(("127.0.0.1", 0))
        s.listen()
        start = time.monotonic()
        with pytest.raises(RunError, match="not a Ray cluster \\(it did not answer a gRPC "
                           "greeting within 1 s"):
            check_address(f"127.0.0.1:{s.getsockname()[1]}", timeout_s=1.0)
        assert time.monotonic() - start < 5
    with http_server() as port, pytest.raises(  # another protocol: refused at once
            RunError, match="not a Ray cluster \\(it answered a gRPC greeting in another"):
        check_address(f"127.0.0.1:{port}")
    grpc = pytest.importorskip("grpc")  # a gRPC server, as Ray's GCS is, passes
    from concurrent import futures

    server = grpc.server(futures.ThreadPoolExecutor(1))
    port = server.add_insecure_port("127.0.0.1:0")
    server.start()
    try:
        check_address(f"127.0.0.1:{port}")
    finally:
        server.stop(0)
    for fine in (None, "auto", "local", "ray://head:10001"):
        check_address(fine)
    with pytest.raises(RunError, match="HOST:PORT"):
        check_address("head:port")


class Quiet(http.server.BaseHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:  # noqa: A002 - its signature
        pass


@contextlib.contextmanager
def http_server() -> Iterator[int]:
    """A real HTTP server on a free loopback port, served from a thread."""
    server = http.server.HTTPServer(("127.0.0.1", 0), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield server.server_address[1]
    finally:
        server.shutdown()
        server.server_close()


def test_a_port_where_something_else_listens_is_one_line_in_bounded_time(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    pytest.importorskip("ray", reason="the Ray executor needs the ray extra")
    with http_server() as port:
        start = time.monotonic()
        err = refused(["--run-dir", str(tmp_path / "run"), "--executor", "ray",
                       "--ray-address", f"127.0.0.1:{port}"], capsys)
        assert time.monotonic() - start < 30
    assert f"something listens at 127.0.0.1:{port} but it is not a Ray cluster" in err
    assert not (tmp_path / "run").exists()


def test_the_default_path_never_imports_ray() -> None:
    code = ("import sys, darlei.cli.evolve, darlei.evolution.engine, "
            "darlei.execution.ray_executor, darlei.execution.ray_remote; "
            "from darlei.cli.evolve import pick_executor; pick_executor('local', None, None); "
            "sys.exit('ray' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0
