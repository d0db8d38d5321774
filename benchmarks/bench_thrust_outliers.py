"""False alarms and power of the outlier test of a thrust fit (pipeline/thrust/outliers.py).

Not a speed benchmark (the time per test is printed beside). Each set is 21 plateau means
from tests/thrust/qc_synth.py (1500 us start, up to 1700 and down to 1500 in 20 us steps;
the rig's plateau-to-plateau spread 3 % of the thrust, as the demo's; 0.004 N own se),
fitted with the offset as a log is. Two sources of the per-plateau total sd: ``given``
(the true sqrt(se^2 + tau_i^2), normal quantile), ``reml`` (the fit's own REML variance
component, estimated with every plateau in, normal quantile) and ``fallback`` (what the
pipeline uses: the spread estimated leave-one-out from the fit's scatter, Student's t).
Clean sets give the family-wise false-alarm rate
(Bonferroni allows 1 - (1 - 0.05/21)^21 = 4.88 %); sets with plateau 1 (1520 us, the
motor start) shifted by ``--shift`` N give the power (7 sd at 0.15 N).

Run: ``.venv/bin/python benchmarks/bench_thrust_outliers.py [--sets N] [--shift N]``
(default 1000 sets for ``given``, a third of them for the slower ``fallback``; ~3 min).
Seeds [2320, i] (clean) and [2321, i] (shifted), used nowhere else. Writes
benchmarks/results/thrust_outliers.json.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "thrust_outliers.json"
sys.path.insert(0, str(HERE.parent / "tests" / "thrust"))  # the generator beside the tests


def _rate(hits: int, n: int) -> str:
    p = hits / n
    return f"{hits} / {n} = {100 * p:.1f} % (binomial sd {100 * math.sqrt(p * (1 - p) / n):.1f} %)"


def rig_total_sd(cal):
    """Each point's total standard deviation sqrt(se_i^2 + tau^2 g_i), N, from the rig's
    variance component the fit estimated (REML, :mod:`pipeline.thrust.variance`), for
    :func:`pipeline.thrust.outliers.outlier_test`; None when a curve has no component (an
    unweighted table of points: the test then estimates the spread from the residuals)."""
    sides = [s for s in (cal.forward, cal.reverse) if s is not None]
    components = {id(s.points): s.quadratic.component for s in sides}
    if any(c is None for c in components.values()):
        return None

    def total(points):
        comp = components[id(points)]
        return np.sqrt(comp.se_points ** 2 + comp.component_var)

    return total


def main() -> int:
    from qc_synth import SE_N, plateau_means, total_sd

    from pipeline.thrust.fit import FitOptions, fit_calibration
    from pipeline.thrust.outliers import outlier_test
    from pipeline.thrust.points import ThrustPoints

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=1000)
    ap.add_argument("--shift", type=float, default=0.15)
    args = ap.parse_args()
    opts = FitOptions(offset=True)
    out: dict[str, dict[str, object]] = {}
    for source in ("given", "reml", "fallback"):
        n = args.sets if source != "fallback" else max(args.sets // 3, 1)
        alarms = found = alone = 0
        t0 = time.perf_counter()
        for i in range(n):
            for seed, shift in (([2320, i], None), ([2321, i], (1, args.shift))):
                pwm, y = plateau_means(np.random.default_rng(seed), shift=shift)
                cal = fit_calibration(ThrustPoints(pwm, y, np.full(pwm.size, SE_N)), opts)
                sd = (total_sd(pwm) if source == "given" else
                      rig_total_sd(cal) if source == "reml" else None)
                test = outlier_test(cal, sd)
                if shift is None:
                    alarms += bool(test.flagged)
                else:
                    found += 1 in test.flagged
                    alone += test.flagged == (1,)
        per = (time.perf_counter() - t0) / (2 * n)
        out[source] = {"sets": n, "false_alarms": alarms, "found": found, "found_alone": alone,
                       "seconds_per_test": per}
        print(f"{source}: false alarms {_rate(alarms, n)}; plateau 1 +{args.shift:g} N found "
              f"{_rate(found, n)}, alone {_rate(alone, n)}; {1000 * per:.1f} ms per test")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"shift_n": args.shift, **out}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
