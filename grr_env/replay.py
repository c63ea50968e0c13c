"""``grr-slam replay``: the filters over a real MRCLAM log (work in progress)."""

from __future__ import annotations

import argparse
from typing import Any


def _run(args: argparse.Namespace) -> int:
    raise ValueError("grr-slam replay is not implemented yet")


def register(subparsers: Any) -> None:
    """Add the ``replay`` sub-command to the ``grr-slam`` parser."""
    p = subparsers.add_parser("replay", help="replay the filters over an MRCLAM dataset")
    p.set_defaults(func=_run)
