"""The Dockerfile's install steps in a fresh virtual environment: ``pip install <repo>[app]`` and the
explorer served from it (``--address 127.0.0.1``), page fetched with urllib.

Slow (installs panel, bokeh, vtk ... from the pip cache): runs only with MICRODISK_INSTALL_TEST=1."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(
    os.environ.get("MICRODISK_INSTALL_TEST") != "1",
    reason="set MICRODISK_INSTALL_TEST=1 to run the fresh-venv install check",
)


def test_fresh_venv_install_serves_page(tmp_path):
    import socket

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", f"{ROOT}[app]"], check=True, timeout=900)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    exe = venv / "bin" / "microdisk-explorer"
    proc = subprocess.Popen(
        [str(exe), "--address", "127.0.0.1", "--port", str(port)],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        deadline, body = time.time() + 120, ""
        while time.time() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
                    body = r.read().decode()
                    break
            except OSError:
                time.sleep(0.5)
        assert "microdisk explorer" in body
        health, deadline = b"", time.time() + 60  # the Dockerfile's HEALTHCHECK: 503 until workers are up
        while b'"ok": true' not in health and time.time() < deadline:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=10) as r:
                    health = r.read()
            except OSError:
                time.sleep(0.5)
        assert b'"ok": true' in health
    finally:
        proc.terminate()
        proc.wait(10)
