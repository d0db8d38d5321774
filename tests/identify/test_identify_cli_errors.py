"""Bad [identify] input: one line naming the manifest key, exit 2, nothing written (through
``reconflab identify`` with real broken manifests; the checks run before any processed file
is read, so the campaign needs no processed outputs)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline.cli import main

SCENARIOS = Path(__file__).resolve().parents[2] / "model" / "scenarios"

MANIFEST = """\
[campaign]
name = "c"

[vehicles.hydrostatic]
params = "vehicles/hydrostatic.toml"

[vehicles.standard]
params = "vehicles/standard.toml"

[runs.decay_1]
kind = "hydrostatic"
files = ["decay_1.bag"]
scenario = "hydrostatic.toml"
bodies = { A = "/A", B = "/B" }

[runs.decay_2]
kind = "hydrostatic"
files = ["decay_2.bag"]
scenario = "hydrostatic.toml"
bodies = { A = "/A", B = "/B" }

[runs.step]
kind = "hydrodynamic"
files = ["step.bag"]
scenario = "hydrodynamic_identical.toml"
bodies = { A = "/A", B = "/B" }

[runs.thrust]
kind = "thrust"
vehicle = "standard"
files = ["thrust.csv"]

"""


@pytest.fixture
def camp(tmp_path: Path, monkeypatch) -> Path:
    c = tmp_path / "camp"
    shutil.copytree(SCENARIOS, c)
    for f in ("decay_1.bag", "decay_2.bag", "step.bag", "thrust.csv"):
        (c / f).write_bytes(b"")
    monkeypatch.chdir(tmp_path)
    return c


def fails(camp: Path, capsys, table: str) -> str:
    (camp / "campaign.toml").write_text(MANIFEST + table)
    before = sorted(p.name for p in camp.parent.rglob("*"))
    assert main(["identify", "camp/campaign.toml", "--processed", "processed"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: camp/campaign.toml: identify."), lines[0]
    assert sorted(p.name for p in camp.parent.rglob("*")) == before  # nothing written
    return lines[0]


def test_a_parameter_the_vehicle_does_not_have(camp, capsys):
    line = fails(camp, capsys, '[identify.parameters]\n'
                 '"hydrostatic.linear_damping.K_x" = { bounds = [0.0, 1.0] }\n')
    assert 'identify.parameters."hydrostatic.linear_damping.K_x"' in line
    assert "K_p" in line  # the known paths are listed


def test_a_vehicle_or_module_that_does_not_exist(camp, capsys):
    line = fails(camp, capsys, '[identify.parameters]\n'
                 '"runs.step.C.T1.yaw_deg" = { bounds = [-5.0, 5.0] }\n')
    assert '"runs.step.C.T1.yaw_deg"' in line and "no module 'C'" in line


def test_bounds_that_exclude_the_start_value(camp, capsys):
    line = fails(camp, capsys, '[identify.parameters]\n'
                 '"hydrostatic.linear_damping.K_p" = { bounds = [0.1, 0.2] }\n')
    assert 'identify.parameters."hydrostatic.linear_damping.K_p"' in line
    assert "exclude the start value 0.048" in line


def test_a_run_both_training_and_validating(camp, capsys):
    line = fails(camp, capsys, '[identify]\ntraining = ["decay_1", "step"]\n'
                 'validation = ["decay_1"]\n')
    assert "identify.validation" in line and "decay_1" in line and "both" in line


def test_nothing_left_to_fit(camp, capsys):
    line = fails(camp, capsys, '[identify]\ntraining = ["decay_1"]\nvalidation = []\n'
                 '[identify.parameters]\n'
                 '"standard.linear_damping.X_u" = { bounds = [0.0, 5.0] }\n')
    assert "identify.parameters" in line and "nothing to fit" in line


def test_an_empty_parameter_table_is_nothing_to_fit(camp, capsys):
    line = fails(camp, capsys, '[identify]\n[identify.parameters]\n')
    assert "identify.parameters" in line and "nothing to fit" in line


def test_a_run_kind_with_no_motion_to_fit(camp, capsys):
    line = fails(camp, capsys, '[identify]\ntraining = ["thrust"]\n')
    assert "identify.training" in line and "thrust run" in line and "no motion" in line


def test_an_unknown_key(camp, capsys):
    line = fails(camp, capsys, '[identify]\ntrainig = ["decay_1"]\n')
    assert "identify.trainig: unknown key (did you mean `training`?)" in line


def test_a_prior_without_its_sd(camp, capsys):
    line = fails(camp, capsys, '[identify.parameters]\n'
                 '"hydrostatic.linear_damping.K_p" = { prior = 0.05 }\n')
    assert '"hydrostatic.linear_damping.K_p".prior' in line and "prior_sd" in line
