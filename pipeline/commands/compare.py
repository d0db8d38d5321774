"""``reconflab compare-run`` (a manifest run, called by make) and ``reconflab compare``
(any simulated and measured pose tables)."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import model
from pipeline.commands.origins import run_origins
from pipeline.core.errors import CompareError, located
from pipeline.core.manifest import load_run_campaign
from pipeline.core.stages import HYDROSTATIC, MOTION_KINDS

if TYPE_CHECKING:  # the stage modules are imported when the command runs (start-up time)
    from collections.abc import Sequence

    import pandas as pd

    from pipeline.compare.compare import CompareOptions, JointGeometry
    from pipeline.runsim.events import EventReport
    from pipeline.runsim.record import RunSimulation


def _window(text: str) -> tuple[float, float]:
    a, sep, b = text.partition(":")
    try:
        lo, hi = float(a), float(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:END in s, got {text!r}") from None
    if not sep or hi <= lo:
        raise argparse.ArgumentTypeError(f"expected START:END with END > START, got {text!r}")
    return lo, hi


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="comparison.json")
    p.add_argument("--window", type=_window, metavar="A:B",
                   help="compared window, s after the event (default: all of the overlap)")
    p.add_argument("--align-window", type=_window, metavar="A:B",
                   help="window of the frame alignment, s after the event (default: --window)")
    p.add_argument("--alignment", choices=("auto", "umeyama", "initial"), default="auto",
                   help="frame alignment applied: umeyama (trajectory least squares) or "
                   "initial (the pose at the event); auto: initial for hydrodynamic runs, "
                   "umeyama for hydrostatic runs")
    p.add_argument("--rotation", choices=("auto", "rigid", "yaw"), default="auto",
                   help="Umeyama rotation: rigid (6 DOF) or yaw (the simulation's tilt kept); "
                   "auto: yaw when the simulation assumed zero tilt, else rigid")
    p.add_argument("--joint-distance-mm", type=float, default=5.0,
                   help="joint flagged when the centre distance varies more (default 5 mm)")
    p.add_argument("--joint-angle-deg", type=float, default=1.0,
                   help="joint flagged when the relative attitude varies more (default 1 deg)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare-run", help="compare a run's simulation with its measurement (called by make)",
        description="Align the measured poses of RUN with its simulation (time: the event "
        "stored by simulate-run; frame: Umeyama least squares over the window) and write the "
        "metrics: MSE/RMSE per channel and per run, free-decay period, logarithmic decrement "
        "and equilibrium, joint integrity (docs/formats.md, Comparison JSON).",
    )
    p.add_argument("manifest", type=Path, help="the campaign manifest")
    p.add_argument("run", help="the run name")
    p.add_argument("--sim", type=Path, required=True, help="sim.parquet from simulate-run")
    p.add_argument("--measured", type=Path, required=True, help="the filtered pose table")
    _common(p)
    p.set_defaults(func=run_compare_run)
    c = sub.add_parser(
        "compare", help="compare a simulated and a measured pose table",
        description="Compare SIM (sim time, model frame) with MEASURED (tracking frame). The "
        "event time, kind and bodies come from SIM's metadata when it was written by "
        "simulate-run; otherwise give them.",
    )
    c.add_argument("sim", type=Path, help="simulated pose table")
    c.add_argument("measured", type=Path, help="measured pose table")
    c.add_argument("--t-event", type=float, metavar="S",
                   help="measured time of sim t = 0 (default: from SIM, else detected)")
    c.add_argument("--kind", choices=MOTION_KINDS,
                   help="run kind (default: from SIM's metadata)")
    c.add_argument("--bodies", help="comma-separated bodies (default: SIM's modules)")
    c.add_argument("--scenario", type=Path, help="scenario file, for the joint check")
    _common(c)
    c.set_defaults(func=run_compare)


def _check_json_out(out: Path, inputs: list[Path]) -> None:
    if out.suffix != ".json":
        raise CompareError(out, "the comparison is JSON; name the output *.json")
    for p in inputs:
        if p.exists() and p.resolve() == out.resolve():
            raise CompareError(out, "the output would overwrite an input; choose another --out")


def _setup(sim_path: Path, sim: pd.DataFrame) -> RunSimulation | None:
    """The simulation's run_simulation record (None: not written by simulate-run)."""
    from pipeline.runsim.record import run_simulation_of

    return run_simulation_of(sim, sim_path)


def _options(args: argparse.Namespace) -> CompareOptions:
    from pipeline.compare.compare import CompareOptions
    from pipeline.compare.joints import JointThresholds

    return CompareOptions(window=args.window, align_window=args.align_window,
                          alignment=args.alignment, rotation=args.rotation,
                          joint_thresholds=JointThresholds(args.joint_distance_mm / 1000.0,
                                                           args.joint_angle_deg))


