"""Coverage of the thrust fit's 95 % intervals on logs that start with their tare.

Not a speed benchmark. Each log comes from tests/thrust/tare_synth.py (3 cells at 200 Hz,
1.2 N white noise per cell, 0.18 N quantisation, a 0.4 s first-order lag, tare offsets of a
few newtons, PWM 1525..1700 us in 25 us steps held 30 s) in one of its shapes (tare first,
short tare, partial tare, drift, up-down, down staircase) and goes through the pipeline's
ingest, filter, plateau detection and fit with its offset (as ``make`` does). Methods, on
the same logs:

- ``before``: the fit without the tare reference (before the tare reference was added);
- ``after``: with :func:`pipeline.thrust.plateaus.tare_reference` (the tare observes the
  offset when no plateau overlaps it; see pipeline/thrust/fit.py "Tare");
- ``gls_shared``: the tare plateau left out, the tare as the observation of the offset
  (GLS with D + se_t^2 1 1^T, the variant of the reverted attempt);
- ``free_offset``: the tare plateau left out, the offset free (the reverted attempt);
- ``none_before`` / ``none_after``: without the offset (``offset = "none"``): the tare
  taken as exact beside the tare plateau as an independent zero point (before) and the
  tare's error shared by the plateaus, GLS with D + se_t^2 1 1^T (after);
- ``oracle``: the true plateau variances sigma^2 / N (white noise, unit-gain filter), no
  chi2 scaling, normal quantile: what the plateau means allow at best.

Run: ``.venv/bin/python benchmarks/bench_thrust_coverage.py [--logs N]`` (N per shape,
default 100: 600 logs, ~6 min). Prints coverage and the mean 95 % width of K_L per shape and
overall; writes benchmarks/results/thrust_coverage.json.

``--spread``: the rig that drifts (tests/thrust/spread_synth.py: each plateau's thrust times
1 + N(0, s), s = 0, 1 and 3 %, a spread proportional to the force; the same rig, 30 s tare
and 1525..1700 us staircase as above, full logs through ingest, filter, plateaus and fit).
Per setting ``--logs`` logs (default 500) with seeds 7_310_000 + 1000 k + i (k = 0, 1, 2
the setting, i < logs; no test or other benchmark uses 7_310_000-7_319_999), the level
1600 us held out of each. Methods on the same logs:

- ``component``: the fit of today (pipeline/thrust/variance.py: the rig's variance
  component by REML, GLS, Kenward-Roger, Student's t on Satterthwaite's df) and its
  prediction interval of the held-out level;
- ``chi2_scaled``: the weighted fit before it (covariance scaled by chi2 / dof, Student's t
  on dof), its "prediction" x^T C x + (chi2 / dof) se^2 for comparison.

Reported per setting and method: the coverage of K_L, K_Q and of the held-out level's 95 %
interval, with the pass band 95 % +- 3 binomial sd (92.1-97.9 % at 500), and the MC sd of
the estimates over their mean reported sd (pass band 0.85-1.18), and how often each form
was chosen ("none": tau^2 at its bound 0; counted, never dropped). Writes
benchmarks/results/thrust_spread_coverage.json. ~0.5 s per log on this machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "thrust_coverage.json"
sys.path.insert(0, str(HERE.parent / "tests" / "thrust"))  # the generator beside the tests

METHODS = ("before", "after", "gls_shared", "free_offset", "none_before", "none_after",
           "oracle")


def _oracle(pts, sig2: float, samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(estimates, se) of K_L, K_Q with the true plateau variances, offset fitted."""
    n = pts.pwm - 1500.0
    a = np.column_stack([n, np.abs(n) * n, np.ones_like(n)])
    w = samples / sig2
    cov = np.linalg.inv(a.T @ (a * w[:, None]))
    x = cov @ a.T @ (w * pts.force)
    return x[:2], np.sqrt(np.diag(cov))[:2]


