"""``reconflab ingest`` and ``ingest-run``: outputs with provenance; bad input is one line,
exit 2, nothing written, raw files untouched."""

from __future__ import annotations

import json
import subprocess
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
def camp(tmp_path_factory) -> Path:
    return make_campaign(tmp_path_factory.mktemp("camp")).parent


def fails(capsys, argv: list[str], out: Path, raw: list[Path], message: str) -> str:
    """Run the CLI; assert exit 2, one error line containing ``message``, no output, raw
    files unchanged."""
    before = {p: sha256_file(p) for p in raw}
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and message in lines[0], lines[0]
    assert "Traceback" not in err
    assert not out.exists()
    assert not out.with_name(out.name + ".provenance.json").exists()
    assert {p: sha256_file(p) for p in raw} == before
    return lines[0]


def test_ingest_mocap_bag_to_parquet_and_csv(camp, tmp_path):
    bag = camp / "hydro.bag"
    for out in (tmp_path / "m.parquet", tmp_path / "m.csv"):
        assert main(["ingest", "mocap", str(bag), "--body", "A=/A/pose", "--body", "B=/B/pose",
                     "--out", str(out)]) == 0
        table = read_table(out)
        assert len(table) == 500 and "B.yaw" in table.columns
        prov = json.loads(out.with_name(out.name + ".provenance.json").read_text())
        assert prov["stage"] == "ingest"
        assert prov["inputs"] == [{"path": str(bag), "sha256": sha256_file(bag)}]
        assert prov["parameters"]["bodies"] == {"A": "/A/pose", "B": "/B/pose"}
        assert prov["metadata"]["absolute_start"] == pytest.approx(1.7e9)


def test_ingest_mocap_qtm_all_bodies_and_csv_options(camp, tmp_path):
    out = tmp_path / "q.parquet"
    assert main(["ingest", "mocap", str(camp / "run.tsv"), "--out", str(out)]) == 0
    assert "Module A.qw" in read_table(out).columns
    out2 = tmp_path / "c.parquet"
    assert main(["ingest", "mocap", str(camp / "pose.csv"), "--body", "A=rov",
                 "--csv", "time_column=time", "--csv", "position_unit=mm",
                 "--out", str(out2)]) == 0
    np.testing.assert_allclose(read_table(out2)["A.x"], read_table(out)["Module A.x"],
                               atol=1e-6)


def test_ingest_loadcell_options(camp, tmp_path):
    out = tmp_path / "lc.parquet"
    assert main(["ingest", "loadcell", str(camp / "thrust.csv"), "--cells", "c1", "c2",
                 "--time-column", "time", "--rating-kg", "18", "--out", str(out)]) == 0
    table = read_table(out)
    assert list(table.columns) == ["t", "pwm", "cell_1", "cell_2", "thrust"]
    assert table.attrs["metadata"]["rating_kg"] == 18.0
    prov = table.attrs["provenance"]
    assert prov["parameters"]["loadcell"]["cells"] == ["c1", "c2"]
    out2 = tmp_path / "lc2.parquet"
    assert main(["ingest", "loadcell", str(camp / "thrust.csv"), "--cells", "c1", "c2",
                 "--sample-rate", "200", "--out", str(out2)]) == 0
    meta = read_table(out2).attrs["metadata"]
    assert meta["time"] == {"source": "sample_rate", "sample_rate_hz": 200.0}


@pytest.mark.parametrize("run, stream, columns", [
    ("hydro", "mocap", 21), ("hydro", "pwm", 3), ("qtm", "mocap", 11),
    ("csvrun", "mocap", 11), ("thrust", "loadcell", 5)])
def test_ingest_run_streams(camp, tmp_path, run, stream, columns):
    out = tmp_path / run / f"{stream}.parquet"
    manifest = camp / "campaign.toml"
    assert main(["ingest-run", str(manifest), run, "--stream", stream, "--out", str(out)]) == 0
    table = read_table(out)
    assert table.shape[1] == columns
    prov = table.attrs["provenance"]
    paths = [i["path"] for i in prov["inputs"]]
    assert paths[-1] == str(manifest.resolve()) and len(paths) == 2
    assert prov["parameters"]["run"] == run and prov["parameters"]["stream"] == stream
    assert table.attrs["metadata"]["run"] == run


