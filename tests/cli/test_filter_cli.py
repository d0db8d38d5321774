"""``reconflab filter`` and ``filter-run``: parameters in provenance; bad input is one line,
exit 2, nothing written."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ingest"))
from _campaign import make_campaign

from pipeline.cli import main
from pipeline.core.io import read_table, sha256_file


@pytest.fixture(scope="module")
def ingested(tmp_path_factory) -> dict[str, Path]:
    camp = make_campaign(tmp_path_factory.mktemp("camp")).parent
    out = camp / "processed"
    manifest = camp / "campaign.toml"
    files = {"manifest": manifest}
    for run, stream in (("hydro", "mocap"), ("thrust", "loadcell"), ("qtm", "mocap")):
        f = out / run / f"{stream}.parquet"
        assert main(["ingest-run", str(manifest), run, "--stream", stream, "--out",
                     str(f)]) == 0
        files[run] = f
    return files


def fails(capsys, argv: list[str], out: Path, message: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert not out.exists()


def test_filter_mocap_defaults_and_options(ingested, tmp_path):
    out = tmp_path / "f.parquet"
    assert main(["filter", str(ingested["hydro"]), "--out", str(out)]) == 0
    table = read_table(out)
    rep = table.attrs["metadata"]["filter"]
    assert rep["parameters"]["stream"] == "mocap" and rep["fs_hz"] == 100.0
    assert table.attrs["metadata"]["absolute_start"] == pytest.approx(1.7e9)
    prov = table.attrs["provenance"]
    assert prov["stage"] == "filter"
    assert prov["parameters"]["cutoff_hz"] == 5.0 and prov["parameters"]["order"] == 6
    assert prov["inputs"][0]["sha256"] == sha256_file(ingested["hydro"])
    out2 = tmp_path / "f2.csv"
    assert main(["filter", str(ingested["hydro"]), "--out", str(out2), "--cutoff", "2",
                 "--order", "4", "--resample", "50", "--edge", "trim", "--max-gap", "0.1"]) == 0
    t2 = read_table(out2)
    p2 = t2.attrs["provenance"]["parameters"]
    assert (p2["cutoff_hz"], p2["order"], p2["resample_hz"], p2["edge"], p2["max_gap_s"]) == (
        2.0, 4, 50.0, "trim", 0.1)
    np.testing.assert_allclose(np.diff(t2["t"]), 0.02, atol=1e-9)
    q = t2[["A.qw", "A.qx", "A.qy", "A.qz"]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)


def test_filter_loadcell_guessed(ingested, tmp_path):
    out = tmp_path / "lc.parquet"
    assert main(["filter", str(ingested["thrust"]), "--out", str(out)]) == 0
    table = read_table(out)
    params = table.attrs["provenance"]["parameters"]
    assert params["stream"] == "loadcell" and params["mean_window"] == 500
    assert params["cutoff_hz"] == 2.0
    assert table.attrs["metadata"]["rating_kg"] == 18.0  # ingest metadata carried on


def test_filter_run_uses_the_run_settings(ingested, tmp_path):
    out = tmp_path / "lcf.parquet"
    assert main(["filter-run", str(ingested["manifest"]), "thrust", "--stream", "loadcell",
                 "--in", str(ingested["thrust"]), "--out", str(out)]) == 0
    table = read_table(out)
    params = table.attrs["provenance"]["parameters"]
    assert params["mean_window"] == 50 and params["run"] == "thrust"  # [runs.thrust.filter]
    inputs = [i["path"] for i in table.attrs["provenance"]["inputs"]]
    assert inputs == [str(ingested["thrust"]), str(ingested["manifest"].resolve())]
    plateau = table.loc[(table.t > 8) & (table.t < 13), "thrust"]
    assert plateau.mean() == pytest.approx(2.0, abs=0.01)
    out2 = tmp_path / "mf.parquet"
    assert main(["filter-run", str(ingested["manifest"]), "qtm", "--stream", "mocap",
                 "--in", str(ingested["qtm"]), "--out", str(out2)]) == 0
    assert read_table(out2).attrs["provenance"]["parameters"]["cutoff_hz"] == 5.0


# --- bad input -------------------------------------------------------------------------


def test_cutoff_above_nyquist(capsys, ingested, tmp_path):
    out = tmp_path / "o.parquet"
    fails(capsys, ["filter", str(ingested["hydro"]), "--out", str(out), "--cutoff", "80"],
          out, f"error: {ingested['hydro']}: --cutoff-hz = 80.0: above the Nyquist frequency "
               "(50 Hz) of the 100 Hz stream; choose less than 50")


def test_bad_option_values(capsys, ingested, tmp_path):
    out = tmp_path / "o.parquet"
    fails(capsys, ["filter", str(ingested["hydro"]), "--out", str(out), "--order", "20"], out,
          "--order = 20: must be between 1 and 12")
    fails(capsys, ["filter", str(ingested["hydro"]), "--out", str(out), "--mean-window", "0"],
          out, "--mean-window = 0: must be at least 1 sample")


def test_all_nan_body_and_non_numeric_csv(capsys, tmp_path):
    t = np.arange(100) / 100.0
    df = pd.DataFrame({"t": t, **{f"A.{c}": np.nan for c in
                                  ("x", "y", "z", "qw", "qx", "qy", "qz")}})
    src = tmp_path / "nan.csv"
    df.to_csv(src, index=False)
    out = tmp_path / "o.parquet"
    fails(capsys, ["filter", str(src), "--out", str(out)], out,
          f"{src}: body A has no valid samples")
    df = pd.DataFrame({"t": t, "A.x": "a", "A.y": 0.0, "A.z": 0.0, "A.qw": 1.0, "A.qx": 0.0,
                       "A.qy": 0.0, "A.qz": 0.0})
    df.to_csv(src, index=False)
    fails(capsys, ["filter", str(src), "--out", str(out)], out,
          "non-numeric values in column A.x")


def test_missing_input_and_wrong_stream(capsys, ingested, tmp_path):
    out = tmp_path / "o.parquet"
    fails(capsys, ["filter", str(tmp_path / "gone.parquet"), "--out", str(out)], out,
          "gone.parquet: file not found")
    fails(capsys, ["filter-run", str(ingested["manifest"]), "hydro", "--stream", "loadcell",
                   "--in", str(ingested["hydro"]), "--out", str(out)], out,
          "runs.hydro: a hydrodynamic run has a mocap stream, not loadcell")
    fails(capsys, ["filter", str(ingested["hydro"]), "--out", str(ingested["hydro"])],
          tmp_path / "never", "would overwrite an input")
