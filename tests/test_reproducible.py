"""Reproducible outputs: two clean builds are byte-identical, provenance included.

The build time every output records comes from SOURCE_DATE_EPOCH when it is set; paths below
the project root are written relative to it, so that the same campaign built in two folders
writes the same bytes; figure files carry no date (pipeline/report/figures.py). The end-to-end
check builds the one-run campaign of tests/scratch_build.py, with its identification, in two
scratch projects in different folders and compares every file under processed/ and reports/:
no document records a duration (the identification prints its times on stderr). The one file
of build state that records the machine's clock, the signatures' stat memo
(processed/.signatures/stat.json, pipeline/rules/signatures.py), is not a result and is left
out. The full demo's check is benchmarks/bench_make.py.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
import scratch_build as sb

from pipeline.core.errors import PipelineError
from pipeline.core.io import Provenance, created_utc, read_table, write_json, write_table

PROJECT_ROOT = Path(__file__).resolve().parent.parent


def test_the_build_time_is_source_date_epoch_when_set(monkeypatch):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    assert created_utc() == "2023-11-14T22:13:20+00:00"
    assert Provenance("ingest").record()["created_utc"] == "2023-11-14T22:13:20+00:00"
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "0")
    assert created_utc() == "1970-01-01T00:00:00+00:00"
    monkeypatch.delenv("SOURCE_DATE_EPOCH")
    assert created_utc()[:2] == "20" and created_utc().endswith("+00:00")


@pytest.mark.parametrize("value", ["yesterday", "1.5e9", "-1", "99999999999999999999"])
def test_a_bad_source_date_epoch_is_one_clear_error(monkeypatch, value):
    monkeypatch.setenv("SOURCE_DATE_EPOCH", value)
    with pytest.raises(PipelineError, match="SOURCE_DATE_EPOCH") as err:
        created_utc()
    assert err.value.key == "SOURCE_DATE_EPOCH"


def test_the_same_outputs_in_two_folders_are_the_same_bytes(tmp_path, monkeypatch):
    """Absolute paths below the working directory (the manifest resolves its files) are
    written relative to it: in documents, sidecars, Parquet metadata and pandas' attrs."""
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "1700000000")
    blobs = []
    for name in ("one", "two"):
        root = tmp_path / name / "project"
        (root / "raw").mkdir(parents=True)
        (root / "raw" / "log.csv").write_text("t\n0\n")
        monkeypatch.chdir(root)
        src = (root / "raw" / "log.csv").resolve()
        prov = Provenance("ingest", (str(src),), {"file": src, "list": [str(src)]})
        table = pd.DataFrame({"t": [0.0, 0.5]})
        table.attrs = {"metadata": {"source": str(src)}, "note": str(src)}
        write_table("out.parquet", table, prov, metadata={"source": src})
        write_json("doc.json", {"source": str(src), "elsewhere": "/usr/share/x"}, prov,
                   kind="summary")
        blobs.append([Path(f).read_bytes() for f in ("out.parquet", "out.parquet.provenance.json",
                                                     "doc.json", "doc.json.provenance.json")])
        doc = json.loads(Path("doc.json").read_text())
        assert doc["source"] == "raw/log.csv" and doc["elsewhere"] == "/usr/share/x"
        assert doc["provenance"]["inputs"][0]["path"] == "raw/log.csv"
        back = read_table("out.parquet")
        assert back.attrs["metadata"] == {"source": "raw/log.csv"}
        assert back.attrs["provenance"]["parameters"]["file"] == "raw/log.csv"
    assert blobs[0] == blobs[1]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")
@pytest.mark.skipif(not (PROJECT_ROOT / ".venv/.installed").exists(),
                    reason="needs the project's .venv (run `make setup`)")
def test_two_clean_builds_in_different_folders_are_byte_identical(tmp_path_factory):
    raw = sb.mini_raw(tmp_path_factory.getbasetemp(), identify=True)
    projects = [sb.scratch_project(tmp_path_factory.mktemp(name) / "lab", raw)
                for name in ("first", "second")]
    assert projects[0].parent.name != projects[1].parent.name
    builds = []
    for i, project in enumerate(projects):
        r = sb.make(project, worker=i == 0)  # one through the warm worker, one in process
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        assert "identify mini: done in" in r.stderr  # its times: on stderr, not in a file
        builds.append(sb.outputs(project))
    first, second = builds
    assert all((p / sb.STAT_MEMO).is_file() for p in projects)  # left out of outputs()
    assert sorted(first) == sorted(second)
    assert [p for p in first if first[p] != second[p]] == []
    # what is compared: every stage's output, sidecar and status record, the rules, the
    # pages, the figures and the paper exports, with their recorded build time
    names = set(first)
    for part in ("processed/rules.mk", "processed/rules.key", "/.settings/",
                 "processed/mini/hydrostatic_1/sim.parquet", ".status/sim.parquet.json",
                 "reports/mini/index.html", "reports/mini/runs/hydrostatic_1.html",
                 "reports/mini/paper/MANIFEST.json", ".svg", ".pdf", ".provenance.json",
                 "processed/mini/identify/identification.json", "reports/mini/identify.html",
                 "processed/mini/identify/hydrostatic_1/sim.parquet",
                 "processed/.signatures/raw/mini/hydrostatic_1.bag.sha256"):
        assert any(part in n for n in names), part
    ident = json.loads((projects[0] / "processed/mini/identify/identification.json").read_text())
    assert not [k for k in ident if "time_s" in k or "elapsed" in k], sorted(ident)
    for project in projects:
        text = (project / "reports/mini/index.html").read_text()
        assert "2023-11-14T22:13:20+00:00" in text and str(project) not in text
        for path in names:
            data = (project / path).read_bytes()
            assert str(project).encode() not in data, path
