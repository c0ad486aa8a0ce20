"""Per-step time breakdown of the paper's Coulomb δ = 25° chute on four meshes.

    python bench/chute_breakdown.py            # 'auto' (SuperLU), all four meshes
    python bench/chute_breakdown.py --mesh default --mesh paper --solver superlu --repeat 2

Runs cases/paper/coulomb-d25.toml to t̂ = 2.2 on the meshes coarse 50×12, default 100×25,
paper 200×40 (the paper's own grid) and fine 200×50, each run in its own subprocess (so
that peak resident memory is per run), and
prints for each mesh and solver, per step (mean, ms) and in total (s):

  assembly      disc.assemble (the stepper's timer)
  analysis      PARDISO phase 11 (ordering, symbolic factorisation; 0 for SuperLU)
  factorise     PARDISO phase 22, or SuperLU's splu (factorisation incl. its ordering)
  fwd/back      PARDISO phase 33 (solve with iterative refinement)
  ls-other      the rest of femchute.linsolve: pattern check, residual check
  slicing       the rest of the stepper's solve timer: K = base + friction, K[free][:, free]
  markers, diagnostics, output   the simulation's timers
  loop-other    wall - everything above (bed-law updates, velocity extension, Δt, ...)
  total         wall time of the run

and the unknowns (all dofs; mean and maximum size of the solved system), the number of
PARDISO analyses, peak RSS, the growth of each part between meshes (ratios), and the
earlier targets.  Timings on a shared machine are noisy: with --repeat N each run is
repeated and min and median are printed (the breakdown is that of the fastest run).

The step system and its solve are those of docs/theory-fem.md ("Weak form of one step",
"Linear solver").
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "paper" / "coulomb-d25.toml"
MESHES = {"coarse": (50, 12), "default": (100, 25), "paper": (200, 40), "fine": (200, 50)}
PARTS = ["assembly", "analysis", "factorise", "fwd/back", "ls-other", "slicing", "markers",
         "diagnostics", "output", "loop-other"]


# ------------------------------------------------------------------------------ worker
def worker(nx, nz, solver, out):
    import resource
    import tomllib

    from femchute.run import run_simulation
    from femchute.cases import case_to_toml, load_case, parse_case
    from femchute.simulation import build
    d = tomllib.loads(case_to_toml(load_case(CASE)))
    d["mesh"]["nx"], d["mesh"]["nz"] = nx, nz
    d["discretisation"]["solver"] = solver
    sim = build(parse_case(d))
    lsolver = sim.linear_solver          # the simulation's own solver object
    lsolver.reset_stats()
    sizes = []
    orig = lsolver.solve

    def counting(A, b):
        sizes.append(A.shape[0])
        return orig(A, b)

    lsolver.solve = counting
    t0 = time.perf_counter()
    s = run_simulation(sim, out, force=True)
    wall = time.perf_counter() - t0
    st = dict(lsolver.stats)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    res = dict(nx=nx, nz=nz, solver=s["linear_solver"], wall=wall,
               steps=s["steps"], solves=s["solves"], dofs=s["dofs"],
               active_mean=sum(sizes) / max(len(sizes), 1), active_max=max(sizes, default=0),
               analyses=st["analyses"], fallbacks=st["fallbacks"], rss_mb=rss,
               t_hat=s["t_end_hat"], status=s["status"])
    tm = s["timings_s"]
    ls_total = st["analysis"] + st["factorisation"] + st["solve"] + st["other"]
    parts = {"assembly": tm["assembly"], "analysis": st["analysis"],
             "factorise": st["factorisation"], "fwd/back": st["solve"],
             "ls-other": st["other"], "slicing": max(tm["solve"] - ls_total, 0.0),
             "markers": tm["markers"], "diagnostics": tm["diagnostics"], "output": tm["output"]}
    parts["loop-other"] = max(wall - sum(parts.values()), 0.0)
    res["parts"] = parts
    print("RESULT " + json.dumps(res, default=lambda o: o.item()), flush=True)


# ---------------------------------------------------------------------------- driver
def run_one(nx, nz, solver, env_extra):
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, __file__, "--worker", str(nx), str(nz), solver,
               str(Path(tmp) / "run")]
        env = dict(os.environ, **env_extra)
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"worker failed ({nx}x{nz}, {solver}):\n{p.stderr[-3000:]}")


def report(results, meshes):
    print()
    for key, runs in results.items():
        mesh, solver = key
        best = min(runs, key=lambda r: r["wall"])
        walls = [r["wall"] for r in runs]
        n = best["steps"]
        label = f"{mesh} {best['nx']}x{best['nz']}, {best['solver']}"
        print(f"== {label}: {n} steps, {best['solves']} solves, t_hat = {best['t_hat']:.3f}, "
              f"{best['status']}")
        print(f"   unknowns: {best['dofs']} total; solved system mean {best['active_mean']:.0f}"
              f", max {best['active_max']}; analyses {best['analyses']}, fallbacks "
              f"{best['fallbacks']}; peak RSS {best['rss_mb']:.0f} MB")
        print(f"   wall: min {min(walls):.1f} s, median {statistics.median(walls):.1f} s "
              f"over {len(walls)} run(s)")
        print(f"   {'part':12s} {'ms/step':>9s} {'total s':>9s} {'share':>6s}")
        for p in PARTS:
            v = best["parts"][p]
            print(f"   {p:12s} {1e3 * v / n:9.2f} {v:9.2f} {100 * v / best['wall']:5.1f}%")
        print(f"   {'total':12s} {1e3 * best['wall'] / n:9.2f} {best['wall']:9.2f}")
        fact = best["parts"]["analysis"] + best["parts"]["factorise"]
        rest = best["wall"] - fact
        print(f"   factorisation (analysis + factorise) {1e3 * fact / n:.2f} ms/step; "
              f"everything else {1e3 * rest / n:.2f} ms/step = {rest / max(fact, 1e-12):.2f} x "
              f"the factorisation (target <= 0.5)")
        print()
    # growth between meshes
    names = list(meshes)
    for solver in sorted({k[1] for k in results}):
        rows = [(m, min(results[(m, solver)], key=lambda r: r["wall"]))
                for m in names if (m, solver) in results]
        if len(rows) < 2:
            continue
        print(f"== growth with the mesh ({solver}): "
              "ratio of totals (ratio per step in brackets)")
        hdr = "   " + f"{'part':12s}" + "".join(f"{a[0][:4]}->{b[0][:4]:>10s}"
                                                  for a, b in zip(rows, rows[1:]))
        print(hdr)
        for p in PARTS + ["wall", "steps", "dofs", "active_mean", "rss_mb"]:
            cells = []
            for (_, a), (_, b) in zip(rows, rows[1:]):
                va = a["parts"][p] if p in a["parts"] else a[p]
                vb = b["parts"][p] if p in b["parts"] else b[p]
                tot = vb / va if va else float("nan")
                if p in PARTS or p == "wall":
                    per = (vb / b["steps"]) / (va / a["steps"]) if va else float("nan")
                    cells.append(f"{tot:7.2f} ({per:5.2f})")
                else:
                    cells.append(f"{tot:7.2f}        ")
            print(f"   {p:12s}" + "".join(f"{c:>16s}" for c in cells))
        print()
    d = [min(v, key=lambda r: r["wall"]) for k, v in results.items() if k[0] == "default"]
    for r in d:
        print(f"target: default mesh to t_hat = {r['t_hat']:.2f} in under 180 s with "
              f"{r['solver']}: {r['wall']:.1f} s -> "
              f"{'met' if r['wall'] < 180 and r['t_hat'] > 2.199 else 'NOT met'}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--mesh", action="append", choices=list(MESHES),
                    help="mesh(es) to run (default: all three)")
    ap.add_argument("--solver", action="append", choices=["auto", "superlu", "pardiso"],
                    help="linear solver(s) (default: auto)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per configuration")
    ap.add_argument("--blas-threads", type=int, default=None,
                    help="set OPENBLAS_NUM_THREADS/OMP_NUM_THREADS for the runs")
    a = ap.parse_args(argv)
    if a.worker:
        nx, nz, solver, out = a.worker
        worker(int(nx), int(nz), solver, out)
        return
    meshes = {m: MESHES[m] for m in (a.mesh or list(MESHES))}
    solvers = a.solver or ["auto"]
    env = {}
    if a.blas_threads:
        env = {"OPENBLAS_NUM_THREADS": str(a.blas_threads), "OMP_NUM_THREADS":
               str(a.blas_threads)}
    print(f"case {CASE.relative_to(ROOT)}; machine: {os.cpu_count()} cores; load average "
          f"{os.getloadavg()[0]:.2f} at start; {a.repeat} run(s) each; env {env or '-'}")
    results = {}
    for rep in range(a.repeat):
        for m, (nx, nz) in meshes.items():
            for s in solvers:
                r = run_one(nx, nz, s, env)
                results.setdefault((m, s), []).append(r)
                print(f"  run {rep + 1}: {m} {nx}x{nz} {r['solver']}: {r['wall']:.1f} s wall, "
                      f"{r['steps']} steps, load {os.getloadavg()[0]:.2f}", flush=True)
    report(results, meshes)


if __name__ == "__main__":
    main()
