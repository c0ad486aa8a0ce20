"""Fig. 10 ablation: where the offset of the channel-mean depth 𝓗/H comes from.

    python cases/studies/fig10_ablation.py run    [--out runs/fig10] [--only SET ...]
                                                  [--deltas DEG ...]
                                                  [--fd-mesh 32x8] [--fine-mesh 150x37]
                                                  [--mesh-case CASE --level K [--ratio R]]
                                                  [--fd-out DIR]
    python cases/studies/fig10_ablation.py report [--out runs/fig10] [--json FILE]
                                                  (and the same mesh options as run)

One command reproduces it (sequentially, one simulation at a time, about 30 min of CPU)::

    OMP_NUM_THREADS=1 python cases/studies/fig10_ablation.py run && \\
        python cases/studies/fig10_ablation.py report

On a graded mesh (the converged mesh of the graded convergence study)::

    G="--out runs/fig10-graded --mesh-case cases/paper/coulomb-d25-graded-coarse.toml \\
       --level 2 --fd-out runs/fig10"
    OMP_NUM_THREADS=1 python cases/studies/fig10_ablation.py run $G && \\
        python cases/studies/fig10_ablation.py report $G

``--mesh-case CASE --level K [--ratio 1.5]`` lays CASE's grading keys (breakpoints, ratios,
markers per cell) over every FEM set's base case with nx, nz and the segments' cell counts of
level K of ``femchute converge CASE --ratio 1.5`` (femchute.convergence.level_meshes and
level_overrides, so level 2 of coulomb-d25-graded-coarse.toml is its convergence study's
112 × 27 mesh); the fine set is level K + 1.  Every base case must have CASE's domain and
inflow height (checked: the breakpoints z = h_in and the bed refinement are lengths).  The
FD reference refuses graded meshes (verification/solver.py) and stays on the uniform
--fd-mesh; ``--fd-out DIR`` takes its set from DIR (the uniform study's runs, reused when
they are of exactly the resolved case, else run there).  ``run --deltas 15 25`` runs only
those δ of each set.

``run`` runs the simulation sets below into ``OUT/<set>/d<δ>/`` (``OUT/fd-<mesh>/``,
``OUT/fine-<mesh>/`` for the two sets with a mesh option), one after the other in this
process.  A directory that holds a finished run of exactly the resolved case
(femchute.sweep.reuse_verdict: the base case, the set's overrides and δ, named
``<case name>-<set>-d<δ>``) is reused; one of another case is reported and left alone.  Every
case is checked first (femchute.estimate.check_work).  The sets:

    long     the default (cases/paper/coulomb-d25.toml: cut cells, stick model, exponential
             inflow) run on to t̂ = 3.5 (time.end = 35 output intervals = 1.11755 s); δ = 10…40°
    check    the default exactly as the study runs it (to t̂ = 2.2), δ = 25° only: the long
             runs are the study's runs step for step up to t̂ = 2.1; their output nearest
             t̂ = 2.2 lies one short step (5e-5 s) after the study's end, and the report prints
             the largest profile difference there and both 𝓗/H (equal to 1e-6 at δ = 25°),
             so rows 1, 3 and 4 come from the long runs
    uniform  inflow.profile = "uniform" (the same flux: u_in = inflow.mean_velocity)
    whole    discretisation.surface = "whole-cell" (the MAC staircase) with the stick model
    method   the paper's method, cases/paper/method/coulomb-d25.toml (whole cells + coulomb_model
             = "paper")
    fd       the finite-difference MAC reference (verification.runner.run_fd) of the paper's
             method case on the mesh --fd-mesh (its viscous time-step bound makes the cost grow
             with the cells; 32 × 8 costs ~1.5 min of CPU a δ, 40 × 10 ~3.5 min)
    fine     the default on the mesh --fine-mesh, δ = 15, 25, 35° only (a second mesh:
             ``run --only fine --fine-mesh 200x50``, then ``report --fine-mesh 200x50``)

``report`` prints the table of 𝓗/H per δ (Markdown) and each row's fit 𝓗/H = a tanⁿδ + b
(femchute.plots.fit_power_law, the code of run_studies.py's Fig. 10: scipy curve_fit from the
paper's values) with the rms distance of the depths to the paper's curve 0.19 tan^1.3 δ + 0.38.
The rows (each changes one thing from row 1):

    1  default             long runs, profile at t̂ = 2.2, mean over 0 ≤ x̂ ≤ 1
    2  uniform inflow      uniform set, t̂ = 2.2
    3a x̂ ≥ 0.05            long runs at t̂ = 2.2, mean over 0.05 ≤ x̂ ≤ 1
    3b 0.1 ≤ x̂ ≤ 0.9       long runs at t̂ = 2.2, mean over 0.1 ≤ x̂ ≤ 0.9
    4  t̂ = 3.5             long runs, final profile (t̂ = 3.5)
    4b mean 2.5 ≤ t̂ ≤ 3.5  long runs, the profiles averaged over the outputs 2.5 ≤ t̂ ≤ 3.5
    5  whole cells, stick  whole set
    6  paper's method      method set (whole cells + the paper's law)
    7  FD reference        fd set
    8  finer mesh          fine set (three δ: no fit, the change against row 1 instead)

and three extra rows that change two things (6 + 3a, 7 + 3a, 4 + 3a: the region x̂ ≥ 0.05
on the paper's method, the FD reference and at t̂ = 3.5), to see whether the region's effect
depends on the rest.

The channel mean over [x̂₀, x̂₁] is the integral of the column depths (piecewise constant over
each column of profiles.csv, the columns' edges recovered from their centres, partial columns
counted by their overlap) divided by the region's length (:func:`region_mean`); over the whole
channel it is femchute.sweep.run_scalars' ``h_channel_mean_hat`` (the report checks that).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
PAPER = HERE.parent / "paper"
DELTAS = (10, 15, 20, 25, 30, 35, 40)
FINE_DELTAS = (15, 25, 35)
PAPER_FIT = (0.19, 0.38, 1.3)                  # a, b, n of the paper's Fig. 10
T_EARLY_HAT, T_LATE_HAT = 2.2, 3.5
LONG_END = "1.11755"                           # 35 output intervals of 0.03193 s = 3.5 T


def _mesh(text: str) -> list[str]:
    nx, nz = (int(v) for v in text.lower().split("x"))
    return [f"mesh.nx={nx}", f"mesh.nz={nz}"]


def _toml_list(values) -> str:
    return "[" + ",".join(repr(float(v)) for v in values) + "]"


class GradedMesh:
    """The graded mesh of a case file (its [mesh] grading keys) refined to level ``level`` as
    ``femchute converge CASE --ratio RATIO`` refines it (femchute.convergence.level_meshes and
    level_overrides: nx, nz scaled by ratioᵏ, each segment's cell count scaled with them,
    breakpoints and ratios kept), as ``--set`` items to lay over the study's base cases.

    The breakpoints are lengths in the mesh case's domain: every base case (and every δ) must
    have its geometry and inflow height, which :meth:`check` asserts."""

    GRADING_KEYS = ("x_breaks", "x_ratios", "z_breaks", "z_ratios")

    def __init__(self, case_path, level: int, ratio: float = 1.5):
        from femchute.cases import load_case
        self.path = Path(case_path)
        self.case = load_case(self.path)
        self.level, self.ratio = int(level), float(ratio)
        if self.level < 0:
            raise ValueError(f"--level {level}: must be ≥ 0")

    def cells(self, level: int) -> tuple[int, int]:
        from femchute.convergence import level_meshes
        m = self.case.mesh
        return level_meshes(m.nx, m.nz, level + 1, self.ratio)[level]

    def overrides(self, level: int | None = None) -> list[str]:
        from femchute.convergence import level_overrides
        level = self.level if level is None else level
        m = self.case.mesh
        out = [f"mesh.{k}={_toml_list(getattr(m, k))}" for k in self.GRADING_KEYS
               if getattr(m, k)]
        out.append(f"mesh.markers_per_cell={m.markers_per_cell}")
        return out + level_overrides(self.case, *self.cells(level))

    def tag(self, level: int | None = None) -> str:
        nx, nz = self.cells(self.level if level is None else level)
        return f"{nx}x{nz}"

    def check(self, case) -> None:
        """ValueError unless ``case`` has the mesh case's domain and inflow height (so the
        breakpoints, the gate tip z = h_in and the refined x segment, sit where they were
        put) and is graded."""
        from femchute.grading import is_graded
        mine, g = self.case, case
        for what, a, b in (("geometry.length", mine.geometry.length, g.geometry.length),
                           ("geometry.height", mine.geometry.height, g.geometry.height),
                           ("inflow.height", mine.inflow.height, g.inflow.height)):
            if a != b:
                raise ValueError(f"{g.case.name}: {what} = {b:g}, the mesh case "
                                 f"{self.path.name} has {a:g}: its breakpoints do not apply")
        if not is_graded(g):
            raise ValueError(f"{g.case.name}: the mesh overrides left it uniform")


def sets(fd_mesh="32x8", fine_mesh="150x37", graded: GradedMesh | None = None) -> dict:
    """name -> (base case, overrides, δ list, runner "fem"/"fd").  With ``graded`` every FEM
    set runs on its mesh at its level and "fine" one level finer; the FD reference stays on
    the uniform ``fd_mesh`` (it refuses graded meshes, verification/solver.py)."""
    default = PAPER / "coulomb-d25.toml"
    method = PAPER / "method" / "coulomb-d25.toml"
    grid = graded.overrides() if graded else []
    fine = graded.overrides(graded.level + 1) if graded else _mesh(fine_mesh)
    return {
        "long": (default, [*grid, f"time.end={LONG_END}"], DELTAS, "fem"),
        "check": (default, grid, (25,), "fem"),
        "method": (method, grid, DELTAS, "fem"),
        "uniform": (default, [*grid, "inflow.profile=uniform"], DELTAS, "fem"),
        "whole": (default, [*grid, "discretisation.surface=whole-cell"], DELTAS, "fem"),
        "fine": (default, fine, FINE_DELTAS, "fem"),
        "fd": (method, _mesh(fd_mesh), DELTAS, "fd"),
    }


def set_dir(out: Path, name: str, fd_mesh: str, fine_mesh: str, fd_out=None) -> Path:
    """The directory of a set: OUT/<set>, the mesh appended for fd and fine (fd-32x8); the
    fd set under ``fd_out`` when given (the uniform study's, reused by a graded one)."""
    mesh = {"fd": fd_mesh, "fine": fine_mesh}.get(name)
    root = Path(fd_out) if (name == "fd" and fd_out) else Path(out)
    return root / (f"{name}-{mesh.lower()}" if mesh else name)


def resolved_case(set_name, base, overrides, delta):
    from femchute.sweep import variant_case
    return variant_case(base, [*overrides, f"basal.friction_angle_deg={delta}"],
                        f"{set_name}-d{delta}")


# ------------------------------------------------------------------------ post-processing
def column_edges(x_centres) -> np.ndarray:
    """The columns' edges from their centres, the first starting at x = 0."""
    x = np.asarray(x_centres, float)
    e = np.zeros(len(x) + 1)
    for i, c in enumerate(x):
        e[i + 1] = 2.0 * c - e[i]
    return e


def region_mean(x, h, x0, x1) -> float:
    """(1/(x1 − x0)) ∫_{x0}^{x1} h dx of the piecewise-constant column depths h (columns
    centred at x, the first starting at 0); dry columns count as h = 0."""
    e = column_edges(x)
    overlap = np.clip(np.minimum(e[1:], x1) - np.maximum(e[:-1], x0), 0.0, None)
    return float(np.sum(np.nan_to_num(np.asarray(h, float)) * overlap) / (x1 - x0))


def profile_at(profiles: dict, t: float, rel_tol: float = 1e-3) -> dict:
    """The rows of the profiles table at the output time nearest t; ValueError if none is
    within rel_tol · t (an output time the run does not hold)."""
    times = np.unique(profiles["t"])
    ti = times[np.argmin(np.abs(times - t))]
    if abs(ti - t) > rel_tol * t:
        raise ValueError(f"no output at t = {t:g} s (nearest {ti:g} s)")
    sel = profiles["t"] == ti
    return {k: v[sel] for k, v in profiles.items()}


def time_mean_profile(profiles: dict, t0: float, t1: float) -> dict:
    """The column-by-column mean of the profiles over the output times t0 ≤ t ≤ t1 (the
    outputs are equally spaced); h of a dry column counts as 0."""
    times = np.unique(profiles["t"])
    tol = 1e-6 * max(abs(t1), 1.0)
    use = times[(times >= t0 - tol) & (times <= t1 + tol)]
    if len(use) < 2:
        raise ValueError(f"time mean over [{t0:g}, {t1:g}] s: {len(use)} output time(s)")
    rows = [profile_at(profiles, ti) for ti in use]
    x = rows[0]["x"]
    if any(not np.array_equal(r["x"], x) for r in rows):
        raise ValueError("the profiles' columns differ between output times")
    return {"x": x, "h": np.mean([np.nan_to_num(r["h"]) for r in rows], axis=0),
            "t": np.full(len(x), use[-1]), "n_times": len(use)}


def depth_hat(profile: dict, L: float, H: float, x0_hat=0.0, x1_hat=1.0) -> float:
    """𝓗/H over x0_hat ≤ x̂ ≤ x1_hat of one profile."""
    return region_mean(profile["x"], profile["h"], x0_hat * L, x1_hat * L) / H


#: row key -> (label, set, time: "early" | "late" | "mean", x̂ range)
ROWS = {
    "1": ("default (cut cells, stick, exponential inflow, 0 ≤ x̂ ≤ 1, t̂ = 2.2)",
          "long", "early", (0.0, 1.0)),
    "2": ("uniform inflow of the same flux", "uniform", "early", (0.0, 1.0)),
    "3a": ("mean over x̂ ≥ 0.05", "long", "early", (0.05, 1.0)),
    "3b": ("mean over 0.1 ≤ x̂ ≤ 0.9", "long", "early", (0.1, 0.9)),
    "4": ("at t̂ = 3.5", "long", "late", (0.0, 1.0)),
    "4b": ("time mean over 2.5 ≤ t̂ ≤ 3.5 (extra)", "long", "mean", (0.0, 1.0)),
    "5": ("whole cells, stick model", "whole", "early", (0.0, 1.0)),
    "6": ("paper's method (whole cells + paper's law)", "method", "early", (0.0, 1.0)),
    "7": ("FD reference (paper's method)", "fd", "early", (0.0, 1.0)),
    "8": ("finer mesh", "fine", "early", (0.0, 1.0)),
    "6+3a": ("(extra, two changes) paper's method, mean over x̂ ≥ 0.05", "method", "early",
             (0.05, 1.0)),
    "7+3a": ("(extra, two changes) FD reference, mean over x̂ ≥ 0.05", "fd", "early",
             (0.05, 1.0)),
    "4+3a": ("(extra, two changes) t̂ = 3.5, mean over x̂ ≥ 0.05", "long", "late",
             (0.05, 1.0)),
}


def row_value(profiles: dict, T: float, L: float, H: float, when: str, region) -> float:
    """𝓗/H of one run's profiles table for a row's time and region."""
    if when == "early":
        p = profile_at(profiles, T_EARLY_HAT * T)
    elif when == "late":
        p = profile_at(profiles, T_LATE_HAT * T)
    else:
        p = time_mean_profile(profiles, 2.5 * T, T_LATE_HAT * T)
    return depth_hat(p, L, H, *region)


def paper_curve(tan_delta):
    a, b, n = PAPER_FIT
    return a * np.power(tan_delta, n) + b


# ------------------------------------------------------------------------------ layout
def layout(args) -> tuple[dict, dict, dict, GradedMesh | None]:
    """(sets, {set: directory}, {set: mesh label for the table}, graded mesh or None) of the
    command line's --out, --fd-mesh, --fine-mesh, --mesh-case, --level, --ratio, --fd-out."""
    graded = (GradedMesh(args.mesh_case, args.level, args.ratio) if args.mesh_case else None)
    spec = sets(args.fd_mesh, args.fine_mesh, graded)
    fine = graded.tag(graded.level + 1) if graded else args.fine_mesh
    dirs = {name: set_dir(args.out, name, args.fd_mesh, fine, args.fd_out) for name in spec}
    fd_label = args.fd_mesh.replace("x", " × ") + (" (uniform)" if graded else "")
    labels = {"fd": fd_label, "fine": fine.replace("x", " × ") + (" graded" if graded else "")}
    if graded:
        here = graded.tag().replace("x", " × ")
        labels.update({n: f"{here} graded" for n in spec if n not in labels})
    return spec, dirs, labels, graded


# ------------------------------------------------------------------------------ running
def cmd_run(args) -> int:
    from femchute.estimate import check_work
    from femchute.run import run_case
    from femchute.sweep import reuse_verdict
    from verification.runner import run_fd

    spec, dirs, _, graded = layout(args)
    names = args.only or list(spec)
    todo = []
    for name in names:
        base, ov, deltas, runner = spec[name]
        for d in deltas:
            if args.deltas and d not in args.deltas:
                continue
            case = resolved_case(name, base, ov, d)
            if runner == "fem":
                if graded:
                    graded.check(case)
                check_work(case, allow=args.yes)
            todo.append((name, d, case, runner, dirs[name] / f"d{d}"))
    failed = 0
    cpu0 = time.process_time()
    for name, d, case, runner, out in todo:
        verdict = reuse_verdict(out, case)
        if verdict == "reuse":
            print(f"{name} δ = {d}: reused {out}", flush=True)
            continue
        if verdict != "run":
            print(f"{name} δ = {d}: {verdict}", flush=True)
            failed += 1
            continue
        c0, w0 = time.process_time(), time.perf_counter()
        try:
            if runner == "fd":
                s = run_fd(case, out, quiet=True, force=True)
            else:
                s = run_case(case, out, quiet=True, force=True)
            status = s.get("status", "?") if isinstance(s, dict) else "?"
        except Exception as exc:  # noqa: BLE001 - report it, run the others
            status = f"error: {type(exc).__name__}: {exc}"
        failed += status != "finished"
        print(f"{name} δ = {d}: {status}, {time.process_time() - c0:.0f} s CPU, "
              f"{time.perf_counter() - w0:.0f} s wall (CPU so far "
              f"{time.process_time() - cpu0:.0f} s) -> {out}", flush=True)
    return 1 if failed else 0


# ------------------------------------------------------------------------------ report
def collect(spec: dict, dirs: dict, labels: dict | None = None) -> dict:
    """{row: {"label", "deltas": {δ: 𝓗/H}, "cpu": s}} from the finished runs of the sets
    ``spec`` in their directories ``dirs`` (:func:`layout`; a run missing, unfinished or of
    another case is left out and named in "missing"); ``labels`` = {set: mesh} appended to
    the rows' labels."""
    from femchute.rundir import RunDirectory
    from femchute.scales import Scales
    from femchute.sweep import reuse_verdict, run_scalars
    labels = labels or {}
    res = {"rows": {}, "missing": [], "checks": {}, "wall_s": {}, "active_set_unconverged": {}}
    runs = {}
    for name, (base, ov, deltas, _) in spec.items():
        for d in deltas:
            path = dirs[name] / f"d{d}"
            verdict = reuse_verdict(path, resolved_case(name, base, ov, d))
            if verdict != "reuse":
                res["missing"].append(f"{name} δ = {d}: "
                                      f"{'not run' if verdict == 'run' else verdict}")
                continue
            runs[name, d] = RunDirectory(path)
            summ = runs[name, d].summary
            res["wall_s"].setdefault(name, 0.0)
            res["wall_s"][name] += float(summ.get("wall_time_s", 0.0))
            if summ.get("active_set_unconverged_steps"):
                res["active_set_unconverged"][f"{name} δ = {d}"] = \
                    summ["active_set_unconverged_steps"]
    for key, (label, set_name, when, region) in ROWS.items():
        vals = {}
        for d in spec[set_name][2]:
            r = runs.get((set_name, d))
            if r is None:
                continue
            sc = Scales.of(r.case)
            vals[d] = row_value(r.profiles, sc.T, sc.L, sc.H, when, region)
        if set_name in labels:
            label += f", {labels[set_name]}"
        res["rows"][key] = {"label": label, "set": set_name, "deltas": vals}
    # the inlet strip 0 ≤ x̂ ≤ 0.05 at t̂ = 2.2 of every set (what region 3a leaves out)
    res["inlet"] = {}
    for name in spec:
        vals = {}
        for d in spec[name][2]:
            r = runs.get((name, d))
            if r is not None:
                sc = Scales.of(r.case)
                vals[d] = row_value(r.profiles, sc.T, sc.L, sc.H, "early", (0.0, 0.05))
        res["inlet"][name] = vals
    # checks: row 1 equals run_scalars' channel mean of a run stopped at t̂ = 2.2
    if ("check", 25) in runs and ("long", 25) in runs:
        c, lg = runs["check", 25], runs["long", 25]
        sc = Scales.of(c.case)
        pc = c.rows_at("profiles")
        pl = profile_at(lg.profiles, float(pc["t"][0]))
        diff = max(float(np.nanmax(np.abs(pc[k] - pl[k]))) if np.isfinite(pc[k]).any() else 0.0
                   for k in ("h", "u_mean", "u_surf", "u_base"))
        res["checks"]["long_vs_check_max_profile_diff"] = diff
        res["checks"]["check_run_scalars_hat"] = run_scalars(c)["h_channel_mean_hat"]
        res["checks"]["row1_d25"] = depth_hat(pl, sc.L, sc.H)
    return res


def fit(vals: dict) -> dict | None:
    from femchute.plots import fit_power_law
    if len(vals) < 4:
        return None
    d = sorted(vals)
    return fit_power_law(np.tan(np.radians(d)), [vals[k] for k in d])


def rms_paper(vals: dict) -> float:
    d = sorted(vals)
    y = np.array([vals[k] for k in d])
    return float(np.sqrt(np.mean((y - paper_curve(np.tan(np.radians(d)))) ** 2)))


def table(res: dict) -> str:
    head = ("| # | variant | " + " | ".join(f"δ = {d}°" for d in DELTAS)
            + " | a | b | n | rms to paper |")
    lines = [head, "|" + "---|" * (len(DELTAS) + 6)]
    pc = paper_curve(np.tan(np.radians(DELTAS)))
    lines.append("| – | paper's curve 0.19 tan^1.3δ + 0.38 | "
                 + " | ".join(f"{v:.3f}" for v in pc) + " | 0.19 | 0.38 | 1.3 | 0 |")
    base = res["rows"].get("1", {}).get("deltas", {})
    for key, row in res["rows"].items():
        v = row["deltas"]
        cells = [f"{v[d]:.3f}" if d in v else "" for d in DELTAS]
        f = fit(v) if len(v) == len(DELTAS) else None
        if f is not None:
            tail = (f"{f['a']:.3f} ± {f['a_err']:.3f} | {f['b']:.3f} ± {f['b_err']:.3f} | "
                    f"{f['n']:.2f} ± {f['n_err']:.2f} | {rms_paper(v):.4f}")
        elif v:
            dd = [d for d in v if d in base]
            shift = (np.mean([v[d] - base[d] for d in dd]) if dd else math.nan)
            tail = (f"({len(v)} δ: no fit; mean change against row 1 {shift:+.4f}) | | | "
                    f"{rms_paper(v):.4f} ({len(v)} δ)")
        else:
            tail = "(not run) | | |"
        lines.append(f"| {key} | {row['label']} | " + " | ".join(cells) + f" | {tail} |")
    return "\n".join(lines)


def cmd_report(args) -> int:
    spec, dirs, labels, graded = layout(args)
    if not graded:          # the uniform study: only the two sets with a mesh option say it
        labels = {k: v for k, v in labels.items() if k in ("fd", "fine")}
    res = collect(spec, dirs, labels)
    if graded:
        print(f"mesh: {graded.path.name} level {graded.level} (ratio {graded.ratio:g}), "
              f"{graded.tag().replace('x', ' × ')}; fine set level {graded.level + 1}; "
              f"fd set {dirs['fd']}\n")
    print(table(res))
    if res["checks"]:
        c = res["checks"]
        print(f"\ncheck: the t̂ = 2.2 run (δ = 25°) against the long run's t̂ = 2.2 output: "
              f"largest profile difference {c['long_vs_check_max_profile_diff']:.3g}; "
              f"run_scalars 𝓗/H {c['check_run_scalars_hat']:.6f}, row 1 {c['row1_d25']:.6f}")
    print("\nmean depth over the inlet strip 0 ≤ x̂ ≤ 0.05 at t̂ = 2.2, /H:")
    for name, v in res["inlet"].items():
        if v:
            print(f"  {name:8s} " + "  ".join(f"δ {d}: {v[d]:.3f}" for d in sorted(v)))
    print("\nwall time per set (s, summary.json): "
          + ", ".join(f"{k} {v:.0f}" for k, v in res["wall_s"].items()))
    if res["active_set_unconverged"]:
        print("steps whose stick active set ended at its iteration limit (summary.json "
              "active_set_unconverged_steps): " + ", ".join(
                  f"{k}: {v}" for k, v in res["active_set_unconverged"].items()))
    if res["missing"]:
        print("missing: " + "; ".join(res["missing"]))
    if args.json:
        fits = {k: fit(r["deltas"]) for k, r in res["rows"].items()}
        Path(args.json).write_text(json.dumps({**res, "fits": fits}, indent=2, default=str)
                                   + "\n")
    return 0


def main(argv=None) -> int:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("run", "report"):
        p = sub.add_parser(name)
        p.add_argument("--out", default="runs/fig10", help="directory of the run sets")
        p.add_argument("--fd-mesh", default="32x8", help="FD reference mesh NXxNZ")
        p.add_argument("--fine-mesh", default="150x37", help="mesh of the 'fine' set NXxNZ "
                       "(uniform study; with --mesh-case the fine set is level LEVEL + 1)")
        p.add_argument("--mesh-case", metavar="CASE.toml",
                       help="run every FEM set on this case's graded mesh refined to --level "
                            "as `femchute converge CASE --ratio RATIO` refines it (the FD set "
                            "stays on the uniform --fd-mesh)")
        p.add_argument("--level", type=int, default=2,
                       help="level of --mesh-case (0 = its own mesh; default 2)")
        p.add_argument("--ratio", type=float, default=1.5,
                       help="refinement ratio of the levels of --mesh-case (default 1.5)")
        p.add_argument("--fd-out", metavar="DIR",
                       help="directory holding the fd set (default --out), e.g. the uniform "
                            "study's, whose FD runs a graded study reuses")
        if name == "run":
            p.add_argument("--only", nargs="*", choices=list(sets()),
                           help="sets to run, in this order (default all)")
            p.add_argument("--deltas", nargs="*", type=int, metavar="DEG",
                           help="run only these δ of each set (default all of the set's)")
            p.add_argument("--yes", action="store_true", help="pass femchute check's limits")
        else:
            p.add_argument("--json", help="also write the rows, fits and checks as JSON")
    args = ap.parse_args(argv)
    return cmd_run(args) if args.cmd == "run" else cmd_report(args)


if __name__ == "__main__":
    sys.exit(main())
