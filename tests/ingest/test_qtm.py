"""QTM 6DOF TSV exports: layout, rotation conventions, lost frames, strict header errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from model.rotation import quat_from_matrix, quat_from_rpy, rotation_matrix
from pipeline.core.errors import IngestError
from pipeline.ingest.qtm import quat_from_euler_xyz_intrinsic, read_qtm

HEADER = [
    "NO_OF_FRAMES\t{n}",
    "NO_OF_CAMERAS\t6",
    "NO_OF_BODIES\t{nb}",
    "FREQUENCY\t{fs}",
    "NO_OF_ANALOG\t0",
    "ANALOG_FREQUENCY\t0",
    "DESCRIPTION\t--",
    "TIME_STAMP\t2024-03-05, 10:20:30\t1234.5",
    "DATA_INCLUDED\t6D",
    "BODY_NAMES\t{names}",
]
BLOCK = ["X", "Y", "Z", "Roll", "Pitch", "Yaw", "Residual", *[f"Rot[{i}]" for i in range(9)]]


def euler_xyz_from_quat(q: np.ndarray) -> np.ndarray:
    """Qualisys-standard angles (R = Rx Ry Rz) of quaternions, rad."""
    r = rotation_matrix(q)
    pitch = np.arcsin(np.clip(r[:, 0, 2], -1, 1))
    roll = np.arctan2(-r[:, 1, 2], r[:, 2, 2])
    yaw = np.arctan2(-r[:, 0, 1], r[:, 0, 0])
    return np.column_stack([roll, pitch, yaw])


def poses(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    pos = np.column_stack([1000 * np.sin(t), 500 * t, 200 + 10 * np.cos(3 * t)])
    pos += 0.01 * rng.standard_normal(pos.shape)
    q = quat_from_rpy(1.2 * np.sin(t), 0.6 * np.sin(0.7 * t), 2.5 * np.cos(0.3 * t))
    return pos, q


def write_tsv(path: Path, bodies: dict[str, tuple[np.ndarray, np.ndarray]], fs: float = 100.0,
              block: list[str] = BLOCK, prefix_all: bool = False, lost: dict | None = None,
              header: list[str] | None = None) -> None:
    n = len(next(iter(bodies.values()))[0])
    names = list(bodies)
    lines = [h.format(n=n, nb=len(names), fs=f"{fs:g}", names="\t".join(names))
             for h in (header or HEADER)]
    cols = ["Frame", "Time"]
    for name in names:
        cols += [f"{name} {c}" if (prefix_all or c == "X") else c for c in block]
    lines.append("\t".join(cols) + "\t")
    per_body = {}
    for name, (pos, q) in bodies.items():
        r = rotation_matrix(q)
        rot = r.transpose(0, 2, 1).reshape(n, 9)  # column-major, as QTM writes it
        eul = np.rad2deg(euler_xyz_from_quat(q))
        vals = {"X": pos[:, 0], "Y": pos[:, 1], "Z": pos[:, 2], "Roll": eul[:, 0],
                "Pitch": eul[:, 1], "Yaw": eul[:, 2], "Residual": np.full(n, 1.5)}
        vals.update({f"Rot[{i}]": rot[:, i] for i in range(9)})
        per_body[name] = vals
    for k in range(n):
        row = [str(k + 1), f"{k / fs:.5f}"]
        for name in names:
            kind = (lost or {}).get(name, {}).get(k)
            for c in block:
                if kind == "nan":
                    row.append("NaN")
                elif kind == "zero":
                    row.append("0.00000")
                else:
                    row.append(f"{per_body[name][c][k]:.6f}")
        lines.append("\t".join(row) + "\t")
    path.write_text("\n".join(lines) + "\n")


def assert_same_rotation(qa: np.ndarray, qb: np.ndarray, atol: float) -> None:
    dots = np.abs(np.einsum("ij,ij->i", qa, qb))
    np.testing.assert_allclose(dots, 1.0, atol=atol)


def test_real_export_row_is_column_major():
    """One row of a real QTM export (shiplab/dt_cv, M510A-IRR-EKFPID-020019_6D.tsv, frame 1):
    its Roll/Pitch/Yaw and Rot[0..8] agree only when Rot is read column by column."""
    roll, pitch, yaw = np.deg2rad([-0.65630, 0.09391, 0.05772])
    rot = np.array([1.00000, 0.00099, -0.00165, -0.00101, 0.99993, -0.01145, 0.00164,
                    0.01145, 0.99993])
    q_euler = quat_from_euler_xyz_intrinsic(np.array([roll]), np.array([pitch]),
                                            np.array([yaw]))
    col_major = quat_from_matrix(rot.reshape(1, 3, 3).transpose(0, 2, 1))
    row_major = quat_from_matrix(rot.reshape(1, 3, 3))
    assert abs(np.dot(q_euler[0], col_major[0])) > 1 - 1e-9
    assert abs(np.dot(q_euler[0], row_major[0])) < 1 - 1e-5


def test_rotation_helpers_round_trip():
    _, q = poses(500)
    assert_same_rotation(quat_from_matrix(rotation_matrix(q)), q, 1e-12)
    eul = euler_xyz_from_quat(q)
    assert_same_rotation(quat_from_euler_xyz_intrinsic(*eul.T), q, 1e-12)


@pytest.mark.parametrize("rotation", ["auto", "matrix", "euler"])
def test_two_bodies_read_back(tmp_path, rotation):
    pa, qa = poses(400, 1)
    pb, qb = poses(400, 2)
    f = tmp_path / "run.tsv"
    write_tsv(f, {"Module A": (pa, qa), "B": (pb, qb)})
    table = read_qtm(f, {"A": "Module A", "B": "B"}, rotation=rotation)
    assert list(table.columns[:11]) == ["t", "A.x", "A.y", "A.z", "A.qw", "A.qx", "A.qy",
                                        "A.qz", "A.roll", "A.pitch", "A.yaw"]
    np.testing.assert_allclose(table["t"], np.arange(400) / 100.0, atol=1e-9)
    np.testing.assert_allclose(table[["A.x", "A.y", "A.z"]], pa / 1000.0, atol=1e-9)
    np.testing.assert_allclose(table[["B.x", "B.y", "B.z"]], pb / 1000.0, atol=1e-9)
    tol = 1e-9 if rotation == "euler" else 1e-10
    assert_same_rotation(table[["A.qw", "A.qx", "A.qy", "A.qz"]].to_numpy(), qa, tol)
    assert_same_rotation(table[["B.qw", "B.qx", "B.qy", "B.qz"]].to_numpy(), qb, tol)
    qo = table[["A.qw", "A.qx", "A.qy", "A.qz"]].to_numpy()
    assert np.all(np.einsum("ij,ij->i", qo[1:], qo[:-1]) > 0)  # sign-continuous
    meta = table.attrs["metadata"]
    assert meta["frequency_hz"] == 100.0 and meta["frames"] == 400
    assert meta["time_stamp"] == "2024-03-05T10:20:30"
    assert meta["absolute_start"] == pytest.approx(1709634030.0)
    assert meta["bodies"]["A"]["qtm_body"] == "Module A"
    assert meta["bodies"]["A"]["residual_mm"]["mean"] == pytest.approx(1.5)


def test_euler_only_and_prefixed_columns(tmp_path):
    pa, qa = poses(200)
    f = tmp_path / "e.tsv"
    write_tsv(f, {"A": (pa, qa)}, block=["X", "Y", "Z", "Roll", "Pitch", "Yaw", "Residual"],
              prefix_all=True)
    table = read_qtm(f)
    assert_same_rotation(table[["A.qw", "A.qx", "A.qy", "A.qz"]].to_numpy(), qa, 1e-9)
    assert "Roll, Pitch, Yaw" in table.attrs["metadata"]["bodies"]["A"]["rotation_source"]


def test_lost_frames_nan_and_zeros_and_frozen(tmp_path):
    pa, qa = poses(300)
    pa[150:160] = pa[149]
    qa[150:160] = qa[149]
    f = tmp_path / "lost.tsv"
    write_tsv(f, {"A": (pa, qa)}, lost={"A": {10: "nan", 11: "nan", 50: "zero"}})
    table = read_qtm(f)
    assert table.loc[[10, 11, 50], "A.x"].isna().all()
    assert table.loc[150:159, "A.x"].isna().all() and table["A.x"].notna().sum() == 300 - 13
    assert table.loc[149, "A.x"] == pytest.approx(pa[149, 0] / 1000)  # the measured original
    counts = table.attrs["metadata"]["bodies"]["A"]
    assert (counts["lost"], counts["held"]) == (3, 10)  # held rows: not a lost track
    assert counts["frozen_repeats"] == {"policy": "drop", "reason": "default for qtm",
                                        "min_repeats": 3, "found": 10, "dropped_as_held": 10,
                                        "kept": 0}
    assert counts["rate_hz"] == pytest.approx(100.0)
    kept = read_qtm(f, frozen="keep", frozen_where="runs.X.frozen_repeats")
    info = kept.attrs["metadata"]["bodies"]["A"]
    assert (info["lost"], info["held"], info["frozen_repeats"]["kept"]) == (3, 0, 10)
    assert info["frozen_repeats"]["reason"] == "runs.X.frozen_repeats"
    assert kept.loc[150:159, "A.x"].to_numpy() == pytest.approx(pa[149, 0] / 1000)


def test_frame_column_only_uses_frequency(tmp_path):
    pa, qa = poses(50)
    f = tmp_path / "frames.tsv"
    write_tsv(f, {"A": (pa, qa)}, fs=250.0)
    text = f.read_text().splitlines()
    out = []
    for i, line in enumerate(text):
        parts = line.split("\t")
        out.append("\t".join(parts[:1] + parts[2:]) if i >= 10 else line)
    f.write_text("\n".join(out) + "\n")
    table = read_qtm(f)
    np.testing.assert_allclose(table["t"], np.arange(50) / 250.0, atol=1e-12)


# --- bad input -------------------------------------------------------------------------


def test_malformed_header_names_the_line(tmp_path):
    pa, qa = poses(10)
    f = tmp_path / "bad.tsv"
    header = list(HEADER)
    header[3] = "FREQUENCY\tfast"
    write_tsv(f, {"A": (pa, qa)}, header=header)
    with pytest.raises(IngestError, match="malformed header at line 4: FREQUENCY must be a "
                                          "number, got 'fast'"):
        read_qtm(f)
    header = list(HEADER)
    header[5] = "analog frequency 0"
    write_tsv(f, {"A": (pa, qa)}, header=header)
    with pytest.raises(IngestError, match=r"malformed header at line 6 \('analog frequency 0'\)"):
        read_qtm(f)


def test_missing_keys_and_wrong_kind(tmp_path):
    pa, qa = poses(10)
    f = tmp_path / "k.tsv"
    write_tsv(f, {"A": (pa, qa)}, header=[h for h in HEADER if not h.startswith("FREQ")])
    with pytest.raises(IngestError, match="header lacks FREQUENCY"):
        read_qtm(f)
    write_tsv(f, {"A": (pa, qa)}, header=[h.replace("\t6D", "\t3D") for h in HEADER])
    with pytest.raises(IngestError, match="DATA_INCLUDED is '3D', not 6D"):
        read_qtm(f)
    write_tsv(f, {"A": (pa, qa)}, header=[h.replace("{nb}", "2") for h in HEADER])
    with pytest.raises(IngestError, match="line 10: BODY_NAMES lists 1 bodies but NO_OF_BODIES is 2"):
        read_qtm(f)


def test_unknown_body_lists_body_names(tmp_path):
    pa, qa = poses(10)
    f = tmp_path / "u.tsv"
    write_tsv(f, {"A": (pa, qa), "B": (pa, qa)})
    with pytest.raises(IngestError, match=r"no body 'C' in BODY_NAMES \(A, B\)"):
        read_qtm(f, {"X": "C"})


def test_non_numeric_data_names_the_line(tmp_path):
    pa, qa = poses(10)
    f = tmp_path / "nn.tsv"
    write_tsv(f, {"A": (pa, qa)})
    lines = f.read_text().splitlines()
    parts = lines[14].split("\t")
    parts[3] = "abc"
    lines[14] = "\t".join(parts)
    f.write_text("\n".join(lines) + "\n")
    with pytest.raises(IngestError, match=r"non-numeric value 'abc' on line 15 \(column 4\)"):
        read_qtm(f)


def test_empty_and_all_lost(tmp_path):
    f = tmp_path / "empty.tsv"
    f.write_text("")
    with pytest.raises(IngestError, match="empty file"):
        read_qtm(f)
    pa, qa = poses(5)
    write_tsv(f, {"A": (pa, qa)}, lost={"A": {k: "nan" for k in range(5)}})
    with pytest.raises(IngestError, match="no valid 6DOF frames"):
        read_qtm(f)
    write_tsv(f, {"A": (pa, qa)})
    f.write_text("\n".join(f.read_text().splitlines()[:11]) + "\n")
    with pytest.raises(IngestError, match="no data lines"):
        read_qtm(f)


def test_windows_line_endings_and_bom(tmp_path):
    pa, qa = poses(60)
    f = tmp_path / "crlf.tsv"
    write_tsv(f, {"A": (pa, qa)})
    f.write_bytes(b"\xef\xbb\xbf" + f.read_text().replace("\n", "\r\n").encode())
    table = read_qtm(f)
    assert len(table) == 60
    np.testing.assert_allclose(table[["A.x", "A.y", "A.z"]], pa / 1000.0, atol=1e-9)
