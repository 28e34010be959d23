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
    "MAX_DURATION_S",
    "MAX_MONTE_CARLO",
    "MAX_NOISE_T",
    "MAX_TRIALS",
    "DefaultsHelpFormatter",
    "monte_carlo_runs",
    "noise_std_t",
    "nonempty_name",
    "nonnegative_float",
    "nonnegative_int",
    "positive_int",
    "run_duration_s",
    "trial_count",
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


#: Largest ``reproduce --monte-carlo``: 100 times the paper's 100 plants.
MAX_MONTE_CARLO = 10_000
#: Largest ``reproduce --noise`` (t): an eighth of the machine's 8 t load range; a
#: transducer noisier than that measures nothing the report's verdicts could rest on.
MAX_NOISE_T = 1.0
#: Largest ``tune --trials``: each trial is a closed-loop run of seconds, so this is days of
#: a worker; the study's target is stored in the study's storage as an integer.
MAX_TRIALS = 100_000
#: Largest ``tune --duration`` (s): an hour, 60 times the scenarios' 60 s; the run's signals
#: are allocated for the whole duration.
MAX_DURATION_S = 3600.0

monte_carlo_runs = number_type(
    int, f"an integer from 0 to {MAX_MONTE_CARLO}", lambda v: 0 <= v <= MAX_MONTE_CARLO
)
noise_std_t = number_type(
    float, f"a number from 0 to {MAX_NOISE_T:g} (t)", lambda v: 0 <= v <= MAX_NOISE_T
)
trial_count = number_type(int, f"an integer from 1 to {MAX_TRIALS}", lambda v: 1 <= v <= MAX_TRIALS)
run_duration_s = number_type(
    float, f"a number of seconds above 0 and at most {MAX_DURATION_S:g}",
    lambda v: 0 < v <= MAX_DURATION_S,
)  # fmt: skip


def nonempty_name(text: str) -> str:
    """An argparse ``type=`` for a name (``--study``): refuse an empty or blank one."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"must be a non-empty name, got {text!r}")
    return text
