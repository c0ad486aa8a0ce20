"""The bore a wall reflects: two cases against the depth-averaged (shallow-water) theory.

    python cases/studies/dam_break_wall.py [--runs runs] [--figure docs/figures/wall_bore.png]

runs (or reads, when the run in ``--runs`` is of the shipped case and finished)

* cases/release/stream-wall.toml: a uniform stream (h1, u1) stopped by a wall.  The
  shallow-water jump conditions of a bore that brings the stream to rest
  (:func:`reflected_bore`),

      mass      h1 (u1 + c) = h2 c
      momentum  h1 (u1 + c)^2 + g h1^2/2 = h2 c^2 + g h2^2/2,

  give the depth behind the bore h2 and its speed c (up-slope); the run's bore is where the
  depth first reaches (h1 + h2)/2 (:func:`level_crossing`), its speed the least-squares slope
  of that position (:func:`analyse_stream`);
* cases/release/dam-break-wall.toml: a dam break into a wall, against the shallow-water
  solution of the same release (:func:`shallow_water`, a first-order HLL finite-volume scheme
  with reflecting walls): the wall force (its ρ g h_wall²/2) and the bore, tracked in both the
  same way (:func:`track_bore`; the stream ahead of this bore is not uniform and the water
  behind it not at rest, so the jump conditions hold there only locally);

prints the numbers of docs/validation.md, "The bore reflected by a wall", and writes its
figure.  CPU on one free core: stream-wall about 3 min, dam-break-wall about 1.5 min, the
shallow-water solution 6 s.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
CASE = ROOT / "cases" / "release" / "dam-break-wall.toml"
STREAM = ROOT / "cases" / "release" / "stream-wall.toml"


def reflected_bore(h1: float, u1: float, g: float = 9.81) -> tuple[float, float]:
    """(h2, c): the depth behind a bore that brings a stream of depth h1 (m) and speed
    u1 > 0 (m/s) to rest against a wall, and the bore's speed c (m/s) up-slope relative to
    the bed.  Mass and momentum across the bore in its frame, h1 (u1 + c) = h2 c and
    h1 (u1 + c)² + g h1²/2 = h2 c² + g h2²/2, give u1² = g (h2 − h1)² (h1 + h2)/(2 h1 h2),
    increasing in h2 > h1, solved by bisection; then c = h1 u1/(h2 − h1)."""
    if not (h1 > 0 and u1 > 0):
        raise ValueError(f"need h1 > 0 and u1 > 0, got {h1!r}, {u1!r}")

    def excess(h2):
        return (h2 - h1) * math.sqrt(g * (h1 + h2) / (2 * h1 * h2)) - u1
    lo, hi = h1, 2 * h1
    while excess(hi) < 0:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if excess(mid) < 0 else (lo, mid)
    h2 = 0.5 * (lo + hi)
    return h2, h1 * u1 / (h2 - h1)


def _hll_flux(hl, ql, hr, qr, g, dry):
    """HLL flux of the shallow-water equations (h, q = h u) between states l and r; wave
    speeds from Einfeldt's estimates with a dry-state threshold ``dry`` (m)."""
    ul = np.where(hl > dry, ql / np.maximum(hl, dry), 0.0)
    ur = np.where(hr > dry, qr / np.maximum(hr, dry), 0.0)
    cl, cr = np.sqrt(g * hl), np.sqrt(g * hr)
    sl = np.minimum(ul - cl, ur - cr)
    sr = np.maximum(ul + cl, ur + cr)
    sl = np.where(hl <= dry, ur - 2 * cr, sl)               # dry left: the wet front
    sr = np.where(hr <= dry, ul + 2 * cl, sr)
    fl = np.stack([ql, ql * ul + 0.5 * g * hl**2])
    fr = np.stack([qr, qr * ur + 0.5 * g * hr**2])
    ul_, ur_ = np.stack([hl, ql]), np.stack([hr, qr])
    denom = np.where(sr - sl > 0, sr - sl, 1.0)
    mid = (sr * fl - sl * fr + sl * sr * (ur_ - ul_)) / denom
    return np.where(sl >= 0, fl, np.where(sr <= 0, fr, mid)), np.maximum(np.abs(sl), np.abs(sr))