def _joints(scenario: model.Scenario) -> list[JointGeometry]:
    from pipeline.compare.compare import JointGeometry

    return [JointGeometry(j.name, j.a, j.b, j.r_a, j.r_b, j.q_rel) for j in scenario.joints]


def _event(setup: RunSimulation | None, measured: pd.DataFrame, bodies: Sequence[str],
           kind: str, t_event: float | None, manifest_time: float | None) -> EventReport:
    """The time alignment: given, else the simulation's, else detected in the measurement."""
    from pipeline.runsim.events import EventReport, find_event
    from pipeline.runsim.simulate import KIND_EVENT

    event_name = KIND_EVENT[kind]
    if t_event is not None:
        return EventReport(event_name, t_event, "given (--t-event)", False, None, None,
                           "given", None)
    if setup is not None:
        return setup.event
    return find_event(measured, bodies, event_name, manifest_time)


def _params(args: argparse.Namespace, **extra: Any) -> dict[str, Any]:
    return {"window": args.window, "align_window": args.align_window,
            "alignment": args.alignment, "rotation": args.rotation,
            "joint_distance_mm": args.joint_distance_mm,
            "joint_angle_deg": args.joint_angle_deg, **extra}


def run_compare_run(args: argparse.Namespace) -> int:
    from pipeline.compare.compare import CompareSources, compare
    from pipeline.compare.result import write_comparison
    from pipeline.core.io import Provenance, read_table
    from pipeline.runsim.simulate import check_scenario_bodies

    _check_json_out(args.out, [args.manifest, args.sim, args.measured])
    options = _options(args)
    campaign, r = load_run_campaign(args.manifest, args.run)
    if r.kind not in MOTION_KINDS:
        raise CompareError(campaign.manifest, f"run {r.name!r} is a {r.kind} run; only "
                                              "hydrostatic and hydrodynamic runs are compared")
    assert r.scenario is not None
    scenario = model.load_scenario(r.scenario)
    bodies = list(r.bodies)
    with located(r.scenario):
        check_scenario_bodies(scenario, bodies)
    sim = read_table(args.sim)
    measured = read_table(args.measured)
    meta = sim.attrs.get("metadata", {}) or {}
    if meta.get("run") not in (None, r.name):
        raise CompareError(args.sim, f"this simulation is of run {meta.get('run')!r}, not "
                                     f"{r.name!r}; rebuild it with simulate-run")
    setup = _setup(args.sim, sim)
    manifest_time = r.release_time_s if r.kind == HYDROSTATIC else r.onset_time_s
    with located(args.measured, run_origins(campaign, r, ("release_time_s", "onset_time_s"))):
        event = _event(setup, measured, bodies, r.kind, None, manifest_time)
        result = compare(sim, measured, bodies, r.kind, event, _joints(scenario), setup,
                         options, run=r.name, sources=CompareSources(args.sim, args.measured))
    write_comparison(args.out, replace(result, campaign=campaign.name), Provenance(
        "compare", (str(args.manifest), str(args.sim), str(args.measured), str(r.scenario)),
        _params(args, run=r.name)))
    return 0


def run_compare(args: argparse.Namespace) -> int:
    from pipeline.compare.compare import CompareSources, compare
    from pipeline.compare.result import write_comparison
    from pipeline.core.io import Provenance, existing, read_table

    _check_json_out(args.out, [args.sim, args.measured])
    options = _options(args)
    sim = read_table(args.sim)
    measured = read_table(args.measured)
    meta = sim.attrs.get("metadata", {}) or {}
    kind = args.kind or meta.get("kind")
    if kind not in MOTION_KINDS:
        raise CompareError(args.sim, "the run kind is unknown; give --kind hydrostatic or "
                                     "--kind hydrodynamic")
    if args.bodies:
        bodies = [b.strip() for b in args.bodies.split(",") if b.strip()]
    else:
        bodies = list(meta.get("bodies") or meta.get("modules") or [])
    if not bodies:
        raise CompareError(args.sim, "no bodies named in the table's metadata; give --bodies")
    joints = _joints(model.load_scenario(args.scenario)) if args.scenario else []
    setup = _setup(args.sim, sim)
    with located(args.measured):
        event = _event(setup, measured, bodies, kind, args.t_event, None)
        result = compare(sim, measured, bodies, kind, event, joints, setup, options,
                         run=str(meta.get("run", "")),
                         sources=CompareSources(args.sim, args.measured))
    write_comparison(args.out, result, Provenance(
        "compare", existing([args.sim, args.measured, *([args.scenario] if args.scenario
                                                        else [])]),
        _params(args, t_event=args.t_event, kind=kind, bodies=bodies)))
    return 0
