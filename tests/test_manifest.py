"""Campaign manifests (pipeline.core.manifest)."""

from __future__ import annotations

import textwrap

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.core.errors import ManifestError
from pipeline.core.manifest import load_campaign, run_slug

GOOD = """
[campaign]
description = "two runs"

[vehicles.standard]
params = "vehicles/standard.toml"

[filter]
mocap_cutoff_hz = 4.0

[loadcell]
units = "counts"
scale = [0.01, 0.01, 0.01]

[runs.hs1]
kind = "hydrostatic"
files = ["hs1.bag"]
scenario = "scen.toml"
bodies = { A = "/A/pose", B = "/B/pose" }
release_time_s = 3.0

[runs.thrust_std]
kind = "thrust"
vehicle = "standard"
files = ["thrust.csv"]
[runs.thrust_std.pwm_schedule]
start_s = 20.0
start_pwm_us = 1500.0
stop_pwm_us = 1540.0
step_pwm_us = 20.0
return = true
dwell_s = 30.0
[runs.thrust_std.filter]
loadcell_cutoff_hz = 1.0
"""


def make_campaign(root, text=GOOD, files=("hs1.bag", "scen.toml", "thrust.csv",
                                          "vehicles/standard.toml")):
    root.mkdir(parents=True, exist_ok=True)
    for f in files:
        (root / f).parent.mkdir(parents=True, exist_ok=True)
        (root / f).write_text("x")
    (root / "campaign.toml").write_text(textwrap.dedent(text))
    return root / "campaign.toml"


def test_good_manifest_parses(tmp_path):
    c = load_campaign(make_campaign(tmp_path / "c1"))
    assert c.name == "c1" and c.description == "two runs"
    assert list(c.runs) == ["hs1", "thrust_std"]
    hs = c.run("hs1")
    assert hs.kind == "hydrostatic" and hs.release_time_s == 3.0
    assert hs.bodies == {"A": "/A/pose", "B": "/B/pose"}
    assert hs.filter.mocap_cutoff_hz == 4.0 and hs.filter.order == 6
    th = c.run("thrust_std")
    assert th.pwm_schedule.levels_pwm_us == (1500.0, 1520.0, 1540.0, 1520.0, 1500.0)
    assert th.filter.loadcell_cutoff_hz == 1.0 and th.filter.mocap_cutoff_hz == 4.0
    assert th.loadcell.scale == (0.01, 0.01, 0.01)
    assert c.vehicles["standard"].params == (tmp_path / "c1/vehicles/standard.toml").resolve()


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('kind = "hydrostatic"', 'kind = "hydrostatic"\ncolour = "red"', r"runs\.hs1\.colour: unknown key; see docs"),
        ('kind = "hydrostatic"', 'kind = "static"', r"runs\.hs1\.kind: must be one of"),
        ('release_time_s = 3.0', 'release_time_s = "soon"', r"runs\.hs1\.release_time_s: expected float"),
        ('release_time_s = 3.0', 'release_time = 3.0', r"runs\.hs1\.release_time: renamed to release_time_s"),
        ('files = ["hs1.bag"]', 'files = ["nope.bag"]', r"nope\.bag: file not found \(named by runs\.hs1\.files"),
        ('mocap_cutoff_hz = 4.0', 'mocap_cutoff_hz = -1', r": filter\.mocap_cutoff_hz = -1: must be positive"),
        ('mocap_cutoff_hz = 4.0', 'max_gap_s = 0', r": filter\.max_gap_s = 0: must be positive"),
        ('loadcell_cutoff_hz = 1.0', 'max_gap_s = 0.0', r": runs\.thrust_std\.filter\.max_gap_s = 0\.0: must be positive"),
        ('start_pwm_us = 1500.0', 'start_pwm = 1500.0', r"runs\.thrust_std\.pwm_schedule\.start_pwm: renamed to start_pwm_us"),
        ('step_pwm_us = 20.0', 'step_us = 20.0', r"pwm_schedule\.step_us: renamed to step_pwm_us"),
        ('units = "counts"', 'units = "counts"\nneutral_pwm = 1500', r": loadcell\.neutral_pwm: renamed to neutral_pwm_us"),
        ('scale = [0.01, 0.01, 0.01]', 'scale = [0.01]', r"loadcell\.scale = \[0\.01\]: needs one value per cell"),
        ('scale = [0.01, 0.01, 0.01]', '', r"loadcell\.scale: raw counts need a scale"),
        ('vehicle = "standard"', 'vehicle = "big"', r"no vehicle 'big'"),
        ('dwell_s = 30.0', '', r"missing key runs\.thrust_std\.pwm_schedule\.dwell_s"),
        ('[runs.hs1]', '[runs.hs1]\n', None),
        ('[runs.hs1]', '[runs."-hs1"]', r"must be non-empty printable text not starting with '-'"),
    ],
)
def test_bad_manifests_name_the_key(tmp_path, old, new, match):
    text = GOOD.replace(old, new)
    path = make_campaign(tmp_path / "c", text)
    if match is None:
        load_campaign(path)
        return
    with pytest.raises(ManifestError, match=match):
        load_campaign(path)


