"""Command-line front end: ``pavedesign <command>``.  Thin: every command calls the API."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import PavedesignError


def _cmd_audit(args: argparse.Namespace) -> int:
    from .audit import audit_json, format_audit, run_audit

    report = run_audit(args.model)
    print(audit_json(report) if args.json else format_audit(report))
    return 0 if report.corrected_consistent else 1


def _cmd_verify(args: argparse.Namespace) -> int:
    from .symbolic import audit_json, format_audit, run_audit

    CLOSING = (".consistent", ".lyapunov")

    results = run_audit()
    print(audit_json(results) if args.json else format_audit(results))
    # Exit 1 only if a corrected derivation (the ones that must close) fails to close.
    return 0 if all(res.holds for res in results if res.name.endswith(CLOSING)) else 1


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="pavedesign",
        description="Control design for the load-application system of an accelerated "
        "pavement testing machine (after Reyes Ortiz et al.).",
    )
    sub = parser.add_subparsers(dest="command", metavar="command", required=True)

    p = sub.add_parser("audit", help="dimensional audit of Eq. 6 and the static load map")
    p.add_argument("--model", default="apt_load_system", help="model name or TOML path")
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=_cmd_audit)

    p = sub.add_parser("verify", help="sympy audit of the MRAC Lyapunov derivation (Eq. 7-21)")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    p.set_defaults(func=_cmd_verify)

    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pavedesign`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except PavedesignError as e:
        print(f"pavedesign {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
