"""The tree reads as the flow: imports go down the stage order, never up or sideways.

Order (docs/architecture.md): ``model`` below everything; ``pipeline.core``; then the stages
ingest -> filter -> thrust -> runsim -> compare -> identify -> report. The rule generator and
the demo generator stand aside (core, and for synth the model and the bag writer); ``commands`` and
``cli`` sit on top. A stage may import an earlier stage's public names, never a later
stage's, and never a private (``_``) name of another package. Every import counts, those
inside functions too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("core", "ingest", "filter", "quality", "thrust", "runsim", "compare", "identify",
          "report")
# what each package may import (besides itself and the model)
ALLOWED = {stage: set(STAGES[:i]) for i, stage in enumerate(STAGES)}
ALLOWED["rules"] = {"core"}
ALLOWED["synth"] = {"core", "ingest"}  # the bag writer, for the demo's bags
ALLOWED["commands"] = {*STAGES, "rules", "synth"}
ALLOWED["cli"] = {"core", "commands"}
ALLOWED["worker"] = {"core", "commands", "cli", "client"}
ALLOWED["client"] = {"cli"}  # runs the command in process when no server serves it
# uncertainty: after compare (reads identify's output file, never its code); report draws it
ALLOWED["uncertainty"] = {"core", "ingest", "filter", "thrust", "runsim", "compare"}
ALLOWED["report"] = ALLOWED["report"] | {"uncertainty"}
ALLOWED["commands"] = ALLOWED["commands"] | {"uncertainty"}


def _package_of(module: str) -> str | None:
    """The pipeline package (core, ingest, ...) a dotted module name belongs to."""
    parts = module.split(".")
    if parts[0] != "pipeline":
        return None
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, absolute module, imported names) of every import in the file."""
    rel = path.relative_to(ROOT).with_suffix("")
    package = list(rel.parts[:-1])  # a package's __init__ resolves against the package itself
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, a.name, []) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            out.append((node.lineno, module, [a.name for a in node.names]))
    return out


def _sources(top: str) -> list[Path]:
    return sorted((ROOT / top).rglob("*.py"))


@pytest.mark.parametrize("path", _sources("pipeline"), ids=lambda p: str(p.relative_to(ROOT)))
def test_pipeline_imports_follow_the_flow(path: Path) -> None:
    rel = path.relative_to(ROOT / "pipeline")
    own = rel.parts[0] if len(rel.parts) > 1 else rel.stem
    if own == "__init__":
        return
    assert own in ALLOWED, f"{rel}: package {own!r} has no place in the flow (tests/test_architecture.py)"
    for line, module, names in _imports(path):
        target = _package_of(module)
        if target is None or target == own:
            continue
        if target == "":  # `from pipeline import X`
            targets = [(n, []) for n in names if n != "__version__"]
        else:
            targets = [(target, names)]
        for pkg, imported in targets:
            assert pkg in ALLOWED[own], (
                f"pipeline/{rel}:{line} imports {module} ({pkg}), which {own} may not use")
            private = [n for n in imported if n.startswith("_")]
            assert not private, f"pipeline/{rel}:{line} imports private {private} from {module}"


@pytest.mark.parametrize("path", _sources("model"), ids=lambda p: str(p.relative_to(ROOT)))
def test_model_imports_nothing_of_the_pipeline(path: Path) -> None:
    for line, module, _ in _imports(path):
        assert _package_of(module) is None, f"{path.relative_to(ROOT)}:{line} imports {module}"


def test_the_stage_registry_imports_nothing_of_the_project() -> None:
    """pipeline/core/stages.py is read by the manifest, the layout, the CLI and the rules:
    it stands below all of them (standard library only)."""
    path = ROOT / "pipeline" / "core" / "stages.py"
    found = [(line, module) for line, module, _ in _imports(path)
             if module.split(".")[0] in ("pipeline", "model")]
    assert not found, f"pipeline/core/stages.py imports {found}"


def test_every_stage_is_a_package() -> None:
    for name in (*STAGES, "rules", "synth", "commands"):
        assert (ROOT / "pipeline" / name / "__init__.py").is_file(), name
    loose = sorted(p.name for p in (ROOT / "pipeline").glob("*.py")
                   if p.stem not in ("__init__", "cli", "worker", "client"))
    assert not loose, f"modules outside a stage package: {loose}"


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    """The parser resolves relative and function-level imports (so the test can fail)."""
    fake = ROOT / "pipeline" / "filter" / "_probe_for_test.py"
    body = "def f():\n    from ..compare.compare import compare\n    from pipeline.core.io import _umask\n"
    fake.write_text(body, encoding="utf-8")
    try:
        found = _imports(fake)
    finally:
        fake.unlink()
    assert (2, "pipeline.compare.compare", ["compare"]) in found
    assert (3, "pipeline.core.io", ["_umask"]) in found
    assert "compare" not in ALLOWED["filter"]
