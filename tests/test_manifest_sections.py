"""The manifest's own-table sections ([identify], [uncertainty], [runs.X.csv]) parsed once, by
load_campaign: typed settings on the campaign, and every bad value one line naming the file and
the key, raised at load (so a stage that never reads the section fails on it too, exit 2,
nothing written)."""

from __future__ import annotations

import textwrap

import pytest

from pipeline.cli import main
from pipeline.core.errors import ManifestError
from pipeline.core.manifest import load_campaign
from pipeline.core.settings_csv import CsvPoseSpec
from pipeline.core.settings_identify import IdentifySettings
from pipeline.core.settings_uncertainty import Stated, UncertaintyConfig
from pipeline.core.status import read_status
from pipeline.rules.makerules import render_rules

BASE = """
[campaign]
name = "c"
[runs.hs1]
kind = "hydrostatic"
files = ["hs1.bag"]
scenario = "scen.toml"
bodies = { A = "/A/pose" }
[runs.hs2]
kind = "hydrostatic"
files = ["hs2.bag"]
scenario = "scen.toml"
bodies = { A = "/A/pose" }
[runs.m1]
kind = "measurement"
files = ["pose.csv"]
bodies = { A = "rov", B = "arm" }
[runs.thrust_std]
kind = "thrust"
files = ["thrust.csv"]
[runs.thrust_std.pwm_schedule]
levels_pwm_us = [1500.0, 1600.0]
dwell_s = 10.0
"""
IDENTIFY = """
[identify]
training = ["hs1"]
correlation_limit = 0.9
[identify.parameters]
"sphere.linear_damping.K_p" = { bounds = [0.0, 0.5], prior = 0.1, prior_sd = 0.05 }
"""
UNCERTAINTY = """
[uncertainty]
samples = 16
runs = ["hs2"]
[uncertainty.parameters]
"sphere.mass" = { dist = "uniform", rel = 0.1 }
"""
CSV = """
[runs.m1.csv]
time_column = "time"
time_unit = "ms"
[runs.m1.csv.columns]
"A.x" = "rov_px"
"""


def _manifest(root, *sections: str):
    root.mkdir(parents=True, exist_ok=True)
    for f in ("hs1.bag", "hs2.bag", "scen.toml", "pose.csv", "thrust.csv"):
        (root / f).write_text("x")
    path = root / "campaign.toml"
    path.write_text(textwrap.dedent(BASE) + "".join(textwrap.dedent(s) for s in sections))
    return path


def test_the_sections_are_typed_settings_on_the_campaign(tmp_path):
    c = load_campaign(_manifest(tmp_path, IDENTIFY, UNCERTAINTY, CSV))
    assert isinstance(c.identify, IdentifySettings)
    assert c.identify.training == ("hs1",) and c.identify.correlation_limit == 0.9
    (p,) = c.identify.parameters
    assert (p.name, p.bounds, p.prior, p.prior_sd) == ("sphere.linear_damping.K_p", (0.0, 0.5),
                                                      0.1, 0.05)
    assert isinstance(c.uncertainty, UncertaintyConfig)
    assert c.uncertainty.samples == 16 and c.uncertainty.runs == ("hs2",)
    assert c.uncertainty.parameters == (Stated("sphere.mass", "uniform", rel=0.1),)
    spec = c.run("m1").csv
    assert isinstance(spec, CsvPoseSpec) and spec.time_unit == "ms"
    # every body's every channel mapped: the given column, else the prefix form
    assert spec.columns["A.x"] == "rov_px" and spec.columns["B.qw"] == "arm.qw"
    assert len(spec.columns) == 2 * 7
    # provenance and the settings stamps record the tables as the manifest wrote them
    assert c.run("m1").csv.table == {"time_column": "time", "time_unit": "ms",
                                     "columns": {"A.x": "rov_px"}}
    assert dict(c.uncertainty.table)["samples"] == 16
    # no table: no settings (no identification, no sweep, the CSV default)
    bare = load_campaign(_manifest(tmp_path / "bare"))
    assert bare.identify is None and bare.uncertainty is None and bare.run("m1").csv is None
    empty = load_campaign(_manifest(tmp_path / "empty", "[identify]\n"))
    assert empty.identify == IdentifySettings(manifest=empty.identify.manifest)


