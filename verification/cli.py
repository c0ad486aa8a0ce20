"""Command line: ``python -m verification fd|compare CASE.toml [--set k=v ...] [--out DIR]``.

Exit codes as femchute's (docs/outputs.md): 0 finished; 1 the run failed; 2 bad input or
usage (a case file, an override, an output directory that holds a run without ``--force``,
one another run is writing, a case too large without ``--yes``); 130 interrupted (Ctrl-C),
143 terminated (SIGTERM).  Every error is one line on stderr; ``--debug`` adds the traceback.
"""
from __future__ import annotations

import argparse
import sys

__all__ = ["main"]

PROG = "python -m verification"


def _parser():
    from femchute.cli import OneLineParser
    p = OneLineParser(prog=PROG, description="FD-MAC reference of femchute (paper Sec. 3)")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = p.add_subparsers(dest="command", required=True)
    for name, help_ in (("fd", "run the finite-difference MAC reference on a case"),
                        ("compare", "run the FEM and the FD reference and compare outputs")):
        q = sub.add_parser(name, help=help_)
        q.add_argument("case", help="case file (TOML)")
        q.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="section.key=value", help="override a case key (repeatable)")
        q.add_argument("--out", default=None, help="output directory")
        q.add_argument("--quiet", action="store_true", help="no progress output")
        q.add_argument("--yes", action="store_true",
                       help="run a case larger than the limits of `femchute check`")
        q.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                       help="show the traceback of an error")
        if name == "fd":
            q.add_argument("--force", action="store_true",
                           help="overwrite a directory that holds a run (removes the files "
                                "femchute wrote there, nothing else)")
        if name == "compare":
            q.add_argument("--refine", type=int, default=0, metavar="N",
                           help="repeat on N successively doubled mesh pairs")
    return p


def _error(msg: str, code: int, debug: bool) -> int:
    if debug and sys.exc_info()[0] is not None:
        import traceback
        traceback.print_exc()
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return code


def _run(args) -> int:
    from femchute.cases import load_case
    from femchute.estimate import check_work

    from .solver import check_supported
    case = load_case(args.case, args.overrides)
    check_supported(case)
    if args.command == "compare" and not 0 <= args.refine <= 6:
        from femchute.cases import CaseError
        raise CaseError(f"--refine {args.refine}: must be between 0 and 6")
    levels = [case] if args.command == "fd" else [
        case.replace(**{"mesh.nx": case.mesh.nx * 2 ** k, "mesh.nz": case.mesh.nz * 2 ** k})
        for k in range(args.refine + 1)]
    for c in levels:
        check_work(c, allow=args.yes)
    if args.command == "fd":
        from femchute.writers import default_output_dir
        if not args.out:
            default_output_dir(case)            # a case.name that escapes runs/ is refused
        from .runner import run_fd
        summary = run_fd(case, args.out, quiet=args.quiet, force=args.force)
        if summary["status"] != "finished":
            print(f"{PROG}: run failed: {summary.get('message', '')}", file=sys.stderr)
            return 1
        return 0
    from .compare import compare
    return compare(case, args.out, refine=args.refine, quiet=args.quiet)


def main(argv=None) -> int:
    """``python -m verification``: the exit code (module docstring)."""
    from femchute.cli import signals_as_interrupts
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    with signals_as_interrupts() as seen:
        try:
            args = _parser().parse_args(argv)
            from femchute.cases import CaseError
            from femchute.rundir import RunDirectoryError
            try:
                return _run(args)
            except (CaseError, RunDirectoryError) as exc:
                return _error(str(exc), 2, debug)
            except OSError as exc:
                return _error(f"{exc.filename + ': ' if exc.filename else ''}"
                              f"{exc.strerror or exc}", 2 if exc.filename else 1, debug)
        except KeyboardInterrupt:
            if debug:
                import traceback
                traceback.print_exc()
            code = 143 if seen.signum == 15 else 130
            print(f"{PROG}: {'terminated' if code == 143 else 'interrupted'}; the outputs "
                  "written so far are kept", file=sys.stderr)
            return code
        except Exception as exc:
            return _error(f"unexpected {type(exc).__name__}: "
                          f"{' '.join(str(exc).split())[:300]} (--debug shows the traceback)",
                          1, debug)
