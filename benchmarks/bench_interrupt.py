"""`make` killed with SIGKILL at random moments, at full size.

The whole small demo campaign (``reconflab synth --small``: seven runs of every kind) is built
once uninterrupted in a scratch project (the reference, SOURCE_DATE_EPOCH set; its three thrust
runs fail, their plateaus being too short to fit, and so do the two runs needing their fits:
make's status 2 and those status records are part of what is compared), then N trials
each start a clean build, SIGKILL make's whole process group after a seeded random delay
drawn from (0, the reference build's time) and run make again. Every few trials run with
``RECONFLAB_WORKER=0`` (every command in process) instead of the warm worker. Per trial it
records whether make was still running, the files present right after the kill that are
neither a temporary nor the reference's bytes ("partial": must be 0), the temporaries the
kill left, the rerun's status and time, and the files whose final bytes differ from the
reference (must be 0). It ends with a second clean build in another folder, compared file by
file with the first (byte-identical, provenance included).

Prints a table with the date and the load average; the rerun time is given against the
uninterrupted build's, measured in the same run.

Run: .venv/bin/python benchmarks/bench_interrupt.py [--trials 30] [--local-every 6] [--seed 1]
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
import scratch_build as sb


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--local-every", type=int, default=6,
                    help="every Nth trial runs with RECONFLAB_WORKER=0 (0: never)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    os.environ.setdefault("RECONFLAB_WORKER_DIR", tempfile.mkdtemp(prefix="reconflab-w-"))
    work = Path(tempfile.mkdtemp(prefix="bench-interrupt-"))
    t0 = time.monotonic()
    raw = sb.mini_raw(work, full=True)
    print(f"synth --small: {time.monotonic() - t0:.1f} s", flush=True)
    project = sb.scratch_project(work / "a" / "lab", raw)
    sb.make(project)  # starts the warm server; its cold first build is not the reference
    sb.clean(project)
    t0 = time.monotonic()
    r = sb.make(project)
    reference_s = time.monotonic() - t0
    if r.returncode not in (0, 2) or "report: reports/mini/index.html" not in r.stdout:
        print(r.stdout[-3000:], r.stderr[-3000:])
        return 1
    status = r.returncode  # 2: the small campaign's thrust logs are too short to fit
    failed = [ln for ln in r.stderr.splitlines() if ln.startswith("failed: ")]
    reference = sb.outputs(project)
    print(f"uninterrupted clean build (warm worker): {reference_s:.1f} s, "
          f"{len(reference)} files, make status {status} ({len(failed)} runs failed as "
          "expected: their status records are compared too)", flush=True)
    rng = random.Random(args.seed)
    rows = []
    for i in range(args.trials):
        worker = not (args.local_every and i % args.local_every == args.local_every - 1)
        delay_s = rng.uniform(0.05, reference_s)
        t = sb.kill_trial(project, delay_s, reference, worker=worker)
        t.update(delay_s=delay_s, worker=worker)
        rows.append(t)
        print(f"trial {i + 1:2d}: kill at {delay_s:5.1f} s ({'worker' if worker else 'local '})"
              f" killed={t['killed']!s:5} partial={len(t['partial'])} "
              f"temporaries={len(t['temporaries'])} rerun={t['rerun']} "
              f"({t['rerun_s']:.1f} s) differ={len(t['differ'])}", flush=True)
        if t["partial"] or t["differ"] or t["rerun"] != status:
            print("   ", t["partial"][:5], t["differ"][:5], t["rerun_log"][-800:])
    other = sb.scratch_project(work / "b" / "elsewhere", raw)
    sb.make(other)
    second = sb.outputs(other)
    same = sorted(second) == sorted(reference) and all(second[p] == reference[p]
                                                        for p in reference)
    killed = [t for t in rows if t["killed"]]
    warm = [t["rerun_s"] for t in killed if t["worker"]]
    print()
    print(f"date {dt.datetime.now(dt.UTC):%Y-%m-%d %H:%M} UTC, load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"trials {len(rows)}, make killed mid-build {len(killed)} "
          f"({sum(not t['worker'] for t in killed)} with RECONFLAB_WORKER=0)")
    print(f"files present after a kill that were not final: "
          f"{sum(len(t['partial']) for t in rows)}")
    print(f"temporaries left by a kill: {sum(len(t['temporaries']) for t in rows)} "
          f"(in {sum(bool(t['temporaries']) for t in rows)} trials; removed by the rerun)")
    print(f"reruns with another status than the uninterrupted build's: "
          f"{sum(t['rerun'] != status for t in rows)}; "
          f"final trees differing from the uninterrupted build: "
          f"{sum(bool(t['differ']) for t in rows)}")
    if warm:
        print(f"rerun after a kill (warm worker): median {statistics.median(warm):.1f} s = "
              f"{statistics.median(warm) / reference_s:.2f} x the uninterrupted build "
              f"({reference_s:.1f} s)")
    print(f"second clean build in another folder byte-identical: {same} "
          f"({len(second)} files)")
    bad = any(t["partial"] or t["differ"] or t["rerun"] != status for t in rows) or not same
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