def shallow_water(h0: float, a: float, x_wall: float, t_out, cells: int = 1500,
                  g: float = 9.81, cfl: float = 0.45):
    """The dam break of a column of depth h0 (m) and width a (m) on [0, x_wall] with
    reflecting walls at both ends, by the first-order HLL finite-volume scheme on ``cells``
    cells: (x (cells,), h (len(t_out), cells), q (len(t_out), cells)) at the times t_out."""
    dx = x_wall / cells
    x = (np.arange(cells) + 0.5) * dx
    h = np.where(x < a, h0, 0.0)
    q = np.zeros(cells)
    dry = 1e-9 * h0
    t, out_h, out_q = 0.0, [], []
    for t_next in t_out:
        while t < t_next - 1e-14:
            hl = np.concatenate([[h[0]], h])             # ghost cells: mirrored, q reversed
            ql = np.concatenate([[-q[0]], q])
            hr = np.concatenate([h, [h[-1]]])
            qr = np.concatenate([q, [-q[-1]]])
            flux, speed = _hll_flux(hl, ql, hr, qr, g, dry)
            dt = min(cfl * dx / max(speed.max(), 1e-12), t_next - t)
            h = h - dt / dx * (flux[0, 1:] - flux[0, :-1])
            q = q - dt / dx * (flux[1, 1:] - flux[1, :-1])
            q = np.where(h > dry, q, 0.0)
            h = np.maximum(h, 0.0)
            t += dt
        out_h.append(h.copy())
        out_q.append(q.copy())
    return x, np.array(out_h), np.array(out_q)


def _smooth(h, width=3):
    """Running mean over ``width`` columns (the ends over the columns there are)."""
    kernel = np.ones(width)
    return np.convolve(h, kernel, "same") / np.convolve(np.ones_like(h), kernel, "same")


def track_bore(x, h, u, x_wall, x_prev=None, ahead=(0.01, 0.03), behind=(0.01, 0.04)):
    """The bore in one profile (column centres x (m), depth h (m), depth-mean velocity u (m/s)
    on the run-out before the wall at x_wall): returns (x_b, h1, u1, h2) or None.

    The bore is the steepest rise of the depth (smoothed over three columns) towards the wall,
    searched more than 1 cm before the wall and, with ``x_prev`` (the previous output's
    bore), within 5 cm upstream of it (the bore only moves upstream); h1, u1 are the means of
    h and u over ``ahead`` = (1, 3) cm upstream of it, h2 the median depth over ``behind`` =
    (1, 4) cm downstream (clipped 1 cm before the wall; the median ignores the splash that
    falls back behind the bore); x_b is then refined to where h, read from upstream, first
    rises through (h1 + h2)/2 within a column of the steepest rise."""
    sel = x < x_wall - 0.01
    xs, hs, us = x[sel], h[sel], np.nan_to_num(u[sel])
    rise = np.gradient(_smooth(hs), xs)
    window = np.ones(len(xs), dtype=bool) if x_prev is None else \
        (xs > x_prev - 0.05) & (xs < x_prev + 0.01)
    window &= xs > xs[0] + ahead[1]
    if not window.any():
        return None
    k = int(np.flatnonzero(window)[np.argmax(rise[window])])
    xk = xs[k]
    a = (xs >= xk - ahead[1]) & (xs <= xk - ahead[0])
    b = (xs >= xk + behind[0]) & (xs <= min(xk + behind[1], x_wall - 0.01))
    if not a.any() or not b.any():
        return None
    h1, u1, h2 = float(hs[a].mean()), float(us[a].mean()), float(np.median(hs[b]))
    level = 0.5 * (h1 + h2)
    near = np.flatnonzero((np.abs(xs - xk) <= 1.5 * (xs[1] - xs[0])) & (hs >= level))
    if not len(near) or near[0] == 0:
        return float(xk), h1, u1, h2
    m = near[0]
    xb = xs[m - 1] + (level - hs[m - 1]) / (hs[m] - hs[m - 1]) * (xs[m] - xs[m - 1])
    return float(xb), h1, u1, h2


def _track(times, columns, depths, speeds, x_wall, t_start):
    """track_bore over the outputs from t_start on: rows (t, x_b, h1, u1, h2)."""
    rows, prev = [], None
    for t, h, u in zip(times, depths, speeds):
        if t < t_start:
            continue
        found = track_bore(columns, h, u, x_wall, prev)
        if found is None:
            continue
        prev = found[0]
        rows.append((t, *found))
    return np.array(rows)


