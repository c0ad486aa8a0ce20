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


def dead_zone_over(run_dir: Path, t0: float, t1: float, threshold: float = 0.05) -> dict:
    """The dead zone over a time window: the cells that hold material at every field output
    time in [t0, t1] (s) and whose mean speed stays below ``threshold`` (m/s) at each; their
    area (m², physical: logical cells times 1 − κ n at their centres), the arc-length range
    of their columns (m), their largest bed-normal height (m), and the cell centres (s, n)."""
    from femchute.plots import Run
    r = Run(run_dir)
    bed = bed_curve_of(r.case.geometry)
    times = r.field_times
    sel = np.flatnonzero((times >= t0 - 1e-9) & (times <= t1 + 1e-9))
    if not len(sel):
        raise ValueError(f"no field output in [{t0}, {t1}] s")
    dead = None
    for k in sel:
        t, X, Z, F, fluid = r.field(times[k] / r.T)
        speed = np.hypot(F["u"], F["w"])
        cell_speed = 0.25 * (speed[:-1, :-1] + speed[1:, :-1] + speed[:-1, 1:] + speed[1:, 1:])
        here = fluid & (cell_speed < threshold)
        dead = here if dead is None else dead & here
    Xc = 0.25 * (X[:-1, :-1] + X[1:, :-1] + X[:-1, 1:] + X[1:, 1:])
    Zc = 0.25 * (Z[:-1, :-1] + Z[1:, :-1] + Z[:-1, 1:] + Z[1:, 1:])
    area = np.diff(X[:, 0])[:, None] * np.diff(Z[0])[None, :] * bed.metric(Xc, Zc)
    return dict(t0=float(times[sel[0]]), t1=float(times[sel[-1]]), outputs=len(sel),
                threshold=threshold, area=float(area[dead].sum()),
                s_range=(float(Xc[dead].min()), float(Xc[dead].max())) if dead.any() else None,
                n_max=float(Z[1:, 1:][dead].max()) if dead.any() else 0.0,
                centres=(Xc[dead], Zc[dead]))


def analyse_chute(run_dir: Path, h_min: float = 1e-3, front_tolerance: float = 0.01) -> dict:
    """A silo-fed chute run to rest (inflow.duration, time.stop_kinetic_energy): the deposit
    at the last output (depth profile h(s) of profiles.csv, columns deeper than ``h_min``),
    its front and rear (m of arc length; the markers' front x_front of timeseries.csv), its
    largest depth and where, its volume (logical ∫ h ds and physical ∫ (h − κ h²/2) ds); the
    run-out length past the end of the last bend and in the horizontal from the gate; the
    time the gate closed, the time the stop fired, and the time after which the front stayed
    within ``front_tolerance`` (m) of its final position."""
    run = RunDirectory(run_dir)
    case = run.case
    bed = bed_curve_of(case.geometry)
    p, ts, summary = run.profiles, run.timeseries, run.summary
    times = np.unique(p["t"])
    last = p["t"] == times[-1]
    s, h = p["x"][last], np.nan_to_num(p["h"][last])
    wet = h > h_min
    ds = np.diff(np.unique(p["x"]))[0]
    kappa = bed.curvature(s)
    front_s = float(s[wet].max())
    k_f = int(np.flatnonzero(wet)[-1])          # the deposit: the wet run ending at the front,
    k_r = k_f                                   # across dry gaps of up to two columns
    while k_r > 0 and wet[max(k_r - 3, 0):k_r].any():
        k_r -= 1
    while not wet[k_r]:
        k_r += 1
    x_front = ts["x_front"]
    final = float(x_front[-1])
    moving = np.flatnonzero(np.abs(x_front - final) > front_tolerance)
    t_front = float(ts["t"][moving[-1] + 1]) if len(moving) else float(ts["t"][0])
    arcs = bed.arcs()
    s_flat = arcs[-1][1] if arcs else 0.0
    xi_front, _ = true_plane(bed, final)
    k = int(np.argmax(h))
    details = summary.get("details", {})
    return dict(t_end=float(times[-1]), closes_at=case.inflow.duration,
                stop_time=details.get("stop_time"), stopped_by=details.get("stopped_by"),
                t_front=t_front, front=final, front_profile=front_s,
                rear=float(s[k_r]), wet_rear=float(s[wet].min()),
                h_max=float(h[k]), s_h_max=float(s[k]),
                volume=float(np.sum(h) * ds), area=float(np.sum(h - 0.5 * kappa * h**2) * ds),
                inflow=summary["mass_balance"]["inflow"],
                in_domain=summary["mass_balance"]["in_domain"],
                outflow=summary["mass_balance"]["outflow"],
                runout_past_bend=final - s_flat, s_bend_end=s_flat,
                horizontal_front=float(xi_front),
                ke_peak=details.get("kinetic_energy_peak"), ke_end=details.get("kinetic_energy"))


