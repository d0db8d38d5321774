"""The one summary line of ingest and filter on stderr, and quiet mode (make -s, --quiet)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.commands.quiet import make_silent


@pytest.mark.parametrize(("flags", "silent"), [
    ("s", True), ("s -j2 --jobserver-auth=3,4", True), ("ks -j2", True), ("sk", True),
    ("", False), (" -j2 --jobserver-auth=3,4", False), ("k -j2", False),
    (" -- DEMO_SEED=1", False), ("--no-print-directory", False), ("n", False),
    ("DEMO_SEED=s", False),
])
def test_make_silent(flags: str, silent: bool) -> None:
    assert make_silent({"MAKEFLAGS": flags}) is silent


def write_csv(path: Path) -> None:
    """100 Hz, body A: rows 200..209 hold the pose of row 199, rows 50..51 are blank."""
    t = np.arange(400) * 0.01
    x = 0.2 * t
    x[200:210] = x[199]
    rows = ["t,A.x,A.y,A.z,A.qw,A.qx,A.qy,A.qz"]
    for i, (ti, xi) in enumerate(zip(t, x, strict=True)):
        rows.append(f"{ti:.2f},,,,,,," if i in (50, 51) else f"{ti:.2f},{float(xi)!r},0,0,1,0,0,0")
    path.write_text("\n".join(rows) + "\n")


@pytest.mark.parametrize(("env", "option", "printed"), [
    (None, [], True), ("s -j2", [], False), (None, ["--quiet"], False), ("k -j2", [], True),
])
def test_ingest_and_filter_lines(tmp_path: Path, capsys, monkeypatch, env: str | None,
                                 option: list[str], printed: bool) -> None:
    if env is None:
        monkeypatch.delenv("MAKEFLAGS", raising=False)
    else:
        monkeypatch.setenv("MAKEFLAGS", env)
    src, raw, out = tmp_path / "a.csv", tmp_path / "a.parquet", tmp_path / "f.parquet"
    write_csv(src)
    assert main(["ingest", "mocap", str(src), "--body", "A=A", "--out", str(raw),
                 *option]) == 0
    ingest = capsys.readouterr().err
    assert main(["filter", str(raw), "--out", str(out), *option]) == 0
    filt = capsys.readouterr().err
    if not printed:
        assert ingest == filt == ""
        return
    # the two blank rows are no sample of A (the pose table's rows are the bodies'
    # samples): 398 rows, and they are the 2 samples its own stamps say are missing
    assert ingest == f"ingest {raw}: 398 rows; A 100 Hz, lost 2, held 10, gaps 2\n"
    assert filt == (f"filter {out}: 400 rows at 100 Hz (grid: the stream's nominal rate); A "
                    "100 Hz, lost 2, held 10, gaps 0 split / 2 bridged, 1 segment\n")


def test_frozen_repeats_option(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.delenv("MAKEFLAGS", raising=False)
    src, raw = tmp_path / "a.csv", tmp_path / "a.parquet"
    write_csv(src)
    assert main(["ingest", "mocap", str(src), "--body", "A=A", "--frozen-repeats", "A=keep",
                 "--out", str(raw)]) == 0
    assert "A 100 Hz, lost 2, held 0, repeats kept 10, gaps 1" in capsys.readouterr().err
    assert main(["ingest", "mocap", str(src), "--body", "A=A", "--frozen-repeats", "hold",
                 "--out", str(tmp_path / "b.parquet")]) == 2
    assert capsys.readouterr().err == (f"error: {src}: --frozen-repeats 'hold': use one of "
                                       "drop, keep (or NAME=POLICY)\n")