def fits(shape: str, seed: int) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """{method: (estimates, lo, hi)} of K_L, K_Q for one generated log."""
    from scipy import stats
    from tare_synth import NOISE_N, QUANTUM_N, SHARES, tare_plateaus

    from pipeline.thrust import FitOptions
    from pipeline.thrust.fit import fit_calibration

    plateaus, tare = tare_plateaus(shape, seed)
    pts = plateaus.points()
    opts = FitOptions(offset=True)
    out = {}

    def put(name: str, q) -> None:
        out[name] = (q.values[:2], q.ci95[:2, 0], q.ci95[:2, 1])

    put("before", fit_calibration(pts, opts).forward.quadratic)
    put("after", fit_calibration(pts, opts, None, tare).forward.quadratic)
    rest = pts.select(~np.isin(np.asarray(pts.labels), np.asarray(tare.plateaus, dtype=int)))
    free = tare.__class__(**{**vars(tare), "plateaus": ()})
    put("gls_shared", fit_calibration(rest, opts, None, free).forward.quadratic)
    put("free_offset", fit_calibration(rest, opts).forward.quadratic)
    put("none_before", fit_calibration(pts, FitOptions(offset=False)).forward.quadratic)
    put("none_after", fit_calibration(pts, FitOptions(offset=False), None,
                                      tare).forward.quadratic)
    sig2 = len(SHARES) * (NOISE_N**2 + QUANTUM_N**2 / 12.0)
    x, se = _oracle(pts, sig2, np.array([p.samples for p in plateaus.plateaus], dtype=float))
    z = float(stats.norm.ppf(0.975))
    out["oracle"] = (x, x - z * se, x + z * se)
    return out


SPREADS = (0.0, 0.01, 0.03)
SPREAD_SEED0 = 7_310_000
SPREAD_RESULTS = HERE / "results" / "thrust_spread_coverage.json"


def spread_case(spread: float, seed: int) -> dict[str, dict[str, np.ndarray | str]]:
    """{method: {est, sd, hit (K_L, K_Q, held-out level), form}} of one drifting-rig log."""
    from scipy import stats
    from spread_synth import HELD_OUT_US, K_L, K_Q, spread_plateaus

    from pipeline.thrust.fit import (
        QUADRATIC,
        FitOptions,
        design_matrix,
        fit_calibration,
        weighted_lstsq,
        with_tare,
    )

    plateaus, tare = spread_plateaus(spread, seed)
    pts = plateaus.points()
    opts = FitOptions(offset=True, holdout_pwm_us=HELD_OUT_US)
    cal = fit_calibration(pts, opts, None, tare)
    q = cal.forward.quadratic
    held = cal.holdout.points[0]
    true = np.array([K_L, K_Q])
    out = {"component": {
        "est": q.values[:2], "sd": q.se[:2],
        "hit": np.r_[(q.ci95[:2, 0] <= true) & (true <= q.ci95[:2, 1]), held.inside],
        "form": q.component.form}}
    fitted, _ = with_tare(pts.select(cal.used), opts, tare)
    a, names = design_matrix(fitted.pwm, 1500.0, 0.0, "shifted", QUADRATIC, True)
    w = weighted_lstsq(a, fitted.force, 1.0 / fitted.se**2, names)
    row, _ = design_matrix(np.array([held.pwm]), 1500.0, 0.0, "shifted", QUADRATIC, True)
    var = float(row[0] @ w.cov @ row[0]) + w.chi2_red * held.se**2
    inside = abs(held.measured - float(row[0] @ w.values)) <= (
        stats.t.ppf(0.975, w.dof) * np.sqrt(var))
    out["chi2_scaled"] = {
        "est": w.values[:2], "sd": w.se[:2],
        "hit": np.r_[(w.ci95[:2, 0] <= true) & (true <= w.ci95[:2, 1]), inside],
        "form": "-"}
    return out


