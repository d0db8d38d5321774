"""The ``reconflab`` command line: one subcommand per stage.

Each module in :mod:`pipeline.commands` registers its subcommands through
``register(subparsers)``; a subcommand's handler takes the parsed arguments and returns an
exit status. Known errors (bad input) become one line ``error: <file>: <message>`` and exit
status 2; anything else is a bug and keeps its traceback so that it can be reported.

The run-stage commands make calls (:data:`RUN_STAGES`) also leave a status record of the
attempt beside their output (:mod:`pipeline.core.status`): ok, failed (the stale output is
removed) or skipped (an input is missing because its own stage failed).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import pkgutil
import sys
from collections.abc import Sequence

from pipeline import __version__, commands
from pipeline.core.errors import PipelineError
from pipeline.core.stages import RECORDED

EXIT_BAD_INPUT = 2

#: command -> (its stage, the arguments naming the processed inputs it reads): the stages
#: that record their attempts (pipeline.core.stages), the campaign-wide ones included
#: (reconflab status lists their failures too).
RUN_STAGES: dict[str, tuple[str, tuple[str, ...]]] = {
    s.command: (s.name, s.arguments) for s in RECORDED}


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="reconflab",
        description="Validate multi-body models of connected underwater robots against "
        "motion-capture and load-cell experiments.",
    )
    parser.add_argument("--version", action="version", version=f"reconflab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            register(sub)
    return parser


def _is_bad_input(err: Exception) -> bool:
    """A domain error of either layer. model/ is imported only by the commands that need
    it (importing it costs a second), so its error class is looked up only once loaded."""
    if isinstance(err, PipelineError):
        return True
    model_errors = sys.modules.get("model.errors")
    return model_errors is not None and isinstance(err, model_errors.ModelError)


def _stage_inputs(args: argparse.Namespace, names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for name in names:
        value = getattr(args, name, None)
        for v in value if isinstance(value, list) else [value]:
            if v is not None:
                out.append(str(v).partition("=")[2] if name == "fit" else str(v))
    return out


def _remove_stale(out: str, inputs: Sequence[str]) -> None:
    """Remove the output of an earlier attempt: only a file this project wrote (it has a
    provenance sidecar) and never one of the command's inputs."""
    from pipeline.core.io import SIDECAR_SUFFIX

    target = os.path.realpath(out)
    if not os.path.exists(out + SIDECAR_SUFFIX) or any(
            os.path.realpath(i) == target for i in inputs):
        return
    for f in (out, out + SIDECAR_SUFFIX):
        with contextlib.suppress(FileNotFoundError, IsADirectoryError):
            os.unlink(f)


def shown(line: str) -> str:
    """``line`` with the paths below the working directory (the project root where make
    runs) relative to it, as make's own lines and the records name them."""
    try:
        base = os.getcwd().rstrip(os.sep) + os.sep
    except OSError:  # the working directory was removed: leave paths as they are
        return line
    return line.replace(base, "") if base != os.sep else line


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    stage, inputs = RUN_STAGES.get(args.command, (None, ()))
    out = str(args.out) if stage and getattr(args, "out", None) else None
    if out is not None and stage:  # (out is only set for a stage; this says so to mypy)
        from pipeline.core.status import StageStatus, failed_input, write_status

        read = _stage_inputs(args, inputs)
        cause = failed_input(read)
        if cause is not None:
            _remove_stale(out, read)
            line = f"{out}: not built: its input {cause[0]} failed ({cause[1].stage} stage)"
            write_status(StageStatus(stage, out, "skipped", line, str(cause[0])))
            print(f"skipped: {line}", file=sys.stderr)
            return EXIT_BAD_INPUT
        # "ok" before the attempt: a command killed after its output is in place (SIGKILL
        # skips everything after) leaves the record an uninterrupted run ends with; one
        # killed before leaves no output, so make runs it again
        write_status(StageStatus(stage, out, "ok"))
    try:
        status = args.func(args)
    except Exception as err:
        if not _is_bad_input(err):
            raise
        where = getattr(err, "path", None) or "<input>"
        line = f"{where}: {err.message}"  # type: ignore[attr-defined]
        if stage is not None:  # its files come from the manifest, resolved: name them as make
            line = shown(line)
        print(f"error: {line}", file=sys.stderr)
        if out is not None:
            _remove_stale(out, _stage_inputs(args, inputs))
            write_status(StageStatus(stage, out, "failed", line))  # type: ignore[arg-type]
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
