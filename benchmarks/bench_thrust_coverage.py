"""Coverage of the thrust fit's 95 % intervals on generated load-cell logs (issue #15 item 1).

Each log comes from :func:`pipeline.synth.loadcell.coverage_log` (3 cells at 200 Hz,
0.18 N counts, 1.2 N white noise per cell, 0.4 s lag, tare offsets of a few newtons, PWM
1525..1700 us in 25 us steps held 30 s) in one of its shapes: ``tare_first`` (a 30 s tare
at neutral, itself a plateau), ``short_tare`` (4 s), ``drift`` (0.02 N zero drift) and
``up_down`` (up, down, back to neutral). Every log goes through the pipeline's ingest,
filter, plateau detection and fit (offset fitted, as ``make`` does for logs). Columns:

- before: the fit as on main (no tare reference: the tare segment is a zero-force
  plateau, plateau errors treated as independent);
- after: with :func:`pipeline.thrust.tare_reference` (the tare segment is not fitted, its
  error is shared by every plateau: generalised least squares);
- after, no offset: the same without the offset parameter (GLS with the tare's
  covariance carrying the zero reference).

Run: ``.venv/bin/python benchmarks/bench_thrust_coverage.py [--logs N]`` (N per shape,
default 100: 400 logs, ~40 s). Writes benchmarks/results/thrust_coverage.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS = Path(__file__).resolve().parent / "results" / "thrust_coverage.json"
TRUE = {"K_L": 3.123e-2, "K_Q": 2.52e-4}


def fits(shape: str, seed: int) -> dict[str, object]:
    """The three fits (before, after, after without offset) of one generated log."""
    from pipeline.core.manifest import FilterSettings, LoadCellCalibration
    from pipeline.filter.filtering import FilterParams
    from pipeline.synth.loadcell import coverage_log
    from pipeline.thrust import (
        FitOptions,
        PlateauSettings,
        detect_plateaus,
        fit_calibration,
        series_from_log,
        tare_reference,
    )

    t, pwm, counts, _ = coverage_log(shape, seed)
    df = pd.DataFrame({"t": t, "pwm": pwm, **{f"cell_{i + 1}": counts[:, i] for i in range(3)}})
    series = series_from_log(df, source=f"{shape} {seed}",
                             calibration=LoadCellCalibration(units="counts", scale=(0.18,) * 3),
                             filter_params=FilterParams.from_settings(FilterSettings(),
                                                                      "loadcell"))
    plateaus = detect_plateaus(series.t, series.pwm, series.force,
                               PlateauSettings(min_trim_s=series.settle_s))
    tare = tare_reference(plateaus, series.metadata)
    pts = plateaus.points()
    return {"before": fit_calibration(pts, FitOptions(offset=True)).forward.quadratic,
            "after": fit_calibration(pts, FitOptions(offset=True), None, tare).forward.quadratic,
            "after, no offset": fit_calibration(pts, FitOptions(offset=False), None,
                                                tare).forward.quadratic}


def main() -> None:
    from pipeline.synth.loadcell import COVERAGE_SHAPES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=100, help="logs per shape")
    args = ap.parse_args()
    table: dict[str, dict[str, dict[str, object]]] = {}
    t0 = time.perf_counter()
    for shape in COVERAGE_SHAPES:
        hits: dict[str, np.ndarray] = {}
        worst: dict[str, float] = {}
        for seed in range(args.logs):
            for method, q in fits(shape, seed).items():
                h = hits.setdefault(method, np.zeros(2, dtype=int))
                for j, (name, true) in enumerate(TRUE.items()):
                    lo, hi = q.ci_of(name)
                    h[j] += lo <= true <= hi
                    z = abs(q[name] - true) / q.se_of(name)
                    worst[method] = max(worst.get(method, 0.0), z)
        table[shape] = {m: {"logs": args.logs, "K_L": int(h[0]), "K_Q": int(h[1]),
                            "K_L_coverage": h[0] / args.logs, "K_Q_coverage": h[1] / args.logs,
                            "max_abs_z": worst[m]} for m, h in hits.items()}
    total = {}
    for m in table[COVERAGE_SHAPES[0]]:
        n = sum(table[s][m]["logs"] for s in COVERAGE_SHAPES)
        kl = sum(table[s][m]["K_L"] for s in COVERAGE_SHAPES)
        kq = sum(table[s][m]["K_Q"] for s in COVERAGE_SHAPES)
        total[m] = {"logs": n, "K_L": kl, "K_Q": kq, "K_L_coverage": kl / n,
                    "K_Q_coverage": kq / n}
    print(f"{'shape':<11} {'method':<17} {'logs':>5} {'K_L in':>7} {'K_Q in':>7} "
          f"{'K_L %':>6} {'K_Q %':>6} {'max|z|':>7}")
    for shape, rows in [*table.items(), ("all", total)]:
        for m, r in rows.items():
            print(f"{shape:<11} {m:<17} {r['logs']:>5} {r['K_L']:>7} {r['K_Q']:>7} "
                  f"{100 * r['K_L_coverage']:>6.1f} {100 * r['K_Q_coverage']:>6.1f} "
                  f"{r.get('max_abs_z', float('nan')):>7.2f}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"per_shape": table, "total": total,
                                   "elapsed_s": time.perf_counter() - t0}, indent=2) + "\n")
    print(f"results: {RESULTS} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
