"""The demo's identification on the pipeline's engine, side by side with a baseline's pool.

The baseline (default ``682b339``: the identification on its own fork pool) is checked out
into a temporary ``git worktree``; both trees run ``python -m pipeline.cli identify`` on this
tree's processed/demo (run ``make`` first), alternately, ``--repeat`` times each, into one
output folder (the documents name their paths), after one untimed run each. Printed: wall
and CPU seconds (the children's user + system time; less sensitive to other load than the
wall time) per run, their medians and the ratio new/old, and whether both write the same
bytes (but for the git revision in the provenance). ``--dask`` also times this tree on a
Dask LocalCluster (two single-threaded worker processes on the loopback address) and
compares its bytes.

    .venv/bin/python benchmarks/bench_engine.py [--repeat 3] [--baseline REV] [--dask]
                                                [--workers 2]

Writes benchmarks/results/bench_engine.json.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MANIFEST = ROOT / "raw" / "demo" / "campaign.toml"
EPOCH = "1700000000"  # the same provenance time in every run: the bytes compare


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def identify(tree: Path, out: Path, *options: str) -> tuple[float, float, bytes]:
    """(wall s, CPU s, identification.json bytes) of one ``identify`` by ``tree``'s code
    (into ``out``, emptied first: every run writes the same paths into its documents)."""
    shutil.rmtree(out, ignore_errors=True)
    env = {**os.environ, "PYTHONPATH": str(tree), "SOURCE_DATE_EPOCH": EPOCH}
    doc = out / "identification.json"
    cpu0, t0 = children_cpu(), time.perf_counter()
    subprocess.run([sys.executable, "-m", "pipeline.cli", "identify", str(MANIFEST),
                    "--processed", "processed", "--out", str(doc), "--quiet", *options],
                   cwd=ROOT, env=env, check=True)
    return time.perf_counter() - t0, children_cpu() - cpu0, comparable(doc.read_bytes())


def comparable(doc: bytes) -> bytes:
    """The document without its provenance's git revision (the trees' revisions differ)."""
    return re.sub(rb'"git_revision": "[^"]*"', b'"git_revision": ""', doc)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", default="682b339")
    ap.add_argument("--dask", action="store_true")
    ap.add_argument("--workers", type=int, default=2, help="local processes of both trees")
    args = ap.parse_args()
    if not (ROOT / "processed" / "demo" / "hydrostatic_1" / "comparison.json").exists():
        print("processed/demo is not built: run make first", file=sys.stderr)
        return 2
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.baseline],
                         capture_output=True, text=True, check=True).stdout.strip()
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True, check=True).stdout.strip()
    runs: dict[str, list[tuple[float, float]]] = {"old": [], "new": []}
    outputs: dict[str, set[bytes]] = {"old": set(), "new": set()}
    with tempfile.TemporaryDirectory(prefix="bench-engine-") as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), rev],
                       check=True, capture_output=True)
        try:
            local = ("--workers", str(args.workers))
            for tree in (old, ROOT):  # untimed: numba compiles the old tree's kernels once
                identify(tree, Path(tmp) / "out", *local)
            for i in range(args.repeat):
                for name, tree in (("old", old), ("new", ROOT)):
                    wall, cpu, doc = identify(tree, Path(tmp) / "out", *local)
                    runs[name].append((wall, cpu))
                    outputs[name].add(doc)
                    print(f"{name} {i + 1}/{args.repeat}: {wall:.1f} s wall, {cpu:.1f} s CPU",
                          flush=True)
            dask = None
            if args.dask:
                dask = dask_runs(Path(tmp), args.repeat)
                outputs["dask"] = {d for _, _, d in dask}
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           check=False, capture_output=True)
    med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
           for k, v in runs.items()}
    same = len(set().union(*outputs.values())) == 1
    print(f"\nidentify on the demo, median of {args.repeat}, {os.cpu_count()} cores, load "
          f"{os.getloadavg()[0]:.1f}: old {rev} {med['old'][0]:.1f} s wall / "
          f"{med['old'][1]:.1f} s CPU, new {head} {med['new'][0]:.1f} s / {med['new'][1]:.1f} s;"
          f" ratio new/old wall {med['new'][0] / med['old'][0]:.3f}, CPU "
          f"{med['new'][1] / med['old'][1]:.3f}; identification.json identical: {same}")
    result = {"baseline": rev, "head": head, "cores": os.cpu_count(),
              "workers": args.workers, "load": os.getloadavg()[0], "runs": runs,
              "median_wall_s": {k: v[0] for k, v in med.items()},
              "median_cpu_s": {k: v[1] for k, v in med.items()},
              "ratio_wall": med["new"][0] / med["old"][0],
              "ratio_cpu": med["new"][1] / med["old"][1], "identical": same}
    if dask is not None:
        walls = [w for w, _, _ in dask]
        result["dask_wall_s"] = walls
        print(f"new on a Dask LocalCluster (2 worker processes): median "
              f"{statistics.median(walls):.1f} s wall")
    out = ROOT / "benchmarks" / "results" / "bench_engine.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    return 0 if same else 1


def dask_runs(tmp: Path, repeat: int) -> list[tuple[float, float, bytes]]:
    """This tree's identify on a LocalCluster of two worker processes (which import this
    tree: PYTHONPATH is set before they start)."""
    os.environ["PYTHONPATH"] = str(ROOT)
    from distributed import LocalCluster

    out = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        for i in range(repeat):
            wall, cpu, doc = identify(ROOT, tmp / "out", "--scheduler",
                                      cluster.scheduler_address)
            out.append((wall, cpu, doc))
            print(f"dask {i + 1}/{repeat}: {wall:.1f} s wall (the workers' CPU not counted)",
                  flush=True)
    return out


if __name__ == "__main__":
    sys.exit(main())
