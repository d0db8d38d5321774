"""`make` of the demo campaign and whole-process bag ingest: this tree against a baseline.

The baseline (default ``6aa5338``, before the warm worker) is checked out into a temporary
``git worktree``; this tree's sources are linked into a scratch project. Both use this
tree's .venv and their own copy of the demo campaign's raw data (generated once, by this
tree; its generation is timed separately) and are run alternately:

- clean ``make`` (``make clean`` first; for this tree with no server running, with the
  server left from the previous build, with ``RECONFLAB_WORKER_FIRST=wait``, and with -j1);
- no-op ``make``;
- touching ``raw/demo/hydrostatic_3.bag``: ``make`` of the campaign and run pages
  (``rebuild``), then ``make`` for ``report-paper`` alone (timed separately);
- whole-process ``reconflab ingest mocap`` of the 300,000-message ROS1 bag of
  bench_ingest_bags (warm: a server running; cold: ``RECONFLAB_WORKER=0``) and the
  baseline's, against a process that reads the bag with rosbags' highlevel reader into
  the same columns and writes them to Parquet.

The baseline runs its CLI as ``python -m pipeline.cli`` from its worktree (this venv's
``reconflab`` script would import this tree). Prints a table of ratios with the date and
the load average; writes benchmarks/results/bench_make.json.

``--rebuild`` instead times what the README promises, against main's tree (default baseline
``main``; each tree with its own warm worker, the venv's ``reconflab`` importing that tree),
the two trees run alternately, ``SOURCE_DATE_EPOCH`` set, each with its own copy of
/work/main's raw/demo (or a generated one):

- a clean ``make campaign-demo``;
- a no-op ``make campaign-demo``;
- ``touch raw/demo/hydrostatic_1.bag`` (content unchanged), then ``make campaign-demo``;
- this tree only: the bag's content changed (hydrostatic_2.bag's bytes), ``make
  campaign-demo`` (what it rebuilds is listed), then its bytes restored and make again;
  then a second clean build.

and checks, for this tree, that the touched rebuild rewrote no file, that the restored
rebuild and the second clean build are byte-identical with the first clean build (every file
under processed/ and reports/ but the signatures' stat memo), and that they are. Writes
benchmarks/results/bench_make_rebuild.json.

Run: .venv/bin/python benchmarks/bench_make.py [--quick] [--repeat N] [--baseline REV]
         [--ingest-repeat N] [--jobs-rounds N]
     .venv/bin/python benchmarks/bench_make.py --rebuild [--baseline REV] [--repeat N]
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
VENV = ROOT / ".venv"
RESULTS = HERE / "results"
sys.path.insert(0, str(HERE))

ROSBAGS_SCRIPT = """
import sys
sys.path.insert(0, {bench!r})
import pandas as pd
from bench_ingest_bags import BODIES, rosbags_per_message
cols = {{}}
for name, a in rosbags_per_message(__import__("pathlib").Path(sys.argv[1])).items():
    cols["t"] = a[:, 0]
    for i, c in enumerate(("x", "y", "z", "qw", "qx", "qy", "qz"), 1):
        cols[f"{{name}}.{{c}}"] = a[:, i]
