"""Mesh convergence: ``femchute converge CASE.toml --levels L [--ratio r] [--out DIR]``.

The case runs on L meshes, level k with nx = round(nx₀ rᵏ), nz = round(nz₀ rᵏ) (markers per
cell kept, so the marker density grows with the mesh), each in ``OUT/level-k/`` (a rerun skips
finished levels).  A graded mesh keeps its grading: each segment's cell count is scaled with
nx or nz (breakpoints and ratios kept, so the levels sample one map; :func:`level_overrides`),
and the refinement ratio of the analysis is the cell-count ratio (``dx`` in levels.csv is
length/nx, the mean column width).
For each scalar output (femchute.sweep.run_scalars: channel-mean depth, γ̄ at x̂ = 0.5,
ū at the outlet, h, ū, u_surf, u_b at x̂ = 0.5) and each triple of successive levels
(f₃ coarse, f₂, f₁ fine; refinement ratios r₃₂, r₂₁ from the actual nx):

    observed order  p = ln((f₃ − f₂)/(f₂ − f₁)) / ln r      (equal ratios; Celik et al. 2008's
                    fixed-point form for unequal ones), from |ratio| when it oscillates
    GCI_fine        = Fs |f₁ − f₂| / (r₂₁ᵖ − 1),  Fs = 1.25 (three or more grids); with two
                    grids only, p is the assumed ``--formal-order`` and Fs = 3
    extrapolated    f₁ + (f₁ − f₂)/(r₂₁ᵖ − 1)   (Richardson)
    convergence     "monotone" (0 < R < 1), "oscillatory" (R < 0), "divergent" (R ≥ 1),
                    R = (f₁ − f₂)/(f₂ − f₃)

the same for the profiles' values at x̂ = 0.25 and 0.75 (kind "station": h_x25, u_base_x75, ...),
and for the profiles of profiles.csv at the final time (h, u_mean, u_surf, u_base,
gamma_mean) the L2 difference between successive levels, sqrt((1/L)∫(f_{k+1} − f_k)² dx),
both interpolated to the common x of 400 points (columns with no material count as h = 0 and
are left out of the velocity differences), and its order ln(d_k/d_{k+1})/ln r.

With ``--average-from SECONDS`` the scalars and the profile differences are those of the
profiles averaged over the output times t ≥ SECONDS (femchute.sweep.time_averaged_profile):
in a quasi-steady state whose surface carries waves, the instantaneous values at a station
change with the phase of the waves, which moves with the mesh, and the time mean is the
quantity that converges.

Files: ``levels.csv`` (one row per level: nx, nz, dx, status, wall time, the scalars),
``convergence.csv`` (one row per quantity: kind = scalar | station | l2, the values per level, p,
convergence, GCI, relative GCI, extrapolated value) and ``convergence.png`` (log-log:
|f_{k+1} − f_k| and the L2 differences against dx, with slopes 1 and 2).
"""
from __future__ import annotations

import csv
import io
import math
import sys
import time
from pathlib import Path

import numpy as np

from .cases import CaseError, load_case
from .rundir import RunDirectoryError, make_output_directory
from .rundir_lock import RunLock

SCALARS = ("h_channel_mean", "gamma_mean", "u_mean_out", "h_mid", "u_mean_mid", "u_surf_mid",
           "u_base_mid")
PROFILES = ("h", "u_mean", "u_surf", "u_base", "gamma_mean")
#: the profiles' values at the quarter stations x̂ = 0.25 and 0.75 (kind "station" in
#: convergence.csv; named h_x25, ..., gamma_mean_x75; tables only, not in the plot)
STATIONS = (0.25, 0.75)


def station_scalars(profile, length) -> dict:
    """h, u_mean, u_surf, u_base and gamma_mean of a profile (a table of profiles.csv at one
    time, or a time mean) at x̂ = 0.25 and 0.75, linearly interpolated between columns."""
    out = {}
    for xh in STATIONS:
        for q in PROFILES:
            out[f"{q}_x{round(100 * xh)}"] = float(np.interp(xh * length, profile["x"],
                                                             profile[q]))
    return out


