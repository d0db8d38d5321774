"""The export readers and ``reconflab inspect`` through the command line and the manifest:
success writes the table, bad input is one line naming the file (and docs/formats.md),
exit 2, nothing written, raw files untouched; inspect's options and manifest lines read the
file they describe."""

from __future__ import annotations

import shlex
import shutil
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ingest"))
from _campaign import START_NS, write_hydro_bag, write_qtm

from pipeline.cli import main
from pipeline.core.io import read_table, sha256_file
from pipeline.core.manifest import load_campaign

DATA = Path(__file__).resolve().parents[1] / "data"
SAMPLES = {
    "motive": (DATA / "motive" / "V4_throw_003_excerpt.csv", "V4Glider", 53),
    "vicon": (DATA / "vicon" / "tracker_objects_fixture.csv", "Box", 5),
    "tum": (DATA / "tum" / "fr2_desk_groundtruth_excerpt.txt", "body", 40),
    "euroc": (DATA / "euroc" / "V102_groundtruth_excerpt.csv", "body", 40),
}


def fails(capsys, argv: list[str], out: Path | None, raw: list[Path], *parts: str) -> str:
    before = {p: sha256_file(p) for p in raw}
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and "Traceback" not in err
    for part in parts:
        assert part in lines[0], lines[0]
    if out is not None:
        assert not out.exists()
        assert not out.with_name(out.name + ".provenance.json").exists()
    assert {p: sha256_file(p) for p in raw} == before
    return lines[0]


@pytest.mark.parametrize("fmt", list(SAMPLES))
def test_ingest_mocap_each_export(tmp_path: Path, fmt: str) -> None:
    path, body, rows = SAMPLES[fmt]
    out = tmp_path / "m.parquet"
    assert main(["ingest", "mocap", str(path), "--out", str(out)]) == 0
    table = read_table(out)
    assert len(table) == rows and f"{body}.qw" in table
    assert table.attrs["provenance"]["parameters"]["format"] == fmt


@pytest.mark.parametrize(("fmt", "line", "new", "part"), [
    ("motive", 1, "Format Version,1.24,Rotation Type,Quaternion", "lacks Length Units"),
    ("vicon", 2, "fast", "line 2"),
    ("tum", 5, "1311868163.8731 -0.1357", "line 5: 2 values"),
    ("euroc", 1, "#timestamp, p_RS_R_x [m]", "line 1"),
])
def test_wrong_header_exit_2(capsys, tmp_path: Path, fmt: str, line: int, new: str,
                             part: str) -> None:
    src = SAMPLES[fmt][0]
    bad = tmp_path / src.name
    lines = src.read_text().splitlines()
    lines[line - 1] = new
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "m.parquet"
    msg = fails(capsys, ["ingest", "mocap", str(bad), "--out", str(out)], out, [bad],
                str(bad), part, "docs/formats.md")
    assert msg.startswith(f"error: {bad}: ")


def test_unknown_format_option(capsys, tmp_path: Path) -> None:
    path = SAMPLES["tum"][0]
    out = tmp_path / "m.parquet"
    fails(capsys, ["ingest", "mocap", str(path), "--format", "kitti", "--out", str(out)], out,
          [path], "unknown format 'kitti'")


MANIFEST = """
[runs.glider]
kind = "hydrostatic"
files = ["{motive}"]
scenario = "s.toml"
bodies = {{ G = "V4Glider" }}

[runs.segments]
kind = "hydrostatic"
files = ["{vicon}"]
scenario = "s.toml"
format = "{fmt}"
bodies = {{ R = "Root" }}
"""


def _campaign(root: Path, fmt: str = "vicon") -> Path:
    root.mkdir()
    (root / "s.toml").write_text("duration = 1.0\n")
    shutil.copy(SAMPLES["motive"][0], root / "glider.csv")
    shutil.copy(DATA / "vicon" / "nexus_segments_fixture.csv", root / "seg.dat")
    manifest = root / "campaign.toml"
    manifest.write_text(MANIFEST.format(motive="glider.csv", vicon="seg.dat", fmt=fmt))
    return manifest


def test_ingest_run_from_the_manifest(tmp_path: Path) -> None:
    manifest = _campaign(tmp_path / "c")
    out = tmp_path / "g.parquet"
    assert main(["ingest-run", str(manifest), "glider", "--stream", "mocap", "--out",
                 str(out)]) == 0
    assert "G.qz" in read_table(out)
    out2 = tmp_path / "s.parquet"
    assert main(["ingest-run", str(manifest), "segments", "--stream", "mocap", "--out",
                 str(out2)]) == 0
    table = read_table(out2)
    np.testing.assert_allclose(table["R.x"], [0.1, 0.101, 0.102, 0.103])


def test_ingest_run_unknown_format_key(capsys, tmp_path: Path) -> None:
    manifest = _campaign(tmp_path / "c", fmt="nexus")
    out = tmp_path / "s.parquet"
    fails(capsys, ["ingest-run", str(manifest), "segments", "--stream", "mocap", "--out",
                   str(out)], out, [manifest], str(manifest), "runs.segments.format",
          "'nexus'")


# --- inspect -------------------------------------------------------------------------


def _inspect(capsys, path: Path, *extra: str) -> tuple[list[str], dict, list[str]]:
    assert main(["inspect", str(path), *extra]) == 0
    out = capsys.readouterr().out.splitlines()
    start = out.index("manifest:")
    toml = "\n".join(line[2:] for line in out[start + 1:])
    options = next((line for line in out if line.startswith("options: ")), "options: ")
    return out, tomllib.loads(toml), shlex.split(options[len("options: "):])


