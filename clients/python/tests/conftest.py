"""The server the client's tests talk to: `QUADSIM_URL` if set, else a `quadsim serve`
started here from `QUADSIM_BIN` (default: the workspace's debug build) on a free port
with a fresh data directory."""

from __future__ import annotations

import os
import socket
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def base_url():
    url = os.environ.get("QUADSIM_URL")
    if url:
        yield url.rstrip("/")
        return
    binary = os.environ.get("QUADSIM_BIN", str(ROOT / "target" / "debug" / "quadsim"))
    port = _free_port()
    with tempfile.TemporaryDirectory() as data:
        proc = subprocess.Popen(
            [binary, "serve", "--addr", f"127.0.0.1:{port}", "--data-dir", data, "--workers", "2"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        url = f"http://127.0.0.1:{port}"
        try:
            deadline = time.time() + 30
            while True:
                try:
                    urllib.request.urlopen(f"{url}/readyz", timeout=1)
                    break
                except OSError:
                    assert proc.poll() is None, "quadsim serve exited"
                    assert time.time() < deadline, "quadsim serve not ready in 30 s"
                    time.sleep(0.1)
            yield url
        finally:
            proc.terminate()
            proc.wait(timeout=30)


@pytest.fixture()
def qs(base_url):
    from quadsim_client import Client

    with Client(base_url) as client:
        yield client


@pytest.fixture()
def short(qs):
    """The report's polynomial move under the geometric controller, cut to 1 s."""
    scenario = qs.get_scenario("report-4-geometric")
    scenario["simulation"]["duration_s"] = 1.0
    return scenario
