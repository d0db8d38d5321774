"""``reconflab simulate-run``: the run-matched simulation of one manifest run (make calls it)."""

from __future__ import annotations

import argparse
from pathlib import Path

import model
from pipeline.commands.origins import run_origins
from pipeline.core.errors import CompareError, Origin, located
from pipeline.core.manifest import load_run_campaign
from pipeline.core.stages import HYDROSTATIC, MOTION_KINDS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate-run", help="simulate a hydrostatic/hydrodynamic run from its measured state",
        description="Build RUN's scenario from MANIFEST (its scenario file, the thrust fits, the "
        "PWM commands) and the measured state at the release / onset (detected unless the "
        "manifest gives release_time_s / onset_time_s), simulate it and write the simulated pose "
        "table (sim time: t = 0 at the event; model frame). How the event, tilt and initial "
        "state were found is stored in the table's metadata (run_simulation).",
    )
    p.add_argument("manifest", type=Path, help="the campaign manifest")
    p.add_argument("run", help="the run name")
    p.add_argument("--measured", type=Path, required=True, help="the filtered pose table")
    p.add_argument("--pwm", type=Path, help="the run's PWM table (t, MODULE.THRUSTER in us)")
    p.add_argument("--fit", action="append", default=[], metavar="THRUSTER=FIT",
                   help="thrust-fit JSON for MODULE.THRUSTER (repeatable)")
    p.add_argument("--out", type=Path, required=True, help="sim.parquet (or .csv)")
    p.add_argument("--tilt", choices=("auto", "zero", "static", "joint"), default="auto",
                   help="tracking-frame tilt for the initial state (default: static for "
                   "hydrodynamic runs, zero for hydrostatic runs)")
    p.add_argument("--rate-hz", "--rate", dest="rate_hz", type=float, metavar="HZ",
                   help="output rate, Hz (default: the scenario's)")
    p.add_argument("--duration-s", "--duration", dest="duration_s", type=float, metavar="S",
                   help="simulated time after the event, s (default: to the end of the record)")
    p.set_defaults(func=run)


def parse_fits(items: list[str]) -> dict[str, Path]:
    """``MODULE.THRUSTER=FIT`` arguments -> {thruster: path}."""
    out: dict[str, Path] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or "." not in key or not value:
            raise CompareError(None, f"--fit takes MODULE.THRUSTER=FIT.json, e.g. "
                                     f"A.T1=fit.json; got {item!r}")
        out[key] = Path(value)
    return out


def run(args: argparse.Namespace) -> int:
    from pipeline.core.io import Provenance, check_out, existing, read_json, read_table, write_table
    from pipeline.runsim.simulate import SimOptions, Sources, check_scenario_bodies, simulate_run

    fit_paths = parse_fits(args.fit)
    inputs = [args.manifest, args.measured, *([args.pwm] if args.pwm else []),
              *fit_paths.values()]
    check_out(args.out, inputs)
    given = {"rate_hz": args.rate_hz, "duration_s": args.duration_s}
    flags = {k: Origin(args.measured, "--" + k.replace("_", "-"), v)
             for k, v in given.items() if v is not None}
    with located(args.measured, flags):
        options = SimOptions(tilt=args.tilt, **given)
    campaign, r = load_run_campaign(args.manifest, args.run)
    if r.kind not in MOTION_KINDS:
        raise CompareError(campaign.manifest, f"run {r.name!r} is a {r.kind} run; only "
                                              "hydrostatic and hydrodynamic runs are simulated")
    assert r.scenario is not None  # the manifest requires it for these kinds
    template = model.load_scenario(r.scenario)
    with located(r.scenario):
        check_scenario_bodies(template, list(r.bodies))
    measured = read_table(args.measured)
    pwm = read_table(args.pwm) if args.pwm else None
    fits = {k: read_json(v, "thrust_fit") for k, v in fit_paths.items()}
    manifest_time = r.release_time_s if r.kind == HYDROSTATIC else r.onset_time_s
    origins = run_origins(campaign, r, ("release_time_s", "onset_time_s", "pwm_channels",
                                        "thrust_fits"))
    with located(args.measured, origins):
        result = simulate_run(template, r.kind, list(r.bodies), measured,
                              manifest_time=manifest_time, pwm=pwm, fits=fits, options=options,
                              sources=Sources(args.measured, args.pwm, r.scenario, fit_paths))
    meta = dict(result.table.attrs.get("metadata", {}))
    meta.update(campaign=campaign.name, run=r.name, kind=r.kind, bodies=list(r.bodies),
                time="sim time, s: t = 0 at the event (run_simulation.event.t_event in the "
                     "measured table's time base)",
                run_simulation=result.record.to_document())
    params = {"run": r.name, "kind": r.kind, "tilt": args.tilt, "rate_hz": args.rate_hz,
              "duration_s": args.duration_s, "fits": {k: str(v) for k, v in fit_paths.items()},
              "manifest_time": manifest_time}
    write_table(args.out, result.table,
                Provenance("simulate", existing([*inputs, r.scenario]), params), metadata=meta)
    return 0