# ------------------------------------------------------------------------------ analysis
def observed_order(f3, f2, f1, r32, r21=None, max_iter=200, tol=1e-12):
    """Observed order p from coarse f3, medium f2, fine f1 and ratios r32 (coarse/medium
    cell size) and r21 (medium/fine; default r32).  Returns (p, R) with R = ε21/ε32 the
    convergence ratio; p uses |ε32/ε21| (so it is finite for oscillatory convergence) and is
    NaN when two levels agree exactly."""
    r21 = r32 if r21 is None else r21
    e32, e21 = f3 - f2, f2 - f1
    if e32 == 0 or e21 == 0:
        return math.nan, (0.0 if e21 == 0 else math.inf)
    R = e21 / e32
    s = 1.0 if e32 / e21 > 0 else -1.0
    a = abs(e32 / e21)
    p = math.log(a) / math.log(r21)
    if abs(r21 - r32) > 1e-12:
        for _ in range(max_iter):
            try:
                q = math.log((r21 ** p - s) / (r32 ** p - s))
            except (ValueError, ZeroDivisionError, OverflowError):
                break
            p_new = abs(math.log(a) + q) / math.log(r21)
            if abs(p_new - p) < tol:
                p = p_new
                break
            p = p_new
    elif s < 0:
        p = abs(p)
    if R >= 1:                       # divergent: differences grow under refinement
        p = -abs(p)
    return p, R


def gci(f2, f1, r21, p, n_grids=3):
    """Roache's grid convergence index of the fine solution f1: absolute and relative
    (divided by |f1|).  Fs = 1.25 for three or more grids, 3 for two."""
    fs = 1.25 if n_grids >= 3 else 3.0
    if not (math.isfinite(p) and p > 0):
        return math.nan, math.nan
    g = fs * abs(f1 - f2) / (r21 ** p - 1.0)
    return g, (g / abs(f1) if f1 != 0 else math.nan)


def _kind(R):
    if not math.isfinite(R):
        return "n/a"
    if 0 < R < 1:
        return "monotone"
    if R < 0:
        return "oscillatory"
    if R == 0:
        return "converged"
    return "divergent"


def analyse_values(values, h, formal_order=1.0) -> dict:
    """Order, GCI and extrapolation for a quantity with ``values`` on levels of cell sizes
    ``h`` (coarse to fine).  The finest triple is used; with two levels, the assumed
    ``formal_order`` and Fs = 3."""
    f = [float(v) for v in values]
    h = [float(x) for x in h]
    out = {"p": math.nan, "R": math.nan, "convergence": "n/a", "gci": math.nan,
           "gci_rel": math.nan, "extrapolated": math.nan, "p_all": []}
    if len(f) < 2 or not all(map(math.isfinite, f)):
        return out
    if len(f) >= 3:
        for k in range(len(f) - 2):
            p, _ = observed_order(f[k], f[k + 1], f[k + 2], h[k] / h[k + 1],
                                  h[k + 1] / h[k + 2])
            out["p_all"].append(p)
        f3, f2, f1 = f[-3:]
        r32, r21 = h[-3] / h[-2], h[-2] / h[-1]
        p, R = observed_order(f3, f2, f1, r32, r21)
        n = 3
    else:
        f2, f1 = f
        r21 = h[0] / h[1]
        p, R, n = formal_order, math.nan, 2
    out["p"], out["R"] = p, R
    out["convergence"] = _kind(R) if n >= 3 else "assumed order"
    out["gci"], out["gci_rel"] = gci(f2, f1, r21, p, n)
    if math.isfinite(p) and p > 0:
        out["extrapolated"] = f1 + (f1 - f2) / (r21 ** p - 1.0)
    return out


def l2_difference(xa, fa, xb, fb, length, n=400, mask_dry=True):
    """sqrt((1/L)∫(f_b − f_a)² dx) with both profiles linearly interpolated to n points;
    NaN entries (no material) are left out (``mask_dry``) or counted as 0."""
    xs = (np.arange(n) + 0.5) * length / n
    ga = np.interp(xs, xa, fa if mask_dry else np.nan_to_num(fa))
    gb = np.interp(xs, xb, fb if mask_dry else np.nan_to_num(fb))
    ok = np.isfinite(ga) & np.isfinite(gb)
    if not ok.any():
        return math.nan
    return float(np.sqrt(np.sum((gb[ok] - ga[ok]) ** 2) / n))


def profile_orders(diffs, h) -> tuple[float, list[float]]:
    """Orders ln(d_k/d_{k+1})/ln(h_k/h_{k+1}) of successive L2 differences; (last, all)."""
    ps = []
    for k in range(len(diffs) - 1):
        a, b = diffs[k], diffs[k + 1]
        ps.append(math.log(a / b) / math.log(h[k + 1] / h[k + 2])
                  if a > 0 and b > 0 else math.nan)
    return (ps[-1] if ps else math.nan), ps