def _ingest_with(tmp_path: Path, path: Path, options: list[str]) -> Path:
    out = tmp_path / f"from_inspect_{path.stem}.parquet"
    assert main(["ingest", "mocap", str(path), *options, "--out", str(out)]) == 0
    return out


def test_inspect_ros1_bag(capsys, tmp_path: Path) -> None:
    bag = tmp_path / "hydro.bag"
    write_hydro_bag(bag)
    out, manifest, options = _inspect(capsys, bag)
    text = "\n".join(out)
    assert out[0] == f"{bag}: ros1, 3 topics"
    assert "/A/pose  geometry_msgs/msg/PoseStamped  500 samples" in text
    assert "/pwm  std_msgs/msg/Float32MultiArray  40 samples, 10 Hz, span 3.900 s" in text
    assert manifest["runs"]["RUN"]["bodies"] == {"A": "/A/pose", "B": "/B/pose"}
    assert manifest["runs"]["RUN"]["files"] == ["hydro.bag"]
    # a bag alone has no model: the proposed run is a measurement run, and loads as it stands
    assert manifest["runs"]["RUN"]["kind"] == "measurement"
    start = out.index("manifest:")
    (tmp_path / "campaign.toml").write_text("\n".join(line[2:] for line in out[start + 1:]))
    assert load_campaign(tmp_path).run("RUN").kind == "measurement"
    table = read_table(_ingest_with(tmp_path, bag, options))
    assert len(table) == 500 and "B.qw" in table


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_inspect_ros2_bag(capsys, tmp_path: Path, storage: str) -> None:
    from pipeline.synth.bags import PoseStream, write_ros2_bag

    n = 120
    stamps = START_NS + np.arange(n, dtype=np.int64) * 20_000_000  # 50 Hz
    pos = np.column_stack([np.arange(n) * 0.01, np.zeros(n), np.ones(n)])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    bag = tmp_path / f"b_{storage}"
    write_ros2_bag(bag, [PoseStream("/vrpn_client_node/rov/pose", stamps, stamps + 1_000_000,
                                    pos, q)], storage=storage)
    out, manifest, options = _inspect(capsys, bag)
    text = "\n".join(out)
    assert out[0] == f"{bag}: ros2, 1 topics"
    assert "/vrpn_client_node/rov/pose  geometry_msgs/msg/PoseStamped  120 samples, 50 Hz, " \
           "span 2.380 s" in text
    assert options == ["--body", "rov=/vrpn_client_node/rov/pose"]
    assert manifest["runs"]["RUN"]["bodies"] == {"rov": "/vrpn_client_node/rov/pose"}
    assert len(read_table(_ingest_with(tmp_path, bag, options))) == n


@pytest.mark.parametrize("fmt", list(SAMPLES))
def test_inspect_exports(capsys, tmp_path: Path, fmt: str) -> None:
    path, body, rows = SAMPLES[fmt]
    out, manifest, options = _inspect(capsys, path)
    assert out[0] == f"{path}: {fmt}, {len(manifest['runs']['RUN']['bodies'])} bodies"
    assert body in manifest["runs"]["RUN"]["bodies"]
    assert any(line.strip().startswith(f"{body}  ") and f"{rows} samples" in line
               for line in out)
    assert len(read_table(_ingest_with(tmp_path, path, options))) == rows


def test_inspect_qtm_names_with_spaces(capsys, tmp_path: Path) -> None:
    tsv = tmp_path / "run.tsv"
    write_qtm(tsv)
    out, manifest, options = _inspect(capsys, tsv)
    assert out[0] == f"{tsv}: qtm, 1 bodies"
    assert "options: --body 'Module A=Module A'" in out
    assert manifest["runs"]["RUN"]["bodies"] == {"Module A": "Module A"}
    assert options == ["--body", "Module A=Module A"]
    assert "Module A  Rot[0..8]" in "\n".join(out)
    assert len(read_table(_ingest_with(tmp_path, tsv, options))) == 400


def test_inspect_motive_counts(capsys) -> None:
    out, _, _ = _inspect(capsys, SAMPLES["motive"][0])
    line = next(line for line in out if line.strip().startswith("V4Glider  "))
    # lost: 6 frames without a pose and the 74 the excerpt leaves out (its stamps)
    assert "53 samples, 120 Hz, span 0.925 s, valid 38, lost 80, held 9" in line


def test_inspect_plain_csv(capsys, tmp_path: Path) -> None:
    f = tmp_path / "p.csv"
    t = np.arange(50) / 25.0
    lines = ["time,rov.x,rov.y,rov.z,rov.qw,rov.qx,rov.qy,rov.qz"]
    lines += [f"{v:.2f},{v},0,1,1,0,0,0" for v in t]
    f.write_text("\n".join(lines) + "\n")
    out, manifest, options = _inspect(capsys, f)
    assert out[0] == f"{f}: csv, 1 bodies"
    assert "rov  quaternion  50 samples, 25 Hz, span 1.960 s" in "\n".join(out)
    assert manifest["runs"]["RUN"]["csv"] == {"time_column": "time"}
    assert options == ["--body", "rov=rov"]
    out_file = tmp_path / "c.parquet"
    assert main(["ingest", "mocap", str(f), *options, "--csv", "time_column=time",
                 "--out", str(out_file)]) == 0


def test_inspect_bad_file_one_line(capsys, tmp_path: Path) -> None:
    f = tmp_path / "x.bag"
    f.write_bytes(b"not a bag at all")
    fails(capsys, ["inspect", str(f)], None, [f], str(f))
    fails(capsys, ["inspect", str(tmp_path / "missing.csv")], None, [], "file not found")
