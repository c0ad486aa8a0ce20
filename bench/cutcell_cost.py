"""What cut cells cost on the paper's chute: three variants side by side.

    python bench/cutcell_cost.py                       # the three variants, once each
    python bench/cutcell_cost.py --repeat 3            # median and min over 3 runs
    python bench/cutcell_cost.py --variant cut/stick --mesh 50x12
    python bench/cutcell_cost.py --variant cut/stick --cprofile 25   # + the top 25 functions

Runs cases/paper/coulomb-d25.toml (100×25, to its end t̂ = 2.2) as

  whole/paper   surface = "whole-cell", coulomb_model = "paper"  (the paper's method,
                cases/paper/method/coulomb-d25.toml)
  whole/stick   surface = "whole-cell", coulomb_model = "stick"
  cut/stick     surface = "cut-cell",   coulomb_model = "stick"  (the default: the case as it is)

each in its own subprocess (PYTHONPATH decides which femchute is measured, so the same script
times a git worktree of an older commit), and prints the wall time, steps, linear solves
(per step, and the largest number in one step), the active-set steps that hit
``basal.active_set_iterations`` (``active_set_unconverged_steps``), and a per-phase profile
(s in total and ms per step, of the fastest run):

  assembly      disc.assemble, everything below included (the stepper's timer)
   cut-cells    TaylorHoodQ2Q1._cut_matrices (cut bases, sub-cell contractions)
   ghost        TaylorHoodQ2Q1._velocity_ghost_penalty_matrix
   bed          the bed friction / normal-force operators (_bed_terms, _cut_bed_terms)
   gather       TaylorHoodQ2Q1._gather (the COO -> CSR of the cell matrices)
  fluid-region  the surface's fluid_cells (the cut-cell quadrature of cutcell.fluid_region;
                the flagged cells for whole cells); part of the simulation's markers timer
  factorise     SuperLU's factorisation and solve (PARDISO: analysis + factorisation + solve)
  ls-other      the rest of femchute.linsolve (pattern and residual checks)
  slicing       the rest of the stepper's solve timer (K[free][:, free], periodic reduction)
  bed-update    the bed law's active-set updates (with the reactions and normal forces)
  markers       the simulation's markers timer without fluid-region (advection, injection)
  diagnostics, output   the simulation's timers
  loop-other    wall − everything above (velocity extension, Δt, callbacks)

Timers wrap the methods of the run's own objects (nested ones are listed indented); they
add a few µs per call.  On a shared machine repeat the runs and compare medians; the CPU time
of the run (time.process_time, the threads of NumPy's BLAS included) is printed as well, as
it depends less on what else runs.
"""
from __future__ import annotations

import argparse
import cProfile
import functools
import io
import json
import os
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "paper" / "coulomb-d25.toml"
VARIANTS = {
    "whole/paper": ("whole-cell", "paper"),
    "whole/stick": ("whole-cell", "stick"),
    "cut/stick": ("cut-cell", "stick"),
}
PARTS = [("assembly", 0), ("cut-cells", 1), ("ghost", 1), ("bed", 1), ("gather", 1),
         ("fluid-region", 0), ("factorise", 0), ("ls-other", 0), ("slicing", 0),
         ("bed-update", 0), ("markers", 0), ("diagnostics", 0), ("output", 0),
         ("loop-other", 0)]


# ------------------------------------------------------------------------------ worker
def _timed(obj, name, acc, key):
    """Replace obj.name by a wrapper adding its wall time to acc[key] (if obj has it)."""
    f = getattr(obj, name, None)
    if f is None:
        return
    acc.setdefault(key, 0.0)

    @functools.wraps(f)
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return f(*args, **kwargs)
        finally:
            acc[key] += time.perf_counter() - t0
    setattr(obj, name, wrapper)


