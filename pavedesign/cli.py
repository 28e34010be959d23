"""Command-line front end: ``pavedesign <command>``.  Thin: every command calls the API."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import PavedesignError

__all__ = [
    "build_parser",
    "main",
]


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


def _cmd_tune(args: argparse.Namespace) -> int:
    from .tuning.command import tune_command

    return tune_command(args)


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .report import ReproduceSettings, reproduce

    settings = ReproduceSettings(
        model=args.model,
        monte_carlo_runs=args.monte_carlo,
        wheel_pass=not args.no_wheel_pass,
        noise_std=args.noise,
    )
    summary = reproduce(args.out, settings, progress=not args.no_progress)
    held = sum(c.holds for c in summary.claims)
    print(f"wrote {len(summary.files)} files to {summary.out} in {summary.runtime_s:.1f} s")
    print(f"claims of Section III that hold on the model: {held} of {len(summary.claims)}")
    for c in summary.claims:
        print(f"  [{'holds' if c.holds else 'fails'}] {c.claim}")
    return 0


def _cmd_codegen(args: argparse.Namespace) -> int:
    from .codegen import generate_code

    result = generate_code(
        args.controller, args.out, model=args.model, constrained=args.constrained
    )
    print(f"wrote {len(result.files)} files to {result.out_dir}:")
    for path in result.files:
        print(f"  {path.name}")
    print(f"build the example (in {result.out_dir}):")
    print(f"  {result.build_command}")
    if args.build:
        exe = result.build_example()
        print(f"built {exe}")
    return 0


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

    from .tuning.command import add_tune_arguments

    p = sub.add_parser("tune", help="Optuna study: multi-objective, constraint-aware tuning")
    add_tune_arguments(p)
    p.set_defaults(func=_cmd_tune)

    p = sub.add_parser(
        "reproduce",
        help="re-run the paper's Section III: figures, metrics.csv and report.md",
    )
    p.add_argument("--out", default="results", help="output directory (default ./results)")
    p.add_argument("--model", default="apt_load_system", help="model name or TOML path")
    p.add_argument(
        "--monte-carlo",
        type=int,
        default=100,
        metavar="N",
        help="perturbed plants of the Monte Carlo (default 100; 0 skips it)",
    )
    p.add_argument("--no-wheel-pass", action="store_true", help="skip the wheel-pass scenario")
    p.add_argument("--noise", type=float, default=0.0, help="load-sensor noise std (t)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser(
        "codegen",
        help="generate C for a controller (CasADi codegen), the ZOH plant and an example",
    )
    p.add_argument("--controller", required=True, choices=["dmpc", "mrac", "pid"])
    p.add_argument("--out", default="pave_codegen", help="output directory")
    p.add_argument("--model", default="apt_load_system", help="model name or TOML path")
    p.add_argument(
        "--constrained",
        action="store_true",
        help="dmpc only: generate the constrained DMPC (pave_cdmpc, QP solved by CasADi's "
        "generated qrqp) instead of the unconstrained one",
    )
    p.add_argument("--build", action="store_true", help="also compile the example with gcc")
    p.set_defaults(func=_cmd_codegen)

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
