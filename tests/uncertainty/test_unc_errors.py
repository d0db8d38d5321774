"""Bad input: one line naming the key (unknown parameter or distribution, "fit" without a
fit, "identified" without an identification), raised when the manifest is loaded where the
table alone says it, exit status 2 through the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
from unc_helpers import config, free_decay, scenario

from pipeline.core.errors import ManifestError
from pipeline.core.manifest import load_campaign
from pipeline.core.settings_uncertainty import Shared, Stated, parse_uncertainty
from pipeline.uncertainty.distributions import RunContext, build_design

FIT = {"K_L": 0.03, "K_Q": 2.5e-4, "covariance": {"params": ["K_L", "K_Q", "offset"], "matrix": [
    [2e-5, -1e-7, 0.0], [-1e-7, 6e-10, 0.0], [0.0, 0.0, 0.03]]}}

MANIFEST = """
[campaign]
name = "c"
[runs.hs1]
kind = "hydrostatic"
files = ["hs1.bag"]
scenario = "scen.toml"
bodies = { A = "/A/pose" }
[uncertainty]
samples = 8
[uncertainty.parameters]
"""


def _campaign(tmp_path, table: str):
    for f in ("hs1.bag", "scen.toml"):
        (tmp_path / f).write_text("x")
    (tmp_path / "campaign.toml").write_text(textwrap.dedent(MANIFEST) + table)
    return tmp_path / "campaign.toml"


@pytest.mark.parametrize("table, match", [
    ('"sphere.K_p" = { dist = "lognormal", rel = 0.3 }',
     r'uncertainty.parameters."sphere.K_p".dist: unknown distribution \'lognormal\''),
    ('"sphere.K_p" = "posterior"',
     r'uncertainty.parameters."sphere.K_p": unknown distribution \'posterior\''),
    ('"sphere.K_p" = { dist = "normal" }', r'"sphere.K_p".sd: a normal distribution needs sd'),
    ('"sphere.linear_damping.K_p" = "fit"', r'"fit" applies to a thruster'),
    ('"nodot" = { dist = "uniform", rel = 0.3 }', r'"nodot": name a parameter VEHICLE.PATH'),
])
def test_bad_distributions_name_the_key(tmp_path, table, match):
    manifest = _campaign(tmp_path, table)
    with pytest.raises(ManifestError, match=match):
        load_campaign(manifest)
    proc = subprocess.run([sys.executable, "-m", "pipeline.cli", "uncertainty", str(manifest)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {manifest}: uncertainty.")


def test_an_unknown_key_of_a_distribution_fails_the_manifest(tmp_path):
    manifest = _campaign(tmp_path, '"sphere.K_p" = { dist = "uniform", rel = 0.3, width = 2 }')
    with pytest.raises(ManifestError, match=r'uncertainty\.parameters\."sphere\.K_p"\.width: '
                                            r'unknown key;'):
        load_campaign(manifest)
    with pytest.raises(ManifestError, match=r'"a\.mass"\.width: unknown key'):
        parse_uncertainty({"parameters": {"a.mass": {"dist": "normal", "sd": 1.0,
                                                     "width": 2}}}, manifest, {})


def test_unknown_top_key_and_engine(tmp_path):
    manifest = _campaign(tmp_path, '"a.mass" = { dist = "normal", sd = 1.0 }\n')
    campaign = load_campaign(manifest)
    raw = dict(campaign.uncertainty.table)
    kinds = {n: r.kind for n, r in campaign.runs.items()}
    with pytest.raises(ManifestError, match=r"uncertainty\.engine: must be one of pool, dask"):
        parse_uncertainty({**raw, "engine": "spark"}, manifest, kinds)
    with pytest.raises(ManifestError, match=r"uncertainty\.sample: unknown key"):
        parse_uncertainty({**raw, "sample": 3}, manifest, kinds)


def _design(params, sc, fits=None, docs=None, ident=None):
    ctx = RunContext("r", sc, fits or {})
    return build_design(config(*params), [ctx], docs or {}, ident, "campaign.toml",
                        "processed/c/identify/identification.json")


def test_an_unknown_parameter_names_the_key_and_the_known_ones():
    sc = free_decay(1.0, 10.0)
    with pytest.raises(ManifestError) as err:
        _design([Stated("hydrostatic.linear_damping.K_q", "uniform", rel=0.1)], sc)
    msg = str(err.value)
    assert 'uncertainty.parameters."hydrostatic.linear_damping.K_q": unknown parameter' in msg
    assert "linear_damping.K_p" in msg and "\n" not in msg
    with pytest.raises(ManifestError, match="no module of vehicle 'sphere'"):
        _design([Stated("sphere.mass", "uniform", rel=0.1)], sc)


def test_fit_on_a_thruster_without_a_fit():
    sc = scenario("hydrodynamic_small", 1.0, 10.0)
    with pytest.raises(ManifestError, match=r'"standard.thrusters.T1": "fit" on a thruster '
                                            r'without a thrust fit'):
        _design([Shared("standard.thrusters.T1", "fit")], sc)
    # with a fit: one group of two factors, K_L and K_Q drawn for the module that uses it
    d = _design([Shared("standard.thrusters.T1", "fit")], sc, {"A.T1": "thrust_std"},
                {"thrust_std": FIT})
    assert [g.label for g in d.groups] == ["fit thrust_std"] and len(d.factors) == 2


def test_identified_needs_the_identification():
    sc = free_decay(1.0, 10.0)
    p = [Shared("hydrostatic.linear_damping.K_p", "identified")]
    with pytest.raises(ManifestError, match=r"identification\.json does not exist"):
        _design(p, sc)
    ident = {"names": ["hydrostatic.r_b.z"], "parameters": [{"estimate": -0.01}],
             "covariance": [[1e-6]]}
    with pytest.raises(ManifestError, match="did not identify it"):
        _design(p, sc, ident=ident)
    ident = json.loads(json.dumps({"names": ["hydrostatic.linear_damping.K_p"],
                                   "parameters": [{"estimate": 0.05}],
                                   "covariance": [[1e-4]]}))
    d = _design(p, sc, ident=ident)
    assert d.groups[0].kind == "identified" and float(d.groups[0].mean[0]) == 0.05
