"""Adequacy benchmark: how often the verdict flags a fit, on generated single-run cases
(tests/identify/adequacy_generated.py: one thrust step or one free decay through AR(2)
tracking noise), in two settings:

- (a) the truth is the fitted model itself: the flag should be raised on at most 10 % of the
  fits (its family-wise level is 5 %);
- (c) the truth has the generator's rod (mass, buoyancy, drag, added mass) and the model a
  massless one: per run kind the flag rate, the coverage of the module parameters' 95 %
  intervals, and among the thrust steps whose intervals miss a truth the share flagged
  (at least 95 % required). A decay can match the assembly's damping to its noise level while
  a module parameter misses the module's truth, which no residual test can see.

    nice -n 10 .venv/bin/python benchmarks/bench_adequacy.py --cases 500   # full size
    nice -n 10 .venv/bin/python benchmarks/bench_adequacy.py --cases 60    # quicker

Seeds (parameter draw and noise), used nowhere else: (a) steps 7_400_000 + i, (a) decays
7_410_000 + i, (c) steps 7_420_000 + i, (c) decays 7_430_000 + i, i < cases (at most 10 000).
Writes benchmarks/results/bench_adequacy.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from scipy.stats import binom

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "identify"))
sys.path.insert(0, str(ROOT))

import adequacy_generated as ag  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "bench_adequacy.json"
SEEDS = {("a", "step"): 7_400_000, ("a", "decay"): 7_410_000,
         ("c", "step"): 7_420_000, ("c", "decay"): 7_430_000}


def run_setting(setting: str, kind: str, cases: int) -> dict:
    make = ag.step_case if kind == "step" else ag.decay_case
    t0 = time.perf_counter()
    out = []
    for i in range(cases):
        s = SEEDS[(setting, kind)] + i
        out.append(make(s, s, rod=setting == "c"))
    flagged = sum(c.flagged for c in out)
    missing = [c for c in out if c.misses()]
    inside: dict[str, list[int]] = {}
    for c in out:
        names = [p.name for p in c.params]
        for k, j in enumerate(c.fit.fitted):
            n = names[j]
            if n in c.truth:
                ok = abs(c.fit.x[j] - c.truth[n]) <= 1.959964 * c.fit.covariance.sd[k]
                inside.setdefault(n, [0, 0])
                inside[n][0] += int(ok)
                inside[n][1] += 1
    ratios = sorted(c.adequacy.runs[0].ratio for c in out)
    return {"cases": cases, "seeds": [SEEDS[(setting, kind)], SEEDS[(setting, kind)] + cases - 1],
            "flagged": flagged, "flag_rate": flagged / cases,
            "intervals_miss": len(missing),
            "flagged_among_missing": sum(c.flagged for c in missing),
            "coverage": {n: {"inside": v[0], "fitted": v[1]} for n, v in inside.items()},
            "ratio_median": ratios[len(ratios) // 2], "ratio_max": ratios[-1],
            "wall_s": time.perf_counter() - t0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=500, help="cases per setting and run kind")
    args = ap.parse_args()
    t0 = time.perf_counter()
    result: dict = {"cases": args.cases}
    ok = True
    for setting, kind in SEEDS:
        r = run_setting(setting, kind, args.cases)
        result[f"{setting}_{kind}"] = r
        line = (f"({setting}) {kind}: flagged {r['flagged']}/{r['cases']} "
                f"({r['flag_rate']:.1%}), residual/noise median {r['ratio_median']:.3g} max "
                f"{r['ratio_max']:.3g}; intervals miss in {r['intervals_miss']}, of those "
                f"flagged {r['flagged_among_missing']}; {r['wall_s']:.0f} s")
        print(line, flush=True)
        for n, c in r["coverage"].items():
            print(f"    {n}: truth inside its 95 % interval {c['inside']}/{c['fitted']}")
        if setting == "a":
            ok &= r["flagged"] <= 0.10 * r["cases"]
            p_over = binom.sf(0.10 * r["cases"], r["cases"], 0.05)
            print(f"    required: at most 10 % ({0.10 * r['cases']:.0f}); a 5 % method "
                  f"exceeds it with probability {p_over:.1e}")
        elif kind == "step" and r["intervals_miss"]:
            share = r["flagged_among_missing"] / r["intervals_miss"]
            ok &= share >= 0.95
            print(f"    flagged among those whose intervals miss: {share:.1%} (at least 95 %)")
        RESULTS.parent.mkdir(parents=True, exist_ok=True)  # what is done so far
        RESULTS.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n",
                           encoding="utf-8")
    result["passed"] = bool(ok)
    result["wall_s"] = time.perf_counter() - t0
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"{'passed' if ok else 'FAILED'}; {result['wall_s']:.0f} s; results: {RESULTS}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
