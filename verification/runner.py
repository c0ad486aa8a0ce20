"""The time loop of the FD reference: scheduled output, mass balance, run directory.

Writes into the run directory (DESIGN.md §6, same files as femchute): case.toml, summary.json,
profiles.csv, stations.csv, timeseries.csv and (output.fields) fields.xdmf/.h5 on the grid
vertices (u, w, p averaged to the vertices, nu_eff at the corners, fluid mask per cell).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from femchute.cases import case_to_toml
from femchute.io import (PROFILE_COLUMNS, STATION_COLUMNS, TIMESERIES_COLUMNS, FieldWriter,
                         Table, atomic_write, prepare_run_directory, write_json)

from . import __version__, diagnostics
from .solver import GAMMA, SAFETY, FDSolver

__all__ = ["run_fd"]


def _vertex_mesh(grid):
    nx, nz = grid.nx, grid.nz
    X, Z = np.meshgrid(np.arange(nx + 1) * grid.dx, np.arange(nz + 1) * grid.dz, indexing="ij")
    pts = np.column_stack([X.ravel(), Z.ravel()])
    v = lambda i, j: i * (nz + 1) + j  # noqa: E731
    I, J = np.meshgrid(np.arange(nx), np.arange(nz), indexing="ij")
    I, J = I.ravel(), J.ravel()
    quads = np.column_stack([v(I, J), v(I + 1, J), v(I + 1, J + 1), v(I, J + 1)])
    return pts, quads


def _vertex_fields(s):
    nx, nz = s.grid.nx, s.grid.nz
    U, W, P = s.U, s.W, s.P
    u = 0.5 * (U[:nx + 1, :nz + 1] + U[:nx + 1, 1:nz + 2])
    w = 0.5 * (W[:nx + 1, :nz + 1] + W[1:nx + 2, :nz + 1])
    p = 0.25 * (P[:-1, :-1] + P[1:, :-1] + P[:-1, 1:] + P[1:, 1:])
    return dict(u=u.ravel(), w=w.ravel(), p=p.ravel(), nu_eff=s.nuN.ravel())


def run_fd(case, out_dir=None, quiet=False, force=True, initial_profile=None) -> dict:
    """Run the FD-MAC reference on a case and write the run directory; returns the summary.

    ``initial_profile`` (layer only, tests): u(z) at t = 0 instead of the uniform velocity.
    """
    out = prepare_run_directory(Path(out_dir or f"runs/{case.case.name}-fd"), force=force)
    atomic_write(out / "case.toml", case_to_toml(case))
    t0 = time.perf_counter()
    s = FDSolver(case, initial_profile=initial_profile)
    prof, stat, ts = Table(PROFILE_COLUMNS), Table(STATION_COLUMNS), Table(TIMESERIES_COLUMNS)
    fw = None
    if case.output.fields:
        pts, quads = _vertex_mesh(s.grid)
        fw = FieldWriter(out, pts, quads)
    t_end, every = case.time.end, case.output.every
    n_out = int(math.floor(t_end / every + 1e-9))
    out_times = [k * every for k in range(n_out + 1)]
    if t_end - out_times[-1] > 1e-9 * every:
        out_times.append(t_end)
    gr = s.grid
    state = dict(inflow_volume=0.0, outflow_volume=0.0, last_out=0.0, last_t=0.0,
                 dt=0.0, dts=[])

    def layer_flux():
        return float(s.U[0, 1:gr.nz + 1].sum() * gr.dz)

    def write(final=False):
        pr = diagnostics.profiles(s)
        prof.add(**pr)
        for row in diagnostics.stations(s, case.stations, case.output.points_per_depth):
            stat.add(**row)
        interval = s.t - state["last_t"]
        if s.layer:
            volume = gr.length * gr.height
            flux_in = flux_out = layer_flux()
            mass_error = 0.0
        else:
            m = s.markers
            volume = m.volume
            flux_in = s.inflow.flux
            out_vol = m.n_out * m.area
            flux_out = (out_vol - state["last_out"]) / interval if interval > 0 else 0.0
            state["last_out"] = out_vol
            state["outflow_volume"] = out_vol
            state["inflow_volume"] = s.inflow.flux * s.t
            # markers carry the material; the inflow not yet emitted (at most one marker
            # spacing dx/k per inflow row) is counted as pending, so the balance closes
            mass_error = volume + m.pending_volume - (state["inflow_volume"]
                                                      - state["outflow_volume"])
        state["last_t"] = s.t
        xm = 0.5 * gr.length
        mid = lambda k: float(np.interp(xm, pr["x"], pr[k]))  # noqa: E731
        ts.add(t=s.t, dt=state["dt"], volume=volume, flux_in=flux_in, flux_out=flux_out,
               inflow_volume=state["inflow_volume"], outflow_volume=state["outflow_volume"],
               mass_error=mass_error, h_mid=mid("h"), u_mean_mid=mid("u_mean"),
               u_base_mid=mid("u_base"), steps=s.steps)
        prof.write(out / "profiles.csv")
        stat.write(out / "stations.csv")
        ts.write(out / "timeseries.csv")
        if fw is not None:
            fw.write(s.t, _vertex_fields(s), {"fluid": s.flags.fluid[1:-1, 1:-1].ravel()})
        return volume, mass_error

    status, message = "finished", ""
    volume, mass_error = write()
    try:
        for t_next in out_times[1:]:
            while s.t < t_next - 1e-12 * max(1.0, t_next):
                dt = min(s.stable_dt(), t_next - s.t)
                if dt < case.time.dt_min and t_next - s.t > case.time.dt_min:
                    raise FloatingPointError(f"dt = {dt:.3e} s below time.dt_min")
                s.step(dt)
                state["dt"] = dt
                state["dts"].append(dt)
                if s.layer:
                    f = layer_flux() * dt
                    state["inflow_volume"] += f
                    state["outflow_volume"] += f
                if not s.finite():
                    raise FloatingPointError(f"non-finite values at t = {s.t:.6g} s")
            volume, mass_error = write()
            if not quiet:
                print(f"t = {s.t:.5f} s  steps = {s.steps}  dt = {s.stable_dt():.3e} s  "
                      f"volume = {volume:.5g} m^2  mass error = {mass_error:.2e} m^2",
                      flush=True)
    except FloatingPointError as exc:
        status, message = "failed", str(exc)
    finally:
        if fw is not None:
            fw.close()
    dts = np.array(state["dts"]) if state["dts"] else np.zeros(1)
    requested = case.basal.coulomb_model if case.basal.law == "coulomb" else None
    summary = dict(
        status=status, message=message, solver="fd-mac", version=__version__,
        case=case.case.name, kind=case.kind, t_end=s.t, steps=s.steps,
        cells=gr.nx * gr.nz, nx=gr.nx, nz=gr.nz, fluid_cells=s.flags.n_fluid,
        wall_time_s=time.perf_counter() - t0,
        dt=dict(min=float(dts.min()), max=float(dts.max()), mean=float(dts.mean()),
                viscous_bound=s.dt_viscous, dt_max=case.time.dt_max, cfl=case.time.cfl,
                nu_max=s.nu_max, safety=SAFETY,
                rule="min(dt_max, cfl min(dx/|u|max, dz/|w|max), "
                     "safety/(2 nu_max (1/dx^2+1/dz^2))), nu_max = nu + tau0 m"),
        mass_balance=dict(volume=volume, inflow_volume=state["inflow_volume"],
                          outflow_volume=state["outflow_volume"], mass_error=mass_error),
        scheme=dict(grid="staggered MAC with boundary strip", convection_gamma=GAMMA,
                    time="explicit Euler", pressure_solver="scipy.sparse.linalg.splu "
                    "(sparse direct; the paper uses SOR)",
                    bed_law=case.basal.law, coulomb_model_requested=requested,
                    coulomb_model_used=s.coulomb_model_used,
                    note=("coulomb_model = 'stick' is not implemented in the FD reference: "
                          "the paper's law (eqs. 19-28) is used") if requested == "stick"
                    else ""),
    )
    write_json(out / "summary.json", summary)
    if not quiet:
        print(f"{status}: {s.steps} steps, {summary['wall_time_s']:.1f} s wall, "
              f"dt viscous bound {s.dt_viscous:.3e} s -> {out}")
    return summary