def level_crossing(x, h, level, x_wall):
    """The most upstream x < x_wall at which h (read down-slope) reaches ``level`` (linear
    interpolation between columns), or nan."""
    sel = x < x_wall
    x, h = x[sel], h[sel]
    above = np.flatnonzero(h >= level)
    if not len(above) or above[0] == 0:
        return float("nan")
    k = above[0]
    return float(x[k - 1] + (level - h[k - 1]) / (h[k] - h[k - 1]) * (x[k] - x[k - 1]))


def analyse_stream(run, t0=0.1, t1=0.45):
    """The uniform stream stopped by a wall (cases/release/stream-wall.toml): the jump
    conditions' (h2, c) for the stream's (h1, u1); the bore's position where the depth first
    reaches (h1 + h2)/2, its speed fitted over [t0, t1] (after the wall's impulsive start,
    before the rarefaction from the downstream face comes round); the depth behind the bore
    (median of the columns from 2 cm behind it to 1 cm before the wall, at t1); the depth at
    the downstream face; the wall force (mean over [t0 + 0.1, t1]: the water behind the bore
    at rest)."""
    case = run.case
    g, rho = case.geometry.gravity, case.material.density
    h1, u1 = case.initial.depth, case.initial.velocity
    w = case.walls
    x_up = w.positions[0]
    x_down = x_up + (w.thicknesses[0] if w.thicknesses else case.geometry.length / case.mesh.nx)
    h2, c = reflected_bore(h1, u1, g)
    c1 = math.sqrt(g * h1)
    h_star = (c1 - u1 / 2) ** 2 / g
    prof = run.profiles
    times = np.unique(prof["t"])
    cols = np.unique(prof["x"])
    track = []
    for t in times:
        sel = prof["t"] == t
        track.append((t, level_crossing(cols, prof["h"][sel], 0.5 * (h1 + h2), x_up)))
    track = np.array(track)
    fit = (track[:, 0] >= t0) & (track[:, 0] <= t1)
    speed = -np.polyfit(track[fit, 0], track[fit, 1], 1)[0]
    sel = np.isclose(prof["t"], t1)
    xb = track[np.isclose(track[:, 0], t1), 1][0]
    behind = (cols > xb + 0.02) & (cols < x_up - 0.01)
    h2_run = float(np.median(prof["h"][sel][behind]))
    after = (cols > x_down) & (cols < x_down + 0.01)
    h_star_run = float(np.mean(prof["h"][sel][after]))
    ts = run.timeseries
    quiet = (ts["t"] >= t0 + 0.1) & (ts["t"] <= t1)
    force = float(np.mean(ts["wall1_force_normal_N_per_m"][quiet]))
    return dict(h1=h1, u1=u1, h2=h2, c=c, h_star=h_star,
                force=rho * g * (h2**2 - h_star**2) / 2, track=track, speed=speed,
                h2_run=h2_run, h_star_run=h_star_run, force_run=force,
                force_range=(float(ts["wall1_force_normal_N_per_m"][quiet].min()),
                             float(ts["wall1_force_normal_N_per_m"][quiet].max())))


def _run(case_path: Path, out: Path):
    """The finished run of the shipped case in ``out``, run there first if needed."""
    from femchute.cases import case_to_toml, load_case
    from femchute.run import run_case
    from femchute.rundir import RunDirectory
    case = load_case(case_path)
    if (out / "summary.json").is_file() and (out / "case.toml").is_file():
        run = RunDirectory(out)
        same = case_to_toml(run.case).split("\n", 1)[1] == case_to_toml(case).split("\n", 1)[1]
        if same and run.finished:
            return run
    run_case(case, out, force=True)
    return RunDirectory(out)


def analyse(run, swe_cells=1500, t_start=0.4):
    """The reflected bore of the run and of the shallow-water solution, both tracked on the
    run's column centres (the shallow-water h and u interpolated there) from ``t_start`` (s):
    a dict with the tracks (rows t, x_b, h1, u1, h2), the shallow-water profiles and its wall
    force."""
    case = run.case
    g = case.geometry.gravity
    x_wall = case.walls.positions[0]
    h0, a = case.initial.depth, case.initial.width
    prof = run.profiles
    times = np.unique(prof["t"])
    cols = np.unique(prof["x"])
    H = np.array([prof["h"][prof["t"] == t] for t in times])
    U = np.array([prof["u_mean"][prof["t"] == t] for t in times])
    bore = _track(times, cols, H, U, x_wall, t_start)
    x, Hs, Qs = shallow_water(h0, a, x_wall, times, cells=swe_cells, g=g)
    Us = np.where(Hs > 1e-9, Qs / np.maximum(Hs, 1e-12), 0.0)
    inside = cols < x_wall
    Hc = np.array([np.interp(cols[inside], x, hh) for hh in Hs])
    Uc = np.array([np.interp(cols[inside], x, uu) for uu in Us])
    swe = _track(times, cols[inside], Hc, Uc, x_wall, t_start)
    return dict(case=case, times=times, bore=bore, swe=swe, swe_x=x, swe_h=Hs,
                swe_wall_force=case.material.density * g * Hs[:, -1] ** 2 / 2)


