"""Same seed, same numbers: in process, the local pool and a Dask LocalCluster; a killed
sweep resumes from its finished chunks to the same result; a dead scheduler is named."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import sweep_script

from pipeline.core.errors import PipelineError
from pipeline.uncertainty.engine import run_tasks

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def _stack(results):
    return (np.concatenate([r.outputs for r in results]),
            np.concatenate([r.series for r in results]))


def test_pool_and_dask_local_cluster_give_identical_results(dask_cluster):
    tasks = sweep_script.tasks()[:6]
    ref = _stack(run_tasks(tasks, workers=0))
    pool = _stack(run_tasks(tasks, engine="pool", workers=2))
    dask = _stack(run_tasks(tasks, engine="dask", scheduler=dask_cluster.scheduler_address))
    for a, b, c in zip(ref, pool, dask, strict=True):
        assert np.array_equal(a, b) and np.array_equal(a, c)


def test_an_unreachable_scheduler_is_one_line_with_its_address():
    tasks = sweep_script.tasks()[:1]
    with pytest.raises(PipelineError) as err:
        run_tasks(tasks, engine="dask", scheduler="tcp://127.0.0.1:9")
    assert "tcp://127.0.0.1:9" in err.value.message and "\n" not in err.value.message
    assert err.value.key == "scheduler"


def test_a_killed_sweep_resumes_to_the_same_result(tmp_path):
    env = {**os.environ, "PYTHONPATH": f"{HERE}{os.pathsep}{ROOT}"}
    script = str(HERE / "sweep_script.py")
    full = tmp_path / "full.npz"
    subprocess.run([sys.executable, script, str(tmp_path / "a"), str(full)], env=env,
                   check=True, timeout=600)
    n_chunks = len(list((tmp_path / "a").glob("*.npz")))
    store = tmp_path / "b"
    proc = subprocess.Popen([sys.executable, script, str(store), str(tmp_path / "x.npz")],
                            env=env)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and len(list(store.glob("*.npz"))) < 2:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list(store.glob("*.npz")))
    assert 0 < done < n_chunks, "the kill should land mid-sweep"
    resumed = tmp_path / "resumed.npz"
    subprocess.run([sys.executable, script, str(store), str(resumed)], env=env, check=True,
                   timeout=600)
    with np.load(full) as a, np.load(resumed) as b:
        assert np.array_equal(a["outputs"], b["outputs"])
        assert np.array_equal(a["series"], b["series"])
