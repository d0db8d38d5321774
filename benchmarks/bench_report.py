"""Report speed: ``report-paper``, ``report-campaign`` and one ``report-run``, old against new.

"Old" is the repository at ``--old`` (default 6aa5338, before the report work), checked out
with ``git worktree add`` into a temporary folder and run by the same venv with
``PYTHONPATH`` pointing at it; "new" is this tree. Both read the same processed demo
campaign: ``processed/`` of this repository when it holds a built demo (``make``), else
one built into a temporary folder with the CLI (synth, ingest, filter, thrust, simulate,
compare, summarize; a few minutes).

Two measurements per command, each in a fresh process, old and new interleaved (their
order alternating between repetitions):

- whole process: ``python -c 'pipeline.cli.main(...)'`` as ``make`` runs it, interpreter
  start and imports included; wall time, and CPU time (user + sys of the process and of
  its worker processes, from ``getrusage(RUSAGE_CHILDREN)``);
- in process: the same command's ``main`` timed inside a process that has imported the
  libraries and pipeline modules first (what a warm fork server leaves); wall and CPU
  (its own and its workers').

Prints a table of medians and new/old ratios with the date and the load average, checks
that the paper folder's tables (.tex, .csv) are byte-identical between old and new and
that both export the same files, and writes ``benchmarks/results/bench_report.json``.

Run: ``.venv/bin/python benchmarks/bench_report.py [--quick] [--reps N] [--old REV]``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
OLD_REV = "6aa5338"
RUN = "hydrostatic_1"
TARGET_PAPER_S = 5.0

#: What a warm process has imported before the command runs (the in-process mode).
WARM_IMPORTS = """
import importlib
import matplotlib, matplotlib.figure, matplotlib.backends.backend_pdf
import matplotlib.backends.backend_svg, numpy, pandas, pyarrow.parquet, jinja2, scipy.special
for _name in ("pipeline.cli", "pipeline.core.io", "pipeline.core.manifest",
              "pipeline.core.layout", "pipeline.io", "pipeline.manifest", "pipeline.makerules",
              "pipeline.commands.report", "pipeline.report.render", "pipeline.report.inputs",
              "pipeline.report.campaign_page", "pipeline.report.run_page",
              "pipeline.report.paper_exports", "pipeline.report.figures",
              "pipeline.thrust.figure"):
    try:  # the old revision has the modules at their old places
        importlib.import_module(_name)
    except ImportError:
        pass
