"""`make` in scratch projects for the interrupt and reproducibility checks (tests and benchmarks).

A scratch project links this tree's Makefile and packages and uses this tree's .venv, with a
raw/ of its own: a one-run campaign cut from ``reconflab synth --small`` (a free decay and a
measurement-only run over the same bag: ingest, filter, quality, simulate, compare, the run
pages, the summary, the campaign page and the paper exports). Every build runs with
``SOURCE_DATE_EPOCH`` set, so that two builds of the same inputs are byte-identical.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parent.parent
VENV = PROJECT_ROOT / ".venv"
EPOCH = "1700000000"
OUTPUT_DIRS = ("processed", "reports")
#: The signatures' memo of (size, mtime_ns) and hash times: build state that records the
#: machine's clock, so two builds differ there (pipeline/rules/signatures.py).
STAT_MEMO = "processed/.signatures/stat.json"


#: The identification of ``mini_raw(identify=True)``: the one free decay trains, a few
#: residual evaluations (seconds, not the demo's minute).
MINI_IDENTIFY = ('\n[identify]\ntraining = ["hydrostatic_1"]\nvalidation = []\n'
                 'max_evaluations = 4\n')


def mini_raw(folder: Path, full: bool = False, identify: bool = False) -> Path:
    """raw/ with campaign ``mini`` (generated into ``folder`` once, then reused): the small
    synthetic campaign's first free decay and a measurement-only run over its bag, or with
    ``full`` the whole small campaign (seven runs); with ``identify`` the one-run campaign
    also identifies its free decay's parameters (:data:`MINI_IDENTIFY`)."""
    raw = folder / ("raw_full" if full else "raw_identify" if identify else "raw")
    if (raw / "mini" / "campaign.toml").exists():
        return raw
    tmp = folder / f".{raw.name}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    camp = tmp / "mini"
    subprocess.run([str(VENV / "bin/reconflab"), "synth", str(camp), "--small"], check=True,
                   capture_output=True, env={**os.environ, "RECONFLAB_WORKER": "0"})
    if not full:
        text = (camp / "campaign.toml").read_text()
        head, rest = text.split("\n[runs.hydrostatic_1]", 1)
        run = "[runs.hydrostatic_1]" + rest.split("\n[runs.", 1)[0]
        text = (f"{head}\n{run}\n\n[runs.tracking]\nkind = \"measurement\"\n"
                'files = ["hydrostatic_1.bag"]\n'
                'bodies = { A = "/qualisys/A/pose", B = "/qualisys/B/pose" }\n')
        (camp / "campaign.toml").write_text(text + (MINI_IDENTIFY if identify else ""))
        for p in camp.iterdir():
            if p.name.startswith(("hydrodynamic_", "thrust_", "hydrostatic_2")):
                shutil.rmtree(p) if p.is_dir() else p.unlink()
    tmp.rename(raw)
    return raw


def scratch_project(root: Path, raw: Path) -> Path:
    """A project at ``root`` linking this tree, with a copy of ``raw``."""
    root.mkdir(parents=True, exist_ok=True)
    for name in ("Makefile", "pyproject.toml", "model", "pipeline"):
        (root / name).symlink_to(PROJECT_ROOT / name)
    shutil.copytree(raw, root / "raw")
    (root / ".venv-ready").touch()  # newer than pyproject.toml: make will not reinstall
    return root


def make_argv(project: Path, *args: str) -> list[str]:
    venv = [f"VENV={VENV}", f"VENV_STAMP={project / '.venv-ready'}"]
    return ["make", "-C", str(project), "--no-print-directory", *venv, *args]


def make_env(worker: bool = True) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    env["SOURCE_DATE_EPOCH"] = EPOCH
    if not worker:
        env["RECONFLAB_WORKER"] = "0"
    return env


def make(project: Path, *args: str, worker: bool = True) -> subprocess.CompletedProcess:
    """Run make to the end in the scratch project."""
    return subprocess.run(make_argv(project, *args), capture_output=True, text=True,
                          env=make_env(worker), timeout=1800)


def start_make(project: Path, *args: str, worker: bool = True) -> subprocess.Popen:
    """Start make as the leader of a process group of its own (its recipes join it)."""
    return subprocess.Popen(make_argv(project, *args), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=make_env(worker),
                            start_new_session=True)


def kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL make's whole process group (make, its shells and the reconflab commands)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate()


def outputs(project: Path) -> dict[str, str]:
    """SHA-256 of every file below processed/ and reports/, by path relative to the project
    (but :data:`STAT_MEMO`)."""
    found = {}
    for d in OUTPUT_DIRS:
        for p in sorted((project / d).rglob("*")):
            if p.is_file() and str(p.relative_to(project)) != STAT_MEMO:
                found[str(p.relative_to(project))] = hashlib.sha256(p.read_bytes()).hexdigest()
    return found


def is_temporary(path: str) -> bool:
    """An atomic writer's temporary file (``.<name>.<pid>.<random>.tmp``)."""
    name = Path(path).name
    return name.startswith(".") and name.endswith(".tmp")


def clean(project: Path) -> None:
    for d in OUTPUT_DIRS:
        shutil.rmtree(project / d, ignore_errors=True)


def kill_trial(project: Path, delay_s: float, reference: dict[str, str],
               worker: bool = True) -> dict[str, object]:
    """A clean build killed with SIGKILL after ``delay_s``, then make again.

    Returns: ``partial`` (files present after the kill that are neither temporary nor the
    reference's bytes), ``temporaries`` (left by the kill), ``killed`` (whether make was
    still running), ``rerun`` (make's status), ``differ`` (paths whose final bytes, or
    presence, differ from ``reference``) and ``rerun_s``.
    """
    clean(project)
    proc = start_make(project, worker=worker)
    time.sleep(delay_s)
    killed = proc.poll() is None
    kill_group(proc)
    after = outputs(project)
    partial = sorted(p for p, h in after.items() if not is_temporary(p) and reference.get(p) != h)
    temporaries = sorted(p for p in after if is_temporary(p))
    t0 = time.monotonic()
    r = make(project, worker=worker)
    rerun_s = time.monotonic() - t0
    final = outputs(project)
    differ = sorted(p for p in set(final) | set(reference) if final.get(p) != reference.get(p))
    return {"partial": partial, "temporaries": temporaries, "killed": killed,
            "rerun": r.returncode, "rerun_log": r.stdout[-2000:] + r.stderr[-2000:],
            "differ": differ, "rerun_s": rerun_s}
