"""argparse types and the help formatter shared by the commands of :mod:`pavedesign.cli`.

A bad number is refused by argparse itself, with the flag the user typed:
``pavedesign tune: error: argument --trials: must be a positive integer, got -1`` (exit 2).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

__all__ = [
    "HELP_FORMATTER",
    "DefaultsHelpFormatter",
    "nonnegative_float",
    "nonnegative_int",
    "positive_int",
]


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Each option's help ends with its default: ``(default: X)``, ``(default: off)`` for a
    flag; a required option, or one whose help already explains its ``None``, has none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            action.required
            or action.default in (None, argparse.SUPPRESS)
            or not action.option_strings
        ):
            return text
        if action.nargs == 0 and action.const is True and action.default is False:
            return f"{text} (default: off)"  # a store_true flag (its public attributes)
        return super()._get_help_string(action) or text


#: Help formatter of every (sub)command.
HELP_FORMATTER = DefaultsHelpFormatter


def number_type(
    kind: Callable[[str], Any], what: str, ok: Callable[[Any], bool]
) -> Callable[[str], Any]:
    """An argparse ``type=``: parse with ``kind`` and refuse what ``ok`` rejects.

    argparse prefixes the message with the flag the user typed, e.g.
    ``argument --trials: must be a positive integer, got -1``.
    """

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return value

    parse.__name__ = what  # argparse names the type in some messages
    return parse


positive_int = number_type(int, "a positive integer", lambda v: v >= 1)
nonnegative_int = number_type(int, "an integer >= 0", lambda v: v >= 0)
nonnegative_float = number_type(
    float, "a finite number >= 0", lambda v: math.isfinite(v) and v >= 0
)
