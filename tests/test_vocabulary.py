"""One concept, one name: the pose-table schema, the fit's choices and the renamed manifest
keys are defined once and imported everywhere else."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from pipeline.core import manifest, posetable

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = {posetable.POSITION_AXES, posetable.QUAT_AXES, posetable.EULER_AXES,
          posetable.POSE_CHANNELS, posetable.BODY_COLUMNS}
# the report's figures keep their own names until the report rewrite (another lane)
NOT_YET = {"pipeline/report/figures.py"}


def _string_tuples(path: Path) -> list[tuple[int, tuple[str, ...]]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Tuple):
            items = node.value.elts
            if items and all(isinstance(e, ast.Constant) and isinstance(e.value, str)
                             for e in items):
                out.append((node.lineno, tuple(e.value for e in items)))
    return out


@pytest.mark.parametrize("path", sorted((ROOT / "pipeline").rglob("*.py")),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_the_pose_table_columns_are_declared_once(path):
    rel = str(path.relative_to(ROOT))
    if rel in ("pipeline/core/posetable.py", *NOT_YET):
        return
    for line, names in _string_tuples(path):
        assert names not in SCHEMA, f"{rel}:{line} declares {names}; import it from " \
                                    "pipeline.core.posetable"


def test_the_model_writes_the_same_pose_columns():
    from model.simulation import POSE

    assert POSE == posetable.BODY_COLUMNS


def test_the_fit_choices_are_the_models_and_defined_once():
    from model.params import DEADBAND_FORMS

    assert set(manifest.DEADBAND_FORMS) == set(DEADBAND_FORMS)
    for path in sorted((ROOT / "pipeline").rglob("*.py")):
        if path.name == "manifest.py":
            continue
        for line, names in _string_tuples(path):
            assert set(names) not in ({"shifted", "zeroed"}, {"auto", "joint", "separate"}), \
                f"{path.relative_to(ROOT)}:{line} declares {names}; import it from the manifest"


@pytest.mark.parametrize(("table", "old"), sorted(manifest.RENAMED_KEYS))
def test_renamed_keys_are_gone_and_the_new_ones_carry_a_unit(table, old):
    new = manifest.RENAMED_KEYS[table, old]
    assert new.endswith(("_us", "_s", "_hz")), new
    docs = (ROOT / "docs" / "formats.md").read_text(encoding="utf-8")
    assert new in docs
    synth = (ROOT / "pipeline" / "synth" / "campaign.py").read_text(encoding="utf-8")
    assert f'"{old} =' not in synth


ISSUE_REFERENCE = re.compile(r"\(#\d+\b|#\d+ item\b|\bissue #?\d+\b|\bticket #?\d+\b", re.I)
SOURCES = [*sorted((ROOT / "pipeline").rglob("*.py")), *sorted((ROOT / "model").rglob("*.py")),
           *sorted((ROOT / "tests").rglob("*.py")), *sorted((ROOT / "benchmarks").glob("*.py")),
           ROOT / "Makefile", *sorted((ROOT / "pipeline").rglob("*.html"))]


def test_comments_say_why_not_where_from():
    """No issue or ticket numbers in the sources: a comment says why, not which ticket."""
    found = [f"{p.relative_to(ROOT)}:{i}: {line.strip()}" for p in SOURCES
             if p.name != "test_vocabulary.py"
             for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
             if ISSUE_REFERENCE.search(line)]
    assert not found, "\n".join(found)

def test_parameter_units_are_spelled_once():
    """The unit of a parameter name comes from model.parameters.unit_of, nowhere else."""
    from model.parameters import module_paths, unit_of
    from model.scenario import load_module

    vehicle = load_module(ROOT / "model" / "scenarios" / "vehicles" / "standard.toml")
    spelled = {unit_of(p) for p in module_paths(vehicle)} - {"1", "m", "kg", "N", "deg"}
    for path in sorted([*(ROOT / "pipeline").rglob("*.py"), *(ROOT / "model").rglob("*.py")]):
        if path.relative_to(ROOT).as_posix() == "model/parameters.py":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                plain = node.value.replace("²", "^2")
                assert plain not in spelled, \
                    f"{path.relative_to(ROOT)}:{node.lineno} spells {node.value!r}; use " \
                    "model.parameters.unit_of"