pd.DataFrame(cols).to_parquet(sys.argv[2])
"""


class Project:
    """A project folder that make runs in: ``new`` (this tree) or ``old`` (the baseline)."""

    def __init__(self, name: str, path: Path, cli: str, env: dict[str, str]) -> None:
        self.name, self.path, self.cli, self.env = name, path, cli, env

    def make(self, *args: str, extra_env: dict[str, str] | None = None, check: bool = True
             ) -> float:
        """Wall seconds of ``make ARGS`` (which must succeed, with ``check``)."""
        cmd = ["make", "-C", str(self.path), "--no-print-directory", f"VENV={VENV}",
               f"VENV_STAMP={self.path / '.venv-ready'}", f"RECONFLAB={self.cli}", *args]
        t0 = time.perf_counter()
        r = subprocess.run(cmd, env={**self.env, **(extra_env or {})}, capture_output=True,
                           text=True)
        wall = time.perf_counter() - t0
        self.last = r
        if r.returncode != 0 and check:
            raise RuntimeError(f"{self.name}: {' '.join(args)}: {r.stdout[-2000:]}"
                               f"{r.stderr[-2000:]}")
        return wall

    def pages(self) -> list[str]:
        """The campaign's targets except the paper (after a first build)."""
        for line in (self.path / "processed/rules.mk").read_text().splitlines():
            if line.startswith("CAMPAIGN_DEMO :="):
                return [t for t in line.split()[2:] if "/paper/" not in t]
        raise RuntimeError("no CAMPAIGN_DEMO in rules.mk")


def base_env(worker_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("MAKE", "RECONFLAB_WORKER"))}
    env["RECONFLAB_WORKER_DIR"] = str(worker_dir)
    return env


def stop_servers(worker_dir: Path) -> None:
    """Stop the benchmark's warm-worker servers (by their pid files) and wait for them."""
    for pid_file in worker_dir.glob("*.pid"):
        try:
            pid = int(pid_file.read_text())
            os.kill(pid, signal.SIGTERM)
        except (OSError, ValueError):
            continue
        for _ in range(200):
            try:
                with open(f"/proc/{pid}/stat") as fh:
                    if fh.read().split(") ")[-1][:1] == "Z":
                        break
            except OSError:
                break
            time.sleep(0.05)


def setup(tmp: Path, baseline: str | None, worker_dir: Path) -> tuple[list[Project], dict]:
    """The projects, each with a copy of the demo raw data; the generation times."""
    raw = tmp / "raw-demo"
    gen: dict[str, float] = {}
    env = base_env(worker_dir)
    t0 = time.perf_counter()
    subprocess.run([str(VENV / "bin/reconflab"), "synth", str(raw), "--seed", "1"], env=env,
                   check=True, capture_output=True)
    gen["new"] = time.perf_counter() - t0
    projects = []
    new = tmp / "new"
    new.mkdir()
    for name in ("Makefile", "pyproject.toml", "model", "pipeline"):
        (new / name).symlink_to(ROOT / name)
    projects.append(Project("new", new, str(VENV / "bin/reconflab"), env))
    if baseline:
        old = tmp / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old),
                        baseline], check=True, capture_output=True)
        cli = f"{VENV / 'bin/python'} -m pipeline.cli"
        old_env = {**env, "RECONFLAB_WORKER": "0", "PYTHONPATH": str(old)}
        projects.append(Project("old", old, cli, old_env))
        t0 = time.perf_counter()
        subprocess.run([*cli.split(), "synth", str(tmp / "raw-old"), "--seed", "1"], cwd=old,
                       env=old_env, check=True, capture_output=True)
        gen["old"] = time.perf_counter() - t0
    # each project gets the demo as its own code writes it (the manifest's keys were renamed
    # since the baseline: neutral_pwm -> neutral_pwm_us, ...)
    sources = {"new": raw, "old": tmp / "raw-old"}
    for p in projects:
        (p.path / "raw").mkdir(exist_ok=True)
        shutil.copytree(sources[p.name], p.path / "raw" / "demo")
        (p.path / ".venv-ready").touch()
    return projects, gen


