"""The time loop of the FD reference: scheduled output, mass balance, run directory.

Writes into the run directory the same files as femchute (docs/outputs.md): case.toml,
summary.json (the schema of :func:`femchute.rundir.make_summary`, FD-specific information under
``details``), profiles.csv, stations.csv, timeseries.csv and (output.fields) fields.xdmf/.h5 on
the grid vertices (u, w, p averaged to the vertices, nu_eff at the corners, fluid mask per cell).
The scheme is that of docs/theory-fd.md.
"""
from __future__ import annotations

import collections
import time
from pathlib import Path

import numpy as np

from femchute.rundir import STATION_COLUMNS, make_summary, read_run
from femchute.loop import SimulationError
from femchute.scales import case_time_scale, time_scale
from femchute.run import run_loop
from femchute.writers import default_output_dir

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


class FDModel:
    """The FD solver as femchute's time loop and run-directory writers see it (the protocol
    of :mod:`femchute.writers`): one step, the output rows, the fields and the summary.

    Volumes are m² per unit width.  The timeseries has one row per output time (not per step
    as the FEM's): ``flux_out`` is the mean outflow flux since the previous row."""

    #: no timeseries.csv columns beyond those of docs/outputs.md
    extra_series_columns: tuple[str, ...] = ()

    def __init__(self, case, initial_profile=None):
        self.case = case
        self.s = FDSolver(case, initial_profile=initial_profile)
        self.inflow_volume = self.outflow_volume = self.last_out = self.last_t = 0.0
        self.dt_last, self.dts, self.pending = 0.0, [], 0.0
        self.volume = self.mass_error = 0.0          # of the last row
        self.timings = {"step": 0.0, "diagnostics": 0.0, "output": 0.0}
        self._profiles = None
        #: warnings for run.log (the FD reference has none; the writers read the FEM's)
        self.notes: collections.deque = collections.deque()

    @property
    def t(self) -> float:
        return self.s.t

    @property
    def steps(self) -> int:
        return self.s.steps

    def stable_dt(self) -> float:
        return self.s.stable_dt()

    def layer_flux(self) -> float:
        gr = self.s.grid
        return float(self.s.U[0, 1:gr.nz + 1].sum() * gr.dz)

    def advance(self, dt: float) -> None:
        """One solver step of dt, timed; the periodic flux of a layer is counted."""
        s = self.s
        t_step = time.perf_counter()
        s.step(dt)
        self.timings["step"] += time.perf_counter() - t_step
        self.dt_last = dt
        self.dts.append(dt)
        if s.layer:
            f = self.layer_flux() * dt
            self.inflow_volume += f
            self.outflow_volume += f

    def check_finite(self, _=None) -> None:
        """Stop when the solution is not finite (a loop callback)."""
        if not self.s.finite():
            raise SimulationError(f"non-finite values at t = {self.s.t:.6g} s, "
                                  f"step {self.s.steps}")

    # ------------------------------------------------------------------- outputs
    def _profile_columns(self) -> dict:
        """diagnostics.profiles of the current step (computed once per step)."""
        if self._profiles is None or self._profiles[0] != self.s.steps:
            self._profiles = (self.s.steps, diagnostics.profiles(self.s))
        return self._profiles[1]

    def output_rows(self) -> tuple[dict, dict]:
        """profiles.csv and stations.csv rows (every station, in order)."""
        rows = diagnostics.stations(self.s, self.case.stations,
                                    self.case.output.points_per_depth)
        cols = {c: np.concatenate([np.broadcast_to(np.asarray(r[c], dtype=float),
                                                   (np.size(r["z"]),)) for r in rows])
                for c in STATION_COLUMNS} if rows else {c: np.zeros(0) for c in STATION_COLUMNS}
        return self._profile_columns(), cols

    def _volumes(self):
        """(volume, flux_in, flux_out, mass_error) now; updates the in/outflow volumes."""
        s, gr = self.s, self.s.grid
        if s.layer:
            flux = self.layer_flux()
            return gr.length * gr.height, flux, flux, 0.0
        m = s.markers
        interval = s.t - self.last_t
        out_vol = m.n_out * m.area
        flux_out = (out_vol - self.last_out) / interval if interval > 0 else 0.0
        self.last_out = self.outflow_volume = out_vol
        self.inflow_volume = s.inflow.flux * s.t
        # markers carry the material; the inflow not yet emitted (at most one marker
        # spacing dx/k per inflow row) is counted as pending, so the balance closes
        self.pending = m.pending_volume
        mass_error = m.volume + m.pending_volume - (self.inflow_volume - self.outflow_volume)
        return m.volume, s.inflow.flux, flux_out, mass_error

    def series_row(self) -> dict:
        """The timeseries.csv row of an output time (moves the outflow bookkeeping on)."""
        s = self.s
        pr = self._profile_columns()
        volume, flux_in, flux_out, mass_error = self._volumes()
        self.last_t = s.t
        self.volume, self.mass_error = volume, mass_error
        xm = 0.5 * s.grid.length
        mid = lambda k: float(np.interp(xm, pr["x"], pr[k]))  # noqa: E731
        return dict(t=s.t, dt=self.dt_last, volume=volume, flux_in=flux_in, flux_out=flux_out,
                    inflow_volume=self.inflow_volume, outflow_volume=self.outflow_volume,
                    mass_error=mass_error, h_mid=mid("h"), u_mean_mid=mid("u_mean"),
                    u_base_mid=mid("u_base"), steps=s.steps)

    def output_mesh(self):
        return _vertex_mesh(self.s.grid)

    def fields(self):
        return _vertex_fields(self.s), {"fluid": self.s.flags.fluid[1:-1, 1:-1].ravel()}

    def describe(self) -> list[str]:
        gr = self.s.grid
        return [f"FD-MAC reference (docs/theory-fd.md), bed law {_bed_law(self.s)}",
                f"grid {gr.nx} x {gr.nz} cells, dt viscous bound {self.s.dt_viscous:.3e} s"]

    def summary(self, status: str, message: str, wall: float) -> dict:
        return _summary(self.case, self.s, status, message, self, wall)

    def state(self) -> dict:
        raise NotImplementedError("the FD reference writes no checkpoints")

    def load_state(self, state: dict) -> None:
        raise NotImplementedError("the FD reference cannot resume")

    def release_caches(self) -> None:
        """Nothing is cached across steps."""