BAD = [
    # [identify]: wrong type, out of range, unknown key, runs that cannot train
    (IDENTIFY.replace("correlation_limit = 0.9", 'max_evaluations = "many"'),
     r"identify\.max_evaluations: expected an integer >= 2, got 'many'"),
    (IDENTIFY.replace("0.9", "1.5"), r"identify\.correlation_limit: must be in \(0, 1\), got 1\.5"),
    (IDENTIFY.replace("correlation_limit", "corelation_limit"),
     r"identify\.corelation_limit: unknown key \(did you mean `correlation_limit`\?\)"),
    (IDENTIFY.replace('["hs1"]', '["thrust_std"]'),
     r"identify\.training: run 'thrust_std' is a thrust run"),
    (IDENTIFY.replace('["hs1"]', '["hs3"]'), r"identify\.training: no run named 'hs3'"),
    (IDENTIFY.replace('correlation_limit = 0.9', 'validation = ["hs1"]'),
     r"identify\.validation: run 'hs1' is both training and validating"),
    (IDENTIFY.replace(", prior_sd = 0.05", ""),
     r'identify\.parameters\."sphere\.linear_damping\.K_p"\.prior: a Gaussian prior needs '
     r"prior_sd"),
    # [uncertainty]
    (UNCERTAINTY.replace("16", "1"), r"uncertainty\.samples: must be at least 2, got 1"),
    (UNCERTAINTY.replace("samples = 16", 'seed = "one"'),
     r"uncertainty\.seed: expected an integer >= 0, got 'one'"),
    (UNCERTAINTY.replace("samples = 16", 'engine = "spark"'),
     r"uncertainty\.engine: must be one of pool, dask, got 'spark'"),
    (UNCERTAINTY.replace('["hs2"]', '["thrust_std"]'),
     r"uncertainty\.runs: 'thrust_std' is not a motion run"),
    (UNCERTAINTY.replace("rel = 0.1", "rel = 20.0"),
     r'uncertainty\.parameters\."sphere\.mass"\.rel: must be in \(0, 10\), got 20\.0'),
    (UNCERTAINTY.replace("samples", "samplse"),
     r"uncertainty\.samplse: unknown key \(did you mean `samples`\?\)"),
    # [runs.X.csv]
    (CSV.replace('"ms"', '"h"'), r"runs\.m1\.csv\.time_unit: must be one of s, ms, us, ns, "
                                r"got 'h'"),
    (CSV.replace('time_column = "time"', "time_column = 3"),
     r"runs\.m1\.csv\.time_column: expected a string, got int"),
    (CSV.replace('time_unit = "ms"', "min_repeats = -1"),
     r"runs\.m1\.csv\.min_repeats: must be an integer >= 0, got -1"),
    (CSV.replace('"A.x"', '"C.x"'), r"runs\.m1\.csv\.columns\.C\.x: no body 'C' in the run's "
                                    r"bodies \(A, B\)"),
    (CSV.replace('"A.x"', '"A.yaw"'), r"runs\.m1\.csv\.columns\.A\.yaw: unknown channel 'yaw'"),
    (CSV.replace("runs.m1", "runs.thrust_std"),
     r"runs\.thrust_std\.csv: maps the columns of a plain-CSV mocap file"),
]


@pytest.mark.parametrize(("section", "match"), BAD, ids=[m[:40] for _, m in BAD])
def test_a_bad_value_is_one_line_naming_the_file_and_key_at_load(tmp_path, section, match):
    path = _manifest(tmp_path, section)
    with pytest.raises(ManifestError, match=match) as err:
        load_campaign(path)
    assert err.value.path == str(path)
    assert "\n" not in str(err.value) and str(err.value).startswith(f"{path}: ")


@pytest.mark.parametrize(("section", "match", "argv"), [
    # stages that never read the section fail on it: the manifest is checked once, whole
    (UNCERTAINTY.replace("16", "1"), "uncertainty.samples: must be at least 2",
     ["ingest-run", "{m}", "m1", "--stream", "mocap", "--out", "{p}/m1/mocap.parquet"]),
    (CSV.replace('"ms"', '"h"'), "runs.m1.csv.time_unit: must be one of",
     ["identify", "{m}", "--processed", "{p}", "--out", "{p}/identify/identification.json"]),
    (IDENTIFY.replace("0.9", "1.5"), "identify.correlation_limit: must be in (0, 1)",
     ["uncertainty", "{m}", "--processed", "{p}", "--out", "{p}/unc/uncertainty.json"]),
])
def test_the_cli_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, section, match,
                                                          argv):
    path = _manifest(tmp_path / "raw", UNCERTAINTY if "uncertainty" in argv else "", section)
    processed = tmp_path / "processed"
    args = [a.format(m=path, p=processed) for a in argv]
    assert main(args) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: {match}"), lines
    out = args[-1]
    assert not (processed.exists() and any(
        f.is_file() and ".status" not in f.parts for f in processed.rglob("*")))
    status = read_status(out)  # a stage make runs records why it failed, with the same line
    assert status is None or (status.outcome == "failed" and match in status.error)


def test_make_gets_one_failing_target_naming_the_key(tmp_path):
    path = _manifest(tmp_path / "raw" / "c", IDENTIFY.replace("0.9", "1.5"))
    rules = render_rules([path], tmp_path, keep_going=True)
    assert "identify.correlation_limit: must be in (0, 1), got 1.5" in rules.text
    assert "ingest-run" not in rules.text  # no run of the campaign builds on a broken manifest


def test_the_settings_stamps_record_the_tables_as_written(tmp_path):
    """The stamps say what the manifest says: a default the parser fills in is no edit."""
    import json

    from pipeline.rules.makerules import run_settings

    c = load_campaign(_manifest(tmp_path, IDENTIFY, UNCERTAINTY, CSV))
    stamp = json.loads(run_settings(c, c.run("m1"), "ingest-mocap", tmp_path))
    assert stamp["csv"] == {"time_column": "time", "time_unit": "ms",
                            "columns": {"A.x": "rov_px"}}
    assert json.loads(run_settings(c, c.run("hs1"), "ingest-mocap", tmp_path))["csv"] == {}
    stamps = render_rules([c.manifest], tmp_path).stamps
    unc = json.loads(next(v for k, v in stamps.items() if k.endswith("uncertainty.json")))
    assert unc["samples"] == 16 and "seed" not in unc  # written, not the default seed
    ident = json.loads(next(v for k, v in stamps.items() if k.endswith("identify.json")))
    assert ident["identify"]["training"] == ["hs1"] and "max_evaluations" not in ident["identify"]
