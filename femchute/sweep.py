"""Parameter sweeps: ``femchute sweep CASE.toml --vary section.key=v1,v2,... [--vary ...]``.

The variants (the cartesian product of the ``--vary`` lists) run in parallel on a local process
pool (``--workers N``, concurrent.futures) or on an existing Dask distributed cluster
(``--scheduler ADDRESS``; ``distributed`` is imported only then).  Each variant gets its own run
directory under ``--out`` named from its varied values (``friction_angle_deg-25``,
``inclination_deg-40__viscosity-0.02``); a rerun skips variants whose directory holds a
finished ``summary.json``.  ``sweep.csv`` collects one row of scalar results per variant and is
rewritten as variants finish:

    variant, <varied keys>, status, h_channel_mean, h_channel_mean_hat, gamma_mean,
    gamma_mean_hat, u_mean_out, u_mean_out_hat, h_mid, u_mean_mid, u_surf_mid, u_base_mid,
    t_steady, t_steady_hat, t_steady5_hat, t_end, wall_time_s, dir, message

    h_channel_mean   (1/L) ∫₀ᴸ h dx at the final output (midpoint rule over the columns), m
    gamma_mean       γ̄ = (u_surf − u_b)/h at x̂ = 0.5 (linear interpolation), 1/s
    u_mean_out       ū averaged over the last 5 % of the channel (x̂ ≥ 0.95), m/s
    h_mid ... u_base_mid   h, ū, u_surf, u_b at x̂ = 0.5 at the final output
    t_steady         first t after which h_mid and u_mean_mid of timeseries.csv (each smoothed
                     by a running mean over 0.1 T) stay within 1 % of their final values, s
                     (NaN if they never do); t_steady5_hat: the same with 5 %
    *_hat            in the paper's scalings (29): h/H, γ̄ H/U, u/U, t/T; H = 0.15 m,
                     U = sqrt(g L), T = sqrt(L/g) (femchute.scales, docs/theory-model.md)

Progress: one line per finished (or skipped) variant on stdout.  Exit code 0 when every variant
finished, 1 when one failed.
"""
from __future__ import annotations

import csv
import io
import itertools
import math
import os
import re
import sys
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

from .cases import CaseError, load_case, split_assignment
from .rundir import RunDirectory, RunDirectoryError, make_output_directory
from .rundir_lock import RunLock
from .scales import H_REF, Scales  # noqa: F401 - H_REF: the depth scale of the *_hat columns

SCALAR_COLUMNS = ("status", "h_channel_mean", "h_channel_mean_hat", "gamma_mean",
                  "gamma_mean_hat", "u_mean_out", "u_mean_out_hat", "h_mid", "u_mean_mid",
                  "u_surf_mid", "u_base_mid", "t_steady", "t_steady_hat", "t_steady5_hat",
                  "t_end", "wall_time_s")


# ------------------------------------------------------------------------ scalar results
def _smooth(t, f, window):
    """Running mean of f over the time window (s) ending at each sample."""
    f = np.asarray(f, float)
    out = np.full_like(f, np.nan)
    j = 0
    csum = np.concatenate([[0.0], np.cumsum(np.nan_to_num(f))])
    cnt = np.concatenate([[0], np.cumsum(np.isfinite(f))])
    for i in range(len(t)):
        while t[j] < t[i] - window:
            j += 1
        n = cnt[i + 1] - cnt[j]
        if n == i + 1 - j:          # no NaN inside the window
            out[i] = (csum[i + 1] - csum[j]) / n
    return out


def steady_time(t, series, rel_tol=0.01, window=0.0):
    """First time after which every series (smoothed over ``window``) stays within
    ``rel_tol`` of its final value; NaN if the last sample is the first such."""
    t = np.asarray(t, float)
    ok = np.ones(len(t), bool)
    for f in series:
        fs = _smooth(t, f, window) if window > 0 else np.asarray(f, float)
        final = fs[-1]
        if not np.isfinite(final):
            return math.nan
        with np.errstate(invalid="ignore"):
            ok &= np.abs(fs - final) <= rel_tol * abs(final)
    bad = np.nonzero(~ok)[0]
    i = bad[-1] + 1 if len(bad) else 0
    return float(t[i]) if i < len(t) - 1 else math.nan


