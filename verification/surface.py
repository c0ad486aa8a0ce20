"""Cell flags and free-surface boundary values of Griebel, Dornseifer & Neunhoeffer (1998).

A port (own code) of the logic of NaSt2D's MARK_CELLS and SET_UVP_SURFACE: a cell holding at
least one marker is fluid; a fluid cell with an empty neighbour (N, S, W, E) is a surface cell.
On the faces of a surface cell that border empty cells the velocity is set from continuity (one
empty side) or by the special rules of GDN for two or more empty sides; tangential velocities in
the adjacent empty cells follow from zero tangential stress; the surface-cell pressure is set
from zero normal stress, p = 2 nu_eff dw/dz etc. (GDN eq. 3.55 with 1/Re -> nu_eff of the cell).
Velocity faces between two empty cells are set to zero.  Strip (boundary) cells are never empty.
"""
from __future__ import annotations

import numpy as np

from .grid import Grid

__all__ = ["Flags", "flag_cells", "set_surface_velocities", "surface_pressures"]

N_, S_, W_, O_ = 1, 2, 4, 8     # empty neighbour to the north (j+1), south, west (i-1), east


class Flags:
    """Fluid/surface/empty classification of the cells (arrays of shape (nx+2, nz+2))."""

    def __init__(self, grid: Grid, fluid: np.ndarray):
        self.grid = grid
        fl = np.zeros(grid.shape, dtype=bool)
        fl[1:-1, 1:-1] = fluid[1:-1, 1:-1]
        if grid.periodic:
            grid.wrap(fl)
        self.fluid = fl
        empty = np.zeros(grid.shape, dtype=bool)
        empty[1:-1, 1:-1] = ~fl[1:-1, 1:-1]
        if grid.periodic:
            grid.wrap(empty)
        self.empty = empty
        bits = np.zeros(grid.shape, dtype=np.int8)
        c = (slice(1, -1), slice(1, -1))
        bits[c] += N_ * empty[1:-1, 2:] + S_ * empty[1:-1, :-2] \
            + W_ * empty[:-2, 1:-1] + O_ * empty[2:, 1:-1]
        bits[~fl] = 0
        self.bits = bits
        self.surface = fl & (bits > 0)
        self.inner = fl & (bits == 0)

    @property
    def n_fluid(self) -> int:
        return int(self.fluid[1:-1, 1:-1].sum())


def flag_cells(grid: Grid, xm: np.ndarray, zm: np.ndarray) -> Flags:
    """Flags from marker positions (m): cells holding >= 1 marker are fluid."""
    fluid = np.zeros(grid.shape, dtype=bool)
    i = np.clip((xm / grid.dx).astype(int) + 1, 1, grid.nx)
    j = np.clip((zm / grid.dz).astype(int) + 1, 1, grid.nz)
    fluid[i, j] = True
    return Flags(grid, fluid)


