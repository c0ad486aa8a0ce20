"""The largest Courant number that keeps the chute's outputs within their discretisation error.

    python bench/courant.py                       # 100x25, cfl 0.25 ... 1.0
    python bench/courant.py --mesh 200x40 --cfl 0.5 --cfl 0.9

Runs the paper's Coulomb δ = 25° chute (cases/paper/coulomb-d25.toml) to t̂ = 2.2 with
``time.cfl`` = C (Δt = C min(Δx/max|u|, Δz/max|w|), docs/theory-fem.md "Time step") and
``time.dt_max`` raised to 0.01 s so that C alone sets the step, and prints per C: steps,
wall time, the mass balance against its marker bound, whether the Courant guard stopped the
run (the markers' cell bookkeeping assumes a marker crosses at most one cell per step: the
guard fails a run whose realised Courant number exceeds 1), and the change of the chute's
scalars (h, ū, u_surf, u_b, γ̄ at x̂ = 0.25, 0.5, 0.75 and the channel-mean depth) against
the smallest C.  The time-step error is compared with the spatial one: the change of the
same scalars from the mesh to the mesh refined by 1.5 (at the smallest C).  A C is
acceptable when its change is below a tenth of the spatial change for every scalar (the
time step then adds less than 1 % to the discretisation error in quadrature).
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "paper" / "coulomb-d25.toml"
QUANTITIES = ("h", "u_mean", "u_surf", "u_base", "gamma_mean")
STATIONS = (0.25, 0.5, 0.75)


def run(nx, nz, cfl, out):
    """(summary, scalars, wall) of one run; scalars from femchute.sweep.run_scalars."""
    from femchute.run import run_simulation
    from femchute.cases import case_to_toml, load_case, parse_case
    from femchute.rundir import RunDirectory
    from femchute.simulation import build
    d = tomllib.loads(case_to_toml(load_case(CASE)))
    d["mesh"]["nx"], d["mesh"]["nz"] = nx, nz
    d["time"]["cfl"], d["time"]["dt_max"] = cfl, 0.01
    from femchute.loop import SimulationError
    sim = build(parse_case(d))
    t0 = time.perf_counter()
    try:
        summary = run_simulation(sim, out, force=True)
    except SimulationError as exc:      # the Courant guard: the run directory has the rest
        summary = dict(status="failed", message=str(exc), steps=sim.steps,
                       mass_balance=sim.mass_balance())
    wall = time.perf_counter() - t0
    scalars = _scalars(RunDirectory(out), d["geometry"]["length"]) \
        if summary["status"] == "finished" else {}
    return summary, scalars, wall


def _scalars(run, length):
    """The profiles' quantities at the stations x̂ (last output) and the channel-mean depth."""
    import numpy as np
    p = run.rows_at("profiles")
    x = np.asarray(p["x"]) / length
    out = {}
    for q in QUANTITIES:
        for xs in STATIONS:
            out[f"{q}({xs})"] = float(np.interp(xs, x, np.asarray(p[q], dtype=float)))
    out["h_channel_mean"] = float(np.mean(p["h"]))
    return out


def _keys(scalars):
    return list(scalars)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mesh", default="100x25", help="NXxNZ (default 100x25)")
    ap.add_argument("--cfl", action="append", type=float,
                    help="Courant numbers (default 0.25 0.5 0.7 0.8 0.9 1.0)")
    ap.add_argument("--no-spatial", action="store_true",
                    help="skip the refined-mesh run that sets the spatial error scale")
    a = ap.parse_args(argv)
    nx, nz = (int(v) for v in a.mesh.lower().split("x"))
    cfls = sorted(a.cfl or [0.25, 0.5, 0.7, 0.8, 0.9, 1.0])
    print(f"case {CASE.relative_to(ROOT)} on {nx}x{nz}, t_hat = 2.2, dt_max = 0.01 s; "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} at start")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for c in cfls:
            s, sc, wall = run(nx, nz, c, Path(tmp) / f"c{c}")
            results[c] = (s, sc, wall)
            mb = s["mass_balance"]
            print(f"  cfl {c:4.2f}: {s['status']:8s} {s['steps']:5d} steps {wall:7.1f} s  "
                  f"mass error {mb['error']:.2e} m^2 (bound {mb['bound_injection']:.1e})"
                  + ("" if s["status"] == "finished" else f"  [{s['message'][:90]}]"),
                  flush=True)
        spatial = {}
        if not a.no_spatial:
            fx, fz = round(nx * 1.5), round(nz * 1.5)
            s, sc, wall = run(fx, fz, cfls[0], Path(tmp) / "fine")
            print(f"  spatial reference {fx}x{fz} at cfl {cfls[0]}: {s['steps']} steps, "
                  f"{wall:.1f} s", flush=True)
            spatial = sc
    ref = results[cfls[0]][1]
    keys = _keys(ref)
    head = f"{'quantity':22s}" + "".join(f"{'cfl ' + str(c):>12s}" for c in cfls[1:])
    head += f"{'spatial':>12s}" if spatial else ""
    print("\nrelative change against cfl", cfls[0], "(spatial: 1.5x finer mesh)")
    print(head)
    worst = {c: 0.0 for c in cfls[1:]}
    for k in keys:
        line = f"{k:22s}"
        scale = abs(spatial[k] - ref[k]) if spatial else math.nan
        for c in cfls[1:]:
            sc = results[c][1]
            if k not in sc:
                line += f"{'failed':>12s}"
                worst[c] = math.inf
                continue
            rel = abs(sc[k] - ref[k]) / max(abs(ref[k]), 1e-300)
            line += f"{rel:12.2e}"
            if spatial and scale > 0:
                worst[c] = max(worst[c], abs(sc[k] - ref[k]) / scale)
        if spatial:
            line += f"{scale / max(abs(ref[k]), 1e-300):12.2e}"
        print(line)
    if spatial:
        print("\nlargest (time-step change) / (spatial change) over the quantities:")
        for c in cfls[1:]:
            verdict = "acceptable" if worst[c] < 1.0 else "too large"
            print(f"  cfl {c:4.2f}: {worst[c]:.3f}  {verdict}")


if __name__ == "__main__":
    main()