# ------------------------------------------------------------------------------- running
def level_meshes(nx0, nz0, levels, ratio):
    return [(max(1, round(nx0 * ratio ** k)), max(1, round(nz0 * ratio ** k)))
            for k in range(levels)]


def level_overrides(base, nx, nz) -> list[str]:
    """The ``--set`` items of one level: nx and nz, and on a graded mesh the segments' cell
    counts scaled with them (femchute.grading.refine_cells), so a level refines the same
    grading (the same geometric map per segment; breakpoints and ratios kept)."""
    from .grading import refine_cells
    out = [f"mesh.nx={nx}", f"mesh.nz={nz}"]
    m = base.mesh
    for axis, n_old, n_new in (("x", m.nx, nx), ("z", m.nz, nz)):
        cells = refine_cells(getattr(m, f"{axis}_cells"), n_old, n_new)
        if cells is not None:
            out.append(f"mesh.{axis}_cells=[{','.join(str(c) for c in cells)}]")
    return out


def run_levels(case_path, levels, ratio, out_dir, overrides=None, workers=1, stream=None):
    """Run (or reuse) the levels; returns [(level dir, nx, nz)]."""
    from .sweep import reuse_verdict, run_variant, variant_case
    stream = sys.stdout if stream is None else stream
    overrides = list(overrides or [])
    base = load_case(case_path, overrides)
    meshes = level_meshes(base.mesh.nx, base.mesh.nz, levels, ratio)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dirs = []
    for k, (nx, nz) in enumerate(meshes):
        d = out_dir / f"level-{k}"
        dirs.append((d, nx, nz))
        level = overrides + level_overrides(base, nx, nz)
        case = variant_case(case_path, level, f"level-{k}")
        verdict = reuse_verdict(d, case)
        if verdict == "reuse":
            print(f"level {k}: {nx} x {nz}: finished before, skipped", file=stream, flush=True)
            continue
        if verdict != "run":
            raise RunDirectoryError(verdict)
        t0 = time.perf_counter()
        print(f"level {k}: {nx} x {nz} cells ...", file=stream, flush=True)
        res = run_variant(str(Path(case_path).resolve()), level, str(d), f"level-{k}")
        print(f"level {k}: {res.get('status')} in {time.perf_counter() - t0:.1f} s"
              + (f": {res['message']}" if res.get("message") else ""), file=stream, flush=True)
    return dirs


class LevelNotFinished(RuntimeError):
    """A level of a convergence study did not finish: nothing is analysed (exit code 1)."""


def analyse_levels(dirs, formal_order=1.0, average_from=None) -> tuple[list[dict], list[dict]]:
    """(levels rows, convergence rows) from the level directories [(dir, nx, nz)]; with
    ``average_from`` (s) of the profiles averaged over t ≥ average_from instead of the final
    ones (:func:`femchute.sweep.time_averaged_profile`)."""
    from .rundir import RunDirectory
    from .sweep import run_scalars, time_averaged_profile
    runs = [RunDirectory(d) for d, _, _ in dirs]
    L = runs[0].case.geometry.length
    levels, profs = [], []
    for k, (run, (d, nx, nz)) in enumerate(zip(runs, dirs)):
        if run.status != "finished":
            raise LevelNotFinished(
                f"level {k} ({d}) did not finish (summary.json status {run.status!r}"
                + (f": {' '.join(str(run.summary.get('message', '')).split())[:160]}"
                   if run.status is not None else "") + "); nothing analysed (a level cut "
                "short is not compared with the others)")
        t_end, end = run.summary.get("t_end"), run.case.time.end
        stopped = (run.summary.get("details") or {}).get("stopped_by") == "kinetic_energy"
        if not stopped and not (isinstance(t_end, (int, float)) and
                                abs(t_end - end) <= 1e-9 * max(1.0, abs(end))):
            raise LevelNotFinished(f"level {k} ({d}) ends at t_end = {t_end!r} s "
                                   f"(summary.json), not at its time.end = {end:g} s; nothing "
                                   "analysed (a level cut short is not compared with the "
                                   "others)")
        try:
            s = run_scalars(run, average_from)
            profs.append(run.rows_at("profiles") if average_from is None
                         else time_averaged_profile(run.profiles, average_from))
        except ValueError as exc:
            what = "--average-from: " if average_from is not None else ""
            raise CaseError(f"{what}level {k} ({d}): {exc}") from None
        levels.append({"level": k, "nx": nx, "nz": nz, "dx": L / nx, **s,
                       **station_scalars(profs[-1], L)})
        if average_from is not None:
            levels[-1]["average_from"] = average_from
    h = [row["dx"] for row in levels]
    rows = []
    stations = [f"{q}_x{round(100 * xh)}" for xh in STATIONS for q in PROFILES]
    for kind, names in (("scalar", SCALARS), ("station", stations)):
        for q in names:
            vals = [row[q] for row in levels]
            a = analyse_values(vals, h, formal_order)
            rows.append({"quantity": q, "kind": kind, "values": vals, **a})
    for q in PROFILES:
        diffs = [l2_difference(profs[k]["x"], profs[k][q], profs[k + 1]["x"], profs[k + 1][q],
                               L, mask_dry=(q != "h"))
                 for k in range(len(profs) - 1)]
        p, ps = profile_orders(diffs, h)
        rows.append({"quantity": f"L2({q})", "kind": "l2", "values": diffs + [math.nan],
                     "p": p, "p_all": ps, "R": math.nan,
                     "convergence": ("monotone" if len(diffs) > 1 and diffs[-1] < diffs[-2]
                                     else "n/a" if len(diffs) < 2 else "not decreasing"),
                     "gci": math.nan, "gci_rel": math.nan, "extrapolated": math.nan})
    return levels, rows


