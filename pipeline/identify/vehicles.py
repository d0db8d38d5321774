"""Identified vehicle files: the vehicle's module file with the identified values written in.

The file keeps the original's keys and order; a changed entry gets the identified value
(inertia and added mass as 3 / 6 diagonal numbers or the matrix, as the original gives them).
A thruster's misalignment becomes its rotated ``direction``; its thrust scale the
``thrust_scale`` key of the module format; relative ``fit = ...`` paths are rewritten for
the new location. :func:`model.load_module` reads the result as it is.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from model.parameters import ADDED_MASS, AXES, INERTIA, with_values
from model.params import ModuleParams


def _set_matrix(doc: dict[str, Any], key: str, i: int, j: int, value: float) -> None:
    v = doc[key]
    if isinstance(v, list) and v and isinstance(v[0], list):
        v[i][j] = value
        v[j][i] = value
    else:
        v[i] = value


def identified_document(doc: Mapping[str, Any], nominal: ModuleParams,
                        values: Mapping[str, float], source: Path, target: Path
                        ) -> dict[str, Any]:
    """The module document ``doc`` (read from ``source``) with ``values`` ({PATH: value})
    written in, for a file at ``target``."""
    out: dict[str, Any] = {k: (list(map(lambda r: list(r) if isinstance(r, list) else r, v))
                               if isinstance(v, list) else v) for k, v in doc.items()}
    for k in ("linear_damping", "quadratic_damping"):
        out[k] = dict(doc[k])
    out["thrusters"] = [dict(t) for t in doc.get("thrusters", [])]
    new = with_values(nominal, values)
    for path, value in values.items():
        head, _, rest = path.partition(".")
        if head in ("mass", "weight", "buoyancy"):
            out[head] = float(value)
        elif head == "inertia":
            _set_matrix(out, "inertia", *INERTIA[rest], float(value))
        elif head == "added_mass":
            i = ADDED_MASS.index(rest)
            _set_matrix(out, "added_mass", i, i, float(value))
        elif head in ("linear_damping", "quadratic_damping"):
            out[head][rest] = float(value)
        elif head in ("r_g", "r_b"):
            out[head] = list(out[head])
            out[head][AXES.index(rest)] = float(value)
    for t in out["thrusters"]:
        th = new.thruster(t["name"])
        changed = {p.rsplit(".", 1)[-1]: v for p, v in values.items()
                   if p.startswith(f"thrusters.{t['name']}.")}
        if "yaw_deg" in changed or "pitch_deg" in changed:
            t["direction"] = [float(x) for x in th.direction]
        for a in AXES:
            if f"position.{a}" in {p.split(f"thrusters.{t['name']}.", 1)[-1]
                                   for p in values}:
                t["position"] = [float(x) for x in th.position]
        for key in ("K_L", "K_Q"):
            if key in changed:
                t[key] = float(changed[key])
        if "thrust_scale" in changed:
            t["thrust_scale"] = float(changed["thrust_scale"]) * float(t.get("thrust_scale",
                                                                           1.0))
        if "fit" in t and not Path(str(t["fit"])).is_absolute():
            t["fit"] = os.path.relpath(source.parent / str(t["fit"]), target.parent)
    if not out["thrusters"]:
        del out["thrusters"]
    return out


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write {v} to TOML")
        return repr(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps(doc: Mapping[str, Any], header: str = "") -> str:
    """A module document as TOML: scalars and arrays, then tables, then [[thrusters]]."""
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    tables = {k: v for k, v in doc.items() if isinstance(v, Mapping)}
    arrays = {k: v for k, v in doc.items()
              if isinstance(v, list) and v and all(isinstance(x, Mapping) for x in v)}
    for k, v in doc.items():
        if k not in tables and k not in arrays:
            lines.append(f"{k} = {_value(v)}")
    for k, v in tables.items():
        lines += ["", f"[{k}]", *(f"{kk} = {_value(vv)}" for kk, vv in v.items())]
    for k, items in arrays.items():
        for item in items:
            lines += ["", f"[[{k}]]", *(f"{kk} = {_value(vv)}" for kk, vv in item.items())]
    return "\n".join(lines) + "\n"


def identified_vehicle_text(source: Path, nominal: ModuleParams, values: Mapping[str, float],
                            target: Path, note: str) -> str:
    """The identified vehicle file's text (``values``: {PATH: value} of this vehicle)."""
    doc = tomllib.loads(source.read_text(encoding="utf-8"))
    return dumps(identified_document(doc, nominal, values, source, target), note)