def test_the_truth_key_names_a_file_no_computation_needs(tmp_path):
    """Top-level ``truth`` (a generated campaign's truth file): resolved beside the manifest;
    only the identification page reads it, so a missing file is no manifest error here
    (that page names it, tests/identify/test_truth_key.py), a wrong type is."""
    c = load_campaign(make_campaign(tmp_path / "c1", 'truth = "truth.toml"\n' + GOOD))
    assert c.truth == (tmp_path / "c1/truth.toml").resolve() and not c.truth.exists()
    assert load_campaign(make_campaign(tmp_path / "c2")).truth is None
    with pytest.raises(ManifestError, match=r"truth: expected str, got int"):
        load_campaign(make_campaign(tmp_path / "c3", "truth = 1\n" + GOOD))


def test_not_toml_and_missing_manifest(tmp_path):
    bad = tmp_path / "b"
    bad.mkdir()
    (bad / "campaign.toml").write_text("[runs\n")
    with pytest.raises(ManifestError, match="not valid TOML"):
        load_campaign(bad)
    with pytest.raises(ManifestError, match="manifest not found"):
        load_campaign(tmp_path / "empty")


def test_unknown_run_lists_known(tmp_path):
    c = load_campaign(make_campaign(tmp_path / "c"))
    with pytest.raises(ManifestError, match=r"no run named 'x' \(runs: hs1, thrust_std\)"):
        c.run("x")


def test_run_slug_is_safe_and_distinct():
    assert run_slug("hydrostatic_1") == "hydrostatic_1"
    s = run_slug("<script>alert(1)</script>")
    assert all(ch.isalnum() or ch in "_.-" for ch in s)
    assert s != run_slug("<script>alert(2)</script>")


@given(st.lists(st.text(min_size=1, max_size=60).filter(lambda s: s.strip()), min_size=2,
                max_size=6, unique=True))