def bench_builds(projects: list[Project], repeat: int, quick: bool, worker_dir: Path
                 ) -> dict[str, list[float]]:
    times: dict[str, list[float]] = {}

    def add(key: str, value: float) -> None:
        times.setdefault(key, []).append(value)
        print(f"  {key}: {value:.2f} s", flush=True)

    for _ in range(repeat):
        for p in projects:
            variants = [("clean", {})]
            if p.name == "new" and not quick:
                variants = [("clean, no server", {}), ("clean, server warm", {}),
                            ("clean, first call waits", {"RECONFLAB_WORKER_FIRST": "wait"}),
                            ("clean -j1, server warm", {"-j1": "1"})]
            elif p.name == "new":
                variants = [("clean, no server", {})]
            for label, extra in variants:
                if "no server" in label or "waits" in label:
                    stop_servers(worker_dir)
                p.make("clean")
                args = ["-j1"] if "-j1" in extra else []
                env = {k: v for k, v in extra.items() if not k.startswith("-")}
                add(f"{p.name} {label}", p.make(*args, extra_env=env))
                if not (p.path / "reports/demo/paper/MANIFEST.json").is_file():
                    # the baseline's make skipped a campaign it could not read and said 0
                    raise RuntimeError(f"{p.name}: the clean make built no report")
            add(f"{p.name} no-op", p.make())
            os.utime(p.path / "raw/demo/hydrostatic_3.bag")
            add(f"{p.name} touch: run + campaign pages", p.make(*p.pages()))
            add(f"{p.name} touch: report-paper", p.make())
    return times


def bench_jobs(new: Project, rounds: int) -> dict[str, list[float]]:
    """Clean builds of this tree with -j1 and with the default (-j per core), alternately,
    the server warm."""
    times: dict[str, list[float]] = {"clean -j1": [], "clean default -j": []}
    for _ in range(rounds):
        for label, args in (("clean -j1", ["-j1"]), ("clean default -j", [])):
            new.make("clean")
            times[label].append(new.make(*args))
            print(f"  {label}: {times[label][-1]:.2f} s", flush=True)
    return times


def bench_ingest(projects: list[Project], repeat: int, worker_dir: Path) -> dict[str, list]:
    from bench_ingest_bags import BODIES, ensure_bags

    bag = ensure_bags()["ROS1 .bag"]
    body = [a for name, topic in BODIES.items() for a in ("--body", f"{name}={topic}")]
    out = worker_dir / "x.parquet"
    new = projects[0]
    script = ROSBAGS_SCRIPT.format(bench=str(HERE))
    routes = {
        "rosbags highlevel process": ([str(VENV / "bin/python"), "-c", script, str(bag),
                                       str(out)], new.env, None),
        "new, warm worker": ([new.cli, "ingest", "mocap", str(bag), *body, "--out", str(out)],
                             new.env, None),
        "new, cold (RECONFLAB_WORKER=0)": (
            [new.cli, "ingest", "mocap", str(bag), *body, "--out", str(out)],
            {**new.env, "RECONFLAB_WORKER": "0"}, None),
    }
    for p in projects[1:]:
        routes["old (baseline) process"] = (
            [*p.cli.split(), "ingest", "mocap", str(bag), *body, "--out", str(out)], p.env,
            p.path)
    subprocess.run(routes["new, warm worker"][0], env=new.env, check=True)  # start a server
    time.sleep(8)  # let it preload
    times: dict[str, list] = {k: [] for k in routes}
    for _ in range(repeat):
        for label, (cmd, env, cwd) in routes.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, cwd=cwd, check=True, capture_output=True)
            times[label].append(time.perf_counter() - t0)
            print(f"  ingest {label}: {times[label][-1]:.3f} s", flush=True)
    return times


# --- --rebuild: the README's promises, against main ----------------------------------------

EPOCH = "1700000000"
DEMO_RAW = Path("/work/main/raw/demo")
STAT_MEMO = "processed/.signatures/stat.json"  # build state that records the clock


def tree_state(project: Path) -> dict[str, tuple[str, int]]:
    """SHA-256 and mtime_ns of every file below processed/ and reports/ (but the memo)."""
    import hashlib

    found = {}
    for d in ("processed", "reports"):
        for f in sorted((project / d).rglob("*")):
            rel = str(f.relative_to(project))
            if f.is_file() and rel != STAT_MEMO and rel != "processed/.lock":
                found[rel] = (hashlib.sha256(f.read_bytes()).hexdigest(), f.stat().st_mtime_ns)
    return found


