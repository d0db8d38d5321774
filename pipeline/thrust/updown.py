"""A systematic difference between going down and going up the PWM staircase.

At every level visited from both sides, d_j = (mean of the down-approach plateaus) - (mean
of the up-approach plateaus), N (:func:`pipeline.thrust.plateaus.hysteresis`). A
thruster or a cell that lags (friction in the bracket, the motor warming, water still
moving) reads higher coming down than going up at every level; random plateau-to-plateau
scatter gives differences of either sign. The systematic part is the mean difference

    d_bar = mean(d_j),   95 % interval d_bar +- t(0.975, k - 1) s_d / sqrt(k)

over the k levels visited both ways (the paired t interval: each level is its own
control, so the curve, the tare and the offset cancel; the spread s_d of the differences
carries the plateau-to-plateau variance component whatever its size). Needs k >= 2. The
first plateau of a log (``direction = "start"``) was approached from neither side and is
not paired.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pipeline.thrust.plateaus import Plateau, hysteresis

ALPHA = 0.05  #: 1 - the level of the interval


@dataclass(frozen=True)
class UpDown:
    """The mean down-minus-up difference over the levels visited both ways.

    Attributes:
        levels: k, the levels paired.
        pwm: their commands.
        differences: d_j, N.
        mean: d_bar, N.
        sd: s_d, the sample standard deviation of the d_j, N.
        se: s_d / sqrt(k), N.
        ci95: the paired t interval, N.
        higher_down: how many levels read higher going down.
    """

    levels: int
    pwm: tuple[float, ...]
    differences: tuple[float, ...]
    mean: float
    sd: float
    se: float
    ci95: tuple[float, float]
    higher_down: int

    @property
    def excludes_zero(self) -> bool:
        """The interval lies on one side of 0: a systematic difference."""
        return self.ci95[0] > 0 or self.ci95[1] < 0

    def sentence(self) -> str:
        """The finding in one sentence (states whether the interval excludes 0)."""
        lo, hi = self.ci95
        way = "higher" if self.mean > 0 else "lower"
        count = self.higher_down if self.mean > 0 else self.levels - self.higher_down
        if self.excludes_zero:
            return (f"Going down reads {abs(self.mean):.3g} N {way} than going up "
                    f"(mean over the {self.levels} levels visited both ways, {count} of them "
                    f"{way}; paired t 95 % interval {lo:.3g} to {hi:.3g} N): a systematic "
                    f"up/down difference the single curve averages over.")
        return (f"No systematic up/down difference: down minus up is {self.mean:.3g} N on "
                f"average over the {self.levels} levels visited both ways (paired t 95 % "
                f"interval {lo:.3g} to {hi:.3g} N, which contains 0).")

    def as_dict(self) -> dict[str, object]:
        """The document's ``updown`` block."""
        return {"levels": self.levels, "pwm": list(self.pwm),
                "differences": list(self.differences), "mean": self.mean, "sd": self.sd,
                "se": self.se, "ci95": list(self.ci95), "higher_down": self.higher_down,
                "excludes_zero": self.excludes_zero,
                "method": "paired t over the levels visited both ways: mean of d = down - up, "
                          "95 % interval mean +- t(0.975, k - 1) sd / sqrt(k)",
                "sentence": self.sentence()}


def updown_difference(plateaus: tuple[Plateau, ...], tol_us: float = 2.0) -> UpDown | None:
    """:class:`UpDown` of the plateaus, or None when fewer than 2 levels were visited both
    ways (see the module docstring)."""
    pairs = hysteresis(plateaus, tol_us)
    if len(pairs) < 2:
        return None
    from scipy import stats

    d = np.array([h.difference for h in pairs])
    k = d.size
    mean = float(d.mean())
    sd = float(d.std(ddof=1))
    se = sd / math.sqrt(k)
    half = float(stats.t.ppf(1.0 - ALPHA / 2.0, k - 1)) * se
    return UpDown(levels=k, pwm=tuple(h.pwm for h in pairs),
                  differences=tuple(float(v) for v in d), mean=mean, sd=sd, se=se,
                  ci95=(mean - half, mean + half), higher_down=int(np.sum(d > 0)))