def test_slugs_are_safe_and_keep_distinct_names_distinct(names):
    import re

    slugs = [run_slug(n) for n in names]
    assert all(re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", s) for s in slugs)
    assert len(set(slugs)) == len(names)


FIT = (GOOD + """
[runs.thrust_std.fit]
reverse = "joint"
deadband_us = "auto"
pwm_range_us = [1500, 1540]
trim_s = [2.0, 1.0]
outliers = "exclude"

[runs.thrust_two]
kind = "thrust"
vehicle = "standard"
files = ["thrust.csv"]
""").replace("[runs.hs1]", "[fit]\nweighted = false\nmin_dwell_s = 8\n\n[runs.hs1]")


def test_fit_settings_merge_campaign_and_run(tmp_path):
    c = load_campaign(make_campaign(tmp_path / "c", FIT))
    one, two = c.run("thrust_std").fit, c.run("thrust_two").fit
    assert (one.reverse, one.deadband_us, one.pwm_range_us, one.trim_s) == (
        "joint", "auto", (1500.0, 1540.0), (2.0, 1.0))
    assert (one.weighted, one.min_dwell_s) == (False, 8.0)  # from the campaign's [fit]
    assert (one.outliers, two.outliers) == ("exclude", "keep")
    assert (two.reverse, two.deadband_us, two.weighted, two.min_dwell_s) == ("auto", 0.0, False, 8.0)
    assert c.run("hs1").fit == two  # the campaign's settings (a hydrostatic run fits nothing)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ('reverse = "joint"', 'reverse = "both"', r"runs\.thrust_std\.fit\.reverse = \"both\": must be one of auto, joint, separate"),
        ('deadband_us = "auto"', 'deadband_us = "wide"', r"fit\.deadband_us = \"wide\": expected 'auto' or a half-width in us"),
        ('deadband_us = "auto"', 'deadband_us = -4', r"fit\.deadband_us = -4: must be >= 0 us"),
        ('deadband_us = "auto"', 'deadband = "auto"', r"runs\.thrust_std\.fit\.deadband: renamed to deadband_us"),
        ('pwm_range_us = [1500, 1540]', 'pwm_range_us = [1540, 1500]', r"fit\.pwm_range_us = \[1540, 1500\]: needs lo < hi"),
        ('pwm_range_us = [1500, 1540]', 'pwm_range_us = [1500]', r"fit\.pwm_range_us: expected 2 numbers, got 1"),
        ('trim_s = [2.0, 1.0]', 'trim_s = [-1.0]', r"fit\.trim_s = \[-1\.0\]: must be >= 0 s"),
        ('trim_s = [2.0, 1.0]', 'trim = [2.0]', r"runs\.thrust_std\.fit\.trim: unknown key \(did you mean `trim_s`\?\); see docs"),
        ('min_dwell_s = 8', 'min_dwell_s = 0', r"^.*: fit\.min_dwell_s = 0: must be positive"),
        ('outliers = "exclude"', 'outliers = "drop"', r"runs\.thrust_std\.fit\.outliers = \"drop\": must be one of keep, exclude"),
        ('weighted = false', 'weighted = "no"', r"fit\.weighted: expected bool"),
        ('[runs.thrust_std.fit]', '[runs.hs1.fit]\nreverse = "joint"\n[runs.thrust_std.fit]',
         r"runs\.hs1\.fit: only thrust runs fit a thrust curve; this is a hydrostatic run"),
    ],
)
def test_bad_fit_settings_name_the_key(tmp_path, old, new, match):
    text = FIT.replace(old, new)
    assert text != FIT
    with pytest.raises(ManifestError, match=match):
        load_campaign(make_campaign(tmp_path / "c", text))


def test_origins_name_the_table_that_set_each_setting(tmp_path):
    path = make_campaign(tmp_path / "c")
    c = load_campaign(path)
    hs, th = c.origins("hs1", "filter"), c.origins("thrust_std", "filter")
    assert hs["mocap_cutoff_hz"].key == "filter.mocap_cutoff_hz"  # the campaign default
    assert hs["mocap_cutoff_hz"].value == 4.0 and hs["mocap_cutoff_hz"].manifest == path
    assert "order" not in hs  # built-in default: set nowhere
    assert th["loadcell_cutoff_hz"].describe() == "runs.thrust_std.filter.loadcell_cutoff_hz = 1.0"
    assert th["mocap_cutoff_hz"].key == "filter.mocap_cutoff_hz"
    assert c.origins("thrust_std", "pwm_schedule")["dwell_s"].key == \
        "runs.thrust_std.pwm_schedule.dwell_s"
    assert c.origins("thrust_std", "loadcell")["scale"].key == "loadcell.scale"
    assert c.origins("hs1", "run")["release_time_s"].describe() == "runs.hs1.release_time_s = 3.0"
    with pytest.raises(ValueError, match="stage must be one of"):
        c.origins("hs1", "filtering")


def test_errors_name_the_manifest_as_the_caller_named_it(tmp_path, monkeypatch):
    make_campaign(tmp_path / "c", GOOD.replace("mocap_cutoff_hz = 4.0", "mocap_cutoff_hz = 0"))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ManifestError) as info:
        load_campaign("c")
    assert info.value.path == "c/campaign.toml"
    assert info.value.message == "filter.mocap_cutoff_hz = 0: must be positive, got 0 Hz"


