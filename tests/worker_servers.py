"""Stopping the warm-worker servers that tests started (conftest and tests/test_worker.py)."""

from __future__ import annotations

from pathlib import Path


def stop_servers(folder: Path, timeout: float = 10.0) -> None:
    """SIGTERM every server with a pid file in ``folder``; SIGKILL the ones still there."""
    import os
    import signal
    import time

    pids = []
    for pid_file in folder.glob("*.pid"):
        try:
            pids.append(int(pid_file.read_text()))
            os.kill(pids[-1], signal.SIGTERM)
        except (OSError, ValueError):
            continue
    deadline = time.monotonic() + timeout
    for pid in pids:
        while time.monotonic() < deadline and alive(pid):
            time.sleep(0.05)
        if alive(pid):
            os.kill(pid, signal.SIGKILL)


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie of ours is reaped and counts as gone)."""
    import os

    try:
        done, _ = os.waitpid(pid, os.WNOHANG)
        if done:
            return False
    except ChildProcessError:
        pass
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ")[-1][:1] != "Z"
    except OSError:
        return False
