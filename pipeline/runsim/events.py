"""Finding the release of a free decay and the onset of a thrust step in a measured run.

A free decay starts when the held modules are let go: the angular rate leaves the static
noise floor. The first *sustained* departure (above ``median + k * 1.4826 MAD`` of the first
``floor_s`` seconds, for at least ``sustain_s``) locates it coarsely; it is refined backwards
by fitting a hinge ``a(t) = c + alpha (t - t0)_+ + beta (t - t0)_+^2`` to the rate around the
crossing (just after a release the restoring moment gives a constant angular acceleration, so
the rate ramps from zero; the zero-phase low-pass keeps a ramp's zero crossing in place).
A thrust step's onset is the PWM table's first change; without a PWM table, the motion onset
(linear speed instead of angular rate, same procedure). A manifest value overrides the
detection; the detection still runs and a disagreement becomes a warning.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy import signal

from pipeline.core.errors import CompareError
from pipeline.core.posetable import body_velocities, positions, quaternions
from pipeline.runsim.document import Fields

MAD_TO_STD = 1.4826


@dataclass(frozen=True)
class EventSettings:
    """Settings of the release / onset detection.

    Attributes:
        floor_s: length of the run's start assumed static, used for the noise floor, s.
        k_sigma: threshold = floor median + k_sigma * robust std of the floor.
        min_rate_rad_s: lower bound of the angular-rate threshold, rad/s.
        min_speed_m_s: lower bound of the linear-speed threshold, m/s.
        sustain_s: how long the activity must stay above the threshold, s.
        refine_before_s: hinge fit window before the crossing, s.
        refine_after_s: hinge fit window after the crossing, s.
        smooth_hz: low-pass (zero-phase Butterworth, order 4) applied to the pose before
            differentiating, Hz, so that raw as well as filtered tables can be searched.
        pwm_step_us: smallest PWM change taken as a command step, us.
        manifest_tolerance_s: a manifest time further than this from the detection is
            reported as a warning, s.
    """

    floor_s: float = 1.0
    k_sigma: float = 8.0
    min_rate_rad_s: float = 0.005
    min_speed_m_s: float = 0.001
    sustain_s: float = 0.25
    refine_before_s: float = 0.5
    refine_after_s: float = 0.3
    smooth_hz: float = 5.0
    pwm_step_us: float = 5.0
    manifest_tolerance_s: float = 0.3

    def __post_init__(self) -> None:
        for name in ("floor_s", "k_sigma", "min_rate_rad_s", "min_speed_m_s", "sustain_s",
                     "refine_before_s", "refine_after_s", "smooth_hz", "pwm_step_us",
                     "manifest_tolerance_s"):
            if not getattr(self, name) > 0:
                raise CompareError(None, f"{name} must be positive, got "
                                         f"{getattr(self, name)}", key=name)


@dataclass(frozen=True)
class EventReport:
    """Where sim t = 0 is in the run's time base, and how it was found.

    Attributes:
        event: ``"release"`` (free decay) or ``"onset"`` (thrust step).
        t_event: the time used, s from the run's start.
        method: how ``t_event`` was obtained (text for the report).
        from_manifest: True when the manifest's value was used.
        detected: the detected time, s (None when detection was not possible).
        manifest: the manifest's value, s, or None.
        signal: the activity signal the detection used.
        threshold: its threshold (rad/s, m/s or us).
        warnings: disagreements between manifest and data.
    """

    event: str
    t_event: float
    method: str
    from_manifest: bool
    detected: float | None
    manifest: float | None
    signal: str
    threshold: float | None
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def to_document(self) -> dict[str, Any]:
        """The comparison JSON's ``time_alignment`` block (and run_simulation's ``event``)."""
        return {"event": self.event, "t_event": self.t_event, "method": self.method,
                "from_manifest": self.from_manifest, "detected": self.detected,
                "manifest": self.manifest, "signal": self.signal,
                "threshold": self.threshold, "warnings": list(self.warnings)}

    @classmethod
    def from_fields(cls, f: Fields) -> EventReport:
        return cls(event=f.text("event"), t_event=f.num("t_event"), method=f.text("method"),
                   from_manifest=f.flag("from_manifest"), detected=f.opt_num("detected"),
                   manifest=f.opt_num("manifest"), signal=f.text("signal"),
                   threshold=f.opt_num("threshold"), warnings=f.texts("warnings"))

    @classmethod
    def from_document(cls, doc: Any, path: str | None = None) -> EventReport:
        """Read the block; a CompareError naming ``path`` and the field if malformed."""
        return cls.from_fields(Fields(doc, path, "event"))


def activity(table: pd.DataFrame, bodies: Sequence[str], kind: str,
             smooth_hz: float | None = 5.0) -> np.ndarray:
    """Per-sample activity: the largest angular rate |omega| (rad/s, ``kind="rate"``) or
    linear speed |p_dot| (m/s, ``kind="speed"``) over the bodies, from the pose low-passed
    at ``smooth_hz`` (None: as given)."""
    t = table["t"].to_numpy(dtype=float)
    fs = 1.0 / float(np.median(np.diff(t)))
    out = np.zeros(len(t))
    for body in bodies:
        p, q = positions(table, body), quaternions(table, body)
        if smooth_hz is not None and smooth_hz < 0.45 * fs and len(t) > 30:
            sos = signal.butter(4, smooth_hz, fs=fs, output="sos")
            p = signal.sosfiltfilt(sos, p, axis=0)
            q = signal.sosfiltfilt(sos, q, axis=0)
            q /= np.linalg.norm(q, axis=1, keepdims=True)
        if kind == "rate":
            a = np.linalg.norm(body_velocities(t, p, q)[:, 3:], axis=1)
        else:
            a = np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
        out = np.maximum(out, a)
    return out


def _threshold(a: np.ndarray, t: np.ndarray, floor_end: float, settings: EventSettings,
               minimum: float) -> tuple[float, float]:
    floor = a[t <= floor_end]
    if len(floor) < 5:
        floor = a[: max(5, len(a) // 20)]
    med = float(np.median(floor))
    mad = float(np.median(np.abs(floor - med)))
    return med, max(med + settings.k_sigma * MAD_TO_STD * mad, med + minimum)


def _sustained_crossings(a: np.ndarray, threshold: float, n_sustain: int) -> np.ndarray:
    """Indices i where a[i : i + n_sustain] are all above threshold and a[i - 1] is not."""
    above = a > threshold
    if n_sustain <= 1:
        runs = above
    else:
        c = np.concatenate([[0], np.cumsum(above)])
        n = len(a) - n_sustain + 1
        runs = np.zeros(len(a), bool)
        if n > 0:
            runs[:n] = (c[n_sustain:n_sustain + n] - c[:n]) == n_sustain
    starts = runs & ~np.concatenate([[False], above[:-1]])
    return np.flatnonzero(starts)


def _hinge_refine(t: np.ndarray, a: np.ndarray, i_cross: int, settings: EventSettings) -> float:
    """Least-squares t0 of ``c + alpha (t - t0)_+ + beta (t - t0)_+^2`` near the crossing."""
    lo = int(np.searchsorted(t, t[i_cross] - settings.refine_before_s))
    hi = int(np.searchsorted(t, t[i_cross] + settings.refine_after_s)) + 1
    ts, ys = t[lo:hi], a[lo:hi]
    cands = np.arange(lo, i_cross + 1)
    if len(ts) < 4 or len(cands) < 1:
        return float(t[i_cross])
    sse = np.empty(len(cands))
    for k, i0 in enumerate(cands):
        h = np.maximum(ts - t[i0], 0.0)
        x = np.column_stack([np.ones_like(ts), h, h * h])
        coef, *_ = np.linalg.lstsq(x, ys, rcond=None)
        r = ys - x @ coef
        sse[k] = r @ r
    k = int(np.argmin(sse))
    t0 = float(t[cands[k]])
    if 0 < k < len(cands) - 1:  # parabolic refinement between samples
        y0, y1, y2 = sse[k - 1], sse[k], sse[k + 1]
        den = y0 - 2 * y1 + y2
        if den > 0:
            dt = float(t[cands[k + 1]] - t[cands[k]])
            t0 += 0.5 * (y0 - y2) / den * dt
    return t0


@dataclass(frozen=True)
class _Detection:
    t: float
    threshold: float
    crossings: np.ndarray


def detect_motion(table: pd.DataFrame, bodies: Sequence[str], kind: str,
                  settings: EventSettings, floor_end: float | None = None) -> _Detection:
    """The first sustained departure of the activity from the static noise floor, refined.

    Raises:
        CompareError: when the activity never leaves the floor (a run with no motion).
    """
    t = table["t"].to_numpy(dtype=float)
    if len(t) < 10:
        raise CompareError(None, f"only {len(t)} samples; a run needs a record to compare")
    a = activity(table, bodies, kind, settings.smooth_hz)
    fe = t[0] + settings.floor_s if floor_end is None else floor_end
    minimum = settings.min_rate_rad_s if kind == "rate" else settings.min_speed_m_s
    _, thr = _threshold(a, t, fe, settings, minimum)
    dt = float(np.median(np.diff(t)))
    n_sustain = max(1, round(settings.sustain_s / dt))
    cross = _sustained_crossings(a, thr, n_sustain)
    cross = cross[t[cross] > fe] if len(cross) else cross
    if len(cross) == 0:
        unit = "rad/s" if kind == "rate" else "m/s"
        label = "angular rate" if kind == "rate" else "speed"
        raise CompareError(None, f"no motion found: the {label} never stays above "
                                  f"{thr:.3g} {unit} for {settings.sustain_s:g} s after the "
                                  f"first {fe - t[0]:.2f} s; a run with no motion cannot "
                                  "be compared (check the file and the run's kind)")
    return _Detection(_hinge_refine(t, a, int(cross[0]), settings), thr, cross)


def detect_pwm_onset(pwm: pd.DataFrame, settings: EventSettings) -> tuple[float, float]:
    """Time of the first PWM command change (s) and the step size (us, largest channel)."""
    chans = [c for c in pwm.columns if c != "t"]
    if "t" not in pwm or not chans or len(pwm) < 2:
        raise CompareError(None, "a PWM table needs a t column and one column per thruster")
    t = pwm["t"].to_numpy(dtype=float)
    v = pwm[chans].to_numpy(dtype=float)
    dev = np.nanmax(np.abs(v - v[0]), axis=1)
    idx = np.flatnonzero(dev > settings.pwm_step_us)
    if len(idx) == 0:
        raise CompareError(None, f"the PWM commands never change by more than "
                                  f"{settings.pwm_step_us:g} us: no thrust step to compare")
    return float(t[idx[0]]), float(np.nanmax(np.abs(v[idx[0]] - v[0])))


def find_event(table: pd.DataFrame, bodies: Sequence[str], event: str,
               manifest_time: float | None, pwm_onset: tuple[float, float] | None = None,
               settings: EventSettings | None = None) -> EventReport:
    """Locate sim t = 0 for a run (``event`` = ``"release"`` or ``"onset"``).

    Detection: release -> angular-rate departure; onset -> the PWM table's first step
    (``pwm_onset``: :func:`detect_pwm_onset`, s and us), or the linear-speed departure
    without a PWM table. A manifest value overrides; it is checked
    against the data and a disagreement (strong motion long before it, or nothing happening
    at it) becomes a warning.

    When the manifest gives the time and the detection finds no motion (a robot already
    moving when the log starts, a stream too slow or too still), the manifest's time is used
    and the failed cross-check is a warning, not an error.

    Raises:
        CompareError: no motion at all in a run without a manifest time, or a PWM table
        that never steps.
    """
    s = settings or EventSettings()
    if event not in ("release", "onset"):
        raise CompareError(None, f"unknown event {event!r}; use 'release' or 'onset'")
    key = "release_time_s" if event == "release" else "onset_time_s"
    t = table["t"].to_numpy(dtype=float)
    if manifest_time is not None and not t[0] <= manifest_time <= t[-1]:
        raise CompareError(None, f"the manifest's {key} = {manifest_time:g} s lies outside "
                                 f"the record ({t[0]:.3f}..{t[-1]:.3f} s); fix {key}", key=key)
    kind = "rate" if event == "release" else "speed"
    floor_end = None
    if manifest_time is not None and manifest_time < t[0] + s.floor_s + s.sustain_s:
        floor_end = t[0] + 0.8 * (manifest_time - t[0])
    if event == "onset" and pwm_onset is not None:
        motion = None
    elif manifest_time is not None:
        try:
            motion = detect_motion(table, bodies, kind, s, floor_end)
        except CompareError as err:  # the manifest's time stands; the cross-check is a note
            return EventReport(event, float(manifest_time), f"manifest {key} (the "
                               "detection found nothing to cross-check it)", True, None,
                               float(manifest_time), "manifest", None,
                               (f"the manifest's {key} = {manifest_time:g} s was used as "
                                f"given; the detection could not check it ({err.message})",))
    else:
        motion = detect_motion(table, bodies, kind, s, floor_end)
    if event == "onset" and pwm_onset is not None:
        detected, step = pwm_onset
        signal, thr = "pwm", s.pwm_step_us
        how = f"first PWM command step ({step:.0f} us) in the PWM table"
    else:
        assert motion is not None
        detected, thr = motion.t, motion.threshold
        signal = "angular_rate" if kind == "rate" else "linear_speed"
        unit = "rad/s" if kind == "rate" else "m/s"
        how = (f"first sustained {signal.replace('_', ' ')} above {thr:.3g} {unit} "
               "(static floor + 8 robust sigma), refined backwards by a hinge fit")
    warnings: list[str] = []
    if manifest_time is None:
        return EventReport(event, detected, f"detected: {how}", False, detected, None,
                           signal, thr)
    tol = s.manifest_tolerance_s
    if detected < manifest_time - tol:
        warnings.append(
            f"manifest {key} = {manifest_time:g} s looks wrong: strong motion already from "
            f"{detected:.3f} s ({manifest_time - detected:.2f} s before it); check {key}")
    elif detected > manifest_time + tol:
        warnings.append(
            f"manifest {key} = {manifest_time:g} s looks wrong: nothing happens at it, the "
            f"{'motion' if signal != 'pwm' else 'PWM step'} starts at {detected:.3f} s "
            f"({detected - manifest_time:.2f} s later); check {key}")
    return EventReport(event, float(manifest_time), f"manifest {key} (detected: {how})", True,
                       detected, float(manifest_time), signal, thr, tuple(warnings))


def static_window(t_start: float, t_event: float, guard_s: float = 0.15,
                  max_s: float = 5.0, min_s: float = 0.2) -> tuple[float, float] | None:
    """The held, static segment before the event: ``[t_event - max_s, t_event - guard_s]``
    clipped to the record, or None when shorter than ``min_s`` (s)."""
    lo = max(t_start, t_event - max_s)
    hi = t_event - guard_s
    return (lo, hi) if hi - lo >= min_s else None
