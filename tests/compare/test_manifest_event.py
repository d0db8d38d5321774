"""A manifest release/onset time stands when the detection cannot cross-check it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.core.errors import CompareError
from pipeline.runsim.events import find_event


def _moving_from_the_start(speed_m_s: float = 0.4) -> pd.DataFrame:
    rng = np.random.default_rng(0)
    t = np.arange(0, 30, 0.04)
    cols = {"t": t, "A.x": speed_m_s * t + rng.normal(0, 1e-3, t.size),
            "A.y": rng.normal(0, 1e-3, t.size), "A.z": np.zeros(t.size),
            "A.qw": np.ones(t.size), "A.qx": np.zeros(t.size), "A.qy": np.zeros(t.size),
            "A.qz": np.zeros(t.size)}
    for a in ("roll", "pitch", "yaw"):
        cols[f"A.{a}"] = np.zeros(t.size)
    return pd.DataFrame(cols)


def test_without_a_manifest_time_no_departure_is_an_error():
    with pytest.raises(CompareError):
        find_event(_moving_from_the_start(), ["A"], "onset", None)


def test_a_manifest_time_is_used_and_the_failed_check_is_a_warning():
    ev = find_event(_moving_from_the_start(), ["A"], "onset", 4.0)
    assert ev.t_event == 4.0 and ev.from_manifest and ev.detected is None
    assert len(ev.warnings) == 1 and "onset_time_s = 4 s was used as given" in ev.warnings[0]


def test_a_manifest_time_outside_the_record_stays_an_error():
    with pytest.raises(CompareError, match="onset_time_s"):
        find_event(_moving_from_the_start(), ["A"], "onset", 99.0)
