"""What each simulation of a sweep yields: channels at the measured times, MSEs, physics.

A :class:`RunTarget` is one run set up for its sweep: the :class:`SweepPlan` whose output
times are the compared measured samples (``t - t_event``, the run's time base), the
measured poses there in the model frame (mapped by the comparison's applied transform, as
compare does) and what the run's primary MSE averages. :func:`evaluate` turns simulated
states into the channels (``BODY.x|y|z`` m, ``BODY.roll|pitch|yaw`` rad), the per-channel
MSE against the measurement (angles wrapped, as compare), the primary MSE and the physical
outputs: per decay channel the period (s), log decrement and equilibrium (rad) of a free
decay; the final position (m) and heading (rad) of each body after a thrust step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.compare.decay import decay_metrics
from pipeline.core.posetable import EULER_AXES, POSITION_AXES, wrap_angle
from pipeline.core.stages import HYDROSTATIC
from pipeline.uncertainty.batch import SweepPlan, poses

DECAY_OUTPUTS = ("period_s", "log_decrement", "equilibrium")
DECAY_SAMPLES = 1000  # the decay fit sees at most this many samples (evenly decimated)


@dataclass(frozen=True)
class RunTarget:
    """One run's sweep set-up.

    Attributes:
        run: run name. kind: ``hydrostatic`` / ``hydrodynamic``. bodies: compared bodies.
        plan: the shared simulation set-up; ``plan.t_out`` are the compared samples, s.
        measured: (C, K) measured channels in the model frame at ``plan.t_out``.
        primary: the channels whose MSEs the primary MSE averages.
        primary_unit: ``rad^2`` or ``m^2``.
        decay: the free-decay channels (hydrostatic runs).
    """

    run: str
    kind: str
    bodies: tuple[str, ...]
    plan: SweepPlan
    measured: np.ndarray
    primary: tuple[str, ...]
    primary_unit: str
    decay: tuple[str, ...] = ()

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(f"{b}.{a}" for b in self.bodies for a in (*POSITION_AXES, *EULER_AXES))

    def output_names(self) -> tuple[str, ...]:
        """The scalar outputs of each simulation: ``mse.primary``, ``mse.CHANNEL`` and the
        physical outputs (``CHANNEL.period_s``, ..., ``BODY.final_x``, ...)."""
        names = ["mse.primary", *(f"mse.{c}" for c in self.channels)]
        if self.kind == HYDROSTATIC:
            names += [f"{c}.{q}" for c in self.decay for q in DECAY_OUTPUTS]
        else:
            names += [f"{b}.final_{a}" for b in self.bodies for a in ("x", "y", "yaw")]
        return tuple(names)


def channel_series(target: RunTarget, states: np.ndarray) -> np.ndarray:
    """(S, C, K) simulated channels of states (S, K, 13 N)."""
    p = poses(target.plan, states)
    rows = []
    for b in target.bodies:
        pos, rpy = p[f"{b}.pos"], p[f"{b}.rpy"]
        rows += [pos[:, :, i] for i in range(3)] + [rpy[:, :, i] for i in range(3)]
    return np.stack(rows, axis=1)


def _mse(target: RunTarget, series: np.ndarray) -> np.ndarray:
    """(S, C) channel MSEs against the measurement (angle differences wrapped)."""
    e = target.measured[None] - series
    angle = np.array([c.rsplit(".", 1)[1] in EULER_AXES for c in target.channels])
    e[:, angle] = wrap_angle(e[:, angle])
    mse: np.ndarray = np.mean(e * e, axis=2)
    return mse


def _decay(t: np.ndarray, x: np.ndarray) -> list[float]:
    """Period (s), log decrement and equilibrium (rad) of a free decay (compare's
    decay_metrics on the series decimated to at most DECAY_SAMPLES samples)."""
    step = max(1, -(-len(t) // DECAY_SAMPLES))
    m = decay_metrics(t[::step], np.unwrap(x)[::step])
    values = (m.get(q) for q in DECAY_OUTPUTS)
    return [np.nan if v is None else float(v) for v in values]


def evaluate(target: RunTarget, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(scalar outputs (S, len(output_names)), channel series (S, C, K)) of a batch."""
    series = channel_series(target, states)
    mse = _mse(target, series)
    chans = target.channels
    prim = np.mean(mse[:, [chans.index(c) for c in target.primary]], axis=1)
    cols: list[np.ndarray] = [prim[:, None], mse]
    t = target.plan.t_out
    if target.kind == HYDROSTATIC:
        phys = np.array([[v for c in target.decay for v in _decay(t, s[chans.index(c)])]
                         for s in series]).reshape(len(series), -1)
    else:
        idx = [chans.index(f"{b}.{a}") for b in target.bodies for a in ("x", "y", "yaw")]
        phys = series[:, idx, -1]
    cols.append(phys)
    return np.concatenate(cols, axis=1), series


def band_rows(n_rows: int, step: int) -> np.ndarray:
    """The rows of a SALib Sobol design (first-order only, ``step = groups + 2``) that are
    independent draws from the distributions: its A and B matrices."""
    idx = np.arange(n_rows)
    return np.flatnonzero((idx % step == 0) | (idx % step == step - 1))


def channel_names(bodies: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"{b}.{a}" for b in bodies for a in (*POSITION_AXES, *EULER_AXES))