def worker(variant, nx, nz, out, profile_top, permc):
    import tomllib

    if permc != "-":            # an experiment: another column ordering for SuperLU
        from femchute import linsolve
        linsolve.SUPERLU_FAST = dict(linsolve.SUPERLU_FAST, permc_spec=permc)

    from femchute.run import run_simulation
    from femchute.cases import case_to_toml, load_case, parse_case
    from femchute.simulation import build
    surface, model = VARIANTS[variant]
    d = tomllib.loads(case_to_toml(load_case(CASE)))
    d["mesh"]["nx"], d["mesh"]["nz"] = nx, nz
    d["discretisation"]["surface"] = surface
    d["basal"]["coulomb_model"] = model
    sim = build(parse_case(d))
    acc: dict = {}
    disc, bed = sim.disc, sim.bed
    _timed(disc, "_cut_matrices", acc, "cut-cells")
    _timed(disc, "_velocity_ghost_penalty_matrix", acc, "ghost")
    _timed(disc, "_bed_terms", acc, "bed")
    _timed(disc, "_cut_bed_terms", acc, "bed")
    _timed(disc, "_gather", acc, "gather")
    _timed(sim.surface, "fluid_cells", acc, "fluid-region")
    _timed(bed, "update", acc, "bed-update")
    per_step = []                          # solves of each step
    orig_step = sim.stepper.step

    def counting_step(*args, **kwargs):
        x, info = orig_step(*args, **kwargs)
        per_step.append(info.solves)
        return x, info
    sim.stepper.step = counting_step
    lsolver = sim.linear_solver
    lsolver.reset_stats()
    prof = cProfile.Profile() if profile_top else None
    t0, c0 = time.perf_counter(), time.process_time()
    if prof:
        prof.enable()
    s = run_simulation(sim, out, force=True)
    if prof:
        prof.disable()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    st = dict(lsolver.stats)
    tm = s["timings_s"]
    ls_total = st["analysis"] + st["factorisation"] + st["solve"] + st["other"]
    parts = {"assembly": tm["assembly"], "cut-cells": acc["cut-cells"], "ghost": acc["ghost"],
             "bed": acc["bed"], "gather": acc["gather"],
             "fluid-region": acc["fluid-region"],
             "factorise": st["analysis"] + st["factorisation"] + st["solve"],
             "ls-other": st["other"], "slicing": max(tm["solve"] - ls_total, 0.0),
             "bed-update": acc["bed-update"],
             "markers": max(tm["markers"] - acc["fluid-region"], 0.0),
             "diagnostics": tm["diagnostics"], "output": tm["output"]}
    top = sum(v for (k, level) in PARTS if level == 0 and k in parts for v in [parts[k]])
    parts["loop-other"] = max(wall - top, 0.0)
    res = dict(variant=variant, nx=nx, nz=nz, wall=wall, cpu=cpu, steps=s["steps"],
               solves=s["solves"], max_solves=max(per_step, default=0),
               multi_solve_steps=sum(n > 1 for n in per_step),
               unconverged=s.get("active_set_unconverged_steps"), status=s["status"],
               t_hat=s["t_end_hat"], fallbacks=st["fallbacks"],
               unknowns_mean=st["unknowns"] / max(st["calls"], 1), parts=parts)
    if prof:
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(profile_top)
        res["profile"] = buf.getvalue()
    print("RESULT " + json.dumps(res, default=lambda o: o.item()), flush=True)


# ---------------------------------------------------------------------------- driver
def run_one(variant, nx, nz, profile_top, permc):
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, __file__, "--worker", variant, str(nx), str(nz),
               str(Path(tmp) / "run"), str(profile_top), permc]
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"worker failed ({variant}, {nx}x{nz}):\n{p.stderr[-3000:]}")


