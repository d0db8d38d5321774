"""End to end on a generated demo campaign: ingest, filter, simulate-run, compare-run.

The campaign is the synth generator's reduced lab week (``SynthConfig.small()``: the full
structure, every run kind and artifact, shorter records, two free decays), generated once in
a temporary folder. Its truth (truth.toml, which the pipeline never reads) holds the tracking
frame offset injected into the hydrodynamic runs.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

import model
from model.rotation import rotation_matrix
from pipeline.cli import main
from pipeline.compare.paper import PAPER_TABLE_II
from pipeline.compare.result import Comparison
from pipeline.compare.summary import summarize
from pipeline.core.frames import RigidTransform, rot_z, split_tilt_yaw
from pipeline.core.io import read_json
from pipeline.core.layout import run_paths
from pipeline.core.manifest import load_campaign

pytestmark = pytest.mark.slow


def _ok(*argv) -> None:
    assert main([str(a) for a in argv]) == 0, argv


@pytest.fixture(scope="session")
def demo(tmp_path_factory):
    from pipeline.synth.campaign import generate_campaign
    from pipeline.synth.config import SynthConfig

    root = tmp_path_factory.mktemp("demo-campaign")
    generate_campaign(root / "demo", 1, config=SynthConfig.small())
    man = root / "demo" / "campaign.toml"
    campaign = load_campaign(man)
    proc = str(root / "processed")
    docs = {}
    for name, r in campaign.runs.items():
        if r.kind == "thrust":
            continue  # the thrust fits are the thrust stage's; the model's curve is used
        o = run_paths(campaign, r, proc)
        _ok("ingest-run", man, name, "--stream", "mocap", "--out", o.mocap)
        _ok("filter-run", man, name, "--stream", "mocap", "--in", o.mocap, "--out",
            o.mocap_filtered)
        extra = []
        if o.pwm is not None:
            _ok("ingest-run", man, name, "--stream", "pwm", "--out", o.pwm)
            extra = ["--pwm", o.pwm]
        _ok("simulate-run", man, name, "--measured", o.mocap_filtered, *extra,
            "--out", o.sim)
        _ok("compare-run", man, name, "--sim", o.sim, "--measured", o.mocap_filtered,
            "--out", o.comparison)
        docs[name] = read_json(o.comparison)
    truth = tomllib.loads((root / "demo" / "truth.toml").read_text())
    return campaign, docs, truth, root / "demo"


def _true_alignment(run_truth: dict, scenario_path: Path) -> RigidTransform:
    """tracking = offset(ned) and ned = the truth's placement of the template's initial
    pose (yaw about the vertical and a shift): the model -> tracking transform to expect."""
    ref = model.load_scenario(scenario_path).initial["A"]
    off = RigidTransform.from_quaternion(run_truth["frame_offset"]["quaternion"],
                                         run_truth["frame_offset"]["translation_m"])
    rz = rot_z(np.radians(run_truth["initial_yaw_deg"])) @ rotation_matrix(ref.quaternion).T
    placement = RigidTransform(rz, np.asarray(run_truth["initial_position_m"])
                               - rz @ ref.position)
    return off.compose(placement)


def test_demo_frame_offset_is_recovered_within_the_noise(demo):
    campaign, docs, truth, root = demo
    noise_deg = truth["config"]["marker_noise_deg"]
    noise_m = truth["config"]["marker_noise_m"]
    hydro = [n for n, r in campaign.runs.items() if r.kind == "hydrodynamic"]
    assert len(hydro) == 2
    for name in hydro:
        fa = docs[name]["frame_alignment"]
        true = _true_alignment(truth["runs"][name], root / campaign.runs[name].scenario)
        got = RigidTransform.from_quaternion(fa["quaternion"], fa["translation_m"])
        angle = RigidTransform(true.rotation.T @ got.rotation, np.zeros(3)).angle_deg
        shift = float(np.linalg.norm(got.translation - true.translation))
        # below the per-sample marker noise (0.1 deg, 0.5 mm; the offset is 4-12 deg yaw,
        # 0.3-1.5 deg tilt, 5-60 cm): averaged over the held segment, plus the lever arm
        # of the remaining rotation error over the ~5 m from the tracking origin
        assert angle < 0.5 * noise_deg, (name, angle)
        assert shift < 4 * noise_m, (name, shift)
        # the tilt alone, which the dynamics see, from the static segment
        tilt = RigidTransform.from_quaternion(fa["tilt_used_by_simulation"]["quaternion"],
                                              [0, 0, 0]).rotation
        true_tilt, _ = split_tilt_yaw(true.rotation)
        assert RigidTransform(true_tilt.T @ tilt, np.zeros(3)).angle_deg < 0.5 * noise_deg
        # the onset is the PWM step (recorded at 50 Hz: within one sample of the truth)
        ta = docs[name]["time_alignment"]
        assert ta["signal"] == "pwm"
        assert 0.0 <= ta["t_event"] - truth["runs"][name]["onset_time_s"] <= 0.02 + 1e-9


def test_demo_releases_and_decays_match_the_truth(demo):
    campaign, docs, truth, _ = demo
    for name in (n for n, r in campaign.runs.items() if r.kind == "hydrostatic"):
        t = truth["runs"][name]
        doc = docs[name]
        assert doc["time_alignment"]["t_event"] == pytest.approx(t["release_time_s"], abs=0.01)
        fd = doc["free_decay"]["A.roll"]
        assert fd["period_zero_crossings_s"]["measured"] == pytest.approx(t["period_s"],
                                                                          rel=0.02)
        assert doc["joint_integrity"]["A-B"]["ok"]


def test_demo_mse_table_beside_the_papers_table_ii(demo, capsys):
    campaign, docs, _, _ = demo
    runs = {n: {"kind": r.kind, "slug": r.slug} for n, r in campaign.runs.items()
            if n in docs}
    comparisons = {n: Comparison.from_document(d) for n, d in docs.items()}
    summary = summarize(campaign.name, campaign.synthetic, runs, comparisons, {})
    table = summary["mse_table"]
    assert table["unit"] == "rad^2"
    assert table["columns"] == [n for n, r in campaign.runs.items() if r.kind == "hydrostatic"]
    values = list(table["runs"].values())
    assert table["mean"] == pytest.approx(np.mean(values))
    # the demo's truth differs from the model (rod mass and drag, damping 30-50 % off):
    # the free decays miss by a few degrees RMS at most, below the paper's lab runs
    assert all(1e-5 < v < 0.015 for v in values)
    def row(label: str, cols: dict[str, float], mean: float, std: float) -> str:
        cells = " | ".join(f"{k} {v:.5f}" for k, v in cols.items())
        return f"{label:<18} {cells} | mean {mean:.5f}  std {std:.5f}"

    paper = dict(zip(("run 1", "run 2", "run 3", "run 4", "run 5"), PAPER_TABLE_II,
                     strict=True))
    lines = ["MSE simulation vs data, free decays: roll of both modules, rad^2 (runs as "
             "columns, std = sample std)",
             row("demo (synthetic)", table["runs"], table["mean"], table["std"]),
             row("paper Table II", paper, float(np.mean(PAPER_TABLE_II)),
                 float(np.std(PAPER_TABLE_II, ddof=1)))]
    with capsys.disabled():
        print("\n" + "\n".join(lines))
    hydro = summary["mse_table_hydrodynamic"]
    assert hydro["unit"] == "m^2" and hydro["n"] == 2