def test_every_unknown_key_is_named_at_once_with_the_closest_known_key(tmp_path):
    text = (GOOD.replace("scale = [0.01, 0.01, 0.01]",
                         "scale = [0.01, 0.01, 0.01]\ncomand_full_scale = 65535")
            .replace('bodies = { A = "/A/pose", B = "/B/pose" }',
                     'bodys = { A = "/A/pose", B = "/B/pose" }')
            .replace("dwell_s = 30.0", "dwell_s = 30.0\nwobble = 3")
            + '[identify]\ntrainig = ["hs1"]\n')
    with pytest.raises(ManifestError) as info:
        load_campaign(make_campaign(tmp_path / "c", text))
    message = info.value.message
    assert message.startswith("4 unknown keys: ") and "\n" not in message
    assert "loadcell.comand_full_scale (did you mean `command_full_scale`?)" in message
    assert "runs.hs1.bodys (did you mean `bodies`?)" in message
    assert "identify.trainig (did you mean `training`?)" in message
    # nothing near "wobble" among the schedule's keys: the bare path, no guess
    assert "runs.thrust_std.pwm_schedule.wobble," in message
    assert message.index("comand") < message.index("bodys") < message.index("wobble")


def test_unknown_keys_reach_into_stage_tables_and_keep_renamed_hints(tmp_path):
    text = (GOOD.replace("release_time_s = 3.0", "release_time = 3.0")
            + '[runs.hs1.csv]\ntime_colum = "t"\n'
            + '[uncertainty.parameters]\n"a.mass" = { dist = "normal", sdd = 1.0 }\n')
    with pytest.raises(ManifestError) as info:
        load_campaign(make_campaign(tmp_path / "c", text))
    message = info.value.message
    assert "runs.hs1.release_time (renamed to release_time_s)" in message
    assert "runs.hs1.csv.time_colum (did you mean `time_column`?)" in message
    assert 'uncertainty.parameters."a.mass".sdd (did you mean `sd`?)' in message


def test_the_cli_prints_every_unknown_key_in_one_line_naming_the_file(tmp_path):
    import subprocess
    import sys

    text = GOOD.replace("release_time_s = 3.0", "releese_time_s = 3.0\nzzz = 1")
    path = make_campaign(tmp_path / "c", text)
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "rules", str(tmp_path),
                           "--out", str(tmp_path / "rules.mk")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: 2 unknown keys: ")
    assert "runs.hs1.releese_time_s (did you mean `release_time_s`?)" in lines[0]
    assert "runs.hs1.zzz;" in lines[0]
    assert not (tmp_path / "rules.mk").exists()


def test_the_schema_holds_every_key_the_parser_reads():
    """A key read by the parser but missing from the schema would be refused as unknown."""
    import re
    from pathlib import Path

    from pipeline.core import keys, manifest

    def names(schema):
        for key, sub in schema.items():
            yield key
            if isinstance(sub, keys.Each):
                yield from names(sub.keys)
            elif sub is not None:
                yield from names(sub)

    source = Path(manifest.__file__).read_text()
    read = set(re.findall(r'(?:\.get|\.sub|_str_list|_float_list|_pair|_str_map)\('
                          r'(?:\w+, )?"(\w+)"', source))
    assert len(read) > 40 and read <= set(names(manifest.MANIFEST_KEYS))


def test_a_thrust_run_needs_no_vehicle_and_naming_one_attaches_it(tmp_path):
    stand = """
    [runs.cf21]
    kind = "thrust"
    files = ["thrust.csv"]
    """
    c = load_campaign(make_campaign(tmp_path / "stand", stand, files=("thrust.csv",)))
    assert c.vehicles == {} and c.run("cf21").vehicle is None
    assert load_campaign(make_campaign(tmp_path / "c")).run("thrust_std").vehicle == "standard"
def test_holdout_level_is_a_fit_setting(tmp_path):
    text = FIT.replace('trim_s = [2.0, 1.0]', 'trim_s = [2.0, 1.0]\nholdout_pwm_us = 1520')
    c = load_campaign(make_campaign(tmp_path / "c", text))
    assert c.run("thrust_std").fit.holdout_pwm_us == 1520.0
    assert c.run("thrust_two").fit.holdout_pwm_us is None
    bad = FIT.replace('trim_s = [2.0, 1.0]', 'trim_s = [2.0, 1.0]\nholdout_pwm_us = "mid"')
    with pytest.raises(ManifestError, match=r"fit\.holdout_pwm_us: expected"):
        load_campaign(make_campaign(tmp_path / "d", bad))