def _fmt(v):
    if isinstance(v, float):
        return "nan" if v != v else repr(v)
    return v


def write_tables(out_dir, levels, rows):
    from .rundir import atomic_write
    out_dir = Path(out_dir)
    cols = list(levels[0].keys())
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in levels:
        w.writerow([_fmt(r.get(c, "")) for c in cols])
    atomic_write(out_dir / "levels.csv", buf.getvalue())
    n = len(levels)
    cols = (["quantity", "kind"] + [f"level{k}" for k in range(n)]
            + ["p", "p_all", "convergence", "gci", "gci_rel", "extrapolated"])
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([r["quantity"], r["kind"], *[_fmt(v) for v in r["values"]], _fmt(r["p"]),
                    " ".join(f"{p:.4g}" for p in r["p_all"]), r["convergence"],
                    _fmt(r["gci"]), _fmt(r["gci_rel"]), _fmt(r["extrapolated"])])
    atomic_write(out_dir / "convergence.csv", buf.getvalue())


def plot_convergence(levels, rows, out):
    """Log-log: |f_{k+1} − f_k| (relative to |f_finest|) of the scalars and the L2 profile
    differences against the coarser level's dx, with reference slopes 1 and 2."""
    from .plots import _mpl, _save
    plt = _mpl()
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter
    h = np.array([r["dx"] for r in levels])
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.3))
    for r in rows:
        v = np.array(r["values"], float)
        if r["kind"] == "station":
            continue
        if r["kind"] == "scalar":
            d = np.abs(np.diff(v)) / max(abs(v[-1]), 1e-300)
            ax = a
        else:
            d = v[:-1]
            ax = b
        ok = np.isfinite(d) & (d > 0)
        if ok.any():
            lab = r["quantity"] + (f" (p = {r['p']:.2f})" if math.isfinite(r["p"]) else "")
            ax.loglog(h[:-1][ok], d[ok], "o-", ms=4, label=lab)
    for ax in (a, b):
        lines = [ln.get_ydata() for ln in ax.get_lines()]
        if lines and len(h) > 1:
            y0 = float(np.exp(np.mean(np.log(np.concatenate(lines)))))
            hh = np.array([h[:-1].min(), h[:-1].max()])
            for s, ls in ((1, "--"), (2, ":")):
                ax.loglog(hh, y0 * (hh / hh.max()) ** s, color="0.4", ls=ls, lw=0.8,
                          label=f"slope {s}")
        ax.set_xlabel("cell size dx of the coarser level (mm)")
        # one labelled tick per level (a log axis spanning less than a decade otherwise
        # prints its minor tick labels on top of each other)
        ax.xaxis.set_major_locator(FixedLocator(h[:-1]))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{1e3 * v:.3g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    a.set_ylabel("|f_{k+1} − f_k| / |f_finest|")
    b.set_ylabel("‖f_{k+1} − f_k‖_L2 (profiles at the final time, SI units)")
    a.set_title("(a) scalar outputs", fontsize=10, loc="left")
    b.set_title("(b) profiles along x", fontsize=10, loc="left")
    return _save(fig, out)


def converge(case_path, levels, ratio=2.0, out_dir=None, overrides=None, formal_order=1.0,
             stream=None, average_from=None, allow=False):
    """Run the levels, analyse (the final profiles, or with ``average_from`` (s) their mean
    over t ≥ average_from), write levels.csv, convergence.csv, convergence.png."""
    if levels < 2:
        raise CaseError("--levels must be at least 2")
    if not (math.isfinite(ratio) and 1 < ratio <= 16):
        raise CaseError(f"--ratio {ratio:.3g}: must be a number in (1, 16]")
    base = load_case(case_path, list(overrides or []))
    meshes = level_meshes(base.mesh.nx, base.mesh.nz, levels, ratio)
    if any(a[0] >= b[0] or a[1] >= b[1] for a, b in zip(meshes, meshes[1:])):
        raise CaseError(f"--ratio {ratio:.3g}: the meshes {meshes} do not all refine the one "
                        "before in both directions; give a larger ratio")
    from .estimate import check_work
    for nx, nz in meshes:
        check_work(load_case(case_path, list(overrides or []) + level_overrides(base, nx, nz)),
                   allow=allow)
    if average_from is not None:
        end = load_case(case_path, list(overrides or [])).time.end
        if not (math.isfinite(average_from) and 0 <= average_from < end):
            raise CaseError(f"--average-from {average_from:g}: must lie in [0, time.end = "
                            f"{end:g} s)")
    out_dir = make_output_directory(out_dir)
    with RunLock(out_dir, name="converge.lock", what="femchute converge"):
        dirs = run_levels(case_path, levels, ratio, out_dir, overrides, stream=stream)
    lv, rows = analyse_levels(dirs, formal_order, average_from)
    write_tables(out_dir, lv, rows)
    plot_convergence(lv, rows, Path(out_dir) / "convergence.png")
    return lv, rows


def add_command(subparsers) -> None:
    p = subparsers.add_parser(
        "converge", help="mesh convergence study: observed order and GCI of chute outputs",
        description="Run a case on successively refined meshes and report the observed order, "
                    "Roache's grid convergence index and L2 profile differences.")
    p.add_argument("case", help="case file (TOML); its mesh is the coarsest level")
    p.add_argument("--levels", type=int, required=True, metavar="L", help="number of meshes")
    p.add_argument("--ratio", type=float, default=2.0, help="refinement ratio r (default 2)")
    p.add_argument("--out", help="directory (default runs/converge/<case name>)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    p.add_argument("--formal-order", type=float, default=1.0,
                   help="order assumed for the GCI when only two levels are run (default 1)")
    p.add_argument("--average-from", type=float, metavar="SECONDS",
                   help="analyse the profiles averaged over the output times t >= SECONDS "
                        "(a quasi-steady state with waves) instead of the final profiles")
    p.add_argument("--yes", action="store_true",
                   help="run levels larger than the limits of `femchute check`")
    p.set_defaults(func=_main)


def _main(args) -> int:
    case = load_case(args.case, args.set)
    from .writers import default_output_dir
    out = Path(args.out) if args.out else default_output_dir(case, Path("runs") / "converge")
    try:
        lv, rows = converge(args.case, args.levels, args.ratio, out, args.set,
                            args.formal_order, average_from=args.average_from,
                            allow=args.yes)
    except KeyboardInterrupt:
        print(f"femchute converge: interrupted; finished levels are kept in {out}",
              file=sys.stderr)
        return 130
    except LevelNotFinished as exc:
        print(f"femchute converge: error: {exc}", file=sys.stderr)
        return 1
    print(f"{'quantity':18s} " + " ".join(f"{'L' + str(r['level']):>11s}" for r in lv)
          + f" {'p':>7s} {'GCI_rel':>9s}  convergence")
    for r in rows:
        print(f"{r['quantity']:18s} " + " ".join(f"{v:11.5g}" for v in r["values"])
              + f" {r['p']:7.3f} {r['gci_rel']:9.3%}  {r['convergence']}")
    print(f"tables {out / 'convergence.csv'}, {out / 'levels.csv'}; plot "
          f"{out / 'convergence.png'}")
    bad = [r["level"] for r in lv if r["status"] != "finished"]
    return 1 if bad else 0
