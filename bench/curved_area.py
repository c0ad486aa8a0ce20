"""The physical area of released material through a bend (docs/theory-curved-bed.md,
"Markers carry physical area"):

    python bench/curved_area.py [CASE.toml] [--set ...] [--every 0.1] [--root DIR]

runs the case (default cases/curved/release-runout.toml) and prints at every ``--every`` s

* ``N a``: the markers' area (m², per unit width);
* ``region``: the physical area of the fluid region of the written depth h_i (logical),
  Σ_i Δs_i (h_i − κ_i h_i²/2) with κ_i the column's mean curvature, and its error against
  the initial value;
* ``packing``: Σ N_cell a / Σ (physical area of the cell) over the cells wholly inside the
  material (the cell's top at least one cell below h in its column and both neighbours),
  on the columns of the arcs: 1 when every marker stands for the physical area a;
* the front x_front (the largest s holding a marker).

The rows are taken after the first step past each time (the schedule is not aligned).

``--root DIR``: import femchute from DIR (e.g. a checkout of another branch, to compare);
the script itself only needs MarkerSet, OverlayGrid and BedCurve.angle, so it runs on
versions from before bed_geometry.physical_area.  Each run goes into a temporary directory.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?", default=str(ROOT / "cases/curved/release-runout.toml"))
    ap.add_argument("--set", action="append", default=[], dest="overrides")
    ap.add_argument("--every", type=float, default=0.1)
    ap.add_argument("--root", default=str(ROOT))
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = _args(argv)
    sys.path.insert(0, str(Path(args.root).resolve()))
    import femchute
    from femchute.bed_geometry import bed_curve_of
    from femchute.cases import load_case
    from femchute.loop import TimeInterval
    from femchute.run import run_simulation, simulation_loop
    from femchute.simulation import build

    print(f"femchute {femchute.__version__} from {Path(femchute.__file__).parent}")
    case = load_case(args.case, args.overrides)
    sim = build(case)
    grid = sim.grid
    bed = bed_curve_of(case.geometry)
    lines = grid.x_lines
    kappa = (bed.angle(lines[1:]) - bed.angle(lines[:-1])) / np.diff(lines)
    on_arc = np.abs(kappa) > 0
    zl = grid.z_lines
    # physical area of every cell: Δs ∫ (1 − κ n) dn
    cell_area = (np.diff(lines)[:, None] * np.diff(zl)[None, :]
                 * (1.0 - 0.5 * kappa[:, None] * (zl[:-1] + zl[1:])[None, :]))
    rows = []

    def record(s):
        m = s.surface.markers
        h = s.column_depth()
        region = float(np.sum(np.diff(lines) * (h - 0.5 * kappa * h * h)))
        i, j = grid.locate(m.positions)
        counts = np.bincount(i * grid.nz + j, minlength=grid.ncells).reshape(grid.nx, grid.nz)
        hmin = np.minimum(h, np.minimum(np.r_[h[0], h[:-1]], np.r_[h[1:], h[-1]]))
        inside = (zl[1:][None, :] <= (hmin - grid.dz)[:, None]) & on_arc[:, None]
        packing = (float(counts[inside].sum() * m.area / cell_area[inside].sum())
                   if inside.any() else float("nan"))
        x_front = float(m.positions[:, 0].max()) if m.n else 0.0
        rows.append((s.t, m.n * m.area, region, packing, int(inside.sum()), x_front))

    record(sim)
    loop = simulation_loop(sim)
    # not aligned: the run takes the steps it takes without the callback (an aligned schedule
    # would shorten steps to land on its times, and the run would not be the case's own)
    loop.add_callback("curved-area", record, TimeInterval(args.every, aligned=False))
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        summary = run_simulation(sim, Path(out) / "run", loop=loop)
    wall = time.perf_counter() - t0
    region0 = rows[0][2]
    print(f"{'t':>6} {'N a':>12} {'region':>12} {'region err %':>12} {'packing':>9} "
          f"{'cells':>6} {'x_front':>8}")
    for t, na, region, packing, ncell, xf in rows:
        print(f"{t:6.2f} {na:12.6e} {region:12.6e} {100 * (region / region0 - 1):12.3e} "
              f"{packing:9.4f} {ncell:6d} {xf:8.4f}")
    errs = [abs(r[2] / region0 - 1) for r in rows]
    print(f"largest |region error| {100 * max(errs):.4f} %; end t = {summary['t_end']:.3f} s, "
          f"x_front = {summary.get('x_front', float('nan')):.4f} m; wall {wall:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
