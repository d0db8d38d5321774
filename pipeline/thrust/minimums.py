"""Warnings for thrust fits with too little behind them: plateaus, tare samples, rows.

Stated minimums (:data:`MIN_DOF`, :data:`MIN_TARE_SAMPLES`, :data:`MIN_PLATEAU_SHARE`):

- **Points: at least parameters + 4** (6 for K_L, K_Q; 7 with the offset; per curve when
  forward and reverse are fitted apart), i.e. dof = points - parameters >= 4. The
  covariance is scaled by chi2 / dof and the intervals use Student's t with dof: at dof = 4
  t(0.975) is 2.78 (1.42 times the normal 1.96) and chi2 / dof has a relative standard
  deviation sqrt(2 / dof) = 71 %; at dof = 2 they are 4.30 and 100 %, at dof = 1 12.7 and
  141 %: the intervals are then nearly uninformative, the outlier test has no power, and
  an R^2 near 1 says only that a smooth curve passes near a few increasing points.
- **Tare: at least 20 raw samples.** The tare is the plain mean of its samples and shifts
  every plateau alike; its standard error is not measured from its own samples but carried
  over from a plateau's noise (se_p sqrt(N_p / N_t)). Below 20 samples one spike or a step
  transient left in the segment moves the tare by more than a twentieth of its size, and
  the sample's own scatter would pin its standard deviation only within
  1 / sqrt(2 (N - 1)) = 16 % at N = 20 (50 % at N = 3).
- **Rows: at least half of the log inside plateaus.** A staircase log spends most of its
  time on its levels; when most rows fall in no plateau, the command jitters beyond the
  PWM tolerance (a measured rpm, a noisy servo signal) or holds too briefly, and the fit
  rests on the few plateaus that happened to be found.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.thrust.fit import TARE_LABEL, Calibration
from pipeline.thrust.plateaus import PlateauSet, TareReference

MIN_DOF = 4  #: points - parameters below which a curve's fit is warned about
MIN_TARE_SAMPLES = 20  #: raw samples below which the tare is warned about
MIN_PLATEAU_SHARE = 0.5  #: share of the rows inside plateaus below which the log is warned about


@dataclass(frozen=True)
class Minimums:
    """What the fit rests on, against the stated minimums.

    Attributes:
        curves: curve -> (points fitted, the tare's observation not counted; parameters;
            dof).
        tare_samples: raw samples of the tare (None: no tare).
        tare_se_n: the tare's standard error, N (None: no tare).
        rows: rows of the log (None: a table of points).
        plateau_rows: rows inside the plateaus found (None: a table of points).
        warnings: one sentence per minimum not met.
    """

    curves: dict[str, tuple[int, int, int]]
    tare_samples: int | None
    tare_se_n: float | None
    rows: int | None
    plateau_rows: int | None
    warnings: tuple[str, ...]

    def as_dict(self) -> dict[str, object]:
        """The document's ``minimums`` block."""
        return {"curves": {k: {"points": v[0], "parameters": v[1], "dof": v[2],
                               "min_points": v[1] + MIN_DOF} for k, v in self.curves.items()},
                "min_dof": MIN_DOF, "tare_samples": self.tare_samples,
                "tare_se_n": self.tare_se_n, "min_tare_samples": MIN_TARE_SAMPLES,
                "rows": self.rows, "plateau_rows": self.plateau_rows,
                "min_plateau_share": MIN_PLATEAU_SHARE}


def plateau_rows(plateaus: PlateauSet) -> int:
    """Rows of the constant-command runs the plateaus were found in (before trimming)."""
    fs = plateaus.sample_rate_hz
    return int(sum(round((p.t_stop - p.t_step) * fs) + 1 for p in plateaus.plateaus))


def check_minimums(cal: Calibration, tare: TareReference | None = None,
                   rows: int | None = None, in_plateaus: int | None = None,
                   what: str = "plateau") -> Minimums:
    """Compare the calibration with the stated minimums (see the module docstring).

    Args:
        cal: the calibration.
        tare: its zero reference (None: no tare, e.g. a table of points).
        rows: rows of the log; ``in_plateaus``: rows inside its plateaus (None: a table).
        what: what a fitted point is called in the warnings (``"plateau"``, ``"point"``).
    """
    curves: dict[str, tuple[int, int, int]] = {}
    warnings: list[str] = []
    sides = [cal.forward] + ([cal.reverse] if cal.reverse is not None else [])
    for side in sides:
        fit = side.quadratic
        fitted = sum(1 for lab in side.points.labels if lab != TARE_LABEL)
        params = len(fit.names)
        curves[side.side] = (fitted, params, fit.dof)
        if fit.dof < MIN_DOF:
            where = "" if side.side == "both" else f" ({side.side} curve)"
            tare_pt = " and the tare" if fitted < len(side.points) else ""
            warnings.append(
                f"only {fitted} {what}s{tare_pt} fitted{where} for {params} parameters "
                f"({', '.join(fit.names)}): dof = {fit.dof}, below the minimum of {MIN_DOF} "
                f"(at least {params + MIN_DOF} points); the intervals and R^2 = {fit.r2:.4f} "
                f"rest on too few {what}s to show a good fit: record more levels")
    samples = se = None
    if tare is not None:
        samples, se = tare.samples, tare.se_n
        if samples < MIN_TARE_SAMPLES:
            warnings.append(
                f"the tare is the mean of only {samples} sample(s) ({tare.t_start:.3f}-"
                f"{tare.t_end:.3f} s, se {se:.3g} N), below the minimum of "
                f"{MIN_TARE_SAMPLES}: it shifts every plateau alike; record a longer "
                f"no-thrust segment (or set tare_s)")
    if rows and in_plateaus is not None and in_plateaus < MIN_PLATEAU_SHARE * rows:
        n = len([p for p in sides[0].points.labels if p != TARE_LABEL])
        warnings.append(
            f"only {in_plateaus} of the {rows} rows ({100.0 * in_plateaus / rows:.0f} %) lie "
            f"in the plateaus found (fewer than {100 * MIN_PLATEAU_SHARE:.0f} %; {n} "
            f"fitted): the command jitters beyond the PWM tolerance or holds too briefly; "
            f"check --pwm-tolerance-us and --min-dwell-s")
    return Minimums(curves=curves, tare_samples=samples, tare_se_n=se, rows=rows,
                    plateau_rows=in_plateaus, warnings=tuple(warnings))
