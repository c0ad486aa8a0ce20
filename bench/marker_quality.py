"""How well the markers stand for the material, on the cases where it shows
(docs/theory-surface.md, "The markers are the material"):

    python bench/marker_quality.py current [--set mesh.nx=120 --set mesh.nz=24]
        the no-slip viscous gravity current: the moment extent against Huppert's x_N at
        t = 2, 4, 6, 8 s, the exponent over 2-8 s, the markers through the depth at the end
    python bench/marker_quality.py chute CASE.toml [--set ...] [--from 2.5 --to 3.5]
        a silo-fed chute: time means of h, u_b, u_mean, h*u_mean at x^ = 0.5, the flux
        h*u_mean against the inflow along the chute, the markers through the depth, and the
        roughness of h
    python bench/marker_quality.py release CASE.toml [--set ...] [--times 2,3,4]
        a release: roughness of the written depth at t* (the case's time scale sqrt(H0/g),
        H0 the initial depth), the front, the markers through the depth

Each run goes into a temporary directory; prints numbers and the wall time.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from femchute.cases import load_case  # noqa: E402
from femchute.rundir import read_run  # noqa: E402
from femchute.run import run_simulation  # noqa: E402
from femchute.simulation import build  # noqa: E402
from femchute.surface_quality import depth_distribution, roughness  # noqa: E402

G = 9.81


def _run(path, overrides):
    case = load_case(path, list(overrides))
    sim = build(case)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        run_simulation(sim, Path(tmp) / "run")
        run = read_run(Path(tmp) / "run")
        run.profiles, run.timeseries        # read while the directory exists
    return sim, run, time.perf_counter() - t0


def _profile(run, t):
    p = run.profiles
    ts = np.unique(p["t"])
    t_near = ts[np.argmin(np.abs(ts - t))]
    sel = p["t"] == t_near
    return t_near, {k: np.asarray(p[k])[sel] for k in p}


def _distribution(sim, x_max=None):
    m = sim.markers
    return depth_distribution(m.positions, sim.grid, sim.column_depth(), x_max=x_max,
                              spacing_z=None if m.spacing is None else m.spacing[1])


def current(args):
    area, nu = 0.05 * 0.05, 0.01
    eta_n = 1.4112447737714358

    def x_n(t):
        return eta_n * (G * area ** 3 * t / (3 * nu)) ** 0.2

    sim, run, wall = _run(ROOT / "cases/verification/gravity-current.toml", args.set)
    print(f"gravity current {sim.grid.nx}x{sim.grid.nz}, k = {sim.case.mesh.markers_per_cell}: "
          f"{sim.steps} steps, {wall:.1f} s")
    ts = np.arange(2.0, 8.0 + 1e-9, 0.5)
    ext = []
    for t in ts:
        _, row = _profile(run, t)
        x, h = row["x"], row["h"]
        ext.append(math.sqrt(11 / 3 * np.sum(x * x * h) / np.sum(h)))
        if t in (2.0, 4.0, 6.0, 8.0):
            print(f"  t = {t:.0f} s: x_moment/x_N - 1 = {ext[-1] / x_n(t) - 1:+.4f}")
    p = np.polyfit(np.log(ts), np.log(ext), 1)[0]
    print(f"  exponent over 2-8 s: {p:.4f} (1/5)")
    front = float(sim.markers.positions[:, 0].max())
    d = _distribution(sim, x_max=0.6 * front)
    print("  bulk (x < 0.6 x_front) at the end: " + ", ".join(
        f"{k} {v:.4f}" for k, v in d.items()))
    print(f"  roughness of h: {roughness(sim.column_depth()):.4f}")


def chute(args):
    sim, run, wall = _run(args.case, args.set)
    T = math.sqrt(sim.case.geometry.length / sim.case.geometry.gravity)
    p = run.profiles
    ts = np.unique(p["t"])
    win = ts[(ts >= args.t_from * T - 1e-9) & (ts <= args.t_to * T + 1e-9)]
    L = sim.case.geometry.length
    q_in = sim.surface.flux_in
    cols = {k: [] for k in ("h", "u_base", "u_mean", "q")}
    flux_err, rough = [], []
    for t in win:
        _, row = _profile(run, t)
        x = row["x"]
        for key in ("h", "u_base", "u_mean"):
            cols[key].append(np.interp(0.5 * L, x, row[key]))
        q = row["h"] * row["u_mean"]
        cols["q"].append(np.interp(0.5 * L, x, q))
        past = x > 0.1 * L
        flux_err.append(np.nanmax(np.abs(q[past] / q_in - 1)))
        rough.append(roughness(row["h"]))
    print(f"{args.case} {sim.grid.nx}x{sim.grid.nz}, k = {sim.case.mesh.markers_per_cell}: "
          f"{sim.steps} steps, {wall:.1f} s; {len(win)} outputs in "
          f"{args.t_from} <= t^ <= {args.t_to}")
    for key, vals in cols.items():
        v = np.asarray(vals)
        print(f"  {key} at x^ = 0.5: mean {v.mean():.5f}, sd of the mean "
              f"{v.std(ddof=1) / math.sqrt(len(v)) if len(v) > 1 else float('nan'):.5f}")
    print(f"  q/q_in at x^ = 0.5: {np.mean(cols['q']) / q_in:.4f}; largest |h u_mean/q_in - 1|"
          f" past x^ = 0.1, mean over outputs: {np.mean(flux_err):.4f}")
    print(f"  roughness of h (mean over outputs): {np.nanmean(rough):.4f}")
    d = _distribution(sim, x_max=0.9 * L)
    print("  markers at the end (x^ < 0.9): " + ", ".join(f"{k} {v:.4f}" for k, v in d.items()))


def release(args):
    sim, run, wall = _run(args.case, args.set)
    h0 = sim.case.initial.depth
    T = math.sqrt(h0 / sim.case.geometry.gravity)
    print(f"{args.case} {sim.grid.nx}x{sim.grid.nz}, k = {sim.case.mesh.markers_per_cell}: "
          f"{sim.steps} steps, {wall:.1f} s")
    for ts in args.times.split(","):
        t, row = _profile(run, float(ts) * T)
        h = row["h"]
        wet = np.flatnonzero(h > 0.01 * h0)
        front = row["x"][wet[-1]] if len(wet) else float("nan")
        print(f"  t* = {t / T:.3f}: roughness {roughness(h, floor=0.01 * h0):.4f}, "
              f"front (last x with h > 0.01 H0) {front / h0:.3f} H0")
    d = _distribution(sim)
    print("  markers at the end: " + ", ".join(f"{k} {v:.4f}" for k, v in d.items()))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    a = sub.add_parser("current")
    a.add_argument("--set", action="append", default=[])
    b = sub.add_parser("chute")
    b.add_argument("case")
    b.add_argument("--set", action="append", default=[])
    b.add_argument("--from", dest="t_from", type=float, default=2.5)
    b.add_argument("--to", dest="t_to", type=float, default=3.5)
    c = sub.add_parser("release")
    c.add_argument("case")
    c.add_argument("--set", action="append", default=[])
    c.add_argument("--times", default="2,3,4")
    args = ap.parse_args(argv)
    {"current": current, "chute": chute, "release": release}[args.what](args)


if __name__ == "__main__":
    main()