def bore_speed(track, t0, t1):
    """Least-squares speed (m/s, up-slope positive) of the bore position over [t0, t1]."""
    sel = (track[:, 0] >= t0) & (track[:, 0] <= t1)
    return -np.polyfit(track[sel, 0], track[sel, 1], 1)[0]


def dam_break_table(dam, times):
    """Markdown rows: the bore's position in the run and in the shallow-water solution at
    ``times`` and the mean speeds between the first and last of them."""
    lines = ["| t (s) | bore, femchute (m) | bore, shallow water (m) |", "|---|---|---|"]
    pos = {}
    for name in ("bore", "swe"):
        track = dam[name]
        pos[name] = [track[np.isclose(track[:, 0], t), 1][0] for t in times]
    for t, a, b in zip(times, pos["bore"], pos["swe"]):
        lines.append(f"| {t:.2f} | {a:.3f} | {b:.3f} |")
    span = times[-1] - times[0]
    lines.append(f"| mean speed (m/s) | {(pos['bore'][0] - pos['bore'][-1]) / span:.3f} | "
                 f"{(pos['swe'][0] - pos['swe'][-1]) / span:.3f} |")
    return "\n".join(lines)


def impulse_of_impact(h1: float, u1: float, rho: float) -> float:
    """The pressure impulse (N s/m) on one face of a wall that stops a semi-infinite stream
    of depth h1 and speed u1 at once (potential flow; Cooker & Peregrine 1995): P solves
    Laplace's equation with P = 0 on the surface, ∂P/∂z = 0 on the bed and ∂P/∂x = ρ u1 on
    the face, and ∫ P dz = (16/π³) Σ_{n odd} n⁻³ ρ u1 h1² = 0.5428 ρ u1 h1²."""
    series = sum(1.0 / (2 * k - 1) ** 3 for k in range(1, 20001))
    return 16.0 / math.pi**3 * series * rho * u1 * h1**2


