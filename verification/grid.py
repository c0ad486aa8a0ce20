"""Staggered MAC grid with boundary strip (paper Sec. 3.1, Figs. 1-2; NaSt2D layout).

Cells C_ij, i = 0..nx+1, j = 0..nz+1; i = 0, nx+1, j = 0, nz+1 is the boundary strip.
All arrays have shape (nx+2, nz+2) and share one index convention:

* ``P[i, j]`` at the cell centre ((i - 1/2) dx, (j - 1/2) dz)     (kinematic pressure, m^2/s^2)
* ``U[i, j]`` at the right edge   (i dx,        (j - 1/2) dz)     (down-slope velocity, m/s)
* ``W[i, j]`` at the top edge     ((i - 1/2) dx, j dz)            (bed-normal velocity, m/s)

Corner quantities (shear rate, nu_eff at corners) have shape (nx+1, nz+1), index [i, j] at
(i dx, j dz), i = 0..nx, j = 0..nz.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Grid", "nu_eff"]


@dataclass(frozen=True)
class Grid:
    """A uniform staggered grid of [0, length] x [0, height] with nx x nz cells."""
    nx: int
    nz: int
    length: float
    height: float
    periodic: bool = False    # x-periodic (layer kind); else inflow at x = 0, outflow at x = L

    @property
    def dx(self) -> float:
        return self.length / self.nx

    @property
    def dz(self) -> float:
        return self.height / self.nz

    @property
    def shape(self) -> tuple[int, int]:
        return (self.nx + 2, self.nz + 2)

    def zeros(self) -> np.ndarray:
        return np.zeros(self.shape)

    @property
    def x_centres(self) -> np.ndarray:
        """x of the cell-column centres i = 1..nx (m)."""
        return (np.arange(1, self.nx + 1) - 0.5) * self.dx

    @property
    def z_centres(self) -> np.ndarray:
        """z of the cell-row centres j = 1..nz (m)."""
        return (np.arange(1, self.nz + 1) - 0.5) * self.dz

    def wrap(self, a: np.ndarray) -> None:
        """x-periodic ghost columns in place: a[0] = a[nx], a[nx+1] = a[1] (layer kind)."""
        a[0] = a[self.nx]
        a[self.nx + 1] = a[1]


def nu_eff(rate: np.ndarray, nu: float, tau0: float, m: float) -> np.ndarray:
    """Effective viscosity of eq. (4), m^2/s: nu + tau0/|D| (1 - exp(-m |D|)).

    ``rate`` is |D| = sqrt(2 tr D^2) (1/s).  The limit |D| -> 0 is nu + tau0 m; below
    m |D| = 1e-8 the series 1 - x/2 is used (relative error < 1e-16).
    """
    x = m * np.asarray(rate, dtype=float)
    small = x < 1e-8
    phi = np.where(small, 1.0 - 0.5 * x, -np.expm1(-x) / np.where(small, 1.0, x))
    return nu + tau0 * m * phi
