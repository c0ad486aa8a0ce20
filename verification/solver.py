"""One explicit MAC time step of the paper's scheme (Sec. 3) and the stable time step.

Per step (NaSt2D order): flag cells from markers (chute), wall and bed values, free-surface
values, nu_eff (eq. 4), predictors F, G (eqs. 5-6), the pressure from (18) (no-slip,
free-slip) or from (28) with the bed ghosts of (24) (Coulomb), the velocity update (7)-(8),
boundary values again, markers advected and injected.

Layer kind: x-periodic, all nz rows fluid, flat traction-free top at the face z = h (see
:mod:`.boundary`); the chute kind: inflow, gate, outflow, markers and GDN surface cells.
"""
from __future__ import annotations

import math

import numpy as np

from . import boundary, momentum, pressure, surface
from .grid import Grid
from .markers import Markers

__all__ = ["FDSolver", "SAFETY", "GAMMA"]

#: fraction of the explicit viscous bound 1/(2 nu_max (1/dx^2 + 1/dz^2)); the stress operator
#: div(2 nu D(u)) is bounded by twice nu Laplacian (2|D|^2 <= 2|grad u|^2), hence 1/2.
SAFETY = 0.5
#: donor-cell weight of the convective terms (NaSt2D's gamma)
GAMMA = 0.5


def check_supported(case) -> None:
    """The FD reference is the paper's scheme: a Bingham material on a no-slip, free-slip or
    Coulomb bed, kinds chute and layer, on a uniform grid; anything else is a one-line
    CaseError."""
    from femchute.cases import CaseError
    rheology = getattr(case.material, "rheology", "bingham") or "bingham"
    if rheology != "bingham":
        raise CaseError(f"material.rheology = {rheology!r}: the FD reference implements the "
                        "paper's Bingham material only")
    if case.basal.law not in ("no-slip", "free-slip", "coulomb"):
        raise CaseError(f"basal.law = {case.basal.law!r}: the FD reference implements "
                        "'no-slip', 'free-slip' and 'coulomb' only")
    if case.kind not in ("chute", "layer"):
        raise CaseError(f"case.kind = {case.kind!r}: the FD reference runs 'chute' and "
                        "'layer' cases only")
    if getattr(case, "walls", None) is not None:
        raise CaseError("[walls]: the FD reference has no walls across the flow (femchute "
                        "runs them)")
    inflow = getattr(case, "inflow", None)
    if inflow is not None and getattr(inflow, "duration", None) is not None:
        raise CaseError("inflow.duration: the FD reference's silo feeds to time.end (femchute "
                        "runs a finite silo)")
    from femchute.grading import is_graded
    if is_graded(case):
        raise CaseError("mesh.x_breaks/x_ratios/z_breaks/z_ratios: the FD reference runs on "
                        "a uniform staggered grid only (its stencils, eq. (20)'s half-cell "
                        "bed pressure and the marker cell logic assume equal spacing)")