def figure(stream_run, stream, dam_run, dam, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    (a0, a1), (b0, b1) = axes
    # the stream
    prof = stream_run.profiles
    x_wall = stream_run.case.walls.positions[0]
    for t, colour in zip((0.1, 0.2, 0.3, 0.4), ("C0", "C1", "C2", "C3")):
        sel = np.isclose(prof["t"], t)
        a0.plot(prof["x"][sel], 1e3 * prof["h"][sel], color=colour, label=f"t = {t} s")
        xb = x_wall - stream["c"] * t
        a0.plot([0, xb, xb, x_wall], [1e3 * stream["h1"]] * 2 + [1e3 * stream["h2"]] * 2,
                "--", color=colour, lw=0.8)
    a0.axvspan(x_wall, x_wall + 0.0025, color="0.6")
    a0.set_xlim(0.0, 0.4)
    a0.set_xlabel("x (m)")
    a0.set_ylabel("depth h (mm)")
    a0.set_title("stream stopped by a wall: femchute (solid), jump conditions (dashed)",
                 fontsize=9)
    a0.legend(frameon=False, fontsize=8)
    tr = stream["track"]
    a1.plot(tr[:, 0], tr[:, 1], "o", ms=3, label="bore, femchute")
    a1.plot(tr[:, 0], x_wall - stream["c"] * tr[:, 0], "--", label=f"jump conditions, c = "
            f"{stream['c']:.3f} m/s")
    a1.set_xlabel("t (s)")
    a1.set_ylabel("bore position (m)")
    ax = a1.twinx()
    ts = stream_run.timeseries
    ax.plot(ts["t"], ts["wall1_force_normal_N_per_m"], color="C2", lw=0.8,
            label="force on the wall, femchute")
    ax.axhline(stream["force"], color="C2", ls=":", label=r"$\rho g (h_2^2 - h_*^2)/2$")
    ax.set_ylim(0, 30)
    ax.set_ylabel("force on the wall (N/m)")
    a1.legend(frameon=False, fontsize=8, loc="upper right")
    ax.legend(frameon=False, fontsize=8, loc="lower left")
    # the dam break
    ts = dam_run.timeseries
    b0.plot(ts["t"], ts["wall1_force_normal_N_per_m"], label="femchute (reaction of the face)")
    b0.plot(dam["times"], dam["swe_wall_force"], "--", label=r"shallow water, $\rho g h_w^2/2$")
    b0.set_xlabel("t (s)")
    b0.set_ylabel("force on the wall (N/m)")
    b0.set_title("dam break into a wall", fontsize=9)
    b0.legend(frameon=False, fontsize=8)
    prof = dam_run.profiles
    x_wall = dam_run.case.walls.positions[0]
    for t, colour in zip((0.3, 0.5, 0.7, 0.9), ("C0", "C1", "C2", "C3")):
        sel = np.isclose(prof["t"], t)
        b1.plot(prof["x"][sel], 1e3 * prof["h"][sel], color=colour, label=f"t = {t} s")
        k = int(np.argmin(np.abs(dam["times"] - t)))
        b1.plot(dam["swe_x"], 1e3 * dam["swe_h"][k], "--", color=colour, lw=0.8)
    b1.axvspan(x_wall, x_wall + 0.005, color="0.6")
    b1.set_xlim(0, dam_run.case.geometry.length)
    b1.set_xlabel("x (m)")
    b1.set_ylabel("depth h (mm)")
    b1.set_title("femchute (solid), shallow water (dashed)", fontsize=9)
    b1.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default=str(ROOT / "runs"))
    p.add_argument("--figure", default=None)
    args = p.parse_args(argv)
    runs = Path(args.runs)
    stream_run = _run(STREAM, runs / "stream-wall")
    dam_run = _run(CASE, runs / "dam-break-wall")
    st = analyse_stream(stream_run)
    case = stream_run.case
    rho = case.material.density
    ts = stream_run.timeseries
    first = float(ts["wall1_force_normal_N_per_m"][1] * ts["dt"][1])
    print(f"stream-wall: h1 = {1e3 * st['h1']:.2f} mm, u1 = {st['u1']:.3f} m/s")
    print(f"  bore speed     {st['speed']:.4f} m/s (fit over 0.1-0.45 s), "
          f"{bore_speed(st['track'], 0.25, 0.45):.4f} m/s (0.25-0.45 s); jump "
          f"{st['c']:.4f} m/s")
    print(f"  depth behind   {1e3 * st['h2_run']:.2f} mm; jump {1e3 * st['h2']:.2f} mm")
    print(f"  downstream     {1e3 * st['h_star_run']:.3f} mm; (c1 - u1/2)^2/g = "
          f"{1e3 * st['h_star']:.3f} mm")
    print(f"  wall force     {st['force_run']:.3f} N/m (range {st['force_range'][0]:.2f}-"
          f"{st['force_range'][1]:.2f}); rho g (h2^2 - h*^2)/2 = {st['force']:.3f} N/m")
    print(f"  first step's impulse {first:.4f} N s/m; potential flow, both faces "
          f"{2 * impulse_of_impact(st['h1'], st['u1'], rho):.4f} N s/m")
    dam = analyse(dam_run)
    ts = dam_run.timeseries
    k = int(np.argmax(ts["wall1_force_normal_N_per_m"] > 0))
    kp = int(np.nanargmax(ts["wall1_force_normal_N_per_m"]))
    ks = int(np.argmax(dam["swe_wall_force"]))
    kf = int(np.argmax(dam["swe_wall_force"] > 0))
    print(f"dam-break-wall: force from t = {ts['t'][k]:.3f} s (shallow water "
          f"{dam['times'][kf]:.2f} s), peak {ts['wall1_force_normal_N_per_m'][kp]:.2f} N/m at "
          f"{ts['t'][kp]:.3f} s (shallow water {dam['swe_wall_force'][ks]:.2f} N/m at "
          f"{dam['times'][ks]:.2f} s)")
    print(dam_break_table(dam, np.round(np.arange(0.45, 0.86, 0.1), 2)))
    if args.figure:
        figure(stream_run, st, dam_run, dam, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