def differ(a: dict[str, tuple[str, int]], b: dict[str, tuple[str, int]], mtimes: bool = False
           ) -> list[str]:
    """Paths whose bytes (and with ``mtimes`` mtimes) or presence differ."""
    i = slice(None) if mtimes else slice(0, 1)
    return sorted(p for p in set(a) | set(b) if (a.get(p) or ())[i] != (b.get(p) or ())[i])


def rebuild_projects(tmp: Path, baseline: str) -> list[Project]:
    """This tree (linked) and ``baseline`` (a detached git worktree), each with its demo."""
    raw = DEMO_RAW if (DEMO_RAW / "campaign.toml").is_file() else tmp / "raw-demo"
    if raw != DEMO_RAW:
        subprocess.run([str(VENV / "bin/reconflab"), "synth", str(raw), "--seed", "1"],
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, check=True,
                       capture_output=True)
    new, old = tmp / "new", tmp / "old"
    new.mkdir()
    for name in ("Makefile", "pyproject.toml", "model", "pipeline"):
        (new / name).symlink_to(ROOT / name)
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), baseline],
                   check=True, capture_output=True)
    projects = []
    for name, path in (("new", new), ("old", old)):
        workers = tmp / f"w-{name}"
        workers.mkdir(mode=0o700)  # the client uses only a private folder (0700)
        env = {k: v for k, v in os.environ.items()
               if not k.startswith(("MAKE", "RECONFLAB_WORKER"))}
        env.update(PYTHONPATH=str(ROOT if name == "new" else path), SOURCE_DATE_EPOCH=EPOCH,
                   RECONFLAB_WORKER_DIR=str(workers))
        (path / "raw").mkdir(exist_ok=True)
        shutil.copytree(raw, path / "raw" / "demo", copy_function=shutil.copy2)
        (path / ".venv-ready").touch()
        projects.append(Project(name, path, str(VENV / "bin/reconflab"), env))
    return projects


def ran(recipe: str) -> str:
    """``COMMAND RUN`` (or ``COMMAND``) of an echoed ``reconflab COMMAND MANIFEST [RUN] ...``."""
    words = recipe.split()[1:4]
    run = words[2].strip("'") if len(words) > 2 and not words[2].startswith("-") else ""
    return f"{words[0]} {run}".strip()


def bench_rebuild(projects: list[Project], repeat: int) -> tuple[dict, dict]:
    """The timings (case -> project -> seconds per round) and this tree's checks."""
    times: dict[str, dict[str, list[float]]] = {}
    checks: dict[str, object] = {}
    goal = "campaign-demo"

    def timed(case: str, p: Project, check: bool = True) -> None:
        t = p.make(goal, check=check)
        times.setdefault(case, {}).setdefault(p.name, []).append(t)
        print(f"  {p.name} {case}: {t:.2f} s", flush=True)

    new = projects[0]
    bag = new.path / "raw/demo/hydrostatic_1.bag"
    for _ in range(repeat):
        for p in projects:
            p.make("clean")
            timed("clean", p)
        first = tree_state(new.path)
        for p in projects:
            timed("no-op", p)
        for p in projects:
            os.utime(p.path / "raw/demo/hydrostatic_1.bag")
            timed("touched, content unchanged", p)
        checks["touched rewrote (files)"] = differ(first, tree_state(new.path), mtimes=True)
        original = bag.read_bytes()
        shutil.copyfile(new.path / "raw/demo/hydrostatic_2.bag", bag)
        before = tree_state(new.path)
        # another decay's bytes: a run that builds (a failed run would only fail make's end)
        timed("one bag's content changed (this tree)", new, check=False)
        checks["content change: make status"] = new.last.returncode
        checks["content change ran"] = sorted(
            ran(line) for line in new.last.stdout.splitlines() if "/reconflab " in line)
        checks["content change rewrote (files)"] = len(
            differ(before, tree_state(new.path), mtimes=True))
        bag.write_bytes(original)
        timed("its content restored (this tree)", new)
        checks["restored differs from clean (files)"] = differ(first, tree_state(new.path))
        new.make("clean")
        timed("second clean (this tree)", new)
        checks["second clean differs from first (files)"] = differ(first,
                                                                     tree_state(new.path))
        checks["files compared"] = len(first)
    return times, checks


