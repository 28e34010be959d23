"""Command-line front end: ``pavedesign <command>``.  Thin: every command calls the API."""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .argtypes import HELP_FORMATTER, MAX_MONTE_CARLO, MAX_NOISE_T, monte_carlo_runs, noise_std_t
from .errors import PavedesignError

__all__ = ["build_parser", "main"]


def _cmd_audit(args: argparse.Namespace) -> int:
    """Exit 0 when the model is consistent: every term's units and every operating point
    within the machine's physical ranges; 1 when either check fails (the paper's Table I
    model fails the second); 2 for a bad model file."""
    from .audit import audit_json, format_audit, run_audit

    report = run_audit(args.model)
    print(audit_json(report) if args.json else format_audit(report))
    physical = report.operating is None or report.operating.passed
    return 0 if report.corrected_consistent and physical else 1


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


def _print_json(data: Any) -> None:
    print(json.dumps(data, indent=2, allow_nan=False, default=str))


def _finite_or_none(v: Any) -> Any:
    """JSON has no inf/nan: an unsettled or undefined metric is ``null``."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


#: Columns of ``metrics.csv`` that ``reproduce`` summarises (the step scenario).
HEADLINE_COLUMNS = ("settling_time_s", "overshoot_pct", "iae", "u_max_V")


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .outdir import output_dir
    from .report import ReproduceSettings, reproduce
    from .report.claims import tally_text

    settings = ReproduceSettings(
        model=args.model,
        monte_carlo_runs=args.monte_carlo,
        wheel_pass=not args.no_wheel_pass,
        noise_std=args.noise,
    )
    with output_dir(args.out, field="--out", staged=True) as staging:
        summary = reproduce(staging, settings, progress=not args.no_progress)
    out = Path(args.out)  # the staging folder's files now live here
    files = [out / f.relative_to(staging) for f in summary.files]
    held = sum(c.holds for c in summary.claims)
    step = [row for row in summary.metrics if row.get("scenario") == "step"]
    headline = {
        str(row["controller"]): {k: _finite_or_none(row[k]) for k in HEADLINE_COLUMNS if k in row}
        for row in step
    }
    if args.json:
        _print_json(
            {
                "out": str(out),
                "files": [str(f) for f in files],
                "runtime_s": round(summary.runtime_s, 3),
                "claims_held": held,
                "claims": [
                    {"claim": c.claim, "holds": bool(c.holds), "verdict": c.verdict}
                    for c in summary.claims
                ],
                "step": headline,
            }
        )
        return 0
    print(f"wrote {len(files)} files to {out} in {summary.runtime_s:.1f} s")
    print(f"  report: {out / 'report.md'}, metrics: {out / 'metrics.csv'}")
    print(tally_text(summary.claims))
    for c in summary.claims:
        print(f"  [{c.verdict}] {c.claim}")
    print("0.5 t -> 4 t step (settling s, overshoot %, IAE t*s, peak V):")
    for name, m in headline.items():
        cells = ", ".join("n/a" if m.get(k) is None else f"{m[k]:.4g}" for k in HEADLINE_COLUMNS)
        print(f"  {name:>17}: {cells}")
    return 0


def _cmd_codegen(args: argparse.Namespace) -> int:
    from .codegen import generate_code
    from .outdir import output_dir

    with output_dir(args.out, field="--out") as out:
        result = generate_code(
            args.controller,
            out,
            model=args.model,
            constrained=args.constrained,
            observer=args.observer,
            real=args.real,
        )
        exe = result.build_example() if args.build else None
    print(f"wrote {len(result.files)} files to {result.out_dir}:")
    for path in result.files:
        print(f"  {path.name}")
    print(f"build the example (in {result.out_dir}):")
    print(f"  {result.build_command}")
    if exe is not None:
        print(f"built {exe}")
    return 0


def _add_codegen_arguments(p: argparse.ArgumentParser, model_help: str) -> None:
    """The options of ``pavedesign codegen``."""
    p.add_argument(
        "--controller", required=True, choices=["dmpc", "mrac", "pid"], help="controller"
    )
    p.add_argument("--out", default="pave_codegen", help="output directory")
    p.add_argument("--model", default="apt_load_system", help=model_help)
    p.add_argument(
        "--constrained",
        action="store_true",
        help="dmpc only: generate the constrained DMPC (pave_cdmpc: its QP solved in C by a "
        "dense dual active set, warm started and KKT-certified, with CasADi's qrqp as the "
        "recovery) instead of the unconstrained one",
    )
    p.add_argument(
        "--observer",
        action="store_true",
        help="dmpc only: generate the output-feedback DMPC that measures only the load "
        "(pave_dmpc_obs: the steady-state Kalman filter of the defaults' dmpc_observer; "
        "with --constrained around the constrained step)",
    )
    p.add_argument(
        "--real",
        default="double",
        choices=["double", "float"],
        help="C type of every real number (casadi_real, wrappers, headers, example): float "
        "for a microcontroller with a single-precision FPU (Cortex-M4F)",
    )
    p.add_argument("--build", action="store_true", help="also compile the example with gcc")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand (each option's help gives its default)."""
    from . import __version__

    parser = argparse.ArgumentParser(
        prog="pavedesign",
        description="Control design for the load-application system of an accelerated "
        "pavement testing machine (after Reyes Ortiz et al.).",
        formatter_class=HELP_FORMATTER,
    )
    parser.add_argument("--version", action="version", version=f"pavedesign {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="command", required=True)

    def command(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, formatter_class=HELP_FORMATTER)

    model_help = "model name (see models/) or path of a TOML model file"

    p = command(
        "audit",
        "dimensional audit of the state equations, the static load map, and the steady "
        "states against the machine's physical ranges (exit 1 when a check fails)",
    )
    p.add_argument("--model", default="apt_load_system", help=model_help)
    p.add_argument("--json", action="store_true", help="print JSON instead of tables")
    p.set_defaults(func=_cmd_audit)

    p = command("verify", "sympy audit of the MRAC Lyapunov derivation (Eq. 7-21)")
    p.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    p.set_defaults(func=_cmd_verify)

    from .tuning.command import add_tune_arguments

    p = command("tune", "Optuna study: multi-objective, constraint-aware tuning")
    add_tune_arguments(p)
    p.set_defaults(func=_cmd_tune)

    p = command("reproduce", "re-run the paper's Section III: figures, metrics.csv and report.md")
    p.add_argument("--out", default="results", help="output directory")
    p.add_argument("--model", default="apt_load_system", help=model_help)
    p.add_argument(
        "--monte-carlo",
        type=monte_carlo_runs,
        default=100,
        metavar="N",
        help=f"perturbed plants of the Monte Carlo (0 skips it, at most {MAX_MONTE_CARLO})",
    )
    p.add_argument("--no-wheel-pass", action="store_true", help="skip the wheel-pass scenario")
    p.add_argument(
        "--noise",
        type=noise_std_t,
        default=0.0,
        help=f"load-sensor noise std (t, at most {MAX_NOISE_T:g})",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=_cmd_reproduce)

    p = command(
        "codegen", "generate C for a controller (CasADi codegen), the ZOH plant and an example"
    )
    _add_codegen_arguments(p, model_help)
    p.set_defaults(func=_cmd_codegen)

    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like SIGINT's ``KeyboardInterrupt``, so that the
    same clean-up runs (:func:`pavedesign.outdir.output_dir` removes unfinished output)."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise Terminated()


def _system_error(e: BaseException) -> str:
    """One line for an error of the machine rather than of pavedesign's input."""
    if isinstance(e, MemoryError):
        return (
            "out of memory; give a smaller run (fewer --monte-carlo plants, a shorter --duration)"
        )
    if isinstance(e, UnicodeDecodeError):
        return f"a file is not UTF-8 text ({e.reason} at byte {e.start}); save it as UTF-8"
    if isinstance(e, OSError) and e.filename is not None:
        return f"{e.filename}: {e.strerror or e}"
    return f"{type(e).__name__}: {e}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pavedesign`` console script.

    Every error ends in one line on stderr: exit 2 for a :class:`PavedesignError` or an
    error of the machine (``OSError``, ``UnicodeDecodeError``, ``MemoryError``); 130 for
    SIGINT, 143 for SIGTERM (an unfinished output directory is removed).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    command = f"pavedesign {args.command}"
    in_main = threading.current_thread() is threading.main_thread()  # where signals land
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if in_main else None
    try:
        return int(args.func(args))
    except PavedesignError as e:
        print(f"{command}: error: {e}", file=sys.stderr)
        return 2
    except (OSError, UnicodeDecodeError, MemoryError) as e:
        print(f"{command}: error: {_system_error(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:
        name, code = ("SIGTERM", 143) if isinstance(e, Terminated) else ("SIGINT", 130)
        print(f"{command}: interrupted by {name}; no unfinished output kept", file=sys.stderr)
        return code
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
