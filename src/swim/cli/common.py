"""Arguments and output shared by commands: presets, ``--set`` overrides, saved configs, JSON output."""

from __future__ import annotations

import argparse
import functools
import json
import sys
from pathlib import Path
from typing import Any, Callable, TypeVar

from swim.config import PRESET_NAMES, Config, parse_overrides

C = TypeVar("C", bound=Config)


def add_config_args(parser: argparse.ArgumentParser, default_preset: str = "quick", presets: tuple[str, ...] = PRESET_NAMES) -> None:
    """``--preset`` (one of ``presets``), ``--config FILE`` and repeatable ``--set key=value``."""
    parser.add_argument("--preset", choices=presets, default=default_preset, help=f"config preset (default {default_preset})")
    parser.add_argument("--config", help="a saved config.json to start from instead of a preset")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a config field, e.g. --set train.lr=1e-4 (repeatable)"
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks")


def config_from_args(cls: type[C], args: argparse.Namespace) -> C:
    """Build the command's config from ``--config`` or ``--preset``, then apply ``--set``."""
    base = cls.load(args.config) if getattr(args, "config", None) else cls.preset(args.preset)
    return base.with_overrides(parse_overrides(args.set))


def precision_arg(text: str) -> str:
    """argparse ``type`` of a precision flag: the canonical name (``fp32`` / ``bf16`` accepted)."""
    from swim.nn.precision import canonical

    try:
        return canonical(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).removeprefix("precision = ")) from exc


def print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, sort_keys=True, default=float)
    sys.stdout.write("\n")


Command = Callable[[argparse.Namespace], int]


def holding(output: Callable[[argparse.Namespace], str | Path | None], command: str, folder: bool = False) -> Callable[[Command], Command]:
    """A command that runs holding its output (``output(args)``; None: it writes none): a single file by
    :func:`swim.data.lock.claim_file`, a folder (``folder``) by :func:`swim.data.lock.claim`, so that a second command
    writing the same output is refused in one line."""
    def wrap(fn: Command) -> Command:
        @functools.wraps(fn)
        def run(args: argparse.Namespace) -> int:
            from swim.data.lock import claim, claim_file

            path = output(args)
            if path is None:
                return fn(args)
            with (claim if folder else claim_file)(path, command):
                return fn(args)
        return run
    return wrap
