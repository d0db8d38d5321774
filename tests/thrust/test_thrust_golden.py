"""Golden files of the thrust-fit JSON on fixed inputs (deterministic output).

The comparison leaves out the provenance record (timestamps, git revision) and the
input path; numbers compare to 1e-9 relative. Regenerate after an intended change with
``RECONFLAB_UPDATE_GOLDEN=1 pytest tests/thrust/test_thrust_golden.py`` and review the diff.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from thrust_data import GOLDEN

from pipeline.core.io import Provenance, write_table
from pipeline.filter.filtering import butter_lowpass, moving_mean

UPDATE = os.environ.get("RECONFLAB_UPDATE_GOLDEN") == "1"
VOLATILE = ("provenance", "source")


def _stable(doc: dict[str, Any], drop: tuple[str, ...] = ()) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k not in VOLATILE + drop}


def _compare(got: Any, want: Any, where: str = "$") -> None:
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(want), where
        for k in want:
            _compare(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _compare(g, w, f"{where}[{i}]")
    elif isinstance(want, float) and not isinstance(want, bool):
        assert isinstance(got, (int, float)), where
        assert math.isclose(got, want, rel_tol=1e-9, abs_tol=1e-12), f"{where}: {got} != {want}"
    else:
        assert got == want, f"{where}: {got!r} != {want!r}"


def _check(name: str, doc: dict[str, Any]) -> None:
    path = GOLDEN / name
    if UPDATE:
        path.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    want = json.loads(path.read_text())
    _compare(doc, want)


def test_golden_t200_table_fit(cli, t200_16v: Path, tmp_path: Path) -> None:
    out = tmp_path / "fit.json"
    status, err = cli("thrust", t200_16v, "--out", out, "--separate-reverse",
                      "--deadband", "auto")
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["deadband_range"] == [1472.0, 1528.0]
    _check("t200_16V_separate_reverse_auto_deadband.json", _stable(doc))


def _filtered_table(path: Path) -> None:
    """A fixed filtered load-cell table: a 1500..1700 staircase of 15 s steps with seeded
    noise, filtered with the paper's filter, and its filter report in the metadata."""
    fs = 200.0
    rng = np.random.default_rng(20261214)
    levels = np.array([1500.0, 1540.0, 1580.0, 1620.0, 1660.0, 1700.0, 1660.0, 1620.0])
    pwm = np.repeat(levels, int(15 * fs))
    n = pwm - 1500.0
    force = 0.03 * n + 2.5e-4 * np.abs(n) * n + 0.2 + rng.normal(0, 1.0, pwm.size)
    thrust = moving_mean(butter_lowpass(force, fs, 2.0, 6), 500)
    table = pd.DataFrame({"t": np.arange(pwm.size) / fs, "pwm": pwm, "cell_1": thrust,
                          "thrust": thrust})
    meta = {"neutral_pwm": 1500.0, "rating_kg": 18.0, "resolution_n": 0.05,
            "filter": {"parameters": {"cutoff_hz": 2.0, "order": 6, "mean_window": 500}}}
    write_table(path, table, Provenance("filter", (), {}), meta)


def test_golden_filtered_table_fit(cli, tmp_path: Path) -> None:
    table = tmp_path / "loadcell_filtered.parquet"
    _filtered_table(table)
    out = tmp_path / "fit.json"
    status, err = cli("thrust", table, "--out", out, "--vehicle", "standard")
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["input_kind"] == "filtered"
    assert [h["pwm"] for h in doc["hysteresis"]] == [1620.0, 1660.0]
    assert doc["K_L"] == pytest.approx(0.03, rel=0.1)
    # the parquet's own bytes carry a provenance timestamp, so its hash is volatile
    _check("filtered_table_fit.json", _stable(doc, ("source_sha256",)))
