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


@pytest.fixture(scope="module")
def dask_cluster():
    """A Dask LocalCluster on the loopback address (two single-threaded workers in this
    process, over TCP as a real cluster talks): the pipeline engine's Dask side, tested
    without a network."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp://",
                      host="127.0.0.1", dashboard_address=None) as cluster:
        yield cluster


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

    from worker_servers import stop_servers

    folder = getattr(config, "_reconflab_worker_dir", None)
    if folder:
        stop_servers(Path(folder))
        shutil.rmtree(folder, ignore_errors=True)

