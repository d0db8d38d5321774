"""``reconflab simulate-run``: the run-matched simulation of one manifest run (make calls it)."""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator
from pathlib import Path

from pipeline.core.errors import CompareError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate-run", help="simulate a hydrostatic/hydrodynamic run from its measured state",
        description="Build RUN's scenario from MANIFEST (its scenario file, the thrust fits, the "
        "PWM commands) and the measured state at the release / onset (detected unless the "
        "manifest gives release_time / onset_time), simulate it and write the simulated pose "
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
    p.add_argument("--rate", type=float, metavar="HZ", help="output rate (default: scenario's)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated time after the event (default: to the end of the record)")
    p.set_defaults(func=run)


@contextlib.contextmanager
def located(where: Path) -> Iterator[None]:
    """Give library CompareErrors that name no file the file being processed."""
    try:
        yield
    except CompareError as err:
        if err.path is None:  # the library's errors name no file (pipeline.core.errors)
            raise err.at(where) from err
        if Path(err.path).exists():
            raise
        raise CompareError(where, f"{err.path}: {err.message}") from err


def parse_fits(items: list[str]) -> dict[str, Path]:
    """``MODULE.THRUSTER=FIT`` arguments -> {thruster: path}."""
    out: dict[str, Path] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or "." not in key or not value:
            raise CompareError(item, "--fit takes MODULE.THRUSTER=FIT.json, e.g. A.T1=fit.json")
        out[key] = Path(value)
    return out


def run(args: argparse.Namespace) -> int:
    import model
    from pipeline.core.io import Provenance, check_out, existing, read_json, read_table, write_table
    from pipeline.core.manifest import load_campaign
    from pipeline.runsim.simulate import SimOptions, check_scenario_bodies, simulate_run

    fit_paths = parse_fits(args.fit)
    inputs = [args.manifest, args.measured, *([args.pwm] if args.pwm else []),
              *fit_paths.values()]
    check_out(args.out, inputs)
    campaign = load_campaign(args.manifest)
    r = campaign.run(args.run)
    if r.kind not in ("hydrostatic", "hydrodynamic"):
        raise CompareError(campaign.manifest, f"run {r.name!r} is a {r.kind} run; only "
                                              "hydrostatic and hydrodynamic runs are simulated")
    assert r.scenario is not None  # the manifest requires it for these kinds
    template = model.load_scenario(r.scenario)
    check_scenario_bodies(template, list(r.bodies), str(r.scenario))
    measured = read_table(args.measured)
    pwm = read_table(args.pwm) if args.pwm else None
    fits = {k: read_json(v) for k, v in fit_paths.items()}
    with located(args.measured):
        options = SimOptions(tilt=args.tilt, rate=args.rate, duration=args.duration)
        manifest_time = r.release_time if r.kind == "hydrostatic" else r.onset_time
        result = simulate_run(template, r.kind, list(r.bodies), measured,
                              manifest_time=manifest_time, pwm=pwm, fits=fits,
                              options=options, where=str(args.measured))
    meta = dict(result.table.attrs.get("metadata", {}))
    meta.update(campaign=campaign.name, run=r.name, kind=r.kind, bodies=list(r.bodies),
                time="sim time, s: t = 0 at the event (run_simulation.event.t_event in the "
                     "measured table's time base)",
                run_simulation=result.metadata())
    params = {"run": r.name, "kind": r.kind, "tilt": args.tilt, "rate": args.rate,
              "duration": args.duration, "fits": {k: str(v) for k, v in fit_paths.items()},
              "manifest_time": manifest_time}
    write_table(args.out, result.table,
                Provenance("simulate", existing([*inputs, r.scenario]), params), metadata=meta)
    return 0
