"""Interrupted and concurrent builds.

- A writer killed by SIGKILL in the middle of an atomic write leaves the old file (or none)
  and a hidden temporary that the next write of that file removes; a command killed right
  after its output is in place leaves the status record an uninterrupted run ends with.
- `make`'s whole process group killed with SIGKILL at seeded random moments of a clean
  build of a one-run campaign, then `make` again: every file present right after the kill
  is either a temporary or byte-identical to the uninterrupted build's, and the rerun ends
  with exactly the uninterrupted build's files (SOURCE_DATE_EPOCH set). The warm worker's
  server stays up and keeps no child of a killed client.
- Two makes started at once in one tree: the second waits for the first (flock on
  processed/.lock), both succeed, the outputs are the serial build's.

Full size (30 trials on the whole small campaign, with and without the worker):
benchmarks/bench_interrupt.py.
"""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import scratch_build as sb

from pipeline.core.io import (
    atomic_open,
    remove_own_temporaries,
    remove_stale_temporaries,
    write_text,
)

PROJECT_ROOT = Path(__file__).resolve().parent.parent
MAKE_MARKS = (
    pytest.mark.slow,
    pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make"),
    pytest.mark.skipif(not (PROJECT_ROOT / ".venv/.installed").exists(),
                       reason="needs the project's .venv (run `make setup`)"),
)


def needs_make(test):
    """The marks of a test that runs make in a scratch project."""
    for mark in MAKE_MARKS:
        test = mark(test)
    return test


def _killed_python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter (it ends by SIGKILL-ing itself)."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(PROJECT_ROOT),
                               "RECONFLAB_WORKER": "0"})


def test_a_write_killed_midway_keeps_the_old_file_and_the_next_write_sweeps_its_temporary(
        tmp_path):
    target = tmp_path / "out.json"
    write_text(target, "old\n")
    r = _killed_python(f"""
        import os, signal
        from pipeline.core.io import atomic_open
        with atomic_open({str(target)!r}) as fh:
            fh.write("half of the new")
            fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        """, tmp_path)
    assert r.returncode == -signal.SIGKILL
    assert target.read_text() == "old\n"
    left = [p for p in tmp_path.iterdir() if p != target]
    assert len(left) == 1 and sb.is_temporary(str(left[0]))
    assert left[0].name.startswith(".out.json.")
    # the next write of the file removes the dead writer's temporary, a live one's stays
    with atomic_open(target) as fh:
        assert not left[0].exists()
        mine = [p for p in tmp_path.iterdir() if p != target]
        assert len(mine) == 1 and sb.is_temporary(str(mine[0]))
        assert remove_stale_temporaries(target) == [] and mine[0].exists()
        fh.write("new\n")
    assert sorted(tmp_path.iterdir()) == [target] and target.read_text() == "new\n"


def test_a_process_about_to_exit_removes_its_open_temporaries(tmp_path):
    """The warm worker's child of a killed client, stuck in a write past its grace time."""
    target = tmp_path / "out.json"
    write_text(target, "old\n")
    with pytest.raises(FileNotFoundError), atomic_open(target) as fh:
        fh.write("half")
        remove_own_temporaries()
        assert sorted(tmp_path.iterdir()) == [target]
    assert sorted(tmp_path.iterdir()) == [target] and target.read_text() == "old\n"


def test_a_command_killed_after_its_output_leaves_the_uninterrupted_status(tmp_path):
    """SIGKILL right after the output's rename: the record is already the final one."""
    from test_status import _tiny_campaign

    from pipeline.cli import main

    manifest = _tiny_campaign(tmp_path)
    whole, cut = tmp_path / "whole" / "mocap.parquet", tmp_path / "cut" / "mocap.parquet"
    args = ["ingest-run", str(manifest), "still", "--stream", "mocap", "--out"]
    assert main([*args, str(whole)]) == 0
    r = _killed_python(f"""
        import os, signal
        import pipeline.core.io as io
        from pipeline.cli import main
        real = os.replace
        def replace(src, dst):
            real(src, dst)
            if str(dst).endswith("mocap.parquet"):
                os.kill(os.getpid(), signal.SIGKILL)
        io.os.replace = replace
        main({[*args, str(cut)]!r})
        """, tmp_path)
    assert r.returncode == -signal.SIGKILL, r.stderr
    record = ".status/mocap.parquet.json"
    assert (cut.parent / record).read_text() == (whole.parent / record).read_text().replace(
        str(whole), str(cut))
    assert sorted(p.name for p in cut.parent.iterdir()) == sorted(
        p.name for p in whole.parent.iterdir())


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A scratch project with the one-run campaign and its uninterrupted build."""
    base = tmp_path_factory.getbasetemp()
    project = sb.scratch_project(tmp_path_factory.mktemp("interrupt"), sb.mini_raw(base))
    r = sb.make(project)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    reference = sb.outputs(project)
    assert not [p for p in reference if sb.is_temporary(p)]
    sb.clean(project)
    t0 = time.monotonic()
    r = sb.make(project)  # warm: the duration the kill delays are drawn from
    duration_s = time.monotonic() - t0
    assert r.returncode == 0, r.stderr[-3000:]
    assert sb.outputs(project) == reference
    return project, reference, duration_s


def _server_children(folder: Path) -> list[int]:
    kids = []
    for pid_file in folder.glob("*.pid"):
        pid = pid_file.read_text().strip()
        for task in Path(f"/proc/{pid}/task").glob("*"):
            kids += [int(c) for c in (task / "children").read_text().split()]
    return kids


@needs_make
def test_make_killed_at_random_moments_then_rerun_ends_as_an_uninterrupted_build(built):
    project, reference, duration_s = built
    rng = random.Random(15)
    trials = []
    while sum(t["killed"] for t in trials) < 10 and len(trials) < 20:
        delay_s = rng.uniform(0.05, 0.9 * duration_s)
        trial = sb.kill_trial(project, delay_s, reference)
        trial["delay_s"] = delay_s
        trials.append(trial)
        assert not trial["partial"], trial  # no complete-looking file that is not final
        assert trial["rerun"] == 0, trial["rerun_log"]
        assert not trial["differ"], trial
    assert sum(t["killed"] for t in trials) >= 10
    # the warm server survives its clients' deaths and keeps no child of theirs
    folder = Path(os.environ["RECONFLAB_WORKER_DIR"])
    deadline = time.monotonic() + 10
    while _server_children(folder) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _server_children(folder)
    assert sb.make(project).stdout.splitlines() == ["report: reports/mini/index.html"]


@needs_make
def test_two_makes_at_once_in_one_tree_serialise_and_build_the_serial_outputs(built):
    if shutil.which("flock") is None:
        pytest.skip("needs flock (util-linux): without it two makes run unlocked")
    project, reference, _ = built
    sb.clean(project)
    first = sb.start_make(project)
    time.sleep(0.5)
    second = sb.start_make(project)
    out_first, out_second = first.communicate(timeout=1800)[0], second.communicate(1800)[0]
    assert first.returncode == 0 and second.returncode == 0, out_first + out_second
    assert "waiting for processed/.lock" in out_second
    assert sb.outputs(project) == reference
    # the second found everything built: it ran no command
    assert [ln for ln in out_second.splitlines() if "/reconflab " in ln] == []
