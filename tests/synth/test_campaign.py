"""The generated campaign as a whole: determinism, manifest, atomic writing, the CLI."""

from __future__ import annotations

import filecmp
import tomllib
from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.core.manifest import load_campaign
from pipeline.synth import SynthConfig, SynthError, generate_campaign
from pipeline.synth import campaign as campaign_module


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def test_same_seed_gives_byte_identical_files(small_campaign: Path, tmp_path: Path,
                                              seed: int) -> None:
    again = tmp_path / "demo"
    generate_campaign(again, seed, config=SynthConfig.small())
    files = _tree(small_campaign)
    assert files == _tree(again)
    _, mismatch, errors = filecmp.cmpfiles(small_campaign, again, files, shallow=False)
    assert mismatch == [] and errors == []


def test_another_seed_changes_the_truth_and_the_data(small_campaign: Path, tmp_path: Path,
                                                     seed: int) -> None:
    other = tmp_path / "demo"
    generate_campaign(other, seed + 1, config=SynthConfig.small())
    for name in ("truth.toml", "hydrostatic_1.bag", "thrust_standard.csv"):
        assert (other / name).read_bytes() != (small_campaign / name).read_bytes(), name


def test_manifest_is_accepted_by_load_campaign(small_campaign: Path, truth: dict) -> None:
    c = load_campaign(small_campaign)
    assert c.synthetic is True
    assert c.name == "demo"
    # the truth beside the identified estimates (the identification page only)
    assert c.truth == (small_campaign / "truth.toml").resolve() and c.truth.is_file()
    assert set(c.vehicles) == {"sphere", "standard", "small"}
    kinds = [r.kind for r in c.runs.values()]
    assert kinds.count("hydrostatic") == SynthConfig.small().hydrostatic_runs
    assert kinds.count("hydrodynamic") == 2 and kinds.count("thrust") == 3
    hd = c.run("hydrodynamic_small")
    assert hd.pwm_topic == "/thrusters/pwm"
    assert hd.pwm_channels == ("A.T1", "B.T1")
    assert dict(hd.thrust_fits) == {"A.T1": "thrust_standard", "B.T1": "thrust_small"}
    assert hd.files[0].is_dir() and (hd.files[0] / "metadata.yaml").exists()
    assert dict(c.run("hydrostatic_1").bodies) == {"A": "/qualisys/A/pose",
                                                    "B": "/qualisys/B/pose"}
    cal = c.run("thrust_small").loadcell
    assert cal.units == "counts"
    assert cal.scale == pytest.approx([18.0 * 9.80665 / 4096] * 3, rel=1e-12)
    assert list(cal.offset) == truth["loadcell_rig"]["zero_counts"]
    assert cal.rating_kg == 18.0 and cal.sample_rate_hz == 200.0


def test_model_files_load_and_match_the_paper(small_campaign: Path) -> None:
    import model

    sphere = model.load_module(small_campaign / "vehicles/sphere.toml")
    assert sphere.mass == 14.0 and not sphere.thrusters
    assert sphere.quadratic_damping.tolist() == [3.8, 3.8, 3.8, 0.0082, 0.0082, 0.0082]
    standard = model.load_module(small_campaign / "vehicles/standard.toml")
    assert standard.mass == 14.3
    assert standard.linear_damping.tolist() == [0.61, 3.0, 1.9, 0.05, 0.0353, 0.0764]
    curve = standard.thrusters[0].curve
    assert (curve.K_L, curve.K_Q) == (3.123e-2, 2.52e-4)
    small = model.load_module(small_campaign / "vehicles/small.toml")
    assert small.mass < standard.mass
    hs = model.load_scenario(small_campaign / "scenarios/hydrostatic.toml")
    assert set(hs.modules) == {"A", "B"} and len(hs.joints) == 1
    assert hs.joints[0].r_a.tolist() == [0.0, 0.596, 0.0]
    # B rolled 90 deg about x relative to A: q_rel = [cos 45, sin 45, 0, 0]
    assert hs.joints[0].q_rel == pytest.approx([0.5**0.5, 0.5**0.5, 0.0, 0.0], abs=1e-12)
    hd = model.load_scenario(small_campaign / "scenarios/hydrodynamic_small.toml")
    assert set(hd.inputs) == {"A.T1", "B.T1"}


