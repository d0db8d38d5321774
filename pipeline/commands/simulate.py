"""``reconflab simulate``: simulate a model scenario and write the pose table."""

from __future__ import annotations

import argparse
from pathlib import Path

import model


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate", help="simulate a model scenario (TOML) and write the pose table",
        description="Simulate SCENARIO (docs/formats.md, 'Scenario file') with the "
        "Udwadia-Kalaba model and write the simulated pose table (t, per module pose, Euler "
        "angles, body velocities; per joint loads) as CSV or Parquet, with provenance.",
    )
    p.add_argument("scenario", type=Path, help="the scenario file (.toml)")
    p.add_argument("--out", type=Path, required=True, help="output table (.csv or .parquet)")
    p.add_argument("--duration-s", "--duration", dest="duration_s", type=float, default=None,
                   metavar="S", help="simulated time, s (default: the scenario's)")
    p.add_argument("--rate-hz", "--rate", dest="rate_hz", type=float, default=None,
                   metavar="HZ", help="output rate, Hz (default: the scenario's)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from model.scenario_files import scenario_files
    from pipeline.core.io import Provenance, check_table_path, write_table

    check_table_path(args.out)
    scenario = model.load_scenario(args.scenario)
    table = model.simulate(scenario, duration=args.duration_s, rate=args.rate_hz)
    files = [args.scenario, *scenario_files(args.scenario).parameter_files()]
    provenance = Provenance(
        stage="simulate",
        inputs=tuple(str(f) for f in files),
        parameters={"duration_s": args.duration_s, "rate_hz": args.rate_hz},
    )
    write_table(args.out, table, provenance, metadata=table.attrs.get("metadata", {}))
    return 0