def final_profile(run_dir, time=None):
    """profiles.csv at the output time nearest ``time`` (s; default the last), as a dict."""
    return _run(run_dir).rows_at("profiles", time)


def _run(run_dir) -> RunDirectory:
    return run_dir if isinstance(run_dir, RunDirectory) else RunDirectory(run_dir)


def _column_widths(x_centres) -> np.ndarray:
    """Column widths from the column centres of profiles.csv, the first column starting at
    x = 0 (the edges follow as e_{i+1} = 2 x_i − e_i: exact for any grid, graded or not)."""
    x = np.asarray(x_centres, dtype=float)
    edges = np.zeros(len(x) + 1)
    for i, c in enumerate(x):
        edges[i + 1] = 2.0 * c - edges[i]
    return np.diff(edges)


def _profile_scalars(p, L) -> dict:
    """The scalars of the final profile ``p`` (channel mean, values at x̂ = 0.5, outlet)."""
    x, h = p["x"], p["h"]
    dx = L / len(x)
    xm = 0.5 * L
    widths = _column_widths(x)
    if not np.allclose(widths, dx, rtol=1e-9, atol=0.0):    # graded columns
        dx = widths

    def at_mid(col):
        # NaN (no material) in a neighbouring column gives NaN
        return float(np.interp(xm, x, p[col]))
    mean = np.sum(h * dx) if np.ndim(dx) else np.sum(h) * dx    # graded: width-weighted
    out = {"h_channel_mean": float(mean / L), "gamma_mean": at_mid("gamma_mean"),
           "h_mid": at_mid("h"), "u_mean_mid": at_mid("u_mean"),
           "u_surf_mid": at_mid("u_surf"), "u_base_mid": at_mid("u_base")}
    tail = (x >= 0.95 * L) & np.isfinite(p["u_mean"])
    out["u_mean_out"] = float(np.mean(p["u_mean"][tail])) if tail.any() else math.nan
    return out


def time_averaged_profile(profiles: dict, average_from: float) -> dict:
    """The mean over the output times t ≥ ``average_from`` (s) of the profiles (a table of
    profiles.csv: every output time holds the same columns x), column by column; a velocity
    column that is dry (NaN) at some of these times gets the mean over its wet ones.  The
    output times are equally spaced (``output.every``), so the plain mean is the time mean
    to the accuracy of the sampling.  ValueError if fewer than two output times qualify."""
    t = profiles["t"]
    times = np.unique(t[t >= average_from])
    if len(times) < 2:
        raise ValueError(f"average from t = {average_from:g} s: {len(times)} output time(s) "
                         f"at or after it (the run ends at t = {np.max(t):g} s); two are needed")
    rows = [{k: v[t == ti] for k, v in profiles.items()} for ti in times]
    x = rows[0]["x"]
    if any(len(r["x"]) != len(x) or not np.array_equal(r["x"], x) for r in rows):
        raise ValueError("average: the profiles' columns differ between output times")
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)          # all-NaN (dry) columns
        out = {k: np.nanmean(np.stack([r[k] for r in rows]), axis=0) for k in profiles}
    out["x"], out["t"] = x, np.full(len(x), times[-1])
    return out


def run_scalars(run_dir, average_from: float | None = None) -> dict:
    """The scalar results of a finished run directory (see the module docstring); with
    ``average_from`` (s) those of its profiles averaged over t ≥ average_from
    (:func:`time_averaged_profile`) instead of the final profile."""
    run = _run(run_dir)
    summary = run.summary
    sc = Scales.of(run.case)
    L, U, T = sc.L, sc.U, sc.T
    out = {"status": summary.get("status", "?"), "t_end": summary.get("t_end", math.nan),
           "wall_time_s": summary.get("wall_time_s", math.nan)}
    try:
        p = (run.rows_at("profiles") if average_from is None
             else time_averaged_profile(run.profiles, average_from))
    except (OSError, IndexError):
        p = None
    except ValueError:
        if average_from is not None:
            raise
        p = None
    if p is not None and len(p["x"]):
        out.update(_profile_scalars(p, L))
    try:
        ts = run.timeseries
        series = (ts["h_mid"], ts["u_mean_mid"])
        out["t_steady"] = steady_time(ts["t"], series, 0.01, 0.1 * T)
        out["t_steady5_hat"] = steady_time(ts["t"], series, 0.05, 0.1 * T) / T
    except (OSError, ValueError, KeyError):
        pass
    for k in ("h_channel_mean", "gamma_mean", "u_mean_out", "h_mid", "u_mean_mid",
              "u_surf_mid", "u_base_mid", "t_steady", "t_steady5_hat"):
        out.setdefault(k, math.nan)
    out["h_channel_mean_hat"] = out["h_channel_mean"] / sc.H
    out["gamma_mean_hat"] = out["gamma_mean"] * sc.H / U
    out["u_mean_out_hat"] = out["u_mean_out"] / U
    out["t_steady_hat"] = out["t_steady"] / T
    if run.case.kind == "release":          # for the progress line (not in sweep.csv)
        out["x_front"] = summary.get("x_front", math.nan)
        out["h_max"] = summary.get("h_max", math.nan)
        out["stopped_by"] = summary.get("details", {}).get("stopped_by", "time.end")
    return out


