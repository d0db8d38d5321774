"""The identification on every engine writes the same bytes: in this process (one worker),
on the local forked pool and on a Dask LocalCluster on the loopback address (a small
generated campaign, one free decay of ``reconflab synth --small``, through the CLI); a
scheduler that does not answer is one line naming it, exit 2, nothing written."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.core.layout import run_paths
from pipeline.core.manifest import load_campaign

pytestmark = pytest.mark.slow

#: one decay, the linear roll damping and the default nuisance parameters left out: a few
#: evaluations of a real fit, each a round of simulations spread over the workers
IDENTIFY = """
[identify]
training = ["hydrostatic_1"]
validation = []
max_evaluations = 6
[identify.parameters]
"sphere.linear_damping.K_p" = { bounds = [0.0, 0.5] }
"sphere.quadratic_damping.K_pp" = { bounds = [0.0, 0.5] }
"""
DEAD = "tcp://127.0.0.1:9"  # the discard port: nothing listens there


def _ok(*argv) -> None:
    assert main([str(a) for a in argv]) == 0, argv


@pytest.fixture(scope="module")
def decay(tmp_path_factory):
    """(manifest, processed folder) with hydrostatic_1 compared."""
    from pipeline.synth.campaign import generate_campaign
    from pipeline.synth.config import SynthConfig

    root = tmp_path_factory.mktemp("engines")
    camp = root / "c"
    generate_campaign(camp, 1, config=SynthConfig.small())
    man = camp / "campaign.toml"
    head, rest = man.read_text().split("\n[runs.hydrostatic_1]", 1)
    run = "[runs.hydrostatic_1]" + rest.split("\n[runs.", 1)[0].split("\n[identify]")[0]
    man.write_text(f"{head}\n{run}\n{IDENTIFY}")
    c = load_campaign(man)
    proc = root / "processed"
    o = run_paths(c, c.runs["hydrostatic_1"], str(proc))
    _ok("ingest-run", man, "hydrostatic_1", "--stream", "mocap", "--out", o.need("mocap"))
    _ok("filter-run", man, "hydrostatic_1", "--stream", "mocap", "--in", o.need("mocap"),
        "--out", o.need("mocap_filtered"))
    _ok("simulate-run", man, "hydrostatic_1", "--measured", o.need("mocap_filtered"),
        "--out", o.need("sim"))
    _ok("compare-run", man, "hydrostatic_1", "--sim", o.need("sim"), "--measured",
        o.need("mocap_filtered"), "--out", o.need("comparison"))
    return man, proc


def _identified(man: Path, proc: Path, *options: str) -> dict[str, bytes]:
    """Every file ``reconflab identify`` writes, by path (each engine writes to the same
    place at the same SOURCE_DATE_EPOCH: the provenance is the same)."""
    out = proc / "c" / "identify"
    shutil.rmtree(out, ignore_errors=True)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SOURCE_DATE_EPOCH", "1700000000")
        _ok("identify", man, "--processed", proc, "--quiet", *options)
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def in_process(decay):
    return _identified(*decay, "--workers", "1")


def test_the_local_pool_writes_the_bytes_of_one_process(decay, in_process, monkeypatch):
    import pipeline.core.engine as engine

    forked = []
    real = engine._LocalSession.__enter__

    def counting(self):
        s = real(self)
        forked.append(s._pool is not None)
        return s

    monkeypatch.setattr(engine._LocalSession, "__enter__", counting)
    pool = _identified(*decay, "--workers", "2")
    assert forked and forked[0]  # the fit on forked workers (the redo of one run: here)
    assert "identification.json" in in_process and "hydrostatic_1/sim.parquet" in in_process
    assert sorted(pool) == sorted(in_process)
    assert [p for p in pool if pool[p] != in_process[p]] == []


def test_a_dask_cluster_writes_the_bytes_of_one_process(decay, in_process, dask_cluster):
    address = dask_cluster.scheduler_address
    assert address.startswith("tcp://127.0.0.1:")
    dask = _identified(*decay, "--scheduler", address)
    # the simulations ran there (tasks named after the engine's _remote), the problems and
    # the redo's data were scattered to the workers (a tuple, a RedoJob)
    assert {"remote", "tuple", "RedoJob"} <= set(dask_cluster.scheduler.task_prefixes)
    assert sorted(dask) == sorted(in_process)
    assert [p for p in dask if dask[p] != in_process[p]] == []


def _written(out: Path) -> list[str]:
    """The outputs under ``out`` (a failed attempt's status record aside)."""
    return [str(p) for p in out.rglob("*") if p.is_file() and ".status" not in p.parts]


def _fails(argv: list[str], capsys) -> str:
    capsys.readouterr()
    assert main([str(a) for a in argv]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_a_scheduler_that_does_not_answer_is_one_line_naming_it(decay, tmp_path, capsys):
    man, proc = decay
    out = tmp_path / "identify"
    line = _fails(["identify", man, "--processed", proc, "--out", out / "identification.json",
                   "--scheduler", DEAD], capsys)
    assert line.startswith(f"error: {man}: the Dask scheduler at {DEAD} does not answer")
    assert _written(out) == []


def test_the_manifest_scheduler_that_does_not_answer_names_its_key(decay, tmp_path, capsys):
    man, proc = decay
    text = man.read_text()
    shutil.copytree(man.parent, tmp_path / "c")
    bad = tmp_path / "c" / "campaign.toml"
    bad.write_text(text.replace("max_evaluations = 6",
                                f'max_evaluations = 6\nscheduler = "{DEAD}"'))
    out = tmp_path / "identify"
    line = _fails(["identify", bad, "--processed", proc, "--out", out / "identification.json"],
                  capsys)
    assert line.startswith(f'error: {bad}: identify.scheduler = "{DEAD}": the Dask scheduler '
                           f"at {DEAD} does not answer"), line
    assert _written(out) == []
