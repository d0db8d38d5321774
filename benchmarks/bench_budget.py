"""The default build's budget: a clean ``make campaign-demo`` and each stage's share of it,
this tree against a baseline, run alternately (the machines are shared and noisy).

The budget (docs/architecture.md "The build's budget"), for the clean default build of the
demo with the venv present on an otherwise idle 2-core machine: 90 s in all; ingest to
comparison 15 s, identification 35 s, sweep 25 s, pages and exports 15 s.

Each tree gets its own copy of /work/main's raw/demo (or a generated one) and its own warm
worker, ``SOURCE_DATE_EPOCH`` set, as ``bench_make.py --rebuild`` does. make runs with its
``SHELL`` replaced by a wrapper that appends each recipe's (and each ``$(shell ...)``'s)
start, end and command to a log, so that the recipes are classed by the ``reconflab`` verb
they run:

- ``ingest to comparison``: ingest-run, filter-run, quality-run, simulate-run, compare-run,
  thrust-run and the campaign summary;
- ``identification``: identify;
- ``sweep``: uncertainty;
- ``pages and exports``: report-run, report, report-paper, report-uncertainty, ...;
- ``make itself``: rules, the signatures, the settings stamps, make's own parsing.

A stage's **share** is the wall time during which at least one of its recipes ran (the union
of their intervals; under make's -j two stages can run at once, so the shares can add up to
more than the whole); its **recipe time** the sum of its recipes' wall times. Writes
benchmarks/results/bench_budget.json and prints a table with the date and the load.

Run: .venv/bin/python benchmarks/bench_budget.py [--baseline REV] [--repeat N]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))

from bench_make import Project, rebuild_projects, stop_servers  # noqa: E402

#: seconds, for the clean default build of the demo (venv present, idle 2-core machine)
BUDGET_S = {"ingest to comparison": 15.0, "identification": 35.0, "sweep": 25.0,
            "pages and exports": 15.0, "whole build": 90.0}

STAGE_OF_VERB = {
    "ingest-run": "ingest to comparison", "filter-run": "ingest to comparison",
    "quality-run": "ingest to comparison", "simulate-run": "ingest to comparison",
    "compare-run": "ingest to comparison", "thrust-run": "ingest to comparison",
    "summarize": "ingest to comparison", "identify": "identification",
    "uncertainty": "sweep", "rules": "make itself",
}

WRAPPER = """#!/bin/bash
s=$(date +%s%N)
/bin/bash "$@"
rc=$?
e=$(date +%s%N)
printf '%s %s %s %q\\n' "$s" "$e" "$rc" "${@: -1}" >> "$RECONFLAB_BUDGET_LOG"
exit $rc
"""

VERB = re.compile(r"(?:reconflab|pipeline\.cli)[\\'\"]*\s+([a-z][a-z-]*)")


def stage_of(command: str) -> str:
    """The budget line a recipe (or ``$(shell ...)``) belongs to."""
    m = VERB.search(command)
    if not m:
        return "make itself"
    verb = m.group(1)
    if verb.startswith("report") or verb in ("paper", "figures"):
        return "pages and exports"
    return STAGE_OF_VERB.get(verb, "make itself")


def union_s(intervals: list[tuple[int, int]]) -> float:
    """Seconds covered by at least one of the (start, end) nanosecond intervals."""
    total, end = 0, None
    for s, e in sorted(intervals):
        if end is None or s > end:
            total += e - s
            end = e
        elif e > end:
            total += e - end
            end = e
    return total / 1e9


def shares(log: Path) -> dict[str, dict[str, float]]:
    """Each stage's share and recipe time (s) from a wrapper log."""
    by: dict[str, list[tuple[int, int]]] = {}
    for line in log.read_text().splitlines():
        s, e, _rc, cmd = line.split(" ", 3)
        if "RECONFLAB_LOCKED=1" in cmd:  # the make that runs the build under the tree's lock
            continue
        by.setdefault(stage_of(cmd), []).append((int(s), int(e)))
    return {k: {"share_s": union_s(v), "recipe_s": sum(e - s for s, e in v) / 1e9,
                "recipes": len(v)} for k, v in by.items()}


def timed_build(p: Project, wrapper: Path, log: Path) -> dict[str, dict[str, float]]:
    """A clean ``make campaign-demo`` with the timing shell; its shares and its wall time."""
    p.make("clean")
    log.write_text("")
    p.env["RECONFLAB_BUDGET_LOG"] = str(log)
    wall = p.make("campaign-demo", f"SHELL={wrapper}")
    out = shares(log)
    out["whole build"] = {"share_s": wall, "recipe_s": wall, "recipes": 1}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="main")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    started = dt.datetime.now(dt.UTC)
    load_before = os.getloadavg()
    tmp = Path(tempfile.mkdtemp(prefix="bench-budget-"))
    baseline = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.baseline],
                              check=True, capture_output=True, text=True).stdout.strip()
    wrapper = tmp / "timing-shell"
    wrapper.write_text(WRAPPER)
    wrapper.chmod(0o755)
    runs: dict[str, list[dict[str, dict[str, float]]]] = {"new": [], "old": []}
    projects: list[Project] = []
    try:
        projects = rebuild_projects(tmp, baseline)
        for p in projects:  # a first build each: warm workers, compiled kernels cached
            p.make("campaign-demo")
        for i in range(args.repeat):
            for p in projects:
                got = timed_build(p, wrapper, tmp / f"log-{p.name}-{i}")
                runs[p.name].append(got)
                print(f"  {p.name} #{i + 1}: " + ", ".join(
                    f"{k} {v['share_s']:.1f}" for k, v in sorted(got.items())), flush=True)
    finally:
        for p in projects:
            stop_servers(Path(p.env["RECONFLAB_WORKER_DIR"]))
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                        str(tmp / "old")], capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    stages = sorted({k for r in runs["new"] + runs["old"] for k in r},
                    key=lambda k: (k == "whole build", k))
    table = {}
    print(f"\nclean make campaign-demo, median of {args.repeat} (s); this tree against "
          f"{baseline}; load {load_before[0]:.2f} before, {os.getloadavg()[0]:.2f} after")
    print(f"{'stage':24s} {'budget':>7s} {'new':>7s} {'old':>7s} {'new/old':>8s} "
          f"{'new recipes':>12s}")
    for k in stages:
        new = statistics.median(r.get(k, {}).get("share_s", 0.0) for r in runs["new"])
        old = statistics.median(r.get(k, {}).get("share_s", 0.0) for r in runs["old"])
        rec = statistics.median(r.get(k, {}).get("recipe_s", 0.0) for r in runs["new"])
        table[k] = {"budget_s": BUDGET_S.get(k), "new_s": new, "old_s": old,
                    "new_recipe_s": rec}
        budget = f"{BUDGET_S[k]:.0f}" if k in BUDGET_S else "-"
        ratio = f"{new / old:.2f}" if old else "-"
        print(f"{k:24s} {budget:>7s} {new:7.1f} {old:7.1f} {ratio:>8s} {rec:12.1f}")
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "bench_budget.json").write_text(json.dumps(
        {"date": started.isoformat(timespec="seconds"), "baseline": baseline,
         "load_before": load_before, "load_after": os.getloadavg(), "repeat": args.repeat,
         "table": table, "runs": runs}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
