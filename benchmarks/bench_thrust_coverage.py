"""Coverage of the thrust fit's 95 % intervals on logs that start with their tare (#15 item 1).

Not a speed benchmark. Each log comes from tests/thrust/tare_synth.py (3 cells at 200 Hz,
1.2 N white noise per cell, 0.18 N quantisation, a 0.4 s first-order lag, tare offsets of a
few newtons, PWM 1525..1700 us in 25 us steps held 30 s) in one of its shapes (tare first,
short tare, partial tare, drift, up-down, down staircase) and goes through the pipeline's
ingest, filter, plateau detection and fit with its offset (as ``make`` does). Methods, on
the same logs:

- ``before``: the fit without the tare reference (main before issue #15);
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


def main() -> None:
    from tare_synth import K_L, K_Q, SHAPES

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=100, help="logs per shape")
    args = ap.parse_args()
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