def set_surface_velocities(grid: Grid, flags: Flags, U, W, dt, gx, gz):
    """Velocities on surface-cell faces next to empty cells and in empty cells (in place)."""
    nx, nz, dx, dz = grid.nx, grid.nz, grid.dx, grid.dz
    E = flags.empty
    # faces between two empty cells
    U[1:nx, 1:nz + 1][E[1:nx, 1:nz + 1] & E[2:nx + 1, 1:nz + 1]] = 0.0
    W[1:nx + 1, 1:nz][E[1:nx + 1, 1:nz] & E[1:nx + 1, 2:nz + 1]] = 0.0
    a, b = dz / dx, dx / dz
    js, is_ = np.nonzero(flags.surface[1:-1, 1:-1].T)    # j-major loop order as in NaSt2D
    for j, i in zip(js + 1, is_ + 1):
        f = flags.bits[i, j]
        if f == N_:
            W[i, j] = W[i, j - 1] - a * (U[i, j] - U[i - 1, j])
            if E[i - 1, j + 1]:
                U[i - 1, j + 1] = U[i - 1, j] - a * (W[i, j] - W[i - 1, j])
        elif f == S_:
            W[i, j - 1] = W[i, j] + a * (U[i, j] - U[i - 1, j])
            if E[i - 1, j - 1]:
                U[i - 1, j - 1] = U[i - 1, j] + a * (W[i, j - 1] - W[i - 1, j - 1])
        elif f == O_:
            U[i, j] = U[i - 1, j] - b * (W[i, j] - W[i, j - 1])
            if E[i + 1, j - 1]:
                W[i + 1, j - 1] = W[i, j - 1] - b * (U[i, j] - U[i, j - 1])
        elif f == W_:
            U[i - 1, j] = U[i, j] + b * (W[i, j] - W[i, j - 1])
            if E[i - 1, j - 1]:
                W[i - 1, j - 1] = W[i, j - 1] + b * (U[i - 1, j] - U[i - 1, j - 1])
        elif f == N_ | O_:
            U[i, j] = U[i - 1, j]
            W[i, j] = W[i, j - 1]
            if E[i - 1, j + 1]:
                U[i - 1, j + 1] = U[i - 1, j] - a * (W[i, j] - W[i - 1, j])
            if E[i + 1, j + 1]:
                U[i, j + 1] = U[i, j]
                W[i + 1, j] = W[i, j]
            if E[i + 1, j - 1]:
                W[i + 1, j - 1] = W[i, j - 1] - b * (U[i, j] - U[i, j - 1])
        elif f == N_ | W_:
            U[i - 1, j] = U[i, j]
            W[i, j] = W[i, j - 1]
            if E[i - 1, j + 1]:
                U[i - 1, j + 1] = U[i - 1, j]
                W[i - 1, j] = W[i, j]
            if E[i - 1, j - 1]:
                W[i - 1, j - 1] = W[i, j - 1] + b * (U[i - 1, j] - U[i - 1, j - 1])
        elif f == S_ | W_:
            U[i - 1, j] = U[i, j]
            W[i, j - 1] = W[i, j]
            if E[i - 1, j - 1]:
                U[i - 1, j - 1] = U[i - 1, j]
                W[i - 1, j - 1] = W[i, j - 1]
        elif f == S_ | O_:
            U[i, j] = U[i - 1, j]
            W[i, j - 1] = W[i, j]
            if E[i - 1, j - 1]:
                U[i - 1, j - 1] = U[i - 1, j] + a * (W[i, j - 1] - W[i - 1, j - 1])
            if E[i + 1, j - 1]:
                U[i, j - 1] = U[i, j]
                W[i + 1, j - 1] = W[i, j - 1]
        elif f == W_ | O_:
            U[i, j] += dt * gx
            U[i - 1, j] += dt * gx
            if E[i - 1, j - 1]:
                W[i - 1, j - 1] = W[i, j - 1] + b * (U[i - 1, j] - U[i - 1, j - 1])
            if E[i + 1, j - 1]:
                W[i + 1, j - 1] = W[i, j - 1] - b * (U[i, j] - U[i, j - 1])
        elif f == N_ | S_:
            W[i, j] += dt * gz
            W[i, j - 1] += dt * gz
            if E[i - 1, j + 1]:
                U[i - 1, j + 1] = U[i - 1, j] - a * (W[i, j] - W[i - 1, j])
            if E[i - 1, j - 1]:
                U[i - 1, j - 1] = U[i - 1, j] + a * (W[i, j - 1] - W[i - 1, j - 1])
        elif f == N_ | W_ | O_:
            W[i, j] = W[i, j - 1] - a * (U[i, j] - U[i - 1, j])
            U[i, j] += dt * gx
            U[i - 1, j] += dt * gx
            if E[i - 1, j - 1]:
                W[i - 1, j - 1] = W[i, j - 1] + b * (U[i - 1, j] - U[i - 1, j - 1])
            if E[i + 1, j - 1]:
                W[i + 1, j - 1] = W[i, j - 1] - b * (U[i, j] - U[i, j - 1])
            if E[i - 1, j + 1]:
                W[i - 1, j] = W[i, j]
                U[i - 1, j + 1] = U[i - 1, j]
            if E[i + 1, j + 1]:
                W[i + 1, j] = W[i, j]
                U[i, j + 1] = U[i, j]
        elif f == N_ | S_ | W_:
            U[i - 1, j] = U[i, j] + b * (W[i, j] - W[i, j - 1])
            W[i, j] += dt * gz
            W[i, j - 1] += dt * gz
            if E[i - 1, j - 1]:
                W[i - 1, j - 1] = W[i, j - 1]
                U[i - 1, j - 1] = U[i - 1, j]
            if E[i - 1, j + 1]:
                W[i - 1, j] = W[i, j]
                U[i - 1, j + 1] = U[i - 1, j]
        elif f == S_ | W_ | O_:
            W[i, j - 1] = W[i, j] + a * (U[i, j] - U[i - 1, j])
            U[i, j] += dt * gx
            U[i - 1, j] += dt * gx
            if E[i - 1, j - 1]:
                U[i - 1, j - 1] = U[i - 1, j]
                W[i - 1, j - 1] = W[i, j - 1]
            if E[i + 1, j - 1]:
                U[i, j - 1] = U[i, j]
                W[i + 1, j - 1] = W[i, j - 1]
        elif f == N_ | S_ | O_:
            U[i, j] = U[i - 1, j] - b * (W[i, j] - W[i, j - 1])
            W[i, j] += dt * gz
            W[i, j - 1] += dt * gz          # NaSt2D has W[i-1, j] here, a slip (cf. N|S|W)
            if E[i - 1, j + 1]:
                U[i - 1, j + 1] = U[i - 1, j] - a * (W[i, j] - W[i - 1, j])
            if E[i - 1, j - 1]:
                U[i - 1, j - 1] = U[i - 1, j] + a * (W[i, j - 1] - W[i - 1, j - 1])
            if E[i + 1, j - 1]:
                U[i, j - 1] = U[i, j]
                W[i + 1, j - 1] = W[i, j - 1]
            if E[i + 1, j + 1]:
                U[i, j + 1] = U[i, j]
                W[i + 1, j] = W[i, j]
        elif f == N_ | S_ | W_ | O_:
            U[i, j] += dt * gx
            U[i - 1, j] += dt * gx
            W[i, j] += dt * gz
            W[i, j - 1] += dt * gz
            if E[i - 1, j + 1]:
                U[i - 1, j + 1] = U[i - 1, j]
                W[i - 1, j] = W[i, j]
            if E[i + 1, j + 1]:
                U[i, j + 1] = U[i, j]
                W[i + 1, j] = W[i, j]
            if E[i - 1, j - 1]:
                U[i - 1, j - 1] = U[i - 1, j]
                W[i - 1, j - 1] = W[i, j - 1]
            if E[i + 1, j - 1]:
                U[i, j - 1] = U[i, j]
                W[i + 1, j - 1] = W[i, j - 1]