def test_one_line_via_the_console_script(camp, tmp_path):
    out = tmp_path / "x.parquet"
    r = subprocess.run([sys.executable, "-m", "pipeline.cli", "ingest", "mocap",
                        str(camp / "hydro.bag"), "--body", "A=/nope", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "no topic /nope in the bag" in r.stderr
    assert not out.exists()


# --- bad input -------------------------------------------------------------------------


def test_loadcell_non_numeric_cells(capsys, tmp_path):
    log = tmp_path / "bad.csv"
    log.write_text("t,pwm,cell_1,cell_2,cell_3\n0,1500,1,2,3\n0.005,1500,1,two,3\n")
    out = tmp_path / "o.parquet"
    line = fails(capsys, ["ingest", "loadcell", str(log), "--out", str(out)], out, [log],
                 "column 'cell_2' has non-numeric value 'two' on line 3")
    assert str(log) in line


def test_loadcell_missing_columns(capsys, tmp_path):
    log = tmp_path / "m.csv"
    log.write_text("t,pwm,cell_1\n0,1500,1\n")
    out = tmp_path / "o.parquet"
    fails(capsys, ["ingest", "loadcell", str(log), "--out", str(out)], out, [log],
          "missing column(s) cell_2, cell_3")


def test_mocap_csv_missing_columns(capsys, camp, tmp_path):
    out = tmp_path / "o.parquet"
    fails(capsys, ["ingest", "mocap", str(camp / "pose.csv"), "--body", "A=nobody",
                   "--csv", "time_column=time", "--out", str(out)], out, [camp / "pose.csv"],
          "missing column(s) nobody.x")


def test_tsv_malformed_header(capsys, camp, tmp_path):
    bad = tmp_path / "bad.tsv"
    lines = (camp / "run.tsv").read_text().splitlines()
    lines[3] = "FREQUENCY 100"
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.parquet"
    fails(capsys, ["ingest", "mocap", str(bad), "--out", str(out)], out, [bad],
          f"error: {bad}: malformed header at line 4")


def test_all_nan_channel(capsys, tmp_path):
    log = tmp_path / "nan.csv"
    log.write_text("t,pwm,cell_1,cell_2,cell_3\n0,1500,1,,3\n0.005,1500,1,,3\n")
    out = tmp_path / "o.csv"
    fails(capsys, ["ingest", "loadcell", str(log), "--out", str(out)], out, [log],
          "cell column(s) cell_2 hold no numbers")


@pytest.mark.parametrize("name, args, message", [
    ("empty.csv", ["loadcell"], "empty file"),
    ("empty.tsv", ["mocap"], "empty file"),
    ("empty.bag", ["mocap", "--body", "A=/A/pose"], "empty.bag"),
])
def test_empty_files(capsys, tmp_path, name, args, message):
    f = tmp_path / name
    f.write_bytes(b"")
    out = tmp_path / "o.parquet"
    fails(capsys, ["ingest", args[0], str(f), *args[1:], "--out", str(out)], out, [f], message)


def test_manifest_naming_a_missing_file(capsys, camp, tmp_path):
    manifest = tmp_path / "campaign.toml"
    text = (camp / "campaign.toml").read_text().replace('"hydro.bag"', '"gone.bag"')
    manifest.write_text(text)
    for f in ("v.toml", "s.toml", "run.tsv", "pose.csv", "thrust.csv"):
        (tmp_path / f).write_bytes((camp / f).read_bytes())
    out = tmp_path / "o.parquet"
    fails(capsys, ["ingest-run", str(manifest), "hydro", "--stream", "mocap", "--out",
                   str(out)], out, [manifest], "gone.bag: file not found")


def test_a_missing_raw_file_is_named_as_the_manifest_names_it(capsys, camp, tmp_path,
                                                              monkeypatch):
    """As make calls it (paths relative to the project root): one line, the file beside the
    manifest as given, the key and the manifest; no absolute path."""
    folder = tmp_path / "raw" / "c"
    folder.mkdir(parents=True)
    text = (camp / "campaign.toml").read_text().replace('"hydro.bag"', '"gone.bag"')
    (folder / "campaign.toml").write_text(text)
    for f in ("v.toml", "s.toml", "run.tsv", "pose.csv", "thrust.csv"):
        (folder / f).write_bytes((camp / f).read_bytes())
    monkeypatch.chdir(tmp_path)
    line = fails(capsys, ["ingest-run", "raw/c/campaign.toml", "hydro", "--stream", "mocap",
                          "--out", "o.parquet"], tmp_path / "o.parquet",
                 [folder / "campaign.toml"], "gone.bag")
    assert line == ("error: raw/c/gone.bag: file not found (named by runs.hydro.files in "
                    "raw/c/campaign.toml)")


def test_bad_out_suffix_and_overwriting_input(capsys, camp, tmp_path):
    out = tmp_path / "o.json"
    fails(capsys, ["ingest", "mocap", str(camp / "run.tsv"), "--out", str(out)], out,
          [camp / "run.tsv"], "unknown table format")
    copy = tmp_path / "pose.csv"
    pd.read_csv(camp / "pose.csv").to_csv(copy, index=False)
    before = sha256_file(copy)
    assert main(["ingest", "mocap", str(copy), "--body", "A=rov", "--csv", "time_column=time",
                 "--out", str(copy)]) == 2
    assert "would overwrite an input" in capsys.readouterr().err
    assert sha256_file(copy) == before


def test_bad_body_and_csv_pairs(capsys, camp, tmp_path):
    out = tmp_path / "o.parquet"
    fails(capsys, ["ingest", "mocap", str(camp / "hydro.bag"), "--body", "A", "--out",
                   str(out)], out, [camp / "hydro.bag"], "--body 'A': expected NAME=VALUE")
    fails(capsys, ["ingest", "mocap", str(camp / "hydro.bag"), "--out", str(out)], out,
          [camp / "hydro.bag"], "name the bodies with --body")
    fails(capsys, ["ingest", "mocap", str(camp / "pose.csv"), "--body", "A=rov", "--csv",
                   "time_column=time", "--csv", "units=mm", "--out", str(out)], out,
          [camp / "pose.csv"], "unknown key --csv.units")


REAL_BAG = Path(__file__).resolve().parents[1] / "data" / "vicon_transformstamped.bag"


@pytest.mark.skipif(not REAL_BAG.exists(), reason="vendored by the bag readers' tests")
def test_real_vicon_bag_ingest_and_filter(tmp_path):
    """The real recording: a 50 Hz Vicon body and a 200 Hz odometry body in one table."""
    raw = tmp_path / "v.parquet"
    assert main(["ingest", "mocap", str(REAL_BAG), "--body",
                 "V=/vicon/t265_tracker/t265_tracker", "--body", "O=/camera/odom/sample",
                 "--out", str(raw)]) == 0
    out = tmp_path / "vf.parquet"
    assert main(["filter", str(raw), "--out", str(out)]) == 0
    table = read_table(out)
    rep = table.attrs["metadata"]["filter"]
    assert rep["fs_hz"] == 200.0
    assert rep["groups"]["V"]["interpolated_gaps"] == 0  # its own 50 Hz steps are no gaps
    assert rep["groups"]["V"]["segments"] == 1
    for body in ("V", "O"):
        q = table[[f"{body}.qw", f"{body}.qx", f"{body}.qy", f"{body}.qz"]].dropna().to_numpy()
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        assert np.all(np.einsum("ij,ij->i", q[1:], q[:-1]) > 0)
    assert table.attrs["provenance"]["inputs"][0]["sha256"] == sha256_file(raw)
