"""Marker particles of the MAC method (paper Sec. 3.1, Fig. 2; NaSt2D particle logic).

Markers carry the material: each stands for the area a_m = (dx/k) dz_r (m^2 per unit width).
They move with the bilinearly interpolated staggered velocity (explicit Euler, as NaSt2D's
ADVANCE_PARTICLES), leave at x >= L (counted as outflow) and enter at x = 0 on n_r inflow rows
z_r = (r + 1/2) dz_r, dz_r = h_in/n_r, n_r = round(k h_in/dz): row r emits a marker each time its
travelled distance passes dx/k.  The row speeds are u_in(z_r) scaled so that the injected volume
rate is exactly U h_in.
"""
from __future__ import annotations

import numpy as np

from .grid import Grid

__all__ = ["Markers", "interp_u", "interp_w", "interp_p"]


def _bilinear(A, fi, fj, imax, jmax):
    i0 = np.clip(np.floor(fi).astype(int), 0, imax - 1)
    j0 = np.clip(np.floor(fj).astype(int), 0, jmax - 1)
    a = np.clip(fi - i0, 0.0, 1.0)
    b = np.clip(fj - j0, 0.0, 1.0)
    return ((1 - a) * (1 - b) * A[i0, j0] + a * (1 - b) * A[i0 + 1, j0]
            + (1 - a) * b * A[i0, j0 + 1] + a * b * A[i0 + 1, j0 + 1])


def interp_u(grid: Grid, U, x, z):
    """u at points (m/s); U[i, j] sits at (i dx, (j - 1/2) dz)."""
    return _bilinear(U, x / grid.dx, z / grid.dz + 0.5, grid.nx + 1, grid.nz + 1)


def interp_w(grid: Grid, W, x, z):
    """w at points (m/s); W[i, j] sits at ((i - 1/2) dx, j dz)."""
    return _bilinear(W, x / grid.dx + 0.5, z / grid.dz, grid.nx + 1, grid.nz + 1)


def interp_p(grid: Grid, P, x, z):
    """Cell-centred field at points; P[i, j] sits at ((i - 1/2) dx, (j - 1/2) dz)."""
    return _bilinear(P, x / grid.dx + 0.5, z / grid.dz + 0.5, grid.nx + 1, grid.nz + 1)


class Markers:
    """Marker positions, inflow injection and outflow bookkeeping (chute kind)."""

    def __init__(self, grid: Grid, k: int, inflow):
        self.grid, self.k = grid, k
        self.x = np.zeros(0)
        self.z = np.zeros(0)
        n_rows = max(1, int(round(k * inflow.h / grid.dz)))
        self.dz_r = inflow.h / n_rows
        self.z_rows = (np.arange(n_rows) + 0.5) * self.dz_r
        self.dx_m = grid.dx / k
        self.area = self.dx_m * self.dz_r
        speeds = inflow(self.z_rows)
        self.speeds = speeds * inflow.flux / (speeds.sum() * self.dz_r)
        self.travel = np.zeros(n_rows)
        self.n_out = 0

    @property
    def volume(self) -> float:
        """Material area in the domain (m^2 per unit width)."""
        return len(self.x) * self.area

    @property
    def pending_volume(self) -> float:
        """Inflow volume travelled past x = 0 but not yet emitted as markers (m^2)."""
        return float((self.travel * self.dz_r).sum())

    def advect(self, U, W, dt):
        """Explicit Euler step; markers at x >= L are removed (returns their count)."""
        g = self.grid
        u = interp_u(g, U, self.x, self.z)
        w = interp_w(g, W, self.x, self.z)
        self.x = self.x + dt * u
        self.z = np.clip(self.z + dt * w, 1e-9 * g.dz, g.height * (1 - 1e-12))
        self.x = np.maximum(self.x, 1e-9 * g.dx)
        keep = self.x < g.length
        out = int((~keep).sum())
        self.x, self.z = self.x[keep], self.z[keep]
        self.n_out += out
        return out

    def inject(self, dt):
        """Emit markers at the inlet for the distance travelled in dt."""
        self.travel += self.speeds * dt
        xs, zs = [], []
        while True:
            ready = self.travel >= self.dx_m
            if not ready.any():
                break
            self.travel[ready] -= self.dx_m
            xs.append(np.maximum(self.travel[ready], 1e-9 * self.grid.dx))
            zs.append(self.z_rows[ready])
        if xs:
            self.x = np.concatenate([self.x, *xs])
            self.z = np.concatenate([self.z, *zs])

    def column_volume(self):
        """Material area per cell column i = 1..nx (m^2): marker count times a_m."""
        i = np.clip((self.x / self.grid.dx).astype(int), 0, self.grid.nx - 1)
        return np.bincount(i, minlength=self.grid.nx) * self.area
