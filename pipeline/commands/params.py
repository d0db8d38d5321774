"""``reconflab params derive``: a vehicle's damping from the paper's Section IV rules.

Writes a vehicle file (the format of model/scenarios/vehicles/*.toml) whose damping is
derived by :func:`model.derive.derive_damping` (eqs. 28, 29, 30, 32), with a comment header
naming the rule of each value, or prints the table (``--print``): a prior for an
identification.
"""

from __future__ import annotations

import argparse
import os
import tomllib
from pathlib import Path
from typing import Any

import model
from model.errors import ParameterError
from model.params import SNAME_QUADRATIC
from pipeline.core.errors import PipelineError

UNITS_HELP = """units: rho kg/m^3, area m^2, C_d and xi 1, stiffness N m/rad, rotational
quadratic damping N m s^2/rad^2; derived X_u..Z_w N s/m, K_p..N_r N m s/rad, X_uu..Z_ww
N s^2/m^2. Rules: eq. 28 D_Q = 1/2 rho C_d A; eq. 29 D_L = 0.16 m/s * D_Q; eq. 30
K_p, M_q = 2 xi sqrt(k (I + I_A)), k = z_g W - z_b B; eq. 32 N_r = K_p / K_pp * N_rr.
K_pp, M_qq, N_rr are inputs (CFD), by default the vehicle file's."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("params", help="vehicle parameters: derive damping from rules of thumb",
                       description="Vehicle parameter tools.")
    psub = p.add_subparsers(dest="params_command", metavar="ACTION")
    psub.required = True
    d = psub.add_parser(
        "derive", help="damping from the paper's Section IV rules (eqs. 28-32)",
        description="Derive VEHICLE's linear and quadratic damping from the paper's Section "
        "IV rules and write a vehicle file with it (--out) or print a table (--print).",
        epilog=UNITS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    d.add_argument("vehicle", type=Path, help="the vehicle file (.toml)")
    out = d.add_mutually_exclusive_group(required=True)
    out.add_argument("--out", type=Path, help="the derived vehicle file to write (.toml)")
    out.add_argument("--print", action="store_true", help="print the table instead")
    d.add_argument("--rho", type=float, default=1000.0, metavar="KG_M3",
                   help="water density, kg/m^3 (default 1000)")
    d.add_argument("--cd", type=float, default=0.47, metavar="CD",
                   help="drag coefficient of every axis, 1 (default 0.47, a sphere)")
    d.add_argument("--area", type=float, default=None, metavar="M2",
                   help="projected area of every axis, m^2 (default: a sphere of the "
                   "displaced volume B / (rho g))")
    for axis in "xyz":
        d.add_argument(f"--cd-{axis}", type=float, default=None, metavar="CD",
                       help=f"C_d along {axis}, 1 (default --cd)")
        d.add_argument(f"--area-{axis}", type=float, default=None, metavar="M2",
                       help=f"projected area normal to {axis}, m^2 (default --area)")
    d.add_argument("--linear-speed", type=float, default=0.16, metavar="M_S",
                   help="eq. 29's factor D_L / D_Q, m/s (default 0.16)")
    for axis in ("roll", "pitch"):
        d.add_argument(f"--xi-{axis}", type=float, default=0.05, metavar="XI",
                       help=f"damping ratio of {axis}, 1 (default 0.05; the paper: 0.02-0.10)")
        d.add_argument(f"--stiffness-{axis}", type=float, default=None, metavar="NM_RAD",
                       help=f"restoring stiffness of {axis}, N m/rad (default z_g W - z_b B)")
    for name in ("K_pp", "M_qq", "N_rr"):
        d.add_argument(f"--{name.lower().replace('_', '')}", dest=name, type=float,
                       default=None, metavar="V",
                       help=f"{name}, N m s^2/rad^2 (default: the vehicle file's)")
    d.set_defaults(func=run)


def _per_axis(args: argparse.Namespace, name: str,
              default: float) -> tuple[float, float, float]:
    """``--NAME-x``, ``-y``, ``-z`` where given, else ``default`` (the unit of ``--NAME``)."""
    x, y, z = (default if (v := getattr(args, f"{name}_{a}")) is None else v for a in "xyz")
    return x, y, z


def run(args: argparse.Namespace) -> int:
    from model.derive import RULES, DragInputs, RotationInputs, derive_damping, sphere_area

    if args.out is not None:
        if args.out.suffix != ".toml":
            raise PipelineError(args.out, "the derived vehicle file must end in .toml")
        if args.out.exists() and args.out.resolve() == args.vehicle.resolve():
            raise PipelineError(args.out, "the output would overwrite the vehicle file; "
                                "choose another --out")
    params = model.load_module(args.vehicle)
    try:
        rho = args.rho
        if not rho > 0:  # the area's default divides by it
            raise ParameterError("rho", f"--rho must be > 0 kg/m^3, got {rho}")
        area = args.area if args.area is not None else sphere_area(params, rho)
        quad = [getattr(args, n) for n in ("K_pp", "M_qq", "N_rr")]
        quad = [params.quadratic_damping[3 + i] if v is None else v for i, v in enumerate(quad)]
        stiffness = None
        if args.stiffness_roll is not None or args.stiffness_pitch is not None:
            from model.derive import restoring_stiffness

            own = restoring_stiffness(params)
            stiffness = (own[0] if args.stiffness_roll is None else args.stiffness_roll,
                         own[1] if args.stiffness_pitch is None else args.stiffness_pitch)
        drag = DragInputs(
            cd=_per_axis(args, "cd", args.cd), area_m2=_per_axis(args, "area", area),
            rho_kg_m3=rho, linear_speed_m_s=args.linear_speed)
        rotation = RotationInputs(xi=(args.xi_roll, args.xi_pitch), quadratic=tuple(quad),
                                  stiffness=stiffness)
        derived = derive_damping(params, drag, rotation)
    except ParameterError as err:
        raise PipelineError(args.vehicle, err.message) from err
    inputs = {"rho_kg_m3": rho, "cd": list(drag.cd), "area_m2": list(drag.area_m2),
              "linear_speed_m_s": drag.linear_speed_m_s, "xi": list(rotation.xi),
              "stiffness_nm_rad": None if stiffness is None else list(stiffness)}
    rows = [f"{c.name:5s} = {c.value:<12.6g} {c.unit:14s} {c.rule}: {RULES[c.rule]}"
            for c in derived.coefficients]
    if args.print:
        print(f"{params.name} ({args.vehicle}): damping from Section IV rules")
        print("\n".join(rows))
        return 0
    with open(args.vehicle, "rb") as fh:
        doc = tomllib.load(fh)
    doc["linear_damping"] = {c.name: c.value for c in derived.coefficients[:6]}
    doc["quadratic_damping"] = {n: float(v) for n, v in
                                zip(SNAME_QUADRATIC, derived.quadratic, strict=True)}
    _rebase_fits(doc, args.vehicle.parent, args.out.parent)
    header = [f"Vehicle {params.name} from {args.vehicle}, damping derived by "
              "`reconflab params derive` (paper Section IV):",
              *(f"  {r}" for r in rows),
              "inputs: " + ", ".join(f"{k} = {_fmt(v)}" for k, v in inputs.items())]
    _write(args.out, doc, header, args.vehicle, inputs)
    return 0


def _fmt(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def _rebase_fits(doc: dict[str, Any], src: Path, dst: Path) -> None:
    """Thruster ``fit`` paths are relative to the file: keep them pointing at the same fit."""
    for t in doc.get("thrusters", []):
        if isinstance(t, dict) and "fit" in t:
            t["fit"] = os.path.relpath((src / str(t["fit"])).resolve(), dst.resolve())


def _write(out: Path, doc: dict[str, Any], header: list[str], vehicle: Path,
           inputs: dict[str, Any]) -> None:
    from pipeline.core.io import Provenance, write_text
    from pipeline.synth import tomlout  # compact arrays, like the hand-written vehicle files

    text = "".join(f"# {line}\n" for line in header) + "\n" + tomlout.dumps(doc)
    write_text(out, text, Provenance(stage="params derive", inputs=(str(vehicle),),
                                     parameters=inputs))