def spread_main(logs: int) -> None:
    """The --spread study (module docstring)."""
    t0 = time.perf_counter()
    band = 3.0 * np.sqrt(0.95 * 0.05 / logs)
    result: dict[str, dict[str, dict[str, object]]] = {}
    print(f"{'spread':>6} {'method':<12} {'logs':>5} {'K_L %':>6} {'K_Q %':>6} "
          f"{'held %':>7} {'sd K_L':>7} {'sd K_Q':>7} {'pass':>5}  forms / seeds")
    for k, spread in enumerate(SPREADS):
        seeds = range(SPREAD_SEED0 + 1000 * k, SPREAD_SEED0 + 1000 * k + logs)
        cases = [spread_case(spread, seed) for seed in seeds]
        result[f"{spread:g}"] = {}
        for m in ("component", "chi2_scaled"):
            est = np.array([c[m]["est"] for c in cases])
            sd = np.array([c[m]["sd"] for c in cases])
            hit = np.array([c[m]["hit"] for c in cases], dtype=float).mean(axis=0)
            ratio = est.std(axis=0, ddof=1) / sd.mean(axis=0)
            forms: dict[str, int] = {}
            for c in cases:
                forms[str(c[m]["form"])] = forms.get(str(c[m]["form"]), 0) + 1
            ok = bool(np.all(np.abs(hit - 0.95) <= band)
                      and np.all((ratio >= 0.85) & (ratio <= 1.18)))
            result[f"{spread:g}"][m] = {
                "logs": logs, "seeds": [seeds.start, seeds.stop - 1],
                "coverage": {"K_L": hit[0], "K_Q": hit[1], "held_out": hit[2]},
                "sd_ratio": {"K_L": ratio[0], "K_Q": ratio[1]}, "forms": forms,
                "pass": ok}
            print(f"{100 * spread:>5.0f}% {m:<12} {logs:>5} {100 * hit[0]:>6.1f} "
                  f"{100 * hit[1]:>6.1f} {100 * hit[2]:>7.1f} {ratio[0]:>7.3f} "
                  f"{ratio[1]:>7.3f} {'yes' if ok else 'NO':>5}  {forms} / "
                  f"{seeds.start}-{seeds.stop - 1}", flush=True)
    SPREAD_RESULTS.parent.mkdir(parents=True, exist_ok=True)
    SPREAD_RESULTS.write_text(json.dumps(
        {"settings": result, "band": [0.95 - band, 0.95 + band], "sd_ratio_band": [0.85, 1.18],
         "elapsed_s": time.perf_counter() - t0}, indent=2) + "\n")
    print(f"pass bands: coverage {100 * (0.95 - band):.1f}-{100 * (0.95 + band):.1f} %, "
          f"sd ratio 0.85-1.18; results: {SPREAD_RESULTS} ({time.perf_counter() - t0:.0f} s)")


def main() -> None:
    from tare_synth import K_L, K_Q, SHAPES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=None,
                    help="logs per shape (default 100) or per spread setting (default 500)")
    ap.add_argument("--spread", action="store_true",
                    help="the drifting-rig study (0, 1, 3 %% plateau spread; see above)")
    args = ap.parse_args()
    if args.spread:
        spread_main(args.logs or 500)
        return
    args.logs = args.logs or 100
    true = np.array([K_L, K_Q])
    t0 = time.perf_counter()
    table: dict[str, dict[str, dict[str, float]]] = {}
    for shape in SHAPES:
        hit = {m: np.zeros(2) for m in METHODS}
        width = {m: np.zeros(2) for m in METHODS}
        for seed in range(args.logs):
            for m, (_, lo, hi) in fits(shape, seed).items():
                hit[m] += (lo <= true) & (true <= hi)
                width[m] += hi - lo
        table[shape] = {m: {"logs": args.logs, "K_L_in": int(hit[m][0]),
                            "K_Q_in": int(hit[m][1]),
                            "K_L_width": float(width[m][0] / args.logs),
                            "K_Q_width": float(width[m][1] / args.logs)} for m in METHODS}
    total: dict[str, dict[str, float]] = {}
    for m in METHODS:
        rows = [table[s][m] for s in SHAPES]
        n = sum(r["logs"] for r in rows)
        total[m] = {"logs": n, "K_L_in": sum(r["K_L_in"] for r in rows),
                    "K_Q_in": sum(r["K_Q_in"] for r in rows),
                    "K_L_width": float(np.mean([r["K_L_width"] for r in rows])),
                    "K_Q_width": float(np.mean([r["K_Q_width"] for r in rows]))}
    print(f"{'shape':<16} {'method':<12} {'logs':>5} {'K_L %':>6} {'K_Q %':>6} "
          f"{'K_L width':>10} {'K_Q width':>10}")
    for shape, rows in [*table.items(), ("all", total)]:
        for m, r in rows.items():
            print(f"{shape:<16} {m:<12} {r['logs']:>5} {100 * r['K_L_in'] / r['logs']:>6.1f} "
                  f"{100 * r['K_Q_in'] / r['logs']:>6.1f} {r['K_L_width']:>10.3e} "
                  f"{r['K_Q_width']:>10.3e}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps({"per_shape": table, "total": total,
                                   "elapsed_s": time.perf_counter() - t0}, indent=2) + "\n")
    print(f"results: {RESULTS} ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
