"""Module parameter tables (paper Tables I and III) from the model's own parameters
(:func:`model.load_module`, :func:`model.load_scenario`): the values simulated."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import model
from model.parameters import ADDED_MASS, unit_of
from pipeline.report.table import Column, Table, pretty_unit

#: (row key, symbol as text, LaTeX symbol, unit, getter path)
_DOF = ("u", "v", "w", "p", "q", "r")
_AXIS = ("X", "Y", "Z", "K", "M", "N")


def _param_rows() -> list[tuple[str, str, str, str]]:
    def unit(path: str) -> str:
        return pretty_unit(unit_of(path))

    rows = []
    for a, d in zip(_AXIS, _DOF, strict=True):
        rows.append((f"quadratic_damping.{a}_{d}{d}", f"{a}_|{d}|{d}", rf"${a}_{{|{d}|{d}}}$",
                     unit(f"quadratic_damping.{a}_{d}{d}")))
    for a, d in zip(_AXIS, _DOF, strict=True):
        rows.append((f"linear_damping.{a}_{d}", f"{a}_{d}", rf"${a}_{{{d}}}$",
                     unit(f"linear_damping.{a}_{d}")))
    for i, (a, d) in enumerate(zip(_AXIS, _DOF, strict=True)):
        rows.append((f"added_mass.{i}", f"{a}_{d}̇", rf"${a}_{{\dot{{{d}}}}}$",
                     unit(f"added_mass.{ADDED_MASS[i]}")))
    for i, ax in enumerate("xyz"):
        rows.append((f"inertia.{i}", f"I_{ax}{ax}", rf"$I_{{{ax}{ax}}}$",
                     unit(f"inertia.{ax}{ax}")))
    rows.append(("bg_z", "BG_z = z_b − z_g", r"$\overline{BG}_z$", unit("r_b.z")))
    rows += [(k, s, tex, unit(k)) for k, s, tex in
             (("mass", "m", "$m$"), ("weight", "W", "$W$"), ("buoyancy", "B", "$B$"))]
    return rows


PARAMETER_ROWS = tuple(_param_rows())


def parameter_value(params: model.ModuleParams, key: str) -> float:
    """One parameter (a row key of :data:`PARAMETER_ROWS`) of a module, SI units."""
    group, _, name = key.partition(".")
    if group in ("quadratic_damping", "linear_damping"):
        return float(getattr(params, group)[_AXIS.index(name[0])])
    if group == "added_mass":
        return float(params.added_mass[int(name), int(name)])
    if group == "inertia":
        return float(params.inertia[int(name), int(name)])
    if key == "bg_z":
        return float(params.r_b[2] - params.r_g[2])
    if key in ("mass", "weight", "buoyancy"):
        return float(getattr(params, key))
    raise KeyError(key)


def parameter_table(sets: Mapping[str, model.ModuleParams], table_id: str, title: str,
                    notes: Iterable[str] = ()) -> Table:
    """Module parameters as in Tables I and III: one row per parameter, one column per set.

    Args:
        sets: column name (vehicle or module) -> the module's parameters.
        table_id: the table's id.
        title: its caption.
    """
    names = list(sets)
    cols = (Column("symbol", "Parameter", fmt="text"), Column("unit", "Unit", fmt="text"),
            *[Column(f"set{i}", n) for i, n in enumerate(names)])
    rows = [(symbol, unit, *[parameter_value(sets[n], key) for n in names])
            for key, symbol, _latex, unit in PARAMETER_ROWS]
    thrusters: dict[str, dict[str, model.Thruster]] = {}
    for n in names:
        for t in sets[n].thrusters:
            thrusters.setdefault(t.name, {})[n] = t
    for tname, by_set in thrusters.items():
        for label, unit in (("K_L", "N/µs"), ("K_Q", "N/µs²")):
            rows.append((f"{tname}: {label}", unit,
                         *[getattr(by_set[m].curve, label) if m in by_set else None
                           for m in names]))
    return Table(table_id, title, cols, tuple(rows), tuple(notes))


def latex_symbol(row_symbol: str) -> str | None:
    """The LaTeX symbol of a parameter row given its text symbol (for booktabs exports)."""
    for _key, symbol, latex, _unit in PARAMETER_ROWS:
        if symbol == row_symbol:
            return latex
    return None
