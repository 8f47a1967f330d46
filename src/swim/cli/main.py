"""Entry point of ``swim``: finds every command module in :mod:`swim.cli.commands` and dispatches."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from swim import __version__
from swim.cli import commands
from swim.nn.memory import retain_freed_memory


class UserError(Exception):
    """An error caused by the user's input; printed without a traceback."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swim",
        description="Structured World Models from Human Videos: human videos -> affordances -> world model -> goal-image planning.",
    )
    parser.add_argument("--version", action="version", version=f"swim {__version__}")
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
    try:
        result = args.func(args)
    except KeyboardInterrupt:
        print("interrupted; finished work is kept, rerun the same command to resume", file=sys.stderr)
        return 130
    except (UserError, ValueError, FileNotFoundError, RuntimeError) as exc:
        # our error types (ConfigError, ActionError, DataFormatError, ...) derive from these
        if getattr(args, "debug", False):
            raise
        print(f"swim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return int(result or 0)


if __name__ == "__main__":
    sys.exit(main())
