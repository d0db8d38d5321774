"""The checks of a thrust fit that looks fine and may not be: outlying plateaus (kept or
excluded as the manifest says), a systematic up/down difference, and the stated minimums
of plateaus, tare samples and rows (:mod:`outliers`, :mod:`updown`, :mod:`minimums`).

``[fit] outliers = "keep"`` (default): a flagged plateau stays in the fit and is flagged
on the page and in the document. ``"exclude"``: the fit is redone once without the
plateaus the test flagged on the first fit (not iterated: a second pass would test a
curve already cut to suit the data), and the document and page name each excluded
plateau with its z and the threshold.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.core.errors import ThrustFitError
from pipeline.core.manifest import OUTLIER_ACTIONS
from pipeline.thrust.fit import Calibration
from pipeline.thrust.minimums import Minimums, check_minimums, plateau_rows
from pipeline.thrust.outliers import OutlierTest, PlateauResidual, TotalSd, outlier_test
from pipeline.thrust.plateaus import PlateauSet, TareReference
from pipeline.thrust.points import ThrustPoints
from pipeline.thrust.updown import UpDown, updown_difference


@dataclass(frozen=True)
class Review:
    """The checks of one calibration.

    Attributes:
        action: ``"keep"`` or ``"exclude"`` (the manifest's ``fit.outliers``).
        test: the outlier test of the first fit (None: a table of points, not tested).
        excluded: the flagged plateaus left out of the final fit (the largest |z| of each).
        updown: the systematic up/down difference (None: fewer than 2 levels both ways).
        minimums: the stated minimums against the final fit.
        warnings: one sentence each, for the document's ``warnings`` and the page.
    """

    action: str
    test: OutlierTest | None
    excluded: tuple[PlateauResidual, ...]
    updown: UpDown | None
    minimums: Minimums
    warnings: tuple[str, ...]

    def document(self) -> dict[str, Any]:
        """The document's ``outliers``, ``updown``, ``minimums`` and ``warnings`` keys."""
        outliers = None
        if self.test is not None:
            t = self.test
            outliers = {
                "action": self.action, "alpha": t.alpha, "reference": t.reference,
                "sd_source": t.sd_source, "method": t.method(),
                "thresholds": t.thresholds,
                "scatter": {k: {"form": form, "tau2": tau2}
                            for k, (form, tau2) in t.scatter.items()},
                "flagged": list(t.flagged),
                "excluded": [_row(p, t) for p in self.excluded],
                "plateaus": [_row(p, t) for p in t.plateaus],
            }
        return {"outliers": outliers,
                "updown": None if self.updown is None else self.updown.as_dict(),
                "minimums": self.minimums.as_dict(), "warnings": list(self.warnings)}


def _row(p: PlateauResidual, test: OutlierTest) -> dict[str, Any]:
    return {"index": p.index, "curve": p.curve, "pwm": p.pwm, "residual": p.residual,
            "se": p.se, "sd": p.sd, "leverage": p.leverage, "z": p.z,
            "threshold": p.threshold, "outlier": p.outlier}


def _worst(test: OutlierTest) -> list[PlateauResidual]:
    """Each flagged plateau once, on the curve where its |z| is largest."""
    best: dict[int, PlateauResidual] = {}
    for p in test.plateaus:
        if p.outlier and (p.index not in best or abs(p.z) > abs(best[p.index].z)):
            best[p.index] = p
    return [best[i] for i in sorted(best)]


def _describe(p: PlateauResidual, direction: str, threshold: float, unit: str) -> str:
    return (f"plateau {p.index} ({p.pwm:g} {unit}, {direction}) lies {p.residual:+.3g} N from "
            f"the curve, |z| = {abs(p.z):.2f} above the threshold {threshold:.2f}")


def review_fit(cal: Calibration, refit: Callable[[ThrustPoints], Calibration],
               plateaus: PlateauSet | None = None, *, action: str = "keep",
               total_sd: TotalSd | np.ndarray | None = None,
               tare: TareReference | None = None, rows: int | None = None,
               unit: str = "us") -> tuple[Calibration, Review]:
    """Check a calibration and, with ``action = "exclude"``, refit it without its outliers.

    Args:
        cal: the fitted calibration.
        refit: fits a point set the same way (options, tare) as ``cal`` was fitted.
        plateaus: the plateaus of a log (None: a table of points: only the minimums).
        action: ``"keep"`` or ``"exclude"``.
        total_sd: per-plateau total standard deviation sqrt(se^2 + tau^2), passed to
            :func:`pipeline.thrust.outliers.outlier_test` (None: from the fit's scatter).
        tare: the zero reference of the log.
        rows: rows of the log (for the share of rows inside plateaus).
        unit: the command's symbol, for the sentences.

    Returns:
        (the final calibration, the review).
    """
    if action not in OUTLIER_ACTIONS:
        raise ThrustFitError(None, f"must be one of {', '.join(OUTLIER_ACTIONS)}, got "
                                   f"{action!r}", key="outliers")
    warnings: list[str] = []
    test = excluded = None
    final = cal
    if plateaus is not None:
        test = outlier_test(cal, total_sd)
        direction = {p.index: p.direction for p in plateaus.plateaus}
        worst = _worst(test)
        if worst and action == "exclude":
            drop = np.isin(np.asarray(cal.points.labels), [p.index for p in worst])
            try:
                final = refit(cal.points.select(~drop))
                excluded = tuple(worst)
            except ThrustFitError as err:  # too few left: keep them, and say so
                warnings.append(f"the outlying plateaus could not be excluded ({err.message}); "
                                f"they are kept")
        for p in worst:
            what = "excluded from the fit" if excluded else "kept in the fit"
            told = _describe(p, direction.get(p.index, "?"), p.threshold, unit)
            warnings.append(f"{told} (Bonferroni over the plateaus at alpha {test.alpha:g}): "
                            f"an outlier, {what} (fit.outliers = \"{action}\")")
    updown = None
    in_plateaus = None
    if plateaus is not None:
        gone = {p.index for p in excluded or ()}
        updown = updown_difference(tuple(p for p in plateaus.plateaus if p.index not in gone))
        in_plateaus = plateau_rows(plateaus)
    minimums = check_minimums(final, tare, rows, in_plateaus,
                              "plateau" if plateaus is not None else "point")
    warnings += minimums.warnings
    return final, Review(action=action, test=test, excluded=excluded or (), updown=updown,
                         minimums=minimums, warnings=tuple(warnings))
