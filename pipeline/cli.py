"""The ``reconflab`` command line: one subcommand per stage.

Each module in :mod:`pipeline.commands` registers its subcommands through
``register(subparsers)``; a subcommand's handler takes the parsed arguments and returns an
exit status. Known errors (bad input) become one line ``error: <file>: <message>`` and exit
status 2; anything else is a bug and keeps its traceback so that it can be reported.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from pipeline import __version__, commands
from pipeline.core.errors import PipelineError

EXIT_BAD_INPUT = 2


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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except Exception as err:
        if not _is_bad_input(err):
            raise
        where = getattr(err, "path", None) or "<input>"
        print(f"error: {where}: {err.message}", file=sys.stderr)  # type: ignore[attr-defined]
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