def test_readme_says_synthetic_and_lists_every_artifact(small_campaign: Path, truth: dict
                                                        ) -> None:
    text = (small_campaign / "README.md").read_text()
    assert "**This campaign is synthetic.**" in text
    for word in ("Marker noise", "Dropouts", "Frozen repeats", "Tracking-frame offset",
                 "Thruster misalignment", "Damping", "Rod", "Load cells", "Tare offsets"):
        assert word in text, word
    for run, doc in truth["runs"].items():
        assert f"| {run} |" in text
        if "artifacts" in doc:
            a = doc["artifacts"]
            assert (f"| {run} | {a['missing_samples']} | {a['nan_samples']} | "
                    f"{a['frozen_samples']} |") in text
        if doc["kind"] == "hydrostatic":
            assert f"{doc['period_s']:.3f}" in text


def test_truth_toml_has_every_parameter(truth: dict, seed: int) -> None:
    assert truth["synthetic"] is True and truth["seed"] == seed
    assert truth["rod"]["mass_kg"] == 0.5 and truth["rod"]["length_m"] == 0.596
    for v in ("sphere", "standard", "small"):
        lin = truth["vehicles"][v]["linear_damping_factor"]
        quad = truth["vehicles"][v]["quadratic_damping_factor"]
        cfg = SynthConfig.small()
        assert all(cfg.damping_linear_factor[0] <= f <= cfg.damping_linear_factor[1] for f in lin)
        assert all(cfg.damping_quadratic_factor[0] <= f <= cfg.damping_quadratic_factor[1]
                   for f in quad)
    for v in ("standard", "small"):
        c = truth["vehicles"][v]["thrust_curve"]
        assert c["K_L"] == pytest.approx(3.123e-2, rel=0.041)
        assert c["K_Q"] == pytest.approx(2.52e-4, rel=0.041)
        assert c["K_L_reverse"] < c["K_L"]
    assert truth["vehicles"]["standard"]["thrust_curve"] != truth["vehicles"]["small"][
        "thrust_curve"]
    for run in ("hydrodynamic_identical", "hydrodynamic_small"):
        d = truth["runs"][run]
        assert set(d["thruster_misalignment_deg"]) == {"A.T1", "B.T1"}
        assert any(abs(x) > 0.1 for x in d["frame_offset"]["rpy_deg"])
    signs = {d["release_offset_deg"] > 0 for d in truth["runs"].values()
             if d["kind"] == "hydrostatic"}
    assert signs == {True, False}  # both release directions


def test_refuses_a_non_empty_folder_and_force_replaces_it(tmp_path: Path) -> None:
    target = tmp_path / "demo"
    target.mkdir()
    (target / "keep.txt").write_text("lab notes")
    with pytest.raises(SynthError, match="not empty; remove it or pass --force"):
        generate_campaign(target, 1, config=SynthConfig.small())
    assert (target / "keep.txt").read_text() == "lab notes"
    generate_campaign(target, 1, config=SynthConfig.small(), force=True)
    assert not (target / "keep.txt").exists()
    assert (target / "campaign.toml").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demo"]  # no temporary leftovers


def test_an_interrupted_run_leaves_no_half_campaign(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(campaign_module, "_thrust_logs", boom)
    with pytest.raises(KeyboardInterrupt):
        generate_campaign(tmp_path / "demo", 1, config=SynthConfig.small())
    assert list(tmp_path.iterdir()) == []


def test_cli_fills_an_empty_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "demo").mkdir()
    assert main(["synth", str(tmp_path / "demo"), "--seed", "3", "--small"]) == 0
    out = capsys.readouterr().out
    assert "synthetic, seed 3" in out
    assert tomllib.loads((tmp_path / "demo/truth.toml").read_text())["seed"] == 3


@pytest.mark.parametrize(
    ("setup", "args", "message"),
    [
        ("nonempty", [], "folder exists and is not empty; remove it or pass --force"),
        ("file", [], "exists and is not a folder"),
        (None, ["--seed", "-4"], "seed must be a non-negative integer"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                              setup: str | None, args: list[str],
                                              message: str) -> None:
    target = tmp_path / "demo"
    if setup == "nonempty":
        target.mkdir()
        (target / "x").write_text("x")
    elif setup == "file":
        target.write_text("not a folder")
    assert main(["synth", str(target), "--small", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"error: {target}: ") and message in err


def test_config_rejects_inconsistent_sizes() -> None:
    with pytest.raises(SynthError, match="must exceed the longest hold"):
        SynthConfig(hydrostatic_duration_s=4.0)
    with pytest.raises(SynthError, match="must be \\(low, high\\)"):
        SynthConfig(hold_s=(3.0, 1.0))
    with pytest.raises(SynthError, match="thrust_min_pwm < 1500 < thrust_max_pwm"):
        SynthConfig(thrust_min_pwm=1500.0)