def _masked(bed, s, h):
    """(ξ, η) (m) of the surface X(s, h(s)), NaN where h is NaN (dry columns)."""
    xi, eta = true_plane(bed, s, np.nan_to_num(h))
    return np.where(np.isnan(h), np.nan, xi), np.where(np.isnan(h), np.nan, eta)


def chute_deposit_figure(run_dir: Path, out: Path, times=(1.0, 1.5, 2.0, 2.5),
                         dead=None) -> Path:
    """The chute from release to deposit in the physical plane: the surface at ``times``
    (s) and at rest, the bed, the dead zone's cells (``dead``: :func:`dead_zone_over`);
    below it the front x_front and the kinetic energy against time with the gate's closing
    and the stop."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    run = RunDirectory(run_dir)
    case = run.case
    bed = bed_curve_of(case.geometry)
    p, ts = run.profiles, run.timeseries
    out_times = np.unique(p["t"])
    fig, (a0, a1) = plt.subplots(2, 1, figsize=(8.5, 6.5), layout="constrained",
                                 height_ratios=(1.5, 1))
    sb = np.linspace(0.0, case.geometry.length, 600)
    xb, eb = true_plane(bed, sb)
    a0.fill_between(xb, eb, eb.min() - 0.05, color="0.85")
    a0.plot(xb, eb, color="0.4", lw=1)
    for t, c in zip(list(times) + [out_times[-1]], ["C0", "C1", "C2", "C3", "k"]):
        k = int(np.argmin(np.abs(out_times - t)))
        sel = p["t"] == out_times[k]
        xi, eta = _masked(bed, p["x"][sel], np.where(np.nan_to_num(p["h"][sel]) > 1e-3,
                                                      p["h"][sel], np.nan))
        label = (f"at rest, t = {out_times[k]:.2f} s" if k == len(out_times) - 1
                 else f"t = {out_times[k]:.2f} s")
        a0.plot(xi, eta, color=c, lw=1.6 if c == "k" else 1.0, label=label)
    if dead is not None and len(dead["centres"][0]):
        xi, eta = true_plane(bed, *dead["centres"])
        a0.plot(xi, eta, "s", ms=2.5, color="C4", alpha=0.7,
                label=f"dead zone: |u| < {dead['threshold']:g} m/s over "
                      f"{dead['t0']:.2f}–{dead['t1']:.2f} s")
    a0.set_aspect("equal")
    a0.set_ylim(eb.min() - 0.05, 0.15)
    a0.set(xlabel="horizontal (m)", ylabel="vertical (m)",
           title=f"{case.case.name}: surface from release to deposit")
    a0.legend(fontsize=7, loc="upper right")
    a1.plot(ts["t"], ts["x_front"], color="C0", label="front x_front (m of arc length)")
    a1.set(xlabel="t (s)", ylabel="front s (m)")
    a1.axvline(case.inflow.duration, color="0.5", ls="--", lw=0.8)
    a1.text(case.inflow.duration, 0.2, " gate closes", fontsize=7, color="0.4")
    ax = a1.twinx()
    ax.semilogy(ts["t"][1:], np.maximum(ts["kinetic_energy"][1:], 1e-6), color="C3",
                lw=0.8, label="kinetic energy (J/m)")
    ax.set_ylabel("kinetic energy (J/m)")
    ax.set_ylim(1e-2, 2e3)
    f = case.time.stop_kinetic_energy
    if f is not None:
        ax.axhline(f * np.nanmax(ts["kinetic_energy"]), color="C3", ls=":", lw=0.8)
    a1.legend(fontsize=7, loc="center right")
    ax.legend(fontsize=7, loc="lower right")
    a1.grid(alpha=0.3)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _reflected_bore(h1, u1, g):
    """dam_break_wall.reflected_bore (the jump conditions of a stream of depth h1 and speed
    u1 brought to rest by a wall: h1 (u1 + c) = h2 c, h1 (u1 + c)² + g h1²/2 = h2 c² +
    g h2²/2), imported from the study beside this one."""
    import sys
    here = str(Path(__file__).resolve().parent)
    if here not in sys.path:
        sys.path.insert(0, here)
    from dam_break_wall import reflected_bore
    return reflected_bore(h1, u1, g)


def bore_in_profile(s, h, u, s_wall, ahead=(0.04, 0.14), behind=0.04):
    """The bore in one profile upstream of a wall (column centres s, depth h, depth-mean
    velocity u; the wall's upstream face at s_wall): ``(s_b, h1, u1, h2)`` or None.

    Across a bore that stops a stream the velocity falls from u1 to 0 as the depth rises from
    h1 to h2, so the point where ū, read from the wall upstream, first rises to u1/2 marks it
    as well as the depth's mid-level (h1 + h2)/2 of dam_break_wall.py; the velocity is used
    because on the run-out the depth is jagged at the scale of a cell and the velocity is not
    (docs/validation.md, "The jagged deposit").  h1 and u1 are the means over ``ahead`` (m)
    upstream of that point, iterated to a fixed point (from u1 the largest ū within 0.6 m of
    the wall); h2 is the mean depth from ``behind`` (m) downstream of it to the face."""
    hs, us = np.nan_to_num(h), np.nan_to_num(u)
    idx = np.flatnonzero(s < s_wall)[::-1]              # from the wall upstream
    near = (s < s_wall) & (s > s_wall - 0.6)
    if not near.any():
        return None
    u1, s_b, h1 = float(us[near].max()), None, 0.0
    for _ in range(50):
        level = 0.5 * u1
        up = idx[us[idx] >= level]
        if not len(up) or up[0] + 1 >= len(s):
            return None
        k = up[0]                    # the first column (from the wall) at or above the level
        s_new = float(s[k] + (us[k] - level) / (us[k] - us[k + 1]) * (s[k + 1] - s[k]))
        a = (s >= s_new - ahead[1]) & (s <= s_new - ahead[0])
        if not a.any():
            return None
        u1_new, h1 = float(us[a].mean()), float(hs[a].mean())
        if s_b is not None and abs(s_new - s_b) < 1e-9 and abs(u1_new - u1) < 1e-12:
            break
        s_b, u1 = s_new, u1_new
    b = (s >= s_b + behind) & (s < s_wall)
    h2 = float(hs[b].mean()) if b.any() else float(hs[idx[0]])
    return s_b, h1, u1, h2


def pile_velocity(s, h, u, s_b, s_wall, behind=0.04):
    """The depth-weighted mean velocity of the pile between the bore s_b (+ ``behind``) and
    the wall, ∫ h ū ds / ∫ h ds (m/s): zero for the jump conditions' pile at rest."""
    hs, us = np.nan_to_num(h), np.nan_to_num(u)
    b = (s >= s_b + behind) & (s < s_wall)
    return float(np.sum(hs[b] * us[b]) / np.sum(hs[b])) if b.any() and hs[b].sum() > 0 else 0.0


def analyse_bore(run_dir: Path, t_from: float | None = None, fit_span: float = 0.2) -> dict:
    """The bore a wall across the run-out reflects up the chute (cases/curved/
    chute-runout-wall.toml): at every output time after the front reached the wall, the
    bore of :func:`bore_in_profile`; its speed c (up-slope), the least-squares slope of its
    position over ``fit_span`` (s) centred on each time; the jump conditions' (h2, c) of the
    local upstream state (h1, u1) with g cos ζ at the bore; the force on the wall against
    the hydrostatic thrust ρ g h_w²/2 of the depth in the column before the face."""
    run = RunDirectory(run_dir)
    case = run.case
    bed = bed_curve_of(case.geometry)
    g, rho = case.geometry.gravity, case.material.density
    s_wall = case.walls.positions[0]
    p, ts = run.profiles, run.timeseries
    times = np.unique(p["t"])
    cols = np.unique(p["x"])
    F = ts["wall1_force_normal_N_per_m"]
    hit = float(ts["t"][np.flatnonzero(np.nan_to_num(F) > 1.0)[0]])
    t_from = hit + 0.1 if t_from is None else t_from
    rows = []
    for t in times:
        if t < t_from - 1e-9:
            continue
        sel = p["t"] == t
        found = bore_in_profile(cols, p["h"][sel], p["u_mean"][sel], s_wall)
        if found is None:
            continue
        s_b, h1, u1, h2 = found
        if s_b <= cols[0] + 0.2 or h1 <= 1e-3 or u1 <= 0:
            break                          # the bore has reached the feeding stream's end
        g_n = g * math.cos(math.radians(float(bed.inclination_deg_at(np.array([s_b]))[0])))
        h2_jump, c_jump = _reflected_bore(h1, u1, g_n)
        u2 = pile_velocity(cols, p["h"][sel], p["u_mean"][sel], s_b, s_wall)
        # mass across the bore with the run's own depths and a moving pile:
        # h1 (u1 + c) = h2 (u2 + c)
        c_mass = (h1 * u1 - h2 * u2) / (h2 - h1) if h2 > h1 else float("nan")
        rows.append((t, s_b, h1, u1, h2, h2_jump, c_jump, u2, c_mass))
    track = np.array(rows)
    speed = np.full(len(track), np.nan)
    for i, t in enumerate(track[:, 0]):
        w = np.abs(track[:, 0] - t) <= 0.5 * fit_span + 1e-9
        if w.sum() >= 3:
            speed[i] = -np.polyfit(track[w, 0], track[w, 1], 1)[0]
    k_w = int(np.searchsorted(cols, s_wall)) - 1               # the column before the face
    h_wall = np.array([np.nan_to_num(p["h"][p["t"] == t])[k_w] for t in times])
    kp = int(np.nanargmax(F))
    return dict(s_wall=s_wall, hit=hit, track=track, speed=speed, times=times,
                h_wall=h_wall, hydrostatic=rho * g * h_wall ** 2 / 2,
                peak_force=float(F[kp]), peak_time=float(ts["t"][kp]),
                final_force=float(F[-1]), final_tangential=float(
                    ts["wall1_force_tangential_N_per_m"][-1]),
                final_hydrostatic=float(rho * g * h_wall[-1] ** 2 / 2),
                final_h_wall=float(h_wall[-1]), t_end=float(times[-1]))


def bore_figure(run_dir: Path, bore: dict, out: Path) -> Path:
    """Three panels: depth profiles before the wall with the bore marked; the bore's
    position and speed against the jump conditions' speed of the local upstream state; the
    force on the wall against ρ g h_w²/2."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    run = RunDirectory(run_dir)
    p, ts = run.profiles, run.timeseries
    tr = bore["track"]
    fig, (a0, a1, a2) = plt.subplots(3, 1, figsize=(8, 9), layout="constrained")
    times = bore["times"]
    show = tr[np.linspace(0, len(tr) - 1, min(5, len(tr))).astype(int), 0] if len(tr) else []
    for t, c in zip(list(show) + [times[-1]], ["C0", "C1", "C2", "C3", "C4", "k"]):
        sel = np.isclose(p["t"], t)
        a0.plot(p["x"][sel], p["h"][sel], color=c, lw=0.9, label=f"t = {t:.2f} s")
        k = np.flatnonzero(np.isclose(tr[:, 0], t)) if len(tr) else []
        if len(k):
            a0.axvline(tr[k[0], 1], color=c, ls=":", lw=0.8)
    a0.axvspan(bore["s_wall"], bore["s_wall"] + 0.02, color="0.5")
    a0.set_xlim(0.8, bore["s_wall"] + 0.1)
    a0.set(xlabel="s (m)", ylabel="depth h (m)",
           title="depth before the wall (dotted: the bore, where the mean velocity is u1/2)")
    a0.legend(fontsize=7, ncol=3)
    a1.plot(tr[:, 0], tr[:, 1], "o-", ms=3, label="bore position s_b (m)")
    a1.set(xlabel="t (s)", ylabel="s_b (m)")
    ax = a1.twinx()
    ax.plot(tr[:, 0], bore["speed"], "s", ms=3, color="C1", label="bore speed, femchute")
    ax.plot(tr[:, 0], tr[:, 6], "--", color="C2", label="jump conditions of (h1, u1)")
    ax.set_ylabel("speed up-slope (m/s)")
    a1.legend(fontsize=7, loc="upper right")
    ax.legend(fontsize=7, loc="lower left")
    a2.plot(ts["t"], ts["wall1_force_normal_N_per_m"], label="normal force on the wall")
    a2.plot(ts["t"], ts["wall1_force_tangential_N_per_m"], lw=0.8,
            label="tangential force")
    a2.plot(times, bore["hydrostatic"], "--", label=r"$\rho g h_w^2/2$ of the depth at the face")
    a2.set(xlabel="t (s)", ylabel="force (N/m)")
    a2.legend(fontsize=7)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    fig.savefig(out, dpi=120)
    plt.close(fig)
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
    ap.add_argument("--chute", action="store_true",
                    help="a silo-fed chute run to rest (inflow.duration): the deposit, "
                         "run-out, time to stop and dead zone instead of the travel angle")
    ap.add_argument("--dead-window", type=float, nargs=2, default=None, metavar=("T0", "T1"),
                    help="--chute: the window (s) of the dead zone (default: the last 0.3 s "
                         "before the gate closes)")
    ap.add_argument("--figure", type=Path, default=None,
                    help="--chute: write the deposit figure to this PNG")
    ap.add_argument("--markers", action="store_true",
                    help="the jagged deposit: the markers of the last checkpoint column by "
                         "column (kernel, count and highest-marker depths, packing)")
    ap.add_argument("--bore", action="store_true",
                    help="a chute against a wall across the run-out: the reflected bore "
                         "against the jump conditions and the force on the wall "
                         "(--figure: its figure)")
    args = ap.parse_args(argv)
    if args.markers:
        m = marker_surface(args.run_dir)
        print(f"t = {m['t']:.2f} s, {m['markers']} markers; columns s = "
              f"{m['s_range'][0]:.3f}..{m['s_range'][1]:.3f} m ({m['columns']}), mean depth "
              f"{m['mean_depth']:.4f} m")
        print(f"jaggedness (rms of h_i - (h_i-1 + h_i+1)/2): kernel depth "
              f"{m['jag_kernel']:.4f} m, count depth {m['jag_count']:.4f} m, highest marker "
              f"{m['jag_top']:.4f} m")
        print(f"markers per column {m['count_mean']:.1f} +- {m['count_std']:.1f}; packing "
              f"N a/(h_top ds) {m['packing_mean']:.3f} +- {m['packing_std']:.3f} (range "
              f"{m['packing_range'][0]:.2f}..{m['packing_range'][1]:.2f})")
        return 0
    if args.bore:
        return _main_bore(args)
    if args.chute:
        return _main_chute(args)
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


def _main_bore(args) -> int:
    b = analyse_bore(args.run_dir)
    print(f"wall at s = {b['s_wall']} m: force from t = {b['hit']:.3f} s, peak "
          f"{b['peak_force']:.1f} N/m at {b['peak_time']:.3f} s; at t = {b['t_end']:.2f} s "
          f"{b['final_force']:.1f} N/m (tangential {b['final_tangential']:.1f}) against "
          f"rho g h_w^2/2 = {b['final_hydrostatic']:.1f} N/m (h_w = {b['final_h_wall']:.4f} m)")
    print("| t (s) | bore s_b (m) | h1 (m) | u1 (m/s) | h2 (m) | h2 jump (m) | speed (m/s) "
          "| c jump (m/s) | pile u2 (m/s) | c mass (m/s) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for row, c in zip(b["track"], b["speed"]):
        t, sb, h1, u1, h2, h2j, cj, u2, cm = row
        print(f"| {t:.2f} | {sb:.3f} | {h1:.4f} | {u1:.3f} | {h2:.4f} | {h2j:.4f} | "
              f"{c:.3f} | {cj:.3f} | {u2:.3f} | {cm:.3f} |")
    if args.figure is not None:
        print(f"wrote {bore_figure(args.run_dir, b, args.figure)}")
    return 0


def marker_surface(run_dir: Path, s_range=None) -> dict:
    """The jagged deposit: the markers of the run's last checkpoint (checkpoint.npz, the state
    at the end) column by column over ``s_range`` (m; default the wet columns on the last
    incline, past the last bend): the hat-kernel depth h of profiles.csv, the count depth
    N a/Δs, the depth of the highest marker (plus half a marker spacing, the top of its
    parcel) and the markers' packing N a/(h_top Δs) (1 for the seeding lattice); the
    jaggedness of each surface, the rms of h_i − (h_{i−1} + h_{i+1})/2."""
    from femchute.checkpoint import read_checkpoint
    run = RunDirectory(run_dir)
    case = run.case
    _, tree = read_checkpoint(Path(run_dir) / "checkpoint.npz")
    mk = tree["sim"]["surface"]["markers"]
    pos, a = np.asarray(mk["positions"]), float(mk["area"])
    nx, L = case.mesh.nx, case.geometry.length
    ds = L / nx
    k = case.mesh.markers_per_cell
    dn = case.geometry.height / case.mesh.nz / k
    i = np.minimum((pos[:, 0] / ds).astype(int), nx - 1)
    count = np.bincount(i, minlength=nx)
    top = np.zeros(nx)
    np.maximum.at(top, i, pos[:, 1] + 0.5 * dn)
    p = run.profiles
    last = p["t"] == np.unique(p["t"])[-1]
    s, h = p["x"][last], np.nan_to_num(p["h"][last])
    if s_range is None:
        arcs = bed_curve_of(case.geometry).arcs()
        s0 = arcs[-1][1] if arcs else 0.0
        wet = np.flatnonzero((h > 0.02) & (s > s0))
        s_range = (float(s[wet[1]]), float(s[wet[-2]]))
    cols = (s >= s_range[0]) & (s <= s_range[1])
    count_depth = count * a / ds
    packing = np.where(top > 0, count_depth / np.maximum(top, 1e-300), np.nan)

    def jag(y):
        return float(np.sqrt(np.mean((y[1:-1] - 0.5 * (y[:-2] + y[2:]))[cols[1:-1]] ** 2)))
    return dict(t=float(np.unique(p["t"])[-1]), s_range=s_range, columns=int(cols.sum()),
                markers=len(pos), jag_kernel=jag(h), jag_count=jag(count_depth),
                jag_top=jag(top), mean_depth=float(h[cols].mean()),
                packing_mean=float(np.nanmean(packing[cols])),
                packing_std=float(np.nanstd(packing[cols])),
                packing_range=(float(np.nanmin(packing[cols])),
                               float(np.nanmax(packing[cols]))),
                count_std=float(np.std(count[cols])), count_mean=float(np.mean(count[cols])))


def _fmt_range(r) -> str:
    return "none" if r is None else f"{r[0]:.3f}..{r[1]:.3f}"


def _main_chute(args) -> int:
    c = analyse_chute(args.run_dir)
    print(f"gate closes at {c['closes_at']} s; stopped by {c['stopped_by']} at t = "
          f"{c['stop_time']} s (kinetic energy {c['ke_end']:.4g} of peak {c['ke_peak']:.4g} "
          f"J/m); front within 1 cm of its final position from t = {c['t_front']:.3f} s")
    print(f"mass: inflow {c['inflow']:.6g}, in domain {c['in_domain']:.6g}, outflow "
          f"{c['outflow']:.3g} m^2")
    print(f"deposit: s = {c['rear']:.3f} .. {c['front_profile']:.3f} m (h > 1 mm; material "
          f"anywhere from s = {c['wet_rear']:.3f} m), markers' "
          f"front {c['front']:.4f} m = {c['runout_past_bend']:.4f} m past the end of the bend "
          f"(s = {c['s_bend_end']:.4f} m), {c['horizontal_front']:.4f} m horizontally from the "
          f"gate; largest depth {c['h_max']:.4f} m at s = {c['s_h_max']:.3f} m; volume "
          f"{c['volume']:.5f} m^2 (logical), {c['area']:.5f} m^2 (physical)")
    closes, end = c["closes_at"], c["t_end"]
    if args.dead_window:
        windows = [tuple(args.dead_window)]
    else:     # the material that stopped for good: slow from t0 to the end, for several t0
        windows = [(t0, end) for t0 in (closes, closes + 0.5, closes + 0.75, closes + 1.0,
                                        closes + 1.5) if t0 < end]
    dead = None
    for t0, t1 in windows:
        for thr in (0.02, 0.05, 0.1):
            d = dead_zone_over(args.run_dir, t0, t1, thr)
            if thr == 0.05 and dead is None and d["area"] > 0:
                dead = d                # the figure's: the earliest window with a dead zone
            print(f"dead zone |u| < {thr} m/s over {d['t0']:.2f}-{d['t1']:.2f} s "
                  f"({d['outputs']} outputs): {d['area']:.4g} m^2, columns s = "
                  f"{_fmt_range(d['s_range'])}, up to n = {d['n_max']:.3f} m")
    d = dead_zone(args.run_dir, 0.01)
    print(f"at rest (t = {d['t']:.2f} s): slower than 0.01 m/s {d['area']:.4g} of "
          f"{d['material_area']:.4g} m^2")
    if args.figure is not None:
        print(f"wrote {chute_deposit_figure(args.run_dir, args.figure, dead=dead)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