def finished(run_dir, case=None) -> bool:
    """The directory holds a finished run (its summary.json says so) and, with ``case``, one
    of that resolved case (:func:`reuse_verdict`)."""
    try:
        return _run(run_dir).finished and (case is None or
                                           reuse_verdict(run_dir, case) == "reuse")
    except RunDirectoryError:
        return False


def reuse_verdict(run_dir, case) -> str:
    """"reuse" when ``run_dir`` holds a finished run of exactly ``case`` (resolved, source
    aside), "run" when it holds no finished run, else a one-line reason naming the first key
    that differs (the finished run is kept, never replaced by a sweep or a convergence
    study)."""
    from .checkpoint import case_differences, case_text
    try:
        run = _run(run_dir)
        if not run.finished:
            return "run"
        theirs = case_text(run.case)
    except RunDirectoryError:
        return "run"
    if theirs == case_text(case):
        return "reuse"
    diff = case_differences(theirs, case)
    key, old, new = diff[0] if diff else ("?", "?", "?")
    return (f"{run_dir} holds a finished run of another case ({key} = {old!r} there, {new!r} "
            "asked for); remove it or choose another --out")


# ----------------------------------------------------------------------------- variants
def parse_vary(items: list[str]) -> list[tuple[str, list[str]]]:
    """``["section.key=v1,v2", ...]`` -> ``[("section.key", ["v1", "v2"]), ...]``."""
    out = []
    for item in items:
        sec, k, rhs = split_assignment(item, "--vary", "section.key=v1,v2,...")
        lhs = f"{sec}.{k}"
        values = [v.strip() for v in rhs.split(",") if v.strip()]
        if not values:
            raise CaseError(f"--vary {item!r}: no values")
        if any(lhs == k for k, _ in out):
            raise CaseError(f"--vary {lhs} given twice")
        out.append((lhs, values))
    return out


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", text).strip("_")


def variants(vary: list[tuple[str, list[str]]]) -> list[tuple[str, dict[str, str]]]:
    """The cartesian product of the varied values: ``[(name, {section.key: value}), ...]``.

    The name joins ``key-value`` of every varied key with ``__``; the section is kept only
    where two varied keys share a name."""
    keys = [k for k, _ in vary]
    short = [k.split(".")[1] for k in keys]
    labels = [s if short.count(s) == 1 else k.replace(".", "_") for k, s in zip(keys, short)]
    out = []
    for combo in itertools.product(*[vals for _, vals in vary]):
        name = "__".join(f"{lab}-{_slug(v)}" for lab, v in zip(labels, combo)) or "base"
        out.append((name, dict(zip(keys, combo))))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise CaseError("--vary: two variants map to the same directory name")
    return out


def _limit_threads():
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


#: a sweep worker's stop: the signal (SIGINT/SIGTERM) the sweep passed on to it, and whether
#: a variant is running (then the signal interrupts it; between variants it only stops the
#: worker from starting another)
_WORKER_STOP: dict = {"signum": None, "armed": False, "worker": False}


def _worker_signal(signum, frame):
    """A sweep worker's SIGINT/SIGTERM handler (outside the time loop, which takes the
    signal itself and stops after its step)."""
    from .loop import last_signal
    last_signal.set(signum)
    _WORKER_STOP["signum"] = signum
    if _WORKER_STOP["armed"]:
        raise KeyboardInterrupt
    _exit_if_orphaned()


