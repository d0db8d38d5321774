"""The atomic writer and provenance records (pipeline.core.io)."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd
import pytest

from pipeline import __version__
from pipeline.core.errors import PipelineError
from pipeline.core.io import (
    SIDECAR_SUFFIX,
    Provenance,
    atomic_open,
    read_json,
    read_table,
    sha256_file,
    write_json,
    write_table,
    write_text,
)


def test_atomic_open_leaves_nothing_when_interrupted(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_open(target) as fh:
        fh.write("half of the new content")
        raise RuntimeError("crash mid-write")
    assert target.read_text() == "old"
    assert sorted(os.listdir(tmp_path)) == ["out.txt"]  # no temporary file left behind


def test_atomic_open_replaces_on_success(tmp_path):
    target = tmp_path / "sub" / "out.txt"
    with atomic_open(target) as fh:
        fh.write("new")
        assert not target.exists()  # invisible until complete
    assert target.read_text() == "new"
    assert sorted(os.listdir(target.parent)) == ["out.txt"]


def test_sha256_file_matches_hashlib(tmp_path):
    import hashlib

    p = tmp_path / "a.bin"
    data = os.urandom(3 << 20)
    p.write_bytes(data)
    assert sha256_file(p) == hashlib.sha256(data).hexdigest()


def test_provenance_records_inputs_and_version(tmp_path):
    src = tmp_path / "in.txt"
    src.write_text("raw")
    rec = Provenance("ingest", (str(src),), {"cutoff_hz": 5.0, "arr": np.arange(2)}).record()
    assert rec["inputs"] == [{"path": str(src), "sha256": sha256_file(src)}]
    assert rec["parameters"] == {"cutoff_hz": 5.0, "arr": [0, 1]}
    assert rec["version"] == __version__
    assert rec["stage"] == "ingest"
    assert "git_revision" in rec


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_table_round_trip_with_metadata(tmp_path, suffix):
    df = pd.DataFrame({"t": np.linspace(0, 1, 5), "A.x": [0.1, 0.2, np.nan, 0.4, 0.5]})
    path = tmp_path / f"pose{suffix}"
    write_table(path, df, Provenance("filter"), {"absolute_start": 1.7e9, "rate_hz": 250.0})
    back = read_table(path)
    np.testing.assert_allclose(back["A.x"].to_numpy(), df["A.x"].to_numpy(), equal_nan=True)
    assert back.attrs["metadata"] == {"absolute_start": 1.7e9, "rate_hz": 250.0}
    assert back.attrs["provenance"]["stage"] == "filter"
    side = json.loads((tmp_path / f"pose{suffix}{SIDECAR_SUFFIX}").read_text())
    assert side["metadata"]["rate_hz"] == 250.0


def test_json_round_trip_and_nan_becomes_null(tmp_path):
    path = tmp_path / "fit.json"
    write_json(path, {"K_L": np.float64(0.03), "bad": float("nan")}, Provenance("thrust"), kind="thrust_fit")
    doc = read_json(path)
    assert doc["K_L"] == 0.03 and doc["bad"] is None
    assert doc["provenance"]["stage"] == "thrust"


def test_unknown_table_suffix_is_a_domain_error(tmp_path):
    with pytest.raises(PipelineError, match=r"unknown table format"):
        write_table(tmp_path / "x.xlsx", pd.DataFrame({"t": [0.0]}), Provenance("x"))
    assert not (tmp_path / "x.xlsx").exists()


def test_read_json_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(PipelineError, match=r"bad\.json: not valid JSON"):
        read_json(bad)
    with pytest.raises(PipelineError, match="file not found"):
        read_json(tmp_path / "missing.json")


def test_write_text_sidecar(tmp_path):
    write_text(tmp_path / "a.html", "<p>x</p>", Provenance("report"))
    assert (tmp_path / "a.html").read_text() == "<p>x</p>"
    assert (tmp_path / f"a.html{SIDECAR_SUFFIX}").exists()


def test_outputs_get_the_usual_file_mode(tmp_path):
    old = os.umask(0o022)
    try:
        write_text(tmp_path / "page.html", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "page.html").stat().st_mode & 0o777 == 0o644


def test_every_document_states_its_schema_version(tmp_path):
    from pipeline.core.schemas import SCHEMA_VERSIONS
    for kind, version in SCHEMA_VERSIONS.items():
        path = tmp_path / f"{kind}.json"
        write_json(path, {"x": 1}, Provenance("test"), kind=kind)
        doc = json.loads(path.read_text())
        assert doc["schema_version"] == version
        assert doc["provenance"]["schema_version"] == SCHEMA_VERSIONS["provenance"]
        assert read_json(path, kind)["x"] == 1
    with pytest.raises(ValueError, match="no schema version"):
        write_json(tmp_path / "x.json", {}, Provenance("test"), kind="no_such_kind")


def test_a_document_of_another_version_is_refused_naming_the_file(tmp_path):
    path = tmp_path / "thrust_fit.json"
    path.write_text(json.dumps({"schema_version": 99, "K_L": 0.03}))
    with pytest.raises(PipelineError) as err:
        read_json(path, "thrust_fit")
    assert str(path) in str(err.value) and "schema_version 99" in str(err.value)
    path.write_text(json.dumps({"K_L": 0.03}))  # written before the versions: version 1
    assert read_json(path, "thrust_fit")["K_L"] == 0.03
