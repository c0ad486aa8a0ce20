"""Command line: ``femchute run CASE.toml [--set section.key=value ...] [--out DIR]``.

``femchute check`` validates a case (docs/case-reference.md), prints it resolved and the
estimate of its work (docs/outputs.md); ``femchute schemes`` lists the registered element
pairs and time steppers (docs/theory-fem.md) and bed laws (docs/theory-bed.md).

Exit codes (docs/outputs.md): 0 finished; 1 the run failed (blow-up, failed solve, a write
that failed such as a full disk; outputs so far are kept and summary.json says "failed");
2 bad input or usage (case file, override, output directory, a directory another run is
writing, a checkpoint that does not belong to the run, a case too large without --yes);
130 interrupted (Ctrl-C; outputs so far are kept, summary.json says "interrupted").  Every
error is one line on stderr; ``--debug`` adds the traceback.
"""
from __future__ import annotations

import argparse
import sys

#: modules that add a sub-command: each has ``add_command(subparsers)``, which adds its
#: parser and sets ``func`` (args -> exit code) with ``set_defaults``
_COMMAND_CANDIDATES = ("femchute.plots", "femchute.sweep", "femchute.convergence")


def _parser() -> argparse.ArgumentParser:
    import importlib
    import importlib.util
    ap = OneLineParser(prog="femchute", description=__doc__.split("\n")[0])
    ap.add_argument("--debug", action="store_true",
                    help="show the traceback of an error (and log to stderr)")
    sub = ap.add_subparsers(dest="command", required=True)
    debug = dict(action="store_true", default=argparse.SUPPRESS,
                 help="show the traceback of an error (and log to stderr)")
    run = sub.add_parser("run", help="run a case")
    run.add_argument("case", nargs="?", help="case file (TOML); omit with --resume")
    run.add_argument("--resume", metavar="DIR",
                     help="continue the interrupted or failed run in DIR from its checkpoint "
                          "(DIR/case.toml; --set may change only time.end and output.*)")
    run.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                     help="override a case key (repeatable)")
    run.add_argument("--out", help="output directory (default runs/<case name>)")
    run.add_argument("--force", action="store_true",
                     help="overwrite a directory that holds a run (removes the files femchute "
                          "wrote there, nothing else)")
    run.add_argument("--yes", action="store_true",
                     help="run a case larger than the limits of `femchute check`")
    run.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    run.add_argument("--debug", **debug)
    chk = sub.add_parser("check", help="validate a case file, print the resolved case and the "
                         "estimate of its work")
    chk.add_argument("case")
    chk.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    chk.add_argument("--yes", action="store_true", help="accept a case beyond the limits")
    chk.add_argument("--debug", **debug)
    sub.add_parser("schemes", help="list the registered discretisations, time steppers "
                   "and bed laws")
    for module in _COMMAND_CANDIDATES:
        if importlib.util.find_spec(module) is not None:
            importlib.import_module(module).add_command(sub)
    return ap


#: set by ``--debug``: the handled errors print their traceback too
_DEBUG = False


def _error(msg: str, code: int) -> int:
    if _DEBUG and sys.exc_info()[0] is not None:
        import traceback
        traceback.print_exc()
    print(f"femchute: error: {msg}", file=sys.stderr)
    return code


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:300] or type(exc).__name__


