"""The ``grr-slam`` command line.

Each sub-command lives in its own module exposing ``register(subparsers)``, which adds an
``argparse`` sub-parser whose ``func`` default takes the parsed namespace and returns an exit code.
Built-in commands are listed in :data:`BUILTIN_COMMANDS`; other packages (``agents``) add theirs
through the ``grr_slam.commands`` entry-point group, so ``grr_env`` never imports them directly.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

from grr_env.cli_types import HelpFormatter

BUILTIN_COMMANDS: tuple[str, ...] = (
    "grr_env.study.cli",
    "grr_env.replay",
)


def build_parser() -> argparse.ArgumentParser:
    """The full parser with built-in and plugin sub-commands."""
    parser = argparse.ArgumentParser(
        prog="grr-slam",
        description="FastSLAM with geometric relation resampling: studies, replay, agents.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in BUILTIN_COMMANDS:
        importlib.import_module(module_name).register(sub)
    for ep in entry_points(group="grr_slam.commands"):
        ep.load()(sub)
    for sub_parser in sub.choices.values():  # one help style for every sub-command
        sub_parser.formatter_class = HelpFormatter
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``grr-slam`` console script; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(list(argv) if argv is not None else None)
    try:
        code = args.func(args)
    except (ValueError, KeyError, OSError) as exc:
        # bad input, a bad path, a full or read-only disk: one line, no traceback
        parser.exit(2, f"grr-slam {args.command}: error: {_one_line(exc)}\n")
    return int(code or 0)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


if __name__ == "__main__":
    sys.exit(main())