def _exit_if_orphaned() -> None:
    """End a stopped worker whose sweep is gone (no one takes its results, and its queue
    would block it for ever)."""
    parent = _WORKER_STOP.get("parent")
    if parent is not None and os.getppid() != parent:
        os._exit(128 + int(_WORKER_STOP["signum"] or 15))


_worker_signal.femchute_handler = True          # (a time loop may replace it: loop._ours)


def _worker_start(parent: int) -> None:
    """Start of a local pool's worker: its own process group (the terminal's Ctrl-C reaches
    the sweep only, which passes it on once), the stop handler, and SIGTERM when the sweep
    dies (Linux: even by kill -9 no worker outlives it)."""
    import signal
    _limit_threads()
    _WORKER_STOP.update(worker=True, parent=parent)   # (the loop's signal stops it too)
    try:
        os.setpgrp()
    except OSError:
        pass
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _worker_signal)
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)  # PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:                  # the sweep died while this one started
        _worker_signal(signal.SIGTERM, None)


def run_variant(case_path: str, overrides: list[str], out_dir: str, name: str) -> dict:
    """Run one variant (in a worker process) unless its directory holds a finished run;
    returns its scalar results plus ``skipped``, ``message`` and ``dir``.  In a local pool's
    worker (:func:`_worker_start`): a worker the sweep stopped starts none ("not started"),
    one stopped while it runs returns status "interrupted" (the run wrote its checkpoint);
    elsewhere Ctrl-C propagates (KeyboardInterrupt)."""
    if not _WORKER_STOP["worker"]:          # (in the caller's process: converge, Dask)
        return _run_variant(case_path, overrides, out_dir, name)
    from .loop import last_signal
    if _WORKER_STOP["signum"] is not None or last_signal.get() is not None:
        return {"status": "not started", "message": "the sweep was stopped",
                "dir": str(out_dir), "skipped": False}
    _WORKER_STOP["armed"] = True
    try:
        return _run_variant(case_path, overrides, out_dir, name)
    except KeyboardInterrupt:
        _WORKER_STOP["armed"] = False
        _WORKER_STOP["signum"] = last_signal.get() or 2
        _exit_if_orphaned()                     # (its run wrote its checkpoint)
        return _interrupted_variant(Path(out_dir))
    finally:
        _WORKER_STOP["armed"] = False


def _interrupted_variant(out: Path) -> dict:
    """The result of a variant stopped by the sweep's signal: what its directory says."""
    res = _directory_result(out)
    if res["status"] in ("not started", "running"):
        res["status"] = "interrupted"
    res.update(skipped=False, dir=str(out))
    return res


def _directory_result(out: Path, case=None) -> dict:
    """The row of a variant as its directory has it: its summary.json's status, message and
    scalars; "not started" when it holds no run (or, with ``case``, another case's)."""
    from .checkpoint import case_text
    try:
        run = RunDirectory(out)
        summary = run.summary
        if not isinstance(summary, dict):
            raise RunDirectoryError("summary.json is not an object")
        if case is not None and case_text(run.case) != case_text(case):
            return {"status": "not started", "message": f"{out} holds another case's run"}
    except (RunDirectoryError, OSError, ValueError):
        return {"status": "not started", "message": ""}
    try:
        res = run_scalars(run)
    except (OSError, ValueError, KeyError, TypeError, RunDirectoryError) as exc:
        res = {"status": str(summary.get("status", "?")), "message": f"no results: {exc}"}
    res.setdefault("message", str(summary.get("message", "")))
    return res


def _run_variant(case_path: str, overrides: list[str], out_dir: str, name: str) -> dict:
    """:func:`run_variant` of a worker that was not stopped."""
    _limit_threads()
    from .loop import SimulationError
    from .run import run_case
    out = Path(out_dir)
    message = ""
    try:
        case = variant_case(case_path, overrides, name)
        verdict = reuse_verdict(out, case)
        if verdict == "reuse":
            res = run_scalars(out)
            res.update(skipped=True, message="", dir=str(out))
            return res
        if verdict != "run":
            return {"status": "bad-input", "message": verdict, "dir": str(out),
                    "skipped": False}
        run_case(case, out, quiet=True, force=True)
    except SimulationError as exc:
        message = str(exc)
    except CaseError as exc:
        return {"status": "bad-input", "message": str(exc), "dir": str(out), "skipped": False}
    except Exception as exc:  # noqa: BLE001 - report, keep the other variants going
        return {"status": "error", "message": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(), "dir": str(out), "skipped": False}
    try:
        res = run_scalars(out)
    except (OSError, ValueError, KeyError, RunDirectoryError) as exc:
        res = {"status": "error", "message": f"no results: {exc}"}
    res.update(skipped=False, message=message or res.get("message", ""), dir=str(out))
    return res


