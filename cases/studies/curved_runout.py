"""Run-out on a curved bed against the sliding block (docs/validation.md, "Run-out on a curved
bed").

The point-mass (sliding-block) model of a Coulomb release: a block starting at rest at arc
length s₀ slides with

    d(u²/2)/ds = g sin ζ(s) − μ (g cos ζ(s) + κ(s) u²),   μ = tan δ,

(the normal force per unit mass g cos ζ + κ u² includes the centripetal term on a curved bed)
until u = 0.  Without the κ u² term the energy balance gives the travel angle of the
classical model exactly: tan α = H/L = μ, H the vertical drop and L the horizontal distance.
``python cases/studies/curved_runout.py RUN_DIR`` compares the centre of mass of a femchute
run (cases/release/curved-runout-release.toml) with both, prints the table of
docs/validation.md and writes docs/figures/curved_runout.png.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from femchute.bed_geometry import bed_curve_of
from femchute.rundir import RunDirectory


def sliding_block(bed, s0: float, mu: float, g: float = 9.81, centripetal: bool = True,
                  s_max: float = 1e3) -> float:
    """Arc length (m) at which a block released at rest at s0 stops (the ODE above in
    E = u²/2 along s; ``centripetal`` False drops κ u²)."""
    def rhs(s, E):
        zeta = np.radians(bed.inclination_deg_at(np.array([s])))[0]
        kappa = bed.curvature(np.array([s]))[0] if centripetal else 0.0
        return [g * math.sin(zeta) - mu * (g * math.cos(zeta) + kappa * 2.0 * max(E[0], 0.0))]

    E0 = 1e-12                       # from (almost) rest: moves where g sin ζ > μ g cos ζ

    def stopped(s, E):
        return E[0] - 0.5 * E0
    stopped.terminal, stopped.direction = True, -1
    sol = solve_ivp(rhs, (s0, s_max), [E0], events=stopped, max_step=1e-2, rtol=1e-10,
                    atol=1e-14)
    return float(sol.t_events[0][0]) if len(sol.t_events[0]) else float("inf")


def true_plane(bed, s, n=0.0):
    """(horizontal, vertical) coordinates (m) of X(s, n) from the start of the bed."""
    x, z = bed.map(np.asarray(s, dtype=float), np.asarray(n, dtype=float))
    zeta = math.radians(bed.inclination_deg)
    return x * math.cos(zeta) + z * math.sin(zeta), -x * math.sin(zeta) + z * math.cos(zeta)


def centre_of_mass(bed, s, h):
    """(ξ, η) (m) of the material of the depth profile h(s) (columns of the profile, each
    weighted by its physical area ∫₀ʰ (1 − κ n) dn and placed at its area centroid)."""
    kappa = bed.curvature(s)
    area = h - 0.5 * kappa * h ** 2
    n_c = np.where(area > 0, (0.5 * h ** 2 - kappa * h ** 3 / 3) / np.maximum(area, 1e-300), 0)
    xi, eta = true_plane(bed, s, n_c)
    return float(np.sum(area * xi) / np.sum(area)), float(np.sum(area * eta) / np.sum(area))


def dead_zone(run_dir: Path, threshold: float = 0.01, time_hat=None) -> dict:
    """The material that has (almost) stopped at an output time (default the last): the
    cells holding material whose mean speed is below ``threshold`` (m/s), their area (m²,
    logical cells times the map's stretch 1 − κ n at their centres) and the arc-length range
    of their columns (m)."""
    from femchute.plots import Run
    r = Run(run_dir)
    bed = bed_curve_of(r.case.geometry)
    t, X, Z, F, fluid = r.field(time_hat)
    speed = np.hypot(F["u"], F["w"])
    cell_speed = 0.25 * (speed[:-1, :-1] + speed[1:, :-1] + speed[:-1, 1:] + speed[1:, 1:])
    Xc = 0.25 * (X[:-1, :-1] + X[1:, :-1] + X[:-1, 1:] + X[1:, 1:])
    Zc = 0.25 * (Z[:-1, :-1] + Z[1:, :-1] + Z[:-1, 1:] + Z[1:, 1:])
    area = np.diff(X[:, 0])[:, None] * np.diff(Z[0])[None, :] * bed.metric(Xc, Zc)
    dead = fluid & (cell_speed < threshold)
    s_dead = Xc[dead]
    return dict(t=float(t), threshold=threshold, area=float(area[dead].sum()),
                material_area=float(area[fluid].sum()),
                s_range=(float(s_dead.min()), float(s_dead.max())) if dead.any() else None)


def analyse(run_dir: Path) -> dict:
    """Travel angle of the run's centre of mass (first and last profiles) and the block's."""
    run = RunDirectory(run_dir)
    case = run.case
    bed = bed_curve_of(case.geometry)
    mu = math.tan(math.radians(case.basal.friction_angle_deg))
    p = run.profiles
    times = np.unique(p["t"])
    first, last = (p["t"] == times[0]), (p["t"] == times[-1])
    s = p["x"][first]
    h0, h1 = np.nan_to_num(p["h"][first]), np.nan_to_num(p["h"][last])
    (x0, z0), (x1, z1) = centre_of_mass(bed, s, h0), centre_of_mass(bed, s, h1)
    s_com0 = float(np.sum(s * h0) / np.sum(h0))
    out = dict(t_end=float(times[-1]), tan_delta=mu, H=z0 - z1, L=x1 - x0,
               tan_alpha=(z0 - z1) / (x1 - x0), s_com0=s_com0,
               front=float(s[h1 > 1e-3].max()), rear=float(s[h1 > 1e-3].min()))
    for key, cen in (("block", True), ("block_no_centripetal", False)):
        s_stop = sliding_block(bed, s_com0, mu, case.geometry.gravity, centripetal=cen)
        xb0, zb0 = true_plane(bed, s_com0)
        xb1, zb1 = true_plane(bed, s_stop)
        out[key] = dict(s_stop=s_stop, tan_alpha=float((zb0 - zb1) / (xb1 - xb0)))
    return out


def wall_force_figure(run_dir: Path, out: Path) -> Path:
    """The force per metre width on each wall of a run over time (timeseries.csv): normal
    (along the bed) and tangential (normal to it), N/m."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ts = RunDirectory(run_dir).timeseries
    cols = [c for c in ts if c.startswith("wall") and c.endswith("_N_per_m")]
    fig, ax = plt.subplots(figsize=(6.5, 3.0), layout="constrained")
    for c in cols:
        ax.plot(ts["t"], ts[c], label=c.replace("_N_per_m", "").replace("_", " "))
    ax.set(xlabel="t (s)", ylabel="force (N/m)", title=f"{run_dir.name}: force on the wall")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--wall-figure", type=Path, default=None,
                    help="write the force on the run's walls over time to this PNG")
    args = ap.parse_args(argv)
    r = analyse(args.run_dir)
    print(f"tan delta = {r['tan_delta']:.4f}")
    print(f"femchute centre of mass: H = {r['H']:.4f} m, L = {r['L']:.4f} m, "
          f"tan alpha = {r['tan_alpha']:.4f} (t = {r['t_end']:.2f} s; deposit "
          f"s = {r['rear']:.3f} .. {r['front']:.3f} m)")
    for key in ("block", "block_no_centripetal"):
        b = r[key]
        print(f"{key}: stops at s = {b['s_stop']:.4f} m, tan alpha = {b['tan_alpha']:.4f}")
    d = dead_zone(args.run_dir)
    print(f"material slower than {d['threshold']} m/s at t = {d['t']:.2f} s: {d['area']:.4g} "
          f"of {d['material_area']:.4g} m^2, columns s = {d['s_range']}")
    if args.wall_figure is not None:
        print(f"wrote {wall_force_figure(args.run_dir, args.wall_figure)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