class FDSolver:
    """State and time step of the FD-MAC reference for one :class:`femchute.cases.Case`."""

    def __init__(self, case, initial_profile=None):
        self.case = case
        g, mat, bas = case.geometry, case.material, case.basal
        check_supported(case)
        self.layer = case.kind == "layer"
        self.grid = Grid(case.mesh.nx, case.mesh.nz, g.length, g.height, periodic=self.layer)
        zeta = math.radians(g.inclination_deg)
        self.gx, self.gz = g.gravity * math.sin(zeta), -g.gravity * math.cos(zeta)
        self.g_cos = g.gravity * math.cos(zeta)
        self.nu, self.tau0, self.m = mat.viscosity, mat.yield_stress, mat.regularisation
        self.nu_max = self.nu + self.tau0 * self.m
        self.law = bas.law
        self.tan_delta = math.tan(math.radians(bas.friction_angle_deg or 0.0))
        self.coulomb_model_used = "paper" if self.law == "coulomb" else None
        gr = self.grid
        self.U, self.W, self.P = gr.zeros(), gr.zeros(), gr.zeros()
        self.t, self.steps = 0.0, 0
        self.coulomb_ghost = None
        self.last_coulomb = None
        self._poisson_cache: dict = {}
        if self.layer:
            u0 = case.initial.velocity
            self.U[:, :] = u0 if initial_profile is None else initial_profile(
                np.r_[-0.5, np.arange(gr.nz) + 0.5, gr.nz + 0.5] * gr.dz)[None, :]
            self.markers = None
            self.inflow = None
            self.inflow_faces = None
            fluid = np.zeros(gr.shape, dtype=bool)
            fluid[1:-1, 1:-1] = True
            self.flags = surface.Flags(gr, fluid)
        else:
            inf = case.inflow
            self.inflow = boundary.InflowProfile(inf.height, inf.mean_velocity, inf.profile,
                                                 inf.alpha, inf.beta)
            self.inflow_faces = self.inflow.face_averages(gr.dz, gr.nz)
            self.markers = Markers(gr, case.mesh.markers_per_cell, self.inflow)
            self.flags = surface.flag_cells(gr, self.markers.x, self.markers.z)
        self.nuC, self.nuN, self.S = momentum.viscosities(gr, self.U, self.W, self.nu,
                                                          self.tau0, self.m)
        self.apply_boundary()

    # ------------------------------------------------------------------ time step size
    @property
    def dt_viscous(self) -> float:
        """SAFETY / (2 nu_max (1/dx^2 + 1/dz^2)), nu_max = nu + tau0 m (s)."""
        g = self.grid
        return SAFETY / (2 * self.nu_max * (1 / g.dx**2 + 1 / g.dz**2))

    def stable_dt(self) -> float:
        """min(dt_max, cfl min(dx/|u|max, dz/|w|max), dt_viscous) (s)."""
        g, c = self.grid, self.case.time
        dt = min(c.dt_max, self.dt_viscous)
        umax, wmax = np.abs(self.U).max(), np.abs(self.W).max()
        if umax > 0:
            dt = min(dt, c.cfl * g.dx / umax)
        if wmax > 0:
            dt = min(dt, c.cfl * g.dz / wmax)
        return dt

    # ------------------------------------------------------------------ boundary values
    def apply_boundary(self, dt=0.0):
        """Wall, bed and (chute) free-surface values for the current flags."""
        gr = self.grid
        boundary.set_walls(gr, self.U, self.W, self.law, self.inflow_faces, self.coulomb_ghost)
        if not self.layer:
            surface.set_surface_velocities(gr, self.flags, self.U, self.W, dt, self.gx, self.gz)
            boundary.set_walls(gr, self.U, self.W, self.law, self.inflow_faces,
                               self.coulomb_ghost)

    def _poisson(self):
        key = (self.flags.inner.tobytes(), self.layer)
        ps = self._poisson_cache.get(key)
        if ps is None:
            if len(self._poisson_cache) > 64:
                self._poisson_cache.clear()
            ps = pressure.PoissonSystem(self.grid, self.flags, free_top=self.layer)
            self._poisson_cache[key] = ps
        return ps

    def masks(self):
        """Which u- and w-points (i, j = 1..nx, 1..nz) the momentum equations update."""
        gr, fl = self.grid, self.flags.fluid
        nx, nz = gr.nx, gr.nz
        um = fl[1:nx + 1, 1:nz + 1] & fl[2:nx + 2, 1:nz + 1]
        wm = fl[1:nx + 1, 1:nz + 1] & fl[1:nx + 1, 2:nz + 2]
        if self.layer:
            wm[:, -1] = True                      # the free top face is a momentum point
        return um, wm

    # ------------------------------------------------------------------ one step
    def step(self, dt):
        """Advance by dt (s)."""
        gr = self.grid
        nx, nz = gr.nx, gr.nz
        if not self.layer:
            self.flags = surface.flag_cells(gr, self.markers.x, self.markers.z)
        self.apply_boundary(dt)
        self.nuC, self.nuN, self.S = momentum.viscosities(gr, self.U, self.W, self.nu,
                                                          self.tau0, self.m)
        um, wm = self.masks()
        F, G, f1 = momentum.predictor(gr, self.U, self.W, self.nuC, self.nuN, self.S, dt,
                                      GAMMA, self.gx, self.gz, um, wm)
        if self.layer:
            gr.wrap(F)
            gr.wrap(G)
        P = self.P
        p_top = None
        if self.layer:
            p_top = boundary.layer_top_pressure(gr, self.W, self.nuC)
        else:
            surface.surface_pressures(gr, self.flags, self.U, self.W, P, self.nuC)
        ps = self._poisson()
        if self.law == "coulomb":
            cs = pressure.coulomb_system(gr, ps, self.U, P, F, G, f1, self.nuN[:, 0],
                                         self.tan_delta, dt, p_top)
            p, ub = cs.solve()
            pts = cs.points
            F[pts, 1] += f1[pts - 1] * (ub - self.U[pts, 0])       # eq. (25)
            self.U[pts, 0] = ub
            ghost = np.full(nx + 1, np.nan)
            ghost[pts] = ub
            self.coulomb_ghost = ghost
            self.last_coulomb = cs
            if self.layer:
                gr.wrap(F)
        elif ps.n:
            p = ps.solve(ps.rhs(F, G, dt, P, p_top))
        else:
            p = np.zeros(0)
        ps.scatter(P, p)
        P[:, 0] = P[:, 1]                          # Neumann strip values (for output only)
        if self.layer:
            P[1:nx + 1, nz + 1] = 2 * p_top - P[1:nx + 1, nz]
            gr.wrap(P)
        else:
            P[0, :] = P[1, :]
            P[nx + 1, :] = P[nx, :]
            P[:, nz + 1] = P[:, nz]
        # velocity update, eqs. (7)-(8)
        I, J = slice(1, nx + 1), slice(1, nz + 1)
        self.U[I, J] = np.where(um, F[I, J] - dt / gr.dx * (P[2:nx + 2, J] - P[I, J]),
                                self.U[I, J])
        self.W[I, J] = np.where(wm, G[I, J] - dt / gr.dz * (P[I, 2:nz + 2] - P[I, J]),
                                self.W[I, J])
        self.apply_boundary(dt=0.0)
        if self.law == "coulomb":
            self.refresh_bed_ghosts()
        if not self.layer:
            self.markers.advect(self.U, self.W, dt)
            self.markers.inject(dt)
        self.t += dt
        self.steps += 1

    def refresh_bed_ghosts(self):
        """Re-solve (23) for the bed ghosts with the current u and p (after the update)."""
        gr = self.grid
        pts, ub, _, _ = pressure.bed_ghosts(gr, self.flags, self.U, self.P, self.nuN[:, 0],
                                            self.tan_delta)
        ghost = np.full(gr.nx + 1, np.nan)
        ghost[pts] = ub
        self.coulomb_ghost = ghost
        boundary.set_walls(gr, self.U, self.W, self.law, self.inflow_faces, ghost)

    # ------------------------------------------------------------------ helpers
    def finite(self) -> bool:
        return bool(np.isfinite(self.U).all() and np.isfinite(self.W).all()
                    and np.isfinite(self.P).all())