def main_rebuild(args: argparse.Namespace) -> int:
    started = dt.datetime.now(dt.UTC)
    load_before = os.getloadavg()
    tmp = Path(tempfile.mkdtemp(prefix="bench-rebuild-"))
    baseline = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.baseline],
                              check=True, capture_output=True, text=True).stdout.strip()
    projects: list[Project] = []
    try:
        projects = rebuild_projects(tmp, baseline)
        times, checks = bench_rebuild(projects, args.repeat)
    finally:
        for p in projects:
            stop_servers(Path(p.env["RECONFLAB_WORKER_DIR"]))
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                        str(tmp / "old")], capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    load_after = os.getloadavg()
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                          capture_output=True, text=True).stdout.strip()
    print(f"\n`make campaign-demo`, wall s (median of {args.repeat}); old: {baseline} "
          f"({args.baseline}), new: {head} and its working tree; {os.cpu_count()} cores")
    print(f"{'case':<42}{'old s':>9}{'new s':>9}{'old/new':>9}")
    for case, by in times.items():
        o, n = by.get("old"), statistics.median(by["new"])
        cells = f"{statistics.median(o):>9.2f}{n:>9.2f}{statistics.median(o) / n:>8.1f}x" \
            if o else f"{'':>9}{n:>9.2f}"
        print(f"{case:<42}{cells}")
    for key, value in checks.items():
        print(f"{key}: {value if not isinstance(value, list) else (len(value), value[:5])}")
    print(f"{started.isoformat(timespec='minutes')}, load average (1/5/15 min) "
          f"{'/'.join(f'{v:.2f}' for v in load_before)} before, "
          f"{'/'.join(f'{v:.2f}' for v in load_after)} after (a shared machine: the load is "
          "other work)")
    from pipeline.core.io import Provenance, write_json

    out = args.out if args.out != RESULTS / "bench_make.json" else \
        RESULTS / "bench_make_rebuild.json"
    write_json(out, {"started_utc": started.isoformat(timespec="seconds"),
                     "baseline": baseline, "head": head, "make_s": times, "checks": checks,
                     "load_average_before": load_before, "load_average_after": load_after},
               Provenance("bench_make", parameters={"rebuild": True}))
    print(f"results: {out}")
    bad = [k for k, v in checks.items() if "differ" in k or "touched" in k if v]
    return 1 if bad else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="smoke test: no baseline, one clean build, one ingest each")
    parser.add_argument("--repeat", type=int, default=1, help="build rounds (default 1)")
    parser.add_argument("--ingest-repeat", type=int, default=5, help="ingest rounds")
    parser.add_argument("--baseline", default="6aa5338", help="baseline revision")
    parser.add_argument("--jobs-rounds", type=int, default=0, metavar="N",
                        help="also N rounds of clean builds with -j1 vs the default -j")
    parser.add_argument("--out", type=Path, default=RESULTS / "bench_make.json")
    parser.add_argument("--rebuild", action="store_true",
                        help="clean, no-op and touched-unchanged make against --baseline "
                             "(default: main), with this tree's byte-identity checks")
    args = parser.parse_args()
    if args.rebuild:
        if args.baseline == "6aa5338":
            args.baseline = "main"
        return main_rebuild(args)
    started = dt.datetime.now(dt.UTC)
    load_before = os.getloadavg()
    tmp = Path(tempfile.mkdtemp(prefix="bench-make-"))
    worker_dir = Path(tempfile.mkdtemp(prefix="bw", dir="/tmp"))
    baseline = None if args.quick else args.baseline
    projects: list[Project] = []
    try:
        projects, gen = setup(tmp, baseline, worker_dir)
        print("raw/demo generation: " + ", ".join(f"{k} {v:.1f} s" for k, v in gen.items()))
        builds = bench_builds(projects, 1 if args.quick else args.repeat, args.quick,
                              worker_dir)
        ingest = bench_ingest(projects, 1 if args.quick else args.ingest_repeat, worker_dir)
        jobs = bench_jobs(projects[0], args.jobs_rounds)
    finally:
        stop_servers(worker_dir)
        for p in projects[1:]:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            str(p.path)], capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.rmtree(worker_dir, ignore_errors=True)
    load_after = os.getloadavg()
    report(args, started, load_before, load_after, gen, builds, ingest, jobs)
    return 0


