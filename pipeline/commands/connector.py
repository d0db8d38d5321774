"""``reconflab connector derive``: a scenario connector's derived body (model.connectors).

Prints the connector's mass, inertia, weight, buoyancy, added mass and damping with the rule
or measurement behind each value, or writes them (``--out``) as a module parameter file (the
format of model/scenarios/vehicles/*.toml) with that account as its comment header.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import model
from model.params import SNAME_LINEAR, SNAME_QUADRATIC
from pipeline.core.errors import PipelineError

RULES = {
    "mass": "density x material volume (+ the water in a flooded bore)",
    "weight": "material mass x g",
    "buoyancy": "rho_w g x outer volume (sealed) or material volume (flooded)",
    "inertia": "uniform material about the CG (+ the bore's water slug, flooded)",
    "centre_of_buoyancy": "the centroid, at the CG",
    "added_mass": "strip theory rho pi a^2 per length across (cylinder, tube); rho V/2 (sphere)",
    "quadratic_damping": "1/2 rho C_d D l across, rho C_d D (l/2)^4/4 rotation (eq. 28)",
    "linear_damping": "linear_speed x quadratic (eq. 29)",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("connector", help="connector bodies: derive one from its geometry",
                       description="Connector body tools (docs/connectors.md).")
    csub = p.add_subparsers(dest="connector_command", metavar="ACTION")
    csub.required = True
    d = csub.add_parser(
        "derive", help="print or write a scenario connector's derived body",
        description="Derive connector NAME of SCENARIO from its geometry (mass, inertia, "
        "weight, buoyancy, added mass, drag) and print it, or write it as a module parameter "
        "file (--out).")
    d.add_argument("scenario", type=Path, help="the scenario file (.toml)")
    d.add_argument("name", help="the connector's name ([connectors.NAME])")
    d.add_argument("--out", type=Path, default=None,
                   help="write the body as a module parameter file (.toml) instead")
    d.set_defaults(func=run)


def _fmt(value: Any) -> str:
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def rows(body: Any) -> list[str]:
    """One line per quantity: name, value, unit, and the rule or "measured"."""
    from model.parameters import unit_of

    quantities = [
        ("mass", body.mass, unit_of("mass")),
        ("weight", body.weight, unit_of("weight")),
        ("buoyancy", body.buoyancy, unit_of("buoyancy")),
        ("inertia", np.diag(body.inertia) if np.allclose(body.inertia, np.diag(
            np.diag(body.inertia))) else body.inertia, unit_of("inertia")),
        ("centre_of_buoyancy", body.centre_of_buoyancy, unit_of("r_b")),
        ("added_mass", np.diag(body.added_mass) if np.allclose(body.added_mass, np.diag(
            np.diag(body.added_mass))) else body.added_mass,
         f"{unit_of('added_mass.X')}, {unit_of('added_mass.K')}"),
        ("linear_damping", dict(zip(SNAME_LINEAR, body.linear_damping.tolist(), strict=True)),
         "SNAME"),
        ("quadratic_damping", dict(zip(SNAME_QUADRATIC, body.quadratic_damping.tolist(),
                                       strict=True)), "SNAME"),
    ]
    out = []
    for name, value, unit in quantities:
        how = "measured" if name in body.measured else RULES[name]
        if isinstance(value, dict):
            value = "{" + ", ".join(f"{k} = {v:.6g}" for k, v in value.items()) + "}"
        out.append(f"{name} = {_fmt(value)} {unit}: {how}")
    if body.entrained_water:
        out.append(f"entrained water = {body.entrained_water:.6g} kg (in mass, not in weight)")
    return out


def run(args: argparse.Namespace) -> int:
    if args.out is not None:
        if args.out.suffix != ".toml":
            raise PipelineError(args.out, "the derived module file must end in .toml")
        if args.out.exists() and args.out.resolve() == args.scenario.resolve():
            raise PipelineError(args.out, "the output would overwrite the scenario; "
                                "choose another --out")
    scenario = model.load_scenario(args.scenario)
    if args.name not in scenario.connectors:
        known = ", ".join(scenario.connectors) or "none"
        raise PipelineError(args.scenario, f"no [connectors.{args.name}]; its connectors: "
                            f"{known}")
    body = scenario.connectors[args.name]
    lines = rows(body)
    title = (f"connector {body.name} of {args.scenario} ({body.geometry.shape} between "
             f"{body.a} and {body.b}), derived by `reconflab connector derive`:")
    if args.out is None:
        print(title)
        print("\n".join(f"  {line}" for line in lines))
        return 0
    _write(args.out, body, [title, *(f"  {line}" for line in lines)], args.scenario)
    return 0


def module_document(body: Any) -> dict[str, Any]:
    """The body as a module parameter file's table (docs/formats.md)."""
    m = body.module

    def compact(a: Any) -> list[Any]:  # a diagonal matrix as its diagonal, as files write it
        values: list[Any] = np.diag(a).tolist() if np.array_equal(a, np.diag(np.diag(a))) \
            else a.tolist()
        return values

    return {
        "name": body.name,
        "description": f"connector {body.name}: {body.geometry.shape}",
        "mass": float(m.mass),
        "weight": float(m.weight),
        "buoyancy": float(m.buoyancy),
        "inertia": compact(m.inertia),
        "added_mass": compact(m.added_mass),
        "r_g": [0.0, 0.0, 0.0],
        "r_b": m.r_b.tolist(),
        "linear_damping": dict(zip(SNAME_LINEAR, m.linear_damping.tolist(), strict=True)),
        "quadratic_damping": dict(zip(SNAME_QUADRATIC, m.quadratic_damping.tolist(),
                                      strict=True)),
    }


def _write(out: Path, body: Any, header: list[str], scenario: Path) -> None:
    from pipeline.core.io import Provenance, write_text
    from pipeline.synth import tomlout

    text = "".join(f"# {line}\n" for line in header) + "\n" + tomlout.dumps(module_document(body))
    write_text(out, text, Provenance(stage="connector derive", inputs=(str(scenario),),
                                     parameters={"connector": body.name}))