def run_fd(case, out_dir=None, quiet=False, force=True, initial_profile=None) -> dict:
    """Run the FD-MAC reference on a case in femchute's time loop and write the run directory
    (outputs at t = k output.every and at the end, no checkpoints); returns the summary.  A
    failed run (blow-up, step below time.dt_min) returns the summary with status "failed".

    ``initial_profile`` (layer only, tests): u(z) at t = 0 instead of the uniform velocity.
    """
    from femchute.progress import Progress
    out = Path(out_dir) if out_dir else default_output_dir(case, "runs").with_name(
        f"{case.case.name}-fd")
    model = FDModel(case, initial_profile=initial_profile)
    try:
        summary = run_loop(model, out, guards=[model.check_finite],
                           progress=None if quiet else Progress(case), force=force,
                           series_every_step=False, checkpoints=False)
    except SimulationError:
        summary = read_run(out).summary
    if not quiet:
        print(f"{summary['status']}: {model.steps} steps, {summary['wall_time_s']:.1f} s "
              f"wall, dt viscous bound {model.s.dt_viscous:.3e} s -> {out}")
    return summary


def _bed_law(s) -> str:
    """The bed law as the FEM names it: "no-slip", "free-slip", "coulomb (paper)"."""
    return f"coulomb ({s.coulomb_model_used})" if s.law == "coulomb" else s.law


def _mass_balance(s, rec) -> dict:
    """The summary's mass balance (m²) in the names of the FEM's: error = initial + inflow −
    outflow − escaped − in_domain.  FD extras: ``pending`` (chute: the inflow not yet emitted
    as markers, part of ``error``) and ``residual`` (the timeseries.csv mass_error: in_domain +
    pending − (inflow − outflow), round-off)."""
    inflow, outflow, volume = rec.inflow_volume, rec.outflow_volume, rec.volume
    if s.layer:
        initial, error = volume, rec.mass_error
    else:
        initial, error = 0.0, inflow - outflow - volume
    mb = {"inflow": inflow, "outflow": outflow, "escaped": 0.0, "in_domain": volume,
          "initial": initial, "error": error,
          "relative_error": error / inflow if inflow > 0 else 0.0, "residual": rec.mass_error}
    if not s.layer:
        mb["pending"] = rec.pending
    return mb


def _summary(case, s, status, message, rec, wall) -> dict:
    """summary.json of an FD run (:func:`femchute.rundir.make_summary`; FD-only under details)."""
    gr = s.grid
    dts = np.array(rec.dts)
    requested = case.basal.coulomb_model if case.basal.law == "coulomb" else None
    details = dict(
        nx=gr.nx, nz=gr.nz, fluid_cells=s.flags.n_fluid,
        dt=dict(mean=float(dts.mean()) if len(dts) else None, viscous_bound=s.dt_viscous,
                dt_max=case.time.dt_max, cfl=case.time.cfl, nu_max=s.nu_max, safety=SAFETY,
                rule="min(dt_max, cfl min(dx/|u|max, dz/|w|max), "
                     "safety/(2 nu_max (1/dx^2+1/dz^2))), nu_max = nu + tau0 m"),
        scheme=dict(grid="staggered MAC with boundary strip", convection_gamma=GAMMA,
                    time="explicit Euler", pressure_solver="scipy.sparse.linalg.splu "
                    "(sparse direct; the paper uses SOR)",
                    coulomb_model_requested=requested,
                    coulomb_model_used=s.coulomb_model_used,
                    note=("coulomb_model = 'stick' is not implemented in the FD reference: "
                          "the paper's law (eqs. 19-28) is used") if requested == "stick"
                    else ""))
    cells = gr.nx * gr.nz
    own_scale = case_time_scale(case)[0]               # the case's own time scale (s)
    return make_summary(
        status=status, message=message, solver="fd-mac", scheme="staggered-mac",
        time_scheme="explicit-euler", linear_solver="superlu", version=__version__,
        case=case.case.name, kind=case.kind, bed_law=_bed_law(s), t_end=s.t,
        t_end_hat=s.t / time_scale(case.geometry.length, case.geometry.gravity),
        time_scale_s=own_scale, t_end_scaled=s.t / own_scale,
        steps=s.steps, solves=s.steps, dofs=3 * cells, active_dofs=3 * s.flags.n_fluid,
        cells=cells, dt_min=float(dts.min()) if len(dts) else None,
        dt_max=float(dts.max()) if len(dts) else None, wall_time_s=wall,
        timings_s=dict(rec.timings), mass_balance=_mass_balance(s, rec),
        details=details)