def report(args, started, load_before, load_after, gen, builds, ingest, jobs) -> None:
    from pipeline.core.io import Provenance, write_json

    def best(v: list[float]) -> float:
        return min(v)

    print(f"\nmake of the demo campaign (wall s, best of {args.repeat}); baseline "
          f"{args.baseline}; {os.cpu_count()} cores")
    print(f"{'case':<44}{'old s':>9}{'new s':>9}{'old/new':>9}")
    pairs = {"clean": "clean, no server", "no-op": "no-op",
             "touch: run + campaign pages": "touch: run + campaign pages",
             "touch: report-paper": "touch: report-paper"}
    for old_key, new_key in pairs.items():
        o, n = builds.get(f"old {old_key}"), builds[f"new {new_key}"]
        ratio = f"{best(o) / best(n):>8.1f}x" if o else f"{'':>9}"
        print(f"{new_key:<44}{best(o) if o else float('nan'):>9.2f}{best(n):>9.2f}{ratio}")
    print("(old: the baseline's own make, serial; new: make -j by default, the warm worker)")
    for key in sorted(k for k in builds if k.startswith("new clean") and "no server" not in k):
        print(f"{key[4:]:<44}{'':>9}{best(builds[key]):>9.2f}")
    print(f"\nwhole-process `ingest mocap` of the 300,000-message ROS1 bag, "
          f"{len(next(iter(ingest.values())))} interleaved rounds: wall s best, median; "
          "rosbags / route per round: median (range)")
    ref = ingest["rosbags highlevel process"]
    for label, v in ingest.items():
        ratios = [a / b for a, b in zip(ref, v, strict=True)]
        print(f"{label:<44}{best(v):>9.3f}{statistics.median(v):>9.3f}"
              f"{statistics.median(ratios):>8.1f}x ({min(ratios):.1f}-{max(ratios):.1f})")
    if any(jobs.values()):
        print(f"\nclean make of this tree, server warm, {args.jobs_rounds} alternating rounds:")
        for label, v in jobs.items():
            print(f"{label:<44}{best(v):>9.2f}{statistics.median(v):>9.2f}  "
                  + " ".join(f"{x:.1f}" for x in v))
    print("raw/demo generation (synth, wall s): "
          + ", ".join(f"{k} {v:.1f}" for k, v in gen.items()))
    print(f"{started.isoformat(timespec='minutes')}, load average (1/5/15 min) "
          f"{'/'.join(f'{v:.2f}' for v in load_before)} before, "
          f"{'/'.join(f'{v:.2f}' for v in load_after)} after")
    doc = {"started_utc": started.isoformat(timespec="seconds"), "baseline": args.baseline,
           "quick": args.quick, "load_average_before": load_before,
           "load_average_after": load_after, "generation_s": gen, "make_s": builds,
           "ingest_s": ingest, "jobs_s": jobs}
    write_json(args.out, doc, Provenance("bench_make", parameters={"quick": args.quick}),
               kind="benchmark")
    print(f"results: {args.out}")


if __name__ == "__main__":
    raise SystemExit(main())
