"""What a graded mesh costs against the uniform mesh of the same cell count.

    python bench/graded_cost.py                     # levels 1 and 2 (75x18, 112x27)
    python bench/graded_cost.py --level 3 --repeat 2
    python bench/graded_cost.py --variant graded --variant uniform   # skip smallest-cell

Runs the Coulomb δ = 25° chute with the paper's exponential inflow to t̂ = 3.5 (the window
of the convergence study, docs/reproduction.md "Mesh convergence of the default scheme") on

  graded          cases/paper/coulomb-d25-graded-coarse.toml refined to the level as
                  ``femchute converge --ratio 1.5`` refines it (femchute.convergence)
  smallest-cell   the same with ``time.marker_substeps = false`` (the time step keeps the
                  Courant bound of the smallest cell a marker is in: the earlier default)
  uniform         the same case, cell count and markers per cell, without the grading keys

each in its own subprocess (PYTHONPATH decides which femchute is measured), and prints per
run the wall time, the CPU time of the subprocess (less sensitive than the wall time to
other jobs on the machine), steps, linear solves, markers and solved unknowns at the end,
and the run's own timers (assembly, solve, markers, diagnostics, output, the rest), then
each variant's ratios to the uniform run of its level.  With ``--repeat N`` the fastest CPU
time of N runs is kept.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "paper" / "coulomb-d25-graded-coarse.toml"
T_END = "1.1175"                # t̂ = 3.5 with T = sqrt(L/g), L = 1 m
GRADING_KEYS = ("x_breaks", "x_cells", "x_ratios", "z_breaks", "z_cells", "z_ratios")
VARIANTS = ("graded", "smallest-cell", "uniform")


def level_case(level: int, variant: str, out: Path) -> tuple[Path, list[str]]:
    """(case file, --set items) of one variant at ``level`` (0 = the case's 50 x 12)."""
    from femchute.cases import case_to_toml, load_case
    from femchute.convergence import level_meshes, level_overrides
    base = load_case(CASE)
    nx, nz = level_meshes(base.mesh.nx, base.mesh.nz, level + 1, 1.5)[level]
    sets = level_overrides(base, nx, nz) + [f"time.end={T_END}"]
    if variant == "smallest-cell":
        sets.append("time.marker_substeps=false")
    if variant != "uniform":
        return CASE, sets
    d = tomllib.loads(case_to_toml(load_case(CASE)))
    for k in GRADING_KEYS:
        d["mesh"].pop(k, None)
    from femchute.cases import parse_case
    path = out / f"uniform-{level}.toml"
    path.write_text(case_to_toml(parse_case(d)))
    return path, [s for s in sets if not s.startswith(("mesh.x_cells", "mesh.z_cells"))]


def run(level: int, variant: str, out: Path) -> dict:
    """One run in a subprocess; its summary's numbers and the subprocess's CPU time."""
    case, sets = level_case(level, variant, out)
    rundir = out / f"{variant}-{level}"
    cmd = [sys.executable, "-c", "import sys; from femchute.cli import main; sys.exit(main())",
           "run", str(case), "--out", str(rundir), "--force", "--quiet"]
    for s in sets:
        cmd += ["--set", s]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, check=True, env=dict(os.environ, OMP_NUM_THREADS="1"))
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    s = json.loads((rundir / "summary.json").read_text())
    t = s["timings_s"]
    return dict(cells=s["cells"], wall=s["wall_time_s"],
                cpu=(after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime),
                steps=s["steps"], solves=s["solves"], markers=s["markers"],
                active=s["active_dofs"], assembly=t["assembly"], solve=t["solve"],
                marker_time=t["markers"], diagnostics=t["diagnostics"], output=t["output"],
                rest=s["wall_time_s"] - sum(t.values()))


COLUMNS = ("wall", "cpu", "steps", "solves", "markers", "active", "assembly", "solve",
           "marker_time", "diagnostics", "output", "rest")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--level", type=int, action="append",
                   help="refinement level (0 = 50x12, ratio 1.5; default 1 and 2)")
    p.add_argument("--variant", action="append", choices=VARIANTS)
    p.add_argument("--repeat", type=int, default=1)
    args = p.parse_args(argv)
    levels = args.level or [1, 2]
    variants = args.variant or list(VARIANTS)
    print(f"load average before: {os.getloadavg()[0]:.2f} (2 cores: above ~1 the wall "
          "times include other jobs' share)")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        for level in levels:
            rows = {}
            for v in variants:
                runs = [run(level, v, out) for _ in range(args.repeat)]
                rows[v] = min(runs, key=lambda r: r["cpu"])
            nx_nz = rows[variants[0]]["cells"]
            print(f"\nlevel {level} ({nx_nz} cells), to t̂ = 3.5; times in s")
            print("| variant | " + " | ".join(COLUMNS) + " |")
            print("|---" * (len(COLUMNS) + 1) + "|")
            for v, r in rows.items():
                print(f"| {v} | " + " | ".join(
                    f"{r[c]:.4g}" if isinstance(r[c], float) else str(r[c]) for c in COLUMNS)
                    + " |")
            if "uniform" in rows:
                u = rows["uniform"]
                for v, r in rows.items():
                    if v != "uniform":
                        print(f"| {v} / uniform | " + " | ".join(
                            f"{r[c] / u[c]:.2f}" if u[c] else "–" for c in COLUMNS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