"""

#: Runs one command in process; prints {"wall": s, "cpu": s} (cpu: own + workers').
IN_PROCESS = WARM_IMPORTS + """
import json, resource, sys, time
from pipeline.cli import main
def cpu():
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime
c0, w0 = cpu(), time.perf_counter()
rc = main(sys.argv[1:])
w1, c1 = time.perf_counter(), cpu()
assert rc == 0, rc
print(json.dumps({"wall": w1 - w0, "cpu": c1 - c0}))
"""

WHOLE = "import sys\nfrom pipeline.cli import main\nsys.exit(main(sys.argv[1:]))\n"


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _env(src: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(src)
    return env


def _run(code: str, argv: list[str], src: Path, cwd: Path) -> tuple[float, float, str]:
    """(wall s, CPU s incl. workers, stdout) of ``python -c code argv`` with src first."""
    c0, w0 = _children_cpu(), time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, *argv], cwd=cwd, env=_env(src),
                       capture_output=True, text=True)
    w1, c1 = time.perf_counter(), _children_cpu()
    if p.returncode != 0:
        raise SystemExit(f"failed ({src}): {' '.join(argv)}\n{p.stderr[-2000:]}")
    return w1 - w0, c1 - c0, p.stdout


def _which(src: Path, cwd: Path) -> str:
    _, _, out = _run("import pipeline, sys; print(pipeline.__file__)", [], src, cwd)
    return out.strip()


# --- the processed demo ------------------------------------------------------------------


def _cli(argv: list[str], cwd: Path) -> None:
    _run(WHOLE, [str(a) for a in argv], ROOT, cwd)


def build_demo(base: Path) -> tuple[Path, Path]:
    """Generate the demo campaign and run every stage on it with the CLI, under ``base``."""
    sys.path.insert(0, str(ROOT))
    from pipeline.core.layout import run_paths
    from pipeline.core.manifest import load_campaign

    raw = base / "raw" / "demo"
    print(f"building a processed demo campaign in {base} (a few minutes) ...", flush=True)
    _cli(["synth", raw, "--seed", "1"], base)
    man = raw / "campaign.toml"
    c = load_campaign(man)
    proc = base / "processed"
    for name, r in c.runs.items():
        if r.kind == "thrust":
            o = run_paths(c, r, str(proc))
            _cli(["ingest-run", man, name, "--stream", "loadcell", "--out", o.loadcell], base)
            _cli(["filter-run", man, name, "--stream", "loadcell", "--in", o.loadcell,
                  "--out", o.loadcell_filtered], base)
            _cli(["thrust-run", man, name, "--in", o.loadcell_filtered, "--out", o.fit],
                 base)
    for name, r in c.runs.items():
        if r.kind == "thrust":
            continue
        o = run_paths(c, r, str(proc))
        _cli(["ingest-run", man, name, "--stream", "mocap", "--out", o.mocap], base)
        _cli(["filter-run", man, name, "--stream", "mocap", "--in", o.mocap, "--out",
              o.mocap_filtered], base)
        extra: list[str] = []
        if o.pwm is not None:
            _cli(["ingest-run", man, name, "--stream", "pwm", "--out", o.pwm], base)
            extra = ["--pwm", o.pwm]
        for thruster, fit_run in sorted(r.thrust_fits.items()):
            extra += ["--fit", f"{thruster}={run_paths(c, c.runs[fit_run], proc).fit}"]
        _cli(["simulate-run", man, name, "--measured", o.mocap_filtered, *extra,
              "--out", o.sim], base)
        _cli(["compare-run", man, name, "--sim", o.sim, "--measured", o.mocap_filtered,
              "--out", o.comparison], base)
    _cli(["summarize", man, "--processed", proc, "--out", proc / "demo" / "summary.json"], base)
    return man, proc


def demo(tmp: Path) -> tuple[Path, Path]:
    man, proc = ROOT / "raw" / "demo" / "campaign.toml", ROOT / "processed"
    if man.is_file() and (proc / "demo" / "summary.json").is_file():
        return man, proc
    return build_demo(tmp / "demo-build")


# --- the benchmark -----------------------------------------------------------------------


#: manifest keys renamed since the old revision (units in the names): new -> old
RENAMED_KEYS = {"neutral_pwm_us": "neutral_pwm", "start_pwm_us": "start_pwm",
                "stop_pwm_us": "stop_pwm", "step_pwm_us": "step_us",
                "levels_pwm_us": "levels_us", "deadband_us": "deadband",
                "pwm_range_us": "pwm_range"}


def old_manifest(man: Path, tmp: Path) -> Path:
    """The manifest as the old revision spells it, in a campaign folder of the same name
    whose other files link to the real ones (the processed layout keys on that name)."""
    folder = tmp / "old-raw" / man.parent.name
    folder.mkdir(parents=True)
    for f in man.parent.iterdir():
        if f.name != man.name:
            (folder / f.name).symlink_to(f.resolve())
    text = man.read_text(encoding="utf-8")
    for new, old in RENAMED_KEYS.items():
        text = re.sub(rf"^(\s*){new}(\s*=)", rf"\g<1>{old}\g<2>", text, flags=re.M)
    (folder / man.name).write_text(text, encoding="utf-8")
    return folder / man.name


def commands(man: Path, proc: Path, out: Path) -> dict[str, list[str]]:
    common = ["--processed", str(proc)]
    return {
        "report-paper": ["report-paper", str(man), *common, "--out",
                         str(out / "paper" / "MANIFEST.json")],
        "report-campaign": ["report-campaign", str(man), *common, "--out",
                            str(out / "index.html")],
        f"report-run {RUN}": ["report-run", str(man), RUN, *common, "--out",
                              str(out / "runs" / f"{RUN}.html")],
    }


def compare_paper(old: Path, new: Path) -> dict[str, object]:
    """Same exported files; tables byte-identical; figures listed with their sizes."""
    def names(d: Path) -> list[str]:
        return sorted(p.name for p in d.iterdir() if not p.name.endswith(".provenance.json"))

    a, b = names(old), names(new)
    tables = [n for n in a if n.endswith((".tex", ".csv"))]
    differing = [n for n in tables if n in b and (old / n).read_bytes() != (new / n).read_bytes()]
    return {"same_files": a == b, "files": len(a), "tables": len(tables),
            "tables_identical": not differing and a == b, "tables_differing": differing}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="one repetition of each")
    ap.add_argument("--reps", type=int, default=3, help="repetitions (default: %(default)s)")
    ap.add_argument("--old", default=OLD_REV, help="the old revision (default: %(default)s)")
    ap.add_argument("--out", type=Path, default=RESULTS / "bench_report.json")
    args = ap.parse_args()
    reps = 1 if args.quick else args.reps
    started = dt.datetime.now(dt.UTC)
    load0 = os.getloadavg()
    # a kill (SIGTERM) unwinds too, so the old revision's worktree is removed
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    with tempfile.TemporaryDirectory(prefix="bench-report-") as tmpdir:
        tmp = Path(tmpdir)
        old_src = tmp / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q",
                        str(old_src), args.old], check=True)
        try:
            man, proc = demo(tmp)
            cwd = tmp / "cwd"
            cwd.mkdir()
            srcs = {"old": old_src, "new": ROOT}
            where = {k: _which(s, cwd) for k, s in srcs.items()}
            assert where["old"].startswith(str(old_src)), where
            assert where["new"].startswith(str(ROOT)), where
            mans = {"old": old_manifest(man, tmp), "new": man}
            cmds = {k: commands(mans[k], proc, tmp / "out" / k) for k in srcs}
            times: dict[str, dict[str, dict[str, list[float]]]] = {}
            for rep in range(reps):
                order = ("old", "new") if rep % 2 == 0 else ("new", "old")
                for name in cmds["new"]:
                    for mode, code in (("whole", WHOLE), ("in-process", IN_PROCESS)):
                        for k in order:
                            wall, cpu, out = _run(code, cmds[k][name], srcs[k], cwd)
                            if mode == "in-process":
                                inner = json.loads(out.strip().splitlines()[-1])
                                wall, cpu = inner["wall"], inner["cpu"]
                            d = times.setdefault(f"{name} | {mode}", {}).setdefault(
                                k, {"wall": [], "cpu": []})
                            d["wall"].append(wall)
                            d["cpu"].append(cpu)
                            print(f"  rep {rep + 1}/{reps} {name:28s} {mode:10s} {k}: "
                                  f"{wall:6.2f} s wall {cpu:6.2f} s CPU", flush=True)
            check = compare_paper(tmp / "out" / "old" / "paper", tmp / "out" / "new" / "paper")
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                            str(old_src)], check=False)
    load1 = os.getloadavg()
    rows = []
    for key, d in times.items():
        med = {k: {m: statistics.median(v[m]) for m in ("wall", "cpu")} for k, v in d.items()}
        rows.append({"what": key, **{f"{k}_{m}_s": med[k][m] for k in med for m in med[k]},
                     "wall_ratio": med["new"]["wall"] / med["old"]["wall"],
                     "cpu_ratio": med["new"]["cpu"] / med["old"]["cpu"],
                     "samples": d})
    print()
    print(f"{started:%Y-%m-%d %H:%M} UTC, {os.cpu_count()} cores, load average "
          f"{load0[0]:.1f} / {load0[1]:.1f} / {load0[2]:.1f} at the start, "
          f"{load1[0]:.1f} / {load1[1]:.1f} / {load1[2]:.1f} at the end; "
          f"median of {reps}; old = {args.old}")
    print()
    print("| command | mode | old wall s | new wall s | new/old | old CPU s | new CPU s "
          "| new/old |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        name, mode = r["what"].split(" | ")
        print(f"| {name} | {mode} | {r['old_wall_s']:.2f} | {r['new_wall_s']:.2f} | "
              f"{r['wall_ratio']:.2f} | {r['old_cpu_s']:.2f} | {r['new_cpu_s']:.2f} | "
              f"{r['cpu_ratio']:.2f} |")
    print()
    paper = next(r for r in rows if r["what"] == "report-paper | whole")
    print(f"report-paper whole process: {paper['new_wall_s']:.2f} s wall (target < "
          f"{TARGET_PAPER_S:g} s: {'met' if paper['new_wall_s'] < TARGET_PAPER_S else 'not met'})")
    print(f"paper exports: {check['files']} files in both: {check['same_files']}; "
          f"{check['tables']} tables byte-identical: {check['tables_identical']}")
    rev = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                         capture_output=True, text=True).stdout.strip()
    doc = {"benchmark": "bench_report", "started_utc": started.isoformat(timespec="seconds"),
           "load_average_start": load0, "load_average_end": load1, "cpus": os.cpu_count(),
           "python": platform.python_version(), "new_revision": rev, "old_revision": args.old,
           "repetitions": reps, "processed": str(proc), "rows": rows, "paper_check": check}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.out}")
    if not check["tables_identical"]:
        print("ERROR: the paper tables differ between old and new", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    shutil.which("git") or sys.exit("git is needed (git worktree add)")
    sys.exit(main())
