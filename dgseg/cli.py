"""The ``dgseg`` command: a thin shell over the Python API (``dgseg.Case``, ``dgseg.run``).

Exit status: 0 done, 1 the solver diverged, 2 bad input (one line on stderr, no outputs),
130 interrupted by SIGINT (Ctrl-C), 143 stopped by SIGTERM.  Outputs written before a stop stay
readable.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from . import __version__, interrupt
from .errors import CaseError
from .interrupt import Terminated


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="dgseg",
        description=(
            "Size and density segregation in granular chute flows (Tunuguntla, Bokhove & "
            "Thornton 2014): upwind DG solver, exact solutions and a particle model."
        ),
    )
    p.add_argument("--version", action="version", version=f"dgseg {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser(
        "run",
        help="run a case file",
        description=(
            "Run one case file (kind dg, exact, dpm or sweep; see docs/case-format.md) and "
            "write OUTDIR/NAME.xdmf, NAME.h5 and NAME.json."
        ),
    )
    r.add_argument("case", help="the case file (TOML)")
    r.add_argument("-o", "--outdir", default="out", help="output directory (default: out)")
    r.add_argument("--force", action="store_true", help="overwrite existing outputs")
    r.add_argument("--quiet", action="store_true", help="no progress output")
    r.add_argument(
        "--restart", action="store_true", help="continue from the last saved step in OUTDIR"
    )
    r.add_argument("--scheduler", default=None, help="dask scheduler address (kind = 'sweep')")
    r.add_argument("--no-plot", action="store_true", help="skip the [plot] table's figures")
    pl = sub.add_parser(
        "plot",
        help="write the figures of a case",
        description=(
            "Write the PNGs a case's [plot] table asks for (phi snapshots with exact shock lines, "
            "or figure 1's shock lines), from the outputs in OUTDIR."
        ),
    )
    pl.add_argument("case", help="the case file (TOML)")
    pl.add_argument("-o", "--outdir", default="out", help="where the outputs are (default: out)")
    return p


def _summary_line(summary: dict) -> str:
    keys = ("status", "final_time", "steps", "rhs_evaluations", "wall_time", "dofs")
    parts = [
        f"{k} {summary[k]:.4g}" if isinstance(summary.get(k), float) else f"{k} {summary.get(k)}"
        for k in keys
        if k in summary
    ]
    if "mass_balance" in summary:
        parts.append(f"mass_balance {summary['mass_balance']:.2e}")
    for k in ("l1_error", "max_error"):
        if k in summary:
            parts.append(f"{k} {summary[k]:.3e}")
    return "  ".join(parts)


def cmd_run(args: argparse.Namespace) -> int:
    """``dgseg run``: validate, then dispatch on the case's kind."""
    from .api import run_case
    from .case import Case

    case = Case.from_toml(args.case)
    outdir = Path(args.outdir)
    summary = run_case(
        case,
        outdir,
        force=args.force,
        quiet=args.quiet,
        restart=args.restart,
        scheduler=args.scheduler,
    ).summary
    if not args.quiet:
        print(f"dgseg: {case.name}: " + _summary_line(summary))
        print(f"dgseg: wrote {outdir / case.name}.{{xdmf,h5,json}}")
    if "plot" in case.data and not args.no_plot:
        return cmd_plot(args)
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``dgseg plot``: the figures of a case from its outputs."""
    from .api import plot
    from .case import Case

    case = Case.from_toml(args.case)
    for res in plot(case, Path(args.outdir)):
        print(f"dgseg: wrote {res['path']}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    old = {s: signal.getsignal(s) for s in interrupt.SIGNALS}
    interrupt.install()
    try:
        return cmd_run(args) if args.command == "run" else cmd_plot(args)
    except CaseError as e:
        print(f"dgseg: error: {e}", file=sys.stderr)
        return 2
    except Terminated:
        print("dgseg: stopped by SIGTERM; outputs so far are kept", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("dgseg: interrupted; outputs so far are kept", file=sys.stderr)
        return 130
    except OSError as e:  # disk full, permissions, ... while writing outputs
        print(
            f"dgseg: error: cannot write outputs ({e}); steps saved before are kept",
            file=sys.stderr,
        )
        return 1
    except RuntimeError as e:
        from .dg.timestepping import SolverDiverged
        from .dpm import BlowUp

        if isinstance(e, SolverDiverged | BlowUp):
            print(f"dgseg: solver stopped: {e}; outputs up to then are kept", file=sys.stderr)
            return 1
        raise
    finally:
        for s, h in old.items():
            signal.signal(s, h)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