def surface_pressures(grid: Grid, flags: Flags, U, W, P, nuC):
    """Pressure in surface cells from zero normal stress (in place); empty cells p = 0."""
    dx, dz = grid.dx, grid.dz
    P[flags.empty] = 0.0
    si, sj = np.nonzero(flags.surface[1:-1, 1:-1])
    for i, j in zip(si + 1, sj + 1):
        f, nu = flags.bits[i, j], nuC[i, j]
        if f in (N_, S_):
            P[i, j] = 2.0 * nu / dz * (W[i, j] - W[i, j - 1])
        elif f in (O_, W_):
            P[i, j] = 2.0 * nu / dx * (U[i, j] - U[i - 1, j])
        elif f == N_ | O_:
            P[i, j] = 0.5 * nu * ((U[i, j] + U[i - 1, j] - U[i, j - 1] - U[i - 1, j - 1]) / dz
                                  + (W[i, j] + W[i, j - 1] - W[i - 1, j] - W[i - 1, j - 1]) / dx)
        elif f == N_ | W_:
            P[i, j] = -0.5 * nu * ((U[i, j] + U[i - 1, j] - U[i, j - 1] - U[i - 1, j - 1]) / dz
                                   + (W[i + 1, j] + W[i + 1, j - 1] - W[i, j] - W[i, j - 1]) / dx)
        elif f == S_ | W_:
            P[i, j] = 0.5 * nu * ((U[i, j + 1] + U[i - 1, j + 1] - U[i, j] - U[i - 1, j]) / dz
                                  + (W[i + 1, j] + W[i + 1, j - 1] - W[i, j] - W[i, j - 1]) / dx)
        elif f == S_ | O_:
            P[i, j] = -0.5 * nu * ((U[i, j + 1] + U[i - 1, j + 1] - U[i, j] - U[i - 1, j]) / dz
                                   + (W[i, j] + W[i, j - 1] - W[i - 1, j] - W[i - 1, j - 1]) / dx)
        else:
            P[i, j] = 0.0