def variant_case(case_path, overrides: list[str], name: str):
    """The resolved case of a variant: the base case with the overrides, named
    ``<case name>-<variant>``."""
    case = load_case(case_path, overrides)
    return case.replace(**{"case.name": f"{case.case.name}-{name}"})


def _write_table(path: Path, keys: list[str], rows: list[dict]) -> None:
    from .rundir import atomic_write
    cols = ["variant", *keys, *SCALAR_COLUMNS, "dir", "message"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        vals = []
        for c in cols:
            v = r.get(c, "")
            if isinstance(v, float):
                v = "nan" if v != v else repr(v)
            vals.append(v)
        w.writerow(vals)
    atomic_write(path, buf.getvalue())


def read_sweep(path) -> list[dict]:
    """sweep.csv as a list of row dicts (numbers converted to float where they parse)."""
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = float(v)
            except (TypeError, ValueError):
                pass
    return rows


def _executor(workers: int, scheduler):
    """(submit(fn, *args) -> future, as_completed(futures), close()) for a pool or Dask."""
    if scheduler is not None:
        try:
            import distributed
        except ImportError:
            raise CaseError("--scheduler needs the Dask 'distributed' package: "
                            "pip install 'femchute[dask]' (or pip install distributed)") from None
        own = not isinstance(scheduler, distributed.Client)
        try:
            client = distributed.Client(scheduler) if own else scheduler
        except (OSError, TimeoutError, ValueError) as exc:
            raise CaseError(f"--scheduler {scheduler}: cannot connect: {exc}") from None

        def submit(fn, *args):
            return client.submit(fn, *args, pure=False)

        def close(cancel=False):
            if own:
                client.close()
        return submit, distributed.as_completed, close
    import concurrent.futures as cf
    import multiprocessing as mp
    _limit_threads()          # inherited by the spawned workers before numpy loads
    pool = cf.ProcessPoolExecutor(max_workers=max(1, workers),
                                  mp_context=mp.get_context("spawn"),
                                  initializer=_worker_start, initargs=(os.getpid(),))

    def close(cancel=False):
        if not cancel:
            pool.shutdown(wait=True)
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        stop_workers(procs)
    return pool.submit, cf.as_completed, close


#: seconds the workers of an interrupted sweep have to finish their step, write their
#: checkpoints and release their locks before they are killed
STOP_GRACE_S = 30.0


def stop_workers(procs, grace: float = STOP_GRACE_S) -> None:
    """Pass the signal that stopped the sweep (SIGINT or SIGTERM) on to its worker
    processes, wait up to ``grace`` s for them to end (each stops after its step and writes
    its checkpoint), then kill those left; a second signal meanwhile is passed on too (the
    workers stop at once, in the middle of their step) and shortens the wait to 5 s."""
    import signal

    from .loop import last_signal, sigint_deferred
    signum = last_signal.get() or signal.SIGINT

    def send(sig):
        for p in procs:
            try:
                if p.is_alive():
                    os.kill(p.pid, sig)
            except (OSError, ValueError, AttributeError):
                pass
    with sigint_deferred() as pending:
        send(signum)
        deadline = time.monotonic() + grace
        passed = 0
        while time.monotonic() < deadline and any(_alive(p) for p in procs):
            if len(pending) > passed:
                passed = len(pending)
                send(pending[-1])
                deadline = min(deadline, time.monotonic() + 5.0)
            time.sleep(0.05)
        for p in procs:
            if _alive(p):
                p.kill()
        for p in procs:
            try:
                p.join(5.0)
            except (OSError, ValueError, AssertionError):
                pass


def _alive(p) -> bool:
    try:
        return p.is_alive()
    except (OSError, ValueError, AssertionError):
        return False


def _report_line(name: str, res: dict, n_done: int, n_all: int) -> str:
    """The progress line of one variant."""
    what = "skipped (finished before)" if res.get("skipped") else res.get("status", "?")
    line = f"[{n_done}/{n_all}] {name}: {what}"
    if res.get("status") == "finished" and "x_front" in res:          # kind = "release"
        line += (f", x_front = {res['x_front']:.4g} m, h_max = {res['h_max']:.4g} m, "
                 f"t_end = {res['t_end']:.4g} s (stopped by {res['stopped_by']}), "
                 f"wall {res['wall_time_s']:.1f} s")
    elif res.get("status") == "finished":
        line += (f", H/H = {res['h_channel_mean_hat']:.4f}, gamma_c H/U = "
                 f"{res['gamma_mean_hat']:.4f}, u_out/U = {res['u_mean_out_hat']:.4f}, "
                 f"t_steady/T = {res['t_steady_hat']:.2f}, wall {res['wall_time_s']:.1f} s")
    elif res.get("message"):
        line += f": {res['message']}"
    return line


def _run_pending(case_path, var, todo, overrides, out_dir, workers, scheduler, report):
    """Run the variants ``todo`` (indices into ``var``) on the executor; ``report(i, res)``
    after each, as they finish (a dead worker is reported as status "error")."""
    submit, as_completed, close = _executor(workers, scheduler)
    cancel = False
    try:
        futs = {}
        for i in todo:
            name, vals = var[i]
            ov = overrides + [f"{k}={v}" for k, v in vals.items()]
            futs[submit(run_variant, str(Path(case_path).resolve()), ov,
                        str((out_dir / name).resolve()), name)] = i
        for fut in as_completed(list(futs)):
            i = futs[fut]
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - a dead worker
                res = {"status": "error", "message": f"{type(exc).__name__}: {exc}",
                       "dir": str(out_dir / var[i][0])}
            report(i, res)
    except KeyboardInterrupt:
        cancel = True
        raise
    finally:
        close(cancel)


def run_sweep(case_path, vary: list[str], out_dir, workers: int = 1, scheduler=None,
              overrides: list[str] | None = None, stream=None, allow: bool = False
              ) -> list[dict]:
    """Run the variants of ``case_path`` given by the ``--vary`` strings ``vary``; write
    ``out_dir/<variant>/`` and ``out_dir/sweep.csv``; return the rows of sweep.csv.
    Variants whose directory holds a finished run of the same resolved case are skipped
    (their results are read); one of another case is reported, not replaced.  Every
    variant's work is checked first (``allow``: ``--yes``); the sweep directory is locked
    (``sweep.lock``: a second sweep into it is refused).

    ``scheduler``: None (a local process pool of ``workers`` processes), a Dask scheduler
    address, or a ``distributed.Client``."""
    overrides = list(overrides or [])
    spec = parse_vary(vary)
    stream = sys.stdout if stream is None else stream
    var = variants(spec)
    keys = [k for k, _ in spec]
    # validate every variant (and its work) before starting any
    from .estimate import check_work
    cases = [variant_case(case_path, overrides + [f"{k}={v}" for k, v in vals.items()], name)
             for name, vals in var]
    for c in cases:
        check_work(c, allow=allow)
    out_dir = make_output_directory(out_dir)
    with RunLock(out_dir, name="sweep.lock", what="femchute sweep"):
        return _sweep(case_path, var, keys, cases, overrides, out_dir, workers, scheduler,
                      stream)


def _sweep(case_path, var, keys, cases, overrides, out_dir, workers, scheduler, stream):
    """run_sweep with the sweep directory locked."""
    rows = [dict(variant=name, **vals, status="pending", dir=name) for name, vals in var]
    table = out_dir / "sweep.csv"
    _write_table(table, keys, rows)
    done = [0]
    reported: set[int] = set()

    def report(i, res):
        done[0] += 1
        reported.add(i)
        _set_row(rows[i], res, out_dir, var[i][0])
        _write_table(table, keys, rows)
        print(_report_line(var[i][0], res, done[0], len(var)), file=stream, flush=True)
        if res.get("traceback"):
            print(res["traceback"], file=sys.stderr, flush=True)

    todo = []
    try:
        for i, (name, vals) in enumerate(var):
            d = out_dir / name
            if finished(d, cases[i]):
                res = run_scalars(d)
                res.update(skipped=True, dir=str(d), message="")
                report(i, res)
            else:
                todo.append(i)
        if todo:
            _run_pending(case_path, var, todo, overrides, out_dir, workers, scheduler,
                         report)
    finally:
        # (also when interrupted: the workers are stopped by now) every row says what its
        # directory holds
        from .loop import last_signal, sigint_deferred
        with sigint_deferred() as pending:
            _agree_with_directories(rows, var, cases, out_dir, reported)
            _write_table(table, keys, rows)
        if pending:
            last_signal.set(pending[-1])
            raise KeyboardInterrupt
    return rows


def _set_row(row: dict, res: dict, out_dir: Path, name: str) -> None:
    """Fill a sweep.csv row from a variant's result."""
    for c in SCALAR_COLUMNS:
        row.pop(c, None)
    row.update({k: v for k, v in res.items() if k not in ("skipped", "traceback")})
    row["dir"] = os.path.relpath(res.get("dir", out_dir / name), out_dir)


def _agree_with_directories(rows, var, cases, out_dir: Path, reported: set) -> None:
    """Make sweep.csv agree with the run directories: a variant never reported (the sweep
    was interrupted) gets what its directory holds ("not started" when nothing), and a
    reported one whose directory's summary.json says another status gets the directory's
    (a worker that died: status "error", its message naming the directory's status)."""
    for i, (name, _) in enumerate(var):
        row, d = rows[i], out_dir / name
        if row.get("status") == "bad-input":
            continue                    # (the directory holds another case's run, kept)
        res = _directory_result(d, cases[i])
        theirs = res.get("status")
        if i not in reported:
            if theirs == "running":     # (its worker was killed at the end of the grace)
                res.update(status="interrupted", message=(
                    f"killed while running; {d}/summary.json says 'running'; resume with "
                    f"femchute run --resume {d}"))
            elif theirs == "not started" and not res.get("message"):
                res["message"] = "the sweep was stopped before it started"
            res["dir"] = str(d)
            _set_row(row, res, out_dir, name)
        elif theirs != row.get("status") and theirs != "not started":
            if theirs == "running":
                row["status"] = "error"
                row["message"] = (f"{row.get('message') or 'the worker died'}; "
                                  f"{d}/summary.json says 'running' (resume with femchute "
                                  f"run --resume {d})")
            else:
                before = row.get("message") or row.get("status")
                res["dir"] = str(d)
                _set_row(row, res, out_dir, name)
                row["message"] = "; ".join(m for m in (res.get("message"), before) if m)


# -------------------------------------------------------------------------------- CLI
def add_command(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="run a case for the cartesian product of parameter values",
        description="Run the variants of a case (cartesian product of the --vary lists) in "
                    "parallel; one run directory per variant and sweep.csv with the scalar "
                    "results. A rerun skips variants that finished.")
    p.add_argument("case", help="base case file (TOML)")
    p.add_argument("--vary", action="append", default=[], required=True,
                   metavar="SECTION.KEY=V1,V2,...", help="values of one key (repeatable)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a key of every variant (repeatable)")
    p.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2) // 2),
                   help="processes of the local pool (default: half the cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on an existing Dask distributed cluster, e.g. tcp://host:8786")
    p.add_argument("--out", help="sweep directory (default runs/sweeps/<case name>)")
    p.add_argument("--yes", action="store_true",
                   help="run variants larger than the limits of `femchute check`")
    p.set_defaults(func=_main)


def _main(args) -> int:
    case = load_case(args.case, args.set)
    from .writers import default_output_dir
    out = Path(args.out) if args.out else default_output_dir(case, Path("runs") / "sweeps")
    t0 = time.perf_counter()
    try:
        rows = run_sweep(args.case, args.vary, out, workers=args.workers,
                         scheduler=args.scheduler, overrides=args.set, allow=args.yes)
    except KeyboardInterrupt:
        import signal

        from .loop import last_signal
        term = last_signal.get() == signal.SIGTERM
        print(f"femchute sweep: {'terminated' if term else 'interrupted'}; the running "
              "variants wrote their checkpoints (femchute run --resume DIR continues one); "
              f"table {out / 'sweep.csv'}", file=sys.stderr)
        return 143 if term else 130
    bad = [r["variant"] for r in rows if r.get("status") != "finished"]
    print(f"sweep: {len(rows) - len(bad)}/{len(rows)} variants finished in "
          f"{time.perf_counter() - t0:.1f} s; table {out / 'sweep.csv'}")
    if bad:
        print(f"sweep: not finished: {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0
