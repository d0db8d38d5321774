"""Knobs of the demo-campaign generator: sizes, rates, artifact levels and truth ranges.

:class:`SynthConfig` is the full lab week (the default); :meth:`SynthConfig.small` is a
reduced campaign with the same structure for fast tests. Ranges are ``(low, high)`` and
are drawn uniformly per run from the seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from model.params import G_STANDARD
from pipeline.core.errors import PipelineError


class SynthError(PipelineError):
    """The generator cannot build a campaign with these settings or at this place."""


Range = tuple[float, float]


@dataclass(frozen=True)
class SynthConfig:
    """Settings of one generated campaign (SI units; angles in degrees where named _deg).

    Attributes:
        start_utc: ISO date-time of the first recording (the lab week's clock), UTC.
        hydrostatic_runs: number of free-decay runs (paper: 5).
        hydrostatic_duration_s: length of each free-decay recording, s.
        hold_s: time the system is held still before the release, s.
        release_offset_deg: |A's roll - equilibrium| at release, deg (sign alternates).
        hydrodynamic_duration_s: length of each hydrodynamic recording, s.
        rest_s: time at rest before the thruster step, s.
        step_pwm: PWM of the thruster step, us.
        step_length_s: how long the step is held before returning to neutral, s.
        mocap_rate_hz: motion-capture rate (paper: 250 Hz).
        pwm_rate_hz: rate of the recorded PWM commands, Hz.
        sim_rate_hz: output rate asked from the model; cubic splines (split at the input
            steps) interpolate it to mocap_rate_hz.
        sim_rtol: relative tolerance of the truth integration.
        sim_atol: absolute tolerance of the truth integration.
        marker_noise_m: position noise of a tracked body, m (1 sigma, per axis).
        marker_noise_deg: attitude noise of a tracked body, deg (1 sigma, per axis).
        dropouts: number of lost-tracking intervals per bag (min, max).
        dropout_s: length of one lost-tracking interval, s.
        frozen: number of frozen-repeat intervals per bag (min, max).
        frozen_samples: samples of one frozen-repeat interval.
        latency_s: record-time minus header-stamp latency range, s.
        thrust_tare_s: no-thrust segment at the start of a load-cell log, s.
        thrust_dwell_s: how long each PWM step is held (paper: 30 s).
        thrust_step_us: PWM step of the staircase, us.
        thrust_max_pwm: top of the staircase, us (paper: 1700).
        thrust_min_pwm: bottom of the reverse staircase, us.
        loadcell_rate_hz: load-cell sample rate (paper: 200 Hz).
        loadcell_bits: ADC resolution over the rating, bits.
        loadcell_rating_kg: each cell's rated capacity (paper: 18 kg).
        loadcell_noise_counts: white noise of each cell, counts (1 sigma).
        loadcell_noise_rel: thrust-proportional (turbulence) noise, fraction of the cell's share.
        thrust_lag_s: first-order time constant of the thrust after a PWM step, s.
        plateau_spread: relative 1-sigma change of the thrust from one plateau to the next.
        damping_linear_factor: truth/model factor range of the linear damping.
        damping_quadratic_factor: truth/model factor range of the quadratic damping.
        misalignment_deg: |thruster yaw/pitch misalignment|, deg.
        frame_yaw_deg: |yaw| of the hydrodynamic tracking-frame offset, deg.
        frame_tilt_deg: |roll|, |pitch| of the tracking-frame offset, deg.
        frame_shift_m: |translation| per axis of the tracking-frame offset, m.
        thrust_curve_spread: relative spread of each vehicle's true K_L, K_Q around Table IV.
        reverse_ratio: truth reverse/forward coefficient ratio range (n < 0).
    """

    start_utc: str = "2016-04-12T09:30:00+00:00"
    hydrostatic_runs: int = 5
    hydrostatic_duration_s: float = 42.0
    hold_s: Range = (2.5, 5.0)
    release_offset_deg: Range = (10.0, 35.0)
    hydrodynamic_duration_s: float = 20.0
    rest_s: Range = (2.5, 4.5)
    step_pwm: float = 1550.0
    step_length_s: float = 8.0
    mocap_rate_hz: float = 250.0
    pwm_rate_hz: float = 50.0
    sim_rate_hz: float = 25.0
    sim_rtol: float = 1e-9
    sim_atol: float = 1e-11
    marker_noise_m: float = 0.0005
    marker_noise_deg: float = 0.1
    dropouts: tuple[int, int] = (2, 4)
    dropout_s: Range = (0.02, 0.15)
    frozen: tuple[int, int] = (1, 3)
    frozen_samples: tuple[int, int] = (4, 25)
    latency_s: Range = (0.0008, 0.004)
    thrust_tare_s: float = 20.0
    thrust_dwell_s: float = 30.0
    thrust_step_us: float = 20.0
    thrust_max_pwm: float = 1700.0
    thrust_min_pwm: float = 1300.0
    loadcell_rate_hz: float = 200.0
    loadcell_bits: int = 12
    loadcell_rating_kg: float = 18.0
    loadcell_noise_counts: float = 4.0
    loadcell_noise_rel: float = 0.04
    thrust_lag_s: float = 0.15
    plateau_spread: float = 0.03
    damping_linear_factor: Range = (0.65, 0.85)
    damping_quadratic_factor: Range = (1.2, 1.5)
    misalignment_deg: Range = (0.5, 2.0)
    frame_yaw_deg: Range = (4.0, 12.0)
    frame_tilt_deg: Range = (0.3, 1.5)
    frame_shift_m: Range = (0.05, 0.6)
    thrust_curve_spread: float = 0.04
    reverse_ratio: Range = (0.72, 0.85)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, tuple):
                if len(value) != 2 or not value[0] <= value[1]:
                    raise SynthError("config", f"{f.name} must be (low, high), got {value}")
                values: tuple[float, ...] = value
            elif isinstance(value, (int, float)):
                values = (value,)
            else:
                continue
            if not all(math.isfinite(v) and v >= 0 for v in values):
                raise SynthError("config", f"{f.name} must be finite and >= 0, got {value}")
        if self.hydrostatic_runs < 1:
            raise SynthError("config", "hydrostatic_runs must be at least 1")
        if self.hold_s[1] + 5.0 > self.hydrostatic_duration_s:
            raise SynthError(
                "config",
                f"hydrostatic_duration_s ({self.hydrostatic_duration_s}) must exceed the "
                f"longest hold ({self.hold_s[1]} s) by at least 5 s",
            )
        if self.rest_s[1] + self.step_length_s > self.hydrodynamic_duration_s:
            raise SynthError(
                "config",
                f"rest ({self.rest_s[1]} s) + step ({self.step_length_s} s) must fit in "
                f"hydrodynamic_duration_s ({self.hydrodynamic_duration_s})",
            )
        for name in ("mocap_rate_hz", "pwm_rate_hz", "sim_rate_hz", "loadcell_rate_hz",
                     "thrust_dwell_s", "thrust_step_us", "loadcell_rating_kg"):
            if getattr(self, name) <= 0:
                raise SynthError("config", f"{name} must be > 0, got {getattr(self, name)}")
        if not self.thrust_min_pwm < 1500.0 < self.thrust_max_pwm:
            raise SynthError("config", "thrust_min_pwm < 1500 < thrust_max_pwm is required")
        if not 8 <= self.loadcell_bits <= 24:
            raise SynthError("config", f"loadcell_bits must be 8..24, got {self.loadcell_bits}")

    @classmethod
    def small(cls) -> SynthConfig:
        """A reduced campaign with the full structure (every run kind and artifact), for tests."""
        return cls(
            hydrostatic_runs=2,
            hydrostatic_duration_s=14.0,
            hold_s=(1.0, 1.5),
            hydrodynamic_duration_s=9.0,
            rest_s=(1.0, 1.5),
            step_length_s=5.0,
            thrust_tare_s=2.0,
            thrust_dwell_s=2.0,
            thrust_step_us=50.0,
            thrust_min_pwm=1400.0,
        )

    @property
    def loadcell_scale_n(self) -> float:
        """N per ADC count: rating * g / 2**bits."""
        return float(self.loadcell_rating_kg * G_STANDARD / 2**self.loadcell_bits)