def _first_line(cls) -> str:
    return (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""


def _print_schemes() -> None:
    """The registries, as ``femchute schemes`` prints them: case key, then name and summary."""
    from .basal import bed_laws, coulomb_models
    from .discretisation import schemes
    from .rheology import rheologies
    from .stepper import steppers
    for key, registry in (("discretisation.scheme", schemes()), ("time.scheme", steppers()),
                          ("material.rheology", rheologies()),
                          ("basal.law", bed_laws()), ("basal.coulomb_model", coulomb_models())):
        print(f"{key}:")
        for name, cls in registry.items():
            print(f"  {name:24s} {_first_line(cls)}")


def _load(args, resume):
    """The case of a ``run`` or ``check`` (CASE, or DIR/case.toml with --resume)."""
    from .cases import CaseError, load_case
    if resume:
        if args.case:
            raise CaseError("give either CASE or --resume DIR, not both")
        bad = [s for s in args.set if not s.split("=", 1)[0].strip().startswith(
            ("time.end", "output."))]
        if bad:
            raise CaseError(f"--resume: override {bad[0]!r} would change the run; only "
                            "time.end and output.* may change")
        from .rundir import RunDirectory
        return RunDirectory(resume).load_case(args.set)
    if not args.case:
        raise CaseError("missing CASE (or --resume DIR)")
    return load_case(args.case, args.set)       # (read once: CASE may be a pipe)


def _output_dir(args, case):
    """The run directory: DIR of --resume, --out, or runs/<case.name> (a plain name)."""
    from pathlib import Path

    from .cases import CaseError
    from .writers import default_output_dir
    if args.resume:
        if args.force:
            raise CaseError("--force cannot be combined with --resume (a resumed run keeps "
                            "its directory)")
        if args.out and Path(args.out).resolve() != Path(args.resume).resolve():
            raise CaseError(f"--out {args.out} with --resume {args.resume}: a resumed run "
                            "writes into its own directory; drop --out")
        return Path(args.resume)
    return Path(args.out) if args.out else default_output_dir(case)


def _check(args) -> int:
    from .cases import case_to_toml
    from .estimate import check_work
    case = _load(args, None)
    est = check_work(case, allow=args.yes)
    sys.stdout.write(case_to_toml(case))
    sys.stdout.write(f"\n# estimate: {est}\n")
    return 0


def _interrupted(out, started: float) -> str:
    """The line for Ctrl-C: the run's own message (summary.json, if this run wrote it)."""
    import json

    from .rundir import SUMMARY_FILE
    try:
        path = out / SUMMARY_FILE
        if path.stat().st_mtime >= started:
            message = json.loads(path.read_text()).get("message", "")
            if message:
                return f"femchute: {message}"
    except (OSError, ValueError, AttributeError):
        pass
    return "femchute: interrupted during start-up (nothing to resume yet)"


def _run(args) -> int:
    import time

    from .estimate import check_work
    from .rundir import RunDirectoryError
    from .loop import SimulationError
    from .run import run_case
    from .scales import case_time_scale
    started = time.time() - 1.0
    resume = args.resume
    case = _load(args, resume)
    check_work(case, allow=args.yes)
    out = _output_dir(args, case)
    try:
        summary = run_case(case, out, quiet=args.quiet, force=args.force, resume=bool(resume))
    except RunDirectoryError as exc:
        return _error(str(exc), 2)
    except SimulationError as exc:
        return _error(f"run failed: {exc}; outputs so far are in {out}", 1)
    except KeyboardInterrupt:
        print(_interrupted(out, started), file=sys.stderr)
        return 130
    mb = summary["mass_balance"]
    balance = ""
    if case.kind == "chute":
        balance = (f"; inflow - outflow - in domain = {mb['error']:.3e} m^2 "
                   f"({mb['relative_error']:.2%} of the inflow: inflow not yet emitted as "
                   f"markers, bound {mb['bound_injection']:.2e} m^2)")
    print(f"{case.case.name}: finished t = {summary['t_end']:.4g} s "
          f"({case_time_scale(case)[1]} = {summary['t_end_scaled']:.3f}) "
          f"in {summary['steps']} steps, "
          f"{summary['wall_time_s']:.1f} s wall{balance}; outputs in {out}")
    return 0


def _main(argv: list[str]) -> int:
    global _DEBUG
    args = _parser().parse_args(argv)
    _DEBUG = bool(getattr(args, "debug", False))
    if _DEBUG:
        import logging
        logging.basicConfig(level=logging.INFO, format="femchute: %(name)s: %(message)s")
    from .cases import CaseError
    from .rundir import RunDirectoryError
    try:
        if getattr(args, "func", None) is not None:
            return args.func(args)
        if args.command == "schemes":
            _print_schemes()
            return 0
        return _check(args) if args.command == "check" else _run(args)
    except (CaseError, RunDirectoryError) as exc:
        return _error(str(exc), 2)


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line on stderr (``PROG: error: ...``,
    exit code 2) instead of the usage followed by the error; ``-h`` still prints the help."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (-h for help)\n")


class _SignalSeen:
    """The SIGINT/SIGTERM handler of ``main``: raises KeyboardInterrupt as Python's does for
    SIGINT, and remembers the signal (a library that turns the KeyboardInterrupt of an
    interrupted import into another error still gives exit code 130, SIGTERM 143)."""

    #: the mark of femchute's own handlers: a time loop may replace it (femchute.loop._ours)
    femchute_handler = True

    def __init__(self):
        self.seen = False
        self.signum: int | None = None

    def __call__(self, signum, frame):
        self.seen = True
        self.signum = signum
        loop = sys.modules.get(f"{__package__}.loop")   # never import in a signal handler
        if loop is not None and hasattr(loop, "last_signal"):  # (a half-imported loop)
            loop.last_signal.set(signum)    # (the exit code of a command that catches it: 143)
        raise KeyboardInterrupt


#: exit code of an interrupt by a signal: Ctrl-C (SIGINT) 130, SIGTERM 143
def interrupt_code(signum) -> int:
    import signal
    return 143 if signum == signal.SIGTERM else 130


class signals_as_interrupts:
    """While active (in the main thread): SIGINT and SIGTERM raise KeyboardInterrupt and
    are remembered (``signum``).  The time loop takes the first of either as a request to
    stop after the step (femchute.loop.InterruptFlag)."""

    def __enter__(self) -> _SignalSeen:
        import signal
        import threading
        self.seen = _SignalSeen()
        self.previous = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                if signal.getsignal(sig) in (signal.default_int_handler, signal.SIG_DFL):
                    self.previous[sig] = signal.signal(sig, self.seen)
        return self.seen

    def __exit__(self, *exc):
        import signal
        for sig, old in self.previous.items():
            signal.signal(sig, old)
        return False


def main(argv: list[str] | None = None) -> int:
    """``femchute``: the exit code (module docstring); one line on stderr for an error or an
    interrupt, the traceback too with ``--debug``."""
    global _DEBUG
    import signal
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = _DEBUG = "--debug" in argv
    with signals_as_interrupts() as seen:
        try:
            from .loop import last_signal     # inside: a Ctrl-C during the import is caught
            last_signal.clear()
            code = _main(argv)
        except KeyboardInterrupt:
            if debug:
                import traceback
                traceback.print_exc()
            code = interrupt_code(seen.signum)
            print(f"femchute: {'terminated' if code == 143 else 'interrupted'} during "
                  "start-up (nothing to resume yet)", file=sys.stderr)
            return code
        except Exception as exc:
            if seen.seen:
                print(f"femchute: interrupted during start-up ({type(exc).__name__})",
                      file=sys.stderr)
                return interrupt_code(seen.signum)
            return _error(f"unexpected {type(exc).__name__}: {_one_line(exc)} (--debug shows "
                          "the traceback)", 1)
        if code == 130 and last_signal.get() == signal.SIGTERM:
            return 143
        return code


if __name__ == "__main__":
    sys.exit(main())
