"""The tilt of the tracking frame from a held segment (the run simulation's step 2)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from model.rotation import rotation_matrix
from pipeline.core.errors import CompareError
from pipeline.core.frames import E3, rotation_between
from pipeline.core.posetable import quaternions


def static_tilt(table: pd.DataFrame, bodies: Sequence[str], window: tuple[float, float],
                equilibrium: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
    """The tilt R_tilt of the tracking frame from a static segment at a known equilibrium.

    At equilibrium a body's model attitude is ``R_eq = Rz(.) R_level`` with known roll and
    pitch; the NED down axis seen in the tracking frame is ``g^t = R_b^t R_level^T e3`` for
    each body and sample. R_tilt is the minimal rotation taking e3 to the mean ``g^t``.

    Args:
        table: measured pose table (tracking frame).
        bodies: the bodies to use.
        window: (start, end) of the static segment, s in the table's time base.
        equilibrium: body -> equilibrium quaternion in the model frame (its yaw is ignored);
            default level (roll = pitch = 0) for every body.
    """
    t = table["t"].to_numpy(dtype=float)
    sel = (t >= window[0]) & (t <= window[1])
    if sel.sum() < 2:
        raise CompareError(None,
                           f"static segment {window[0]:.3f}..{window[1]:.3f} s holds "
                           f"{int(sel.sum())} samples; need at least 2")
    downs = []
    for body in bodies:
        r = rotation_matrix(quaternions(table, body)[sel])
        level = np.eye(3) if equilibrium is None or body not in equilibrium else (
            rotation_matrix(np.asarray(equilibrium[body], dtype=float)))
        # down axis of {n} in the body frame at equilibrium: R_eq^T e3 (yaw-invariant)
        down_b = level.T @ E3
        downs.append(r @ down_b)
    g = np.mean(np.concatenate(downs), axis=0)
    return rotation_between(E3, g)

