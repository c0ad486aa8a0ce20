"""Boundary values in the boundary strip (paper Sec. 3.2; NaSt2D SETBCOND/SETSPECBCOND).

Chute (Fig. 4): inflow x = 0, 0 <= z <= h_in: u = u_in(z), w = 0 (each inflow face carries the
exact face average of u_in, so the discrete inflow flux equals U h_in); gate wall above: no-slip;
outflow x = L: zero gradient (u_{nx,j} = u_{nx-1,j}, w_{nx+1,j} = w_{nx,j}, with a Neumann
pressure, the NaSt2D outflow); domain lid z = H: no-slip wall (never reached by the flow).

Layer: x-periodic; the flat top z = h is a free surface at a cell face: zero tangential stress
u_{i,nz+1} = u_{i,nz} - dz/dx (w_{i+1,nz} - w_{i,nz}), ghost w by continuity, and the pressure
ghost p_{i,nz+1} = 2 p_s - p_{i,nz} with p_s = 2 nu_eff dw/dz (zero normal stress at z = h).

Bed z = 0: w = 0 and, for the tangential velocity, no-slip u_{i,0} = -u_{i,1}, free-slip
u_{i,0} = u_{i,1}, or the Coulomb ghost values of eq. (23) (set by :mod:`.pressure`).
"""
from __future__ import annotations

import math

import numpy as np

from .grid import Grid

__all__ = ["InflowProfile", "set_walls", "layer_top_pressure"]


class InflowProfile:
    """u_in(z) = kappa (alpha - exp(beta z)) for 0 <= z <= h (or uniform), m/s.

    kappa = U h / (alpha h - (exp(beta h) - 1)/beta) makes the mean over [0, h] equal U.
    """

    def __init__(self, height, mean_velocity, profile="exponential", alpha=1000.0, beta=45.9):
        self.h, self.U, self.profile = height, mean_velocity, profile
        self.alpha, self.beta = alpha, beta
        if profile == "exponential":
            self.kappa = mean_velocity * height / (alpha * height
                                                   - math.expm1(beta * height) / beta)

    def __call__(self, z):
        z = np.asarray(z, dtype=float)
        if self.profile == "uniform":
            u = np.full_like(z, self.U)
        else:
            u = self.kappa * (self.alpha - np.exp(self.beta * z))
        return np.where((z >= 0) & (z <= self.h), u, 0.0)

    def primitive(self, z):
        """int_0^min(z, h) u_in dz' (m^2/s)."""
        z = np.clip(np.asarray(z, dtype=float), 0.0, self.h)
        if self.profile == "uniform":
            return self.U * z
        return self.kappa * (self.alpha * z - np.expm1(self.beta * z) / self.beta)

    def face_averages(self, dz, nz):
        """Mean of u_in over each inflow face [(j-1) dz, j dz], j = 1..nz (m/s)."""
        edges = np.arange(nz + 1) * dz
        return np.diff(self.primitive(edges)) / dz

    @property
    def flux(self) -> float:
        """Inflow volume flux per unit width, U h (m^2/s)."""
        return self.U * self.h


def set_walls(grid: Grid, U, W, bed_law, inflow_faces=None, coulomb_ghost=None):
    """Set the strip velocities in place for the bed law ('no-slip', 'free-slip', 'coulomb').

    ``inflow_faces`` (chute): u on the faces x = 0, j = 1..nz.  ``coulomb_ghost`` (shape (nx+1,)
    for u-points i = 0..nx, NaN where not a Coulomb cell): bed ghost values from eq. (24);
    elsewhere the Coulomb bed uses the free-slip ghost.
    """
    nx, nz = grid.nx, grid.nz
    if grid.periodic:
        grid.wrap(U)
        grid.wrap(W)
        _layer_top(grid, U, W)
    else:
        U[0, 1:-1] = inflow_faces
        W[0, :] = -W[1, :]                       # w = 0 on x = 0 (inlet and gate)
        U[nx, 1:-1] = U[nx - 1, 1:-1]            # outflow: zero gradient
        W[nx + 1, :] = W[nx, :]
        U[nx + 1, :] = U[nx, :]
        W[:, nz] = 0.0                           # lid: no-slip
        U[:, nz + 1] = -U[:, nz]
    W[:, 0] = 0.0
    if bed_law == "no-slip":
        U[:, 0] = -U[:, 1]
    else:
        U[:, 0] = U[:, 1]
        if bed_law == "coulomb" and coulomb_ghost is not None:
            ok = np.isfinite(coulomb_ghost)
            U[:nx + 1, 0][ok] = coulomb_ghost[ok]
    if not grid.periodic:
        U[nx, 0] = U[nx - 1, 0]                  # outflow: zero gradient of the bed value
        U[nx + 1, 0] = U[nx, 0]
    if grid.periodic:
        grid.wrap(U)
        grid.wrap(W)


def _layer_top(grid: Grid, U, W):
    """Free top face of a layer: zero tangential stress and continuity in the ghost row."""
    nx, nz, dx, dz = grid.nx, grid.nz, grid.dx, grid.dz
    U[1:nx + 1, nz + 1] = U[1:nx + 1, nz] - dz / dx * (W[2:nx + 2, nz] - W[1:nx + 1, nz])
    grid.wrap(U)
    W[1:nx + 1, nz + 1] = W[1:nx + 1, nz] - dz / dx * (U[1:nx + 1, nz + 1] - U[0:nx, nz + 1])
    grid.wrap(W)


def layer_top_pressure(grid: Grid, W, nuC):
    """Surface pressure p_s = 2 nu_eff dw/dz at z = h (kinematic, m^2/s^2), shape (nx,)."""
    nx, nz, dz = grid.nx, grid.nz, grid.dz
    return 2.0 * nuC[1:nx + 1, nz] * (W[1:nx + 1, nz] - W[1:nx + 1, nz - 1]) / dz
