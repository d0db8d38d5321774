"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

PROJECT_ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture
def project_root() -> Path:
    """The source tree's root folder."""
    return PROJECT_ROOT


def pytest_configure(config: pytest.Config) -> None:
    """Warm-worker servers started by the tests' ``reconflab`` calls live in a folder of this
    session's own, idle out soon, and are stopped when the session ends."""
    import os
    import tempfile

    folder = tempfile.mkdtemp(prefix="reconflab-w-")
    os.environ["RECONFLAB_WORKER_DIR"] = folder
    os.environ.setdefault("RECONFLAB_WORKER_IDLE_S", "60")
    config._reconflab_worker_dir = folder  # type: ignore[attr-defined]


def pytest_unconfigure(config: pytest.Config) -> None:
    import shutil

    folder = getattr(config, "_reconflab_worker_dir", None)
    if folder:
        stop_servers(Path(folder))
        shutil.rmtree(folder, ignore_errors=True)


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
        while time.monotonic() < deadline and _alive(pid):
            time.sleep(0.05)
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def _alive(pid: int) -> bool:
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
