"""``argparse`` value types shared by the ``grr-slam`` sub-commands, with clear messages."""

from __future__ import annotations

import argparse
import math


def positive_int(text: str) -> int:
    """An integer >= 1."""
    return _int_at_least(text, 1)


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    return _int_at_least(text, 0)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text}")
    return v


def unit_float(text: str) -> float:
    """A finite number in ``(0, 1]`` (a fraction such as an ESS threshold)."""
    v = positive_float(text)
    if v > 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text}")
    return v


def name_list(text: str) -> tuple[str, ...]:
    """A non-empty comma-separated list of names."""
    out = tuple(s.strip() for s in text.split(",") if s.strip())
    if not out:
        raise argparse.ArgumentTypeError("expected a comma-separated list of names")
    return out


def _int_at_least(text: str, lo: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < lo:
        raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {v}")
    return v


class HelpFormatter(argparse.HelpFormatter):
    """Help with each option's default said once and readably.

    Appends ``(default: X)`` unless the help text already speaks of its default or there is
    none to state (``None``, ``False`` flags); sequences print comma-separated
    (``fastslam2``, not ``('fastslam2',)``). :func:`grr_env.cli.build_parser` sets it on every
    sub-command.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        d = action.default
        if (
            not action.option_strings
            or d is None
            or d is False
            or d is argparse.SUPPRESS
            or "default" in text.lower()
        ):
            return text
        if isinstance(d, list | tuple):
            shown = ",".join(str(v) for v in d)
        else:
            shown = str(d)
        return f"{text} (default: {shown.replace('%', '%%')})"
