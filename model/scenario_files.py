"""The files a scenario references, found as :func:`model.load_scenario` reads them.

A scenario names each module's parameter file (``[modules.NAME] params = ...``, relative to
the scenario) and every thruster may name its thrust-fit document (``fit = ...``, relative
to the file holding the thruster: the module file, or the scenario for a module without
``params``; a scenario's inline ``thrusters`` replace the module file's, and are still read
relative to the module file, as the loader does). The make rules depend on these files, the
report tabulates the module files, the simulation records them as its inputs.

Standard library only and tolerant: a file that cannot be read names nothing here (the
loader reports it, with its key, when the scenario is loaded).
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Reference:
    """A file a scenario references.

    Attributes:
        path: the file, absolute (resolved).
        key: the key naming it, e.g. ``modules.A.params`` or ``thrusters[0].fit`` (in a
            module file), ``modules.A.thrusters[0].fit`` (inline in the scenario).
        source: the file holding that key, absolute.
        module: the scenario's module the file belongs to.
        spelled: the file as the key spells it, joined to the folder of its source as the
            scenario's path was given (not resolved: what a provenance record names).
    """

    path: Path
    key: str
    source: Path
    module: str
    spelled: Path

    @property
    def is_params(self) -> bool:
        """Whether it is a module parameter file (else a thrust-fit document)."""
        return self.key.endswith(".params")


@dataclass(frozen=True)
class ScenarioFiles:
    """What a scenario file references.

    Attributes:
        scenario: the scenario file, as given.
        references: the referenced files in the scenario's order (each module's parameter
            file, then its thrusters' fits); a file shared by two modules is listed twice.
        tomls: the TOML files read to find them: the scenario (resolved) and its module
            files, existing or not.
        modules: the scenario's module names, in its order.
    """

    scenario: Path
    references: tuple[Reference, ...]
    tomls: tuple[Path, ...]
    modules: tuple[str, ...]

    def module_files(self) -> dict[str, Path]:
        """Module name -> its parameter file, or the scenario itself for a module defined
        inline."""
        params = {r.module: r.path for r in self.references if r.is_params}
        return {m: params.get(m, self.scenario) for m in self.modules}

    def parameter_files(self) -> list[Path]:
        """The distinct module parameter files, in the scenario's order, as spelled
        (:attr:`Reference.spelled`)."""
        return list(dict.fromkeys(r.spelled for r in self.references if r.is_params))


def _read_toml(path: Path) -> dict[str, Any] | None:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None


def scenario_files(scenario: str | Path) -> ScenarioFiles:
    """The files ``scenario`` references (module docstring)."""
    given = Path(scenario)
    path = given.resolve()
    tomls = [path]
    doc = _read_toml(path)
    modules = doc.get("modules") if doc else None
    refs: list[Reference] = []
    names: list[str] = []
    for mname, entry in (modules.items() if isinstance(modules, Mapping) else ()):
        if not isinstance(entry, Mapping):
            continue
        names.append(mname)
        src, key, where = path, f"modules.{mname}.thrusters", path
        spelled = given
        thrusters = entry.get("thrusters")
        if isinstance(entry.get("params"), str):
            src = (path.parent / entry["params"]).resolve()
            spelled = given.parent / entry["params"]
            refs.append(Reference(src, f"modules.{mname}.params", path, mname, spelled))
            tomls.append(src)
            if "thrusters" not in entry:
                thrusters, key, where = (_read_toml(src) or {}).get("thrusters"), "thrusters", src
        for i, t in enumerate(thrusters if isinstance(thrusters, list) else ()):
            if isinstance(t, Mapping) and isinstance(t.get("fit"), str):
                refs.append(Reference((src.parent / t["fit"]).resolve(), f"{key}[{i}].fit",
                                      where, mname, spelled.parent / t["fit"]))
    return ScenarioFiles(given, tuple(refs), tuple(tomls), tuple(names))
