"""Broken bags through the CLI: one error line naming the file, exit 2, nothing written."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.core.io import read_table
from pipeline.ingest.bag_write import PoseStream, write_bag

VICON_BAG = Path(__file__).resolve().parent.parent / "data" / "vicon_transformstamped.bag"
VICON = "/vicon/t265_tracker/t265_tracker"


def one_error_line(capsys, argv: list[str], out: Path, path: Path, message: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {path}: "), lines[0]
    assert message in lines[0], lines[0]
    assert not out.exists()
    assert not out.with_name(out.name + ".provenance.json").exists()


def small_bag(tmp_path: Path, kind: str) -> Path:
    n = 300
    s = PoseStream("/p", 10**18 + np.arange(n) * 4_000_000, np.zeros((n, 3)),
                   np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))  # fmt: skip
    return write_bag(tmp_path / ("b.bag" if kind == "ros1" else "b"), kind, [s])


def test_ingest_vicon(tmp_path: Path) -> None:
    out = tmp_path / "mocap.parquet"
    argv = ["ingest", "mocap", str(VICON_BAG), "--body", f"V={VICON}", "--out", str(out)]
    assert main(argv) == 0
    df = read_table(out)
    assert df.shape == (57, 11)
    assert df.attrs["metadata"]["absolute_start_ns"] == 1594684035573823800


def test_empty_bag(tmp_path: Path, capsys) -> None:
    bag = tmp_path / "empty.bag"
    bag.write_bytes(b"")
    out = tmp_path / "o.parquet"
    argv = ["ingest", "mocap", str(bag), "--body", "A=/p", "--out", str(out)]
    one_error_line(capsys, argv, out, bag, "the file is empty")


@pytest.mark.parametrize("kind", ["ros1", "mcap", "sqlite3"])
def test_truncated_bag(tmp_path: Path, capsys, kind: str) -> None:
    bag = small_bag(tmp_path, kind)
    target = bag if kind == "ros1" else next(p for p in bag.iterdir() if p.name != "metadata.yaml")
    raw = target.read_bytes()
    target.write_bytes(raw[: len(raw) // 2])
    out = tmp_path / "o.parquet"
    argv = ["ingest", "mocap", str(bag), "--body", "A=/p", "--out", str(out)]
    one_error_line(capsys, argv, out, bag, "corrupt or truncated bag")


def test_corrupt_lz4_chunk(tmp_path: Path, capsys) -> None:
    n = 300
    s = PoseStream("/p", 10**18 + np.arange(n) * 4_000_000, np.random.default_rng(1).normal(
        size=(n, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))  # fmt: skip
    bag = write_bag(tmp_path / "z.bag", "ros1", [s], compression="lz4")
    raw = bytearray(bag.read_bytes())
    mid = len(raw) // 2
    raw[mid : mid + 64] = bytes(64)
    bag.write_bytes(bytes(raw))
    out = tmp_path / "o.parquet"
    argv = ["ingest", "mocap", str(bag), "--body", "A=/p", "--out", str(out)]
    one_error_line(capsys, argv, out, bag, "corrupt")


def test_no_such_topic(tmp_path: Path, capsys) -> None:
    bag = tmp_path / "v.bag"
    shutil.copy(VICON_BAG, bag)
    out = tmp_path / "o.csv"
    argv = ["ingest", "mocap", str(bag), "--body", "A=/vicon/a", "--out", str(out)]
    one_error_line(capsys, argv, out, bag,
                   "no topic /vicon/a in the bag; topics it has: /camera/accel/sample")  # fmt: skip


def test_wrong_type(tmp_path: Path, capsys) -> None:
    out = tmp_path / "o.parquet"
    argv = ["ingest", "mocap", str(VICON_BAG), "--body", "A=/camera/gyro/sample", "--out",
            str(out)]  # fmt: skip
    one_error_line(capsys, argv, out, VICON_BAG, "has type sensor_msgs/msg/Imu, not a pose type")


def test_bad_thread_cap(tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = small_bag(tmp_path, "sqlite3")
    monkeypatch.setenv("RECONFLAB_THREADS", "zero")
    out = tmp_path / "o.parquet"
    argv = ["ingest", "mocap", str(bag), "--body", "A=/p", "--out", str(out)]
    one_error_line(capsys, argv, out, Path("RECONFLAB_THREADS"), "must be a whole number >= 1")