def report(results, nx, nz):
    print()
    medians = {}
    for variant, runs in results.items():
        best = min(runs, key=lambda r: r["wall"])
        walls = [r["wall"] for r in runs]
        medians[variant] = statistics.median(walls)
        n = best["steps"]
        print(f"== {variant} ({best['nx']}x{best['nz']}): {best['status']}, t_hat = "
              f"{best['t_hat']:.3f}, {n} steps, {best['solves']} solves "
              f"({best['solves'] / n:.2f} per step, at most {best['max_solves']}, "
              f"{best['multi_solve_steps']} steps with more than one), unconverged "
              f"active-set steps {best['unconverged']}, SuperLU fallbacks "
              f"{best['fallbacks']}, solved unknowns {best['unknowns_mean']:.0f} mean")
        cpus = [r["cpu"] for r in runs]
        print(f"   wall: median {medians[variant]:.2f} s, min {min(walls):.2f} s over "
              f"{len(walls)} run(s): " + ", ".join(f"{w:.2f}" for w in walls))
        print(f"   CPU time of the run (both BLAS threads): median "
              f"{statistics.median(cpus):.2f} s: " + ", ".join(f"{c:.2f}" for c in cpus))
        print(f"   {'part':14s} {'ms/step':>9s} {'total s':>9s} {'share':>6s}")
        for p, level in PARTS:
            v = best["parts"][p]
            label = ("  " * level + p)
            print(f"   {label:14s} {1e3 * v / n:9.2f} {v:9.2f} {100 * v / best['wall']:5.1f}%")
        print(f"   {'total':14s} {1e3 * best['wall'] / n:9.2f} {best['wall']:9.2f}")
        if "profile" in best:
            print(best["profile"])
        print()
    ref = medians.get("whole/paper")
    if ref:
        for v, m in medians.items():
            print(f"   {v:12s} median {m:6.2f} s = {m / ref:4.2f} x whole/paper")
        if "cut/stick" in medians:
            r = medians["cut/stick"] / ref
            print(f"target cut/stick (the default scheme) <= 1.2 x whole/paper (the paper's "
                  f"method): {r:.2f} -> {'met' if r <= 1.2 else 'NOT met'}")
    if "cut/stick" in medians and (nx, nz) == (200, 40):
        m = medians["cut/stick"]
        print(f"target: the default scheme on the paper's 200x40 grid to t_hat = 2.2 in under "
              f"60 s: median {m:.1f} s -> {'met' if m < 60 else 'NOT met'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worker", nargs=6, help=argparse.SUPPRESS)
    ap.add_argument("--variant", action="append", choices=list(VARIANTS),
                    help="variant(s) to run (default: all three)")
    ap.add_argument("--mesh", default="100x25", help="NXxNZ (default 100x25)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per variant")
    ap.add_argument("--cprofile", type=int, default=0, metavar="N",
                    help="also print the N functions with the largest own time")
    ap.add_argument("--superlu-permc", default="-", metavar="SPEC",
                    help="an experiment: SuperLU's column ordering in the runs (e.g. COLAMD; "
                         "femchute.linsolve.SUPERLU_FAST's permc_spec is replaced in the "
                         "worker only)")
    a = ap.parse_args(argv)
    if a.worker:
        variant, nx, nz, out, top, permc = a.worker
        worker(variant, int(nx), int(nz), out, int(top), permc)
        return
    nx, nz = (int(v) for v in a.mesh.lower().split("x"))
    variants = a.variant or list(VARIANTS)
    print(f"case {CASE.relative_to(ROOT)} on {nx}x{nz}; {os.cpu_count()} cores; load "
          f"average {os.getloadavg()[0]:.2f} at start; {a.repeat} run(s) each; femchute "
          f"from {os.environ.get('PYTHONPATH') or 'the installed package'}"
          + (f"; SuperLU ordering {a.superlu_permc}" if a.superlu_permc != "-" else ""))
    results: dict = {}
    for rep in range(a.repeat):
        for v in variants:          # interleaved, so that load changes hit every variant
            r = run_one(v, nx, nz, a.cprofile, a.superlu_permc)
            results.setdefault(v, []).append(r)
            print(f"  run {rep + 1}: {v}: {r['wall']:.2f} s ({r['cpu']:.2f} s CPU), "
                  f"{r['steps']} steps, "
                  f"{r['solves']} solves, load {os.getloadavg()[0]:.2f}", flush=True)
    report(results, nx, nz)


if __name__ == "__main__":
    main()
