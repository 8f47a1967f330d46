"""Entry point of ``swim``: finds every command module in :mod:`swim.cli.commands` and dispatches."""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import sys
import traceback

from swim import __version__
from swim.cli import commands
from swim.errors import SwimError, UserError
from swim.nn.memory import retain_freed_memory

__all__ = ["UserError", "build_parser", "describe", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swim",
        description="Structured World Models from Human Videos: human videos -> affordances -> world model -> goal-image planning.",
    )
    parser.add_argument("--version", action="version", version=f"swim {__version__}")
    parser.add_argument("--debug", dest="debug_all", action="store_true",
                        help="show the traceback of every error (also: a command's own --debug, or SWIM_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    retain_freed_memory()  # the command owns the process: big tensors reuse heap pages (swim.nn.memory)
    debug = bool(getattr(args, "debug", False) or args.debug_all or os.environ.get("SWIM_DEBUG") == "1")
    try:
        result = args.func(args)
    except KeyboardInterrupt:
        print("interrupted; finished work is kept, rerun the same command to resume", file=sys.stderr)
        return 130
    except (SwimError, OSError) as exc:
        # the project's errors (ConfigError, DataFormatError, CheckpointError, ...) and the file system's
        if debug:
            raise
        print(f"swim {args.command}: error: {describe(exc)}", file=sys.stderr)
        return 2
    except Exception:
        # anything else is a bug in swim: keep the whole traceback
        traceback.print_exc()
        print(f"swim {args.command}: internal error (a bug in swim {__version__}); please report it with the traceback above",
              file=sys.stderr)
        return 1
    return int(result or 0)


def describe(exc: BaseException) -> str:
    """One line for an error: its message, or for a bare OSError its file and the system's reason."""
    if isinstance(exc, OSError) and not isinstance(exc, SwimError) and exc.strerror:
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror}"
    return " ".join(str(exc).split()) or type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
