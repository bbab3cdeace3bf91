"""``phaselabel review`` as a subprocess on loopback, for the tests and the benches that drive a real server."""

from __future__ import annotations

import socket
import subprocess
import time

import httpx


def free_port() -> int:
    """A loopback TCP port that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_until_up(proc: subprocess.Popen[bytes], url: str, *, timeout_s: float) -> str:
    """Wait until the server at ``url`` answers ``/api/health``: ``up``, or ``exited`` (the process ended) or
    ``timeout`` (it still does not answer after ``timeout_s`` seconds)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if httpx.get(f"{url}/api/health", timeout=1).status_code == 200:
                return "up"
        except httpx.TransportError:
            pass
        if proc.poll() is not None:
            return "exited"
        if time.monotonic() > deadline:
            return "timeout"
        time.sleep(0.1)
