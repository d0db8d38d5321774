"""Motive, Vicon, TUM and EuRoC readers: real excerpts read to the values on their lines
(checked by hand), conventions proven against the markers of a real Motive export, lost
and occluded cells, unit conversion, and one-line errors pointing at docs/formats.md."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.core.errors import IngestError, ManifestError
from pipeline.ingest.dispatch import ingest_run, mocap_format, read_mocap
from pipeline.ingest.euroc import read_euroc
from pipeline.ingest.motive import read_motive
from pipeline.ingest.qtm import quat_from_euler_xyz_intrinsic
from pipeline.ingest.tum import read_tum
from pipeline.ingest.vicon import read_vicon

DATA = Path(__file__).resolve().parents[1] / "data"
MOTIVE_Q = DATA / "motive" / "V4_throw_003_excerpt.csv"
MOTIVE_E = DATA / "motive" / "V4_yaw45roll90_excerpt.csv"
VICON_T = DATA / "vicon" / "tracker_objects_fixture.csv"
VICON_N = DATA / "vicon" / "nexus_segments_fixture.csv"
TUM = DATA / "tum" / "fr2_desk_groundtruth_excerpt.txt"
EUROC = DATA / "euroc" / "V102_groundtruth_excerpt.csv"


def same_rotation(q1: np.ndarray, q2: np.ndarray, tol: float = 1e-9) -> bool:
    """q and -q are the same rotation."""
    q1 = np.asarray(q1) / np.linalg.norm(q1)
    q2 = np.asarray(q2) / np.linalg.norm(q2)
    return abs(abs(float(np.dot(q1, q2))) - 1.0) < tol


def quat(table, body: str, i: int) -> np.ndarray:
    return table.loc[i, [f"{body}.{a}" for a in ("qw", "qx", "qy", "qz")]].to_numpy(float)


def pos(table, body: str, i: int) -> np.ndarray:
    return table.loc[i, [f"{body}.{a}" for a in ("x", "y", "z")]].to_numpy(float)


def edit(src: Path, dst: Path, line: int, new: str) -> Path:
    """A copy of ``src`` with its 1-based ``line`` replaced."""
    lines = src.read_text(encoding="utf-8").splitlines()
    lines[line - 1] = new
    dst.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return dst


def raises_line(fn, *parts: str) -> str:
    with pytest.raises(IngestError) as info:
        fn()
    message = str(info.value)
    assert "\n" not in message
    for part in parts:
        assert part in message, message
    return message


# --- format choice ---------------------------------------------------------------------


@pytest.mark.parametrize(("path", "fmt"), [(MOTIVE_Q, "motive"), (MOTIVE_E, "motive"),
                                            (VICON_T, "vicon"), (VICON_N, "vicon"),
                                            (TUM, "tum"), (EUROC, "euroc")])
def test_format_by_first_line(path: Path, fmt: str) -> None:
    assert mocap_format(path) == fmt


def test_plain_csv_stays_csv(tmp_path: Path) -> None:
    f = tmp_path / "p.csv"
    f.write_text("t,A.x,A.y,A.z,A.qw,A.qx,A.qy,A.qz\n0,1,2,3,1,0,0,0\n")
    assert mocap_format(f) == "csv"
    raises_line(lambda: mocap_format(f, "motiv"), "unknown format 'motiv'", "docs/formats.md")


# --- OptiTrack Motive ------------------------------------------------------------------


def test_motive_quaternion_rows_by_hand() -> None:
    t = read_motive(MOTIVE_Q)
    meta = t.attrs["metadata"]
    assert meta["format"] == "motive-csv" and meta["format_version"] == "1.24"
    # line 8: frame 80, never acquired (position 0, identity rotation) -> lost
    assert np.isnan(pos(t, "V4Glider", 0)).all()
    # line 14: 86,0.716667,-0.048393,0.012525,-0.007343,0.998723,-1119.850464,1560.915771,
    # 34.504105 (Rotation X Y Z W, Position mm)
    assert t.loc[6, "t"] == pytest.approx(0.716667 - 0.666667, abs=1e-9)
    np.testing.assert_allclose(pos(t, "V4Glider", 6), [-1.119850464, 1.560915771, 0.034504105],
                               rtol=0, atol=1e-12)
    assert same_rotation(quat(t, "V4Glider", 6), [0.998723, -0.048393, 0.012525, -0.007343])
    body = meta["bodies"]["V4Glider"]
    # frames 80..85 recorded without a pose, and the 74 frames 123..196 the excerpt leaves
    # out: its own 120 Hz stamps say they are missing
    assert (body["lost_invalid"], body["lost_missing"], body["lost"]) == (6, 74, 80)
    assert body["lost_runs"] == 2
    assert body["samples"] == 53
    # Capture Start Time 2024-04-22 08.22.47.673 PM (read as UTC) + the first time
    assert meta["absolute_start"] == pytest.approx(1713817367.673 + 0.666667, abs=1e-6)


def _marker_spread(path: Path, rotation) -> float:
    """Largest std (m) of a marker's body-frame position over the frames where all five
    markers and the body are seen (a rigid body: ~0 for the right convention)."""
    from model.rotation import rotation_matrix

    t = read_motive(path)
    raw = np.genfromtxt(path, delimiter=",", skip_header=7)
    scale = 1e-3 if "Millimeters" in path.read_text().splitlines()[0] else 1.0
    ncol = 4 if "Quaternion" in path.read_text().splitlines()[0] else 3
    markers = raw[:, 2 + ncol + 3:2 + ncol + 18].reshape(-1, 5, 3) * scale
    ok = np.isfinite(markers).all(axis=(1, 2)) & np.isfinite(t["V4Glider.qw"].to_numpy())
    q = rotation(t, raw, ok)
    p = t.loc[ok, ["V4Glider.x", "V4Glider.y", "V4Glider.z"]].to_numpy()
    local = np.einsum("nji,nkj->nki", rotation_matrix(q), markers[ok] - p[:, None, :])
    assert ok.sum() >= 20
    return float(np.std(local, axis=0).max())


def test_motive_quaternion_convention_against_markers() -> None:
    def table_q(t, raw, ok):
        return t.loc[ok, ["V4Glider.qw", "V4Glider.qx", "V4Glider.qy", "V4Glider.qz"]].to_numpy()

    def inverse(t, raw, ok):
        q = table_q(t, raw, ok).copy()
        q[:, 1:] *= -1
        return q

    assert _marker_spread(MOTIVE_Q, table_q) < 0.002  # body -> global, scalar last
    assert _marker_spread(MOTIVE_Q, inverse) > 0.01  # the conjugate: 15x the spread


def test_motive_euler_xyz_is_intrinsic_against_markers() -> None:
    def table_q(t, raw, ok):
        return t.loc[ok, ["V4Glider.qw", "V4Glider.qx", "V4Glider.qy", "V4Glider.qz"]].to_numpy()

    def extrinsic(t, raw, ok):  # R = Rz Ry Rx of the same angles: the other reading
        from scipy.spatial.transform import Rotation

        q = Rotation.from_euler("xyz", raw[ok, 2:5], degrees=True).as_quat()
        return q[:, [3, 0, 1, 2]]

    assert _marker_spread(MOTIVE_E, table_q) < 0.005
    assert _marker_spread(MOTIVE_E, extrinsic) > 0.03


def test_motive_euler_row_by_hand() -> None:
    t = read_motive(MOTIVE_E)
    # line 8: 0,0.000000,3.782711,29.442549,0.666630,-1.720502,1.284071,0.546926 (deg, m)
    np.testing.assert_allclose(pos(t, "V4Glider", 0), [-1.720502, 1.284071, 0.546926],
                               rtol=0, atol=1e-12)
    want = quat_from_euler_xyz_intrinsic(*np.deg2rad([[3.782711], [29.442549], [0.666630]]))
    assert same_rotation(quat(t, "V4Glider", 0), want[0])
    assert t.attrs["metadata"]["units_in_file"] == {"position": "Meters", "rotation": "deg"}


def test_motive_occluded_cells_are_lost(tmp_path: Path) -> None:
    lines = MOTIVE_Q.read_text().splitlines()
    cells = lines[19].split(",")  # frame 92
    cells[2:9] = [""] * 7
    f = edit(MOTIVE_Q, tmp_path / "occ.csv", 20, ",".join(cells))
    t = read_motive(f)
    assert np.isnan(t.loc[12, ["V4Glider.x", "V4Glider.qw", "V4Glider.yaw"]].to_numpy(float)).all()
    assert t.attrs["metadata"]["bodies"]["V4Glider"]["lost_invalid"] == 7
    assert np.isfinite(pos(t, "V4Glider", 11)).all()


@pytest.mark.parametrize(("unit", "scale"), [("Meters", 1.0), ("Centimeters", 0.01),
                                              ("Millimeters", 0.001)])
def test_motive_length_units(tmp_path: Path, unit: str, scale: float) -> None:
    first = MOTIVE_Q.read_text().splitlines()[0].replace("Millimeters", unit)
    t = read_motive(edit(MOTIVE_Q, tmp_path / "u.csv", 1, first))
    np.testing.assert_allclose(pos(t, "V4Glider", 6), np.array([-1119.850464, 1560.915771,
                                                                34.504105]) * scale, rtol=1e-12)


def test_motive_bodies_mapping_and_unknown() -> None:
    t = read_motive(MOTIVE_Q, {"G": "V4Glider"})
    assert "G.x" in t and "V4Glider.x" not in t
    raises_line(lambda: read_motive(MOTIVE_Q, {"G": "Glider"}), "no rigid body 'Glider'",
                "V4Glider", "docs/formats.md")


@pytest.mark.parametrize(("line", "new", "parts"), [
    (1, "Format Versio,1.24", ("line 1", "not 'Format Version")),
    (1, "Format Version,1.24,Rotation Type,Quaternion", ("lacks Length Units",)),
    (1, "Format Version,1.24,Rotation Type,Helix,Length Units,Meters",
     ("Rotation Type 'Helix'",)),
    (1, "Format Version,1.24,Rotation Type,XYZ,Length Units,Inches", ("Length Units 'Inches'",)),
    (7, "Frame,Time,X,Y,Z,W,X,Y,Z", ("no 'Time (Seconds)' column",)),
    (14, None, ("line 14, column 4", "'oops'")),  # None: line 14, its 4th cell 'oops'
    (14, "86,0.716667,-0.048393,0.012525", ("line 14: 4 fields, the header has 24",)),
])
def test_motive_bad_header_one_line(tmp_path: Path, line: int, new: str | None, parts) -> None:
    if new is None:
        cells = MOTIVE_Q.read_text().splitlines()[line - 1].split(",")
        cells[3] = "oops"
        new = ",".join(cells)
    f = edit(MOTIVE_Q, tmp_path / "bad.csv", line, new)
    raises_line(lambda: read_motive(f), str(f), "docs/formats.md", *parts)


# --- Vicon -------------------------------------------------------------------------------


def test_vicon_tracker_objects_helical() -> None:
    t = read_vicon(VICON_T)
    s = np.sqrt(0.5)
    # line 6: Box RX RY RZ = 0, 0, pi/2 rad (helical: 90 deg about z), T = 1000, 2000, 500 mm
    np.testing.assert_allclose(pos(t, "Box", 0), [1.0, 2.0, 0.5], atol=1e-12)
    assert same_rotation(quat(t, "Box", 0), [s, 0, 0, s])
    # Arm: 120 deg about (1, 1, 1)/sqrt(3): the quaternion [1/2, 1/2, 1/2, 1/2]
    assert same_rotation(quat(t, "Arm", 0), [0.5, 0.5, 0.5, 0.5])
    np.testing.assert_allclose(t["t"], [0, 0.01, 0.02, 0.03, 0.04], atol=1e-12)
    # line 8: Box cells empty -> lost
    assert np.isnan(pos(t, "Box", 2)).all() and np.isfinite(pos(t, "Arm", 2)).all()
    assert t.attrs["metadata"]["bodies"]["Box"]["lost"] == 1


def test_vicon_nexus_segments_deg_and_short_names() -> None:
    t = read_vicon(VICON_N)
    assert t.attrs["metadata"]["section"] == "Segments"
    np.testing.assert_allclose(t["t"], [0, 0.005, 0.01, 0.015], atol=1e-12)
    np.testing.assert_allclose(pos(t, "Root", 0), [0.1, 0.2, 0.3], atol=1e-12)
    half = np.deg2rad(90.5) / 2
    assert same_rotation(quat(t, "Root", 1), [np.cos(half), 0, 0, np.sin(half)])
    t2 = read_vicon(VICON_N, {"R": "Subject01:Root"})
    assert "R.x" in t2


def test_vicon_euler_xyz(tmp_path: Path) -> None:
    ang = [float(a) for a in np.deg2rad([20.0, -35.0, 110.0])]
    f = tmp_path / "e.csv"
    f.write_text("Objects\n50\n,,B,,,,,\nFrame,Sub Frame,RX,RY,RZ,TX,TY,TZ\n"
                 ",,rad,rad,rad,m,m,m\n" + "".join(
                     f"{k},0,{ang[0]!r},{ang[1]!r},{ang[2]!r},1,2,{k}\n" for k in range(3)))
    t = read_mocap(f, {}, fmt="vicon_euler_xyz")
    want = quat_from_euler_xyz_intrinsic(*[[a] for a in ang])[0]
    assert same_rotation(quat(t, "B", 0), want)
    np.testing.assert_allclose(pos(t, "B", 2), [1, 2, 2])
    assert not same_rotation(quat(read_vicon(f), "B", 0), want, tol=1e-3)  # helical differs


@pytest.mark.parametrize(("line", "new", "parts"), [
    (1, "Object", ("line 1", "not a section name")),
    (2, "fast", ("line 2", "frame rate")),
    (4, "Frame,SubFrame,RX,RY,RZ,TX,TY,TZ,RX,RY,RZ,TX,TY,TZ", ("line 4", "Frame,Sub Frame")),
    (5, ",,rad,rad,rad,in,in,in,rad,rad,rad,mm,mm,mm", ("line 5, column 6", "'in'")),
    (7, "2,0,0,0,x,1001,2000,500,1,1,1,1,1,1", ("line 7, column 5", "'x'")),
])
def test_vicon_bad_header_one_line(tmp_path: Path, line: int, new: str, parts) -> None:
    f = edit(VICON_T, tmp_path / "bad.csv", line, new)
    raises_line(lambda: read_vicon(f), str(f), "docs/formats.md", *parts)


def test_vicon_no_objects(tmp_path: Path) -> None:
    f = tmp_path / "traj.csv"
    f.write_text("Trajectories\n100\n,,M1,,\nFrame,Sub Frame,X,Y,Z\n,,mm,mm,mm\n1,0,1,2,3\n")
    raises_line(lambda: read_vicon(f), "no section holds rigid objects", "Trajectories")


# --- TUM ---------------------------------------------------------------------------------


def test_tum_rows_by_hand() -> None:
    t = read_tum(TUM, {"cam": ""})
    # line 4: 1311868163.8697 -0.1357 -1.4217 1.4764 0.6453 -0.5498 0.3363 -0.4101
    np.testing.assert_allclose(pos(t, "cam", 0), [-0.1357, -1.4217, 1.4764], atol=0)
    assert same_rotation(quat(t, "cam", 0), [-0.4101, 0.6453, -0.5498, 0.3363])
    assert np.linalg.norm(quat(t, "cam", 0)) == pytest.approx(1.0, abs=1e-12)
    # line 5: 1311868163.8731 -> t = 0.0034 s
    assert t.loc[1, "t"] == pytest.approx(0.0034, abs=1e-6)
    assert t.attrs["metadata"]["absolute_start"] == 1311868163.8697
    assert len(t) == 40


def test_tum_nan_line_lost_and_errors(tmp_path: Path) -> None:
    f = edit(TUM, tmp_path / "n.txt", 6, "1311868163.8764 nan nan nan nan nan nan nan")
    t = read_tum(f)
    assert np.isnan(pos(t, "body", 2)).all()
    assert t.attrs["metadata"]["bodies"]["body"]["lost"] == 1
    bad = edit(TUM, tmp_path / "b.txt", 7, "1311868163.8797 -0.1358 -1.4220 1.4764 0.6455 x 0.3 1")
    raises_line(lambda: read_tum(bad), "line 7, column 6", "'x'", "docs/formats.md")
    short = edit(TUM, tmp_path / "s.txt", 7, "1311868163.8797 -0.1358 -1.4220 1.4764 0.6455")
    raises_line(lambda: read_tum(short), "line 7: 5 values, expected 8")
    raises_line(lambda: read_tum(TUM, {"a": "", "b": ""}), "holds one body")


# --- EuRoC -------------------------------------------------------------------------------


def test_euroc_rows_by_hand() -> None:
    t = read_euroc(EUROC)
    meta = t.attrs["metadata"]
    # line 2: 1403715524907143168,0.515356,1.996773,0.971104,0.161996,0.789985,-0.205376,
    # 0.554528 (q_RS_w first)
    assert meta["absolute_start_ns"] == 1403715524907143168
    np.testing.assert_allclose(pos(t, "body", 0), [0.515356, 1.996773, 0.971104], atol=0)
    assert same_rotation(quat(t, "body", 0), [0.161996, 0.789985, -0.205376, 0.554528])
    # line 3: 1403715524912143104 -> 4999936 ns later, exact
    assert t.loc[1, "t"] == 4999936 / 1e9
    assert len(t) == 40


def test_euroc_errors(tmp_path: Path) -> None:
    lines = EUROC.read_text().splitlines()
    header = lines[0].replace("q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []",
                              "q_RS_x [], q_RS_y [], q_RS_z [], q_RS_w []")
    f = edit(EUROC, tmp_path / "o.csv", 1, header)
    raises_line(lambda: read_euroc(f), "line 1", "q_w, q_x, q_y, q_z", "docs/formats.md")
    f = edit(EUROC, tmp_path / "t.csv", 2, lines[1] + ",")
    raises_line(lambda: read_euroc(f), "line 2: trailing comma")
    f = edit(EUROC, tmp_path / "s.csv", 2, ",".join(lines[1].split(",")[:7]))
    raises_line(lambda: read_euroc(f), "line 2: 7 values")
    f = edit(EUROC, tmp_path / "x.csv", 5, lines[4].replace("0.515", "0.5x5", 1))
    raises_line(lambda: read_euroc(f), "line 5, column 2")


# --- the manifest's format key -----------------------------------------------------------


def _campaign(run, manifest: Path):
    return SimpleNamespace(run=lambda name: run, manifest=manifest)


def test_run_format_key_selects_the_reader(tmp_path: Path) -> None:
    copy = tmp_path / "gt.dat.csv"
    copy.write_text(TUM.read_text().replace(" ", ","))  # not TUM any more: by key below
    run = SimpleNamespace(name="r", kind="hydrostatic", files=(VICON_N,), bodies={"R": "Root"},
                          time_source="header", csv=None, format="vicon_euler_xyz",
                          frozen_repeats=None)
    result = ingest_run(_campaign(run, tmp_path / "campaign.toml"), "r", "mocap")
    assert result.parameters["format"] == "vicon_euler_xyz"
    assert "Euler XYZ" in result.metadata["bodies"]["R"]["rotation_source"]
    run.format = "vicon2"
    with pytest.raises(ManifestError, match=r"runs\.r\.format: unknown format 'vicon2'"):
        ingest_run(_campaign(run, tmp_path / "campaign.toml"), "r", "mocap")


# --- empty, truncated and binary files ----------------------------------------------------


def _cut(src: Path, dst: Path, n_bytes: int) -> Path:
    dst.write_bytes(src.read_bytes()[:n_bytes])
    return dst


@pytest.mark.parametrize(("reader", "src", "header_lines", "section"), [
    (read_motive, MOTIVE_Q, 7, "OptiTrack Motive CSV"),
    (read_vicon, VICON_T, 5, "Vicon CSV"),
    (read_tum, TUM, 3, "TUM trajectory text"),
    (read_euroc, EUROC, 1, "EuRoC ground-truth CSV"),
])
def test_hostile_files_one_line(tmp_path: Path, reader, src: Path, header_lines: int,
                                section: str) -> None:
    empty = tmp_path / f"empty{src.suffix}"
    empty.write_bytes(b"")
    raises_line(lambda: reader(empty), str(empty), f'"{section}"')
    binary = tmp_path / f"bin{src.suffix}"
    binary.write_bytes(b"\x00\xff\xfe\x01" * 64)
    raises_line(lambda: reader(binary), str(binary), f'"{section}"')
    lines = src.read_bytes().splitlines(keepends=True)
    head_only = tmp_path / f"head{src.suffix}"
    head_only.write_bytes(b"".join(lines[:header_lines]))
    raises_line(lambda: reader(head_only), str(head_only), f'"{section}"')
    # cut in the middle of the third data line
    cut_at = sum(len(x) for x in lines[:header_lines + 2]) + len(lines[header_lines + 2]) // 2
    cut = _cut(src, tmp_path / f"cut{src.suffix}", cut_at)
    msg = raises_line(lambda: reader(cut), str(cut), f'"{section}"')
    assert f"line {header_lines + 3}" in msg
    raises_line(lambda: reader(tmp_path / f"missing{src.suffix}"), "file not found")


def test_held_policy_for_exports() -> None:
    """The real Motive take ends on 9 held copies of its last pose: dropped as held by
    default (an export), kept with frozen_repeats = "keep"."""
    dropped = read_motive(MOTIVE_Q).attrs["metadata"]["bodies"]["V4Glider"]
    assert (dropped["valid"], dropped["lost_invalid"], dropped["held"]) == (38, 6, 9)
    kept = read_motive(MOTIVE_Q, frozen="keep").attrs["metadata"]["bodies"]["V4Glider"]
    assert (kept["valid"], kept["lost_invalid"], kept["held"]) == (47, 6, 0)
    assert kept["frozen_repeats"]["policy"] == "keep"
    tum = read_mocap(TUM, {"cam": ""}, frozen={"cam": "keep"}).attrs["metadata"]
    assert tum["bodies"]["cam"]["frozen_repeats"]["reason"] == "frozen_repeats.cam"
