"""``q2-p1disc``: Q2 velocity with a discontinuous linear pressure span{1, x, z} per cell.

The pressure is :class:`~femchute.discretisation.elements.ElementQuadP1Disc` (three interior
dofs per cell: 1, t − ½, s − ½ in the local cell coordinates), which gives the classical inf-sup
stable Q2–P1disc pair.  The velocity, its evaluation at points and the lattice members are
those of :class:`~femchute.discretisation.lattice.Q2Lattice`; assembly is the generic
scikit-fem one on subset bases of the active cells.
"""
from __future__ import annotations

import numpy as np
from skfem import MeshQuad

from .base import register
from .elements import ElementQuadP1Disc
from .lattice import Q2Lattice

__all__ = ["Q2P1Disc"]


@register
class Q2P1Disc(Q2Lattice):
    """Q2 velocity with discontinuous linear pressure span{1, x, z} per cell (Q2–P1disc)."""

    name = "q2-p1disc"
    expected_rates = {"velocity_L2": 3.0, "velocity_H1": 2.0, "pressure_L2": 2.0}
    pressure_continuous = False
    intorder = 4

    def make_mesh(self, xs, zs):
        mesh = MeshQuad.init_tensor(xs, zs)
        # ElementQuadP1Disc's X0 runs along +z and X1 along +x (MeshQuad.init_tensor's
        # clockwise vertex order): checked here because pressure_at relies on it
        d1 = mesh.p[:, mesh.t[1]] - mesh.p[:, mesh.t[0]]
        d3 = mesh.p[:, mesh.t[3]] - mesh.p[:, mesh.t[0]]
        assert np.allclose(d1[0], 0) and (d1[1] > 0).all()
        assert np.allclose(d3[1], 0) and (d3[0] > 0).all()
        return mesh

    def make_pressure_element(self):
        return ElementQuadP1Disc()

    def setup_pressure(self):
        self._pdofs = self.pressure_basis.element_dofs            # (3, ncells): 1, t − ½, s − ½

    def periodic_map(self):
        rep = np.arange(self.n_dofs)                        # pressure: no shared dofs
        for comp in (0, 1):
            rep[2 * self.velocity_nodes[-1, :] + comp] = 2 * self.velocity_nodes[0, :] + comp
        return rep

    def pressure_at(self, x, points) -> np.ndarray:
        """(n,) pressure, linear in each cell (the value of the cell the point is in; points
        on a cell edge take the cell above/right, except at x = L, z = H)."""
        i, j, s, t = self.locate(points)
        c = x[self.n_velocity + self._pdofs[:, i * self.nz + j]]
        return c[0] + c[1] * (t - 0.5) + c[2] * (s - 0.5)

    def interpolate(self, velocity=None, pressure=None):
        """Velocity: nodal interpolant.  Pressure: the cell-wise L2 projection onto span{1, x,
        z} (exact for linear pressures), by 4 × 4 Gauss on each cell."""
        x = super().interpolate(velocity=velocity)
        if pressure is not None:
            gp, gw = np.polynomial.legendre.leggauss(4)
            gp, gw = 0.5 * (gp + 1), 0.5 * gw
            S, T = np.meshgrid(gp, gp, indexing="ij")
            W = np.outer(gw, gw)
            e = np.arange(self.ncells)
            i, j = e // self.nz, e % self.nz
            X = (i[:, None, None] + S[None]) * self.dx
            Z = (j[:, None, None] + T[None]) * self.dz
            P = np.broadcast_to(pressure(X, Z), X.shape)
            # the three basis functions are L2-orthogonal on the cell, norms² 1, 1/12, 1/12
            c0 = np.einsum("eab,ab->e", P, W)
            c1 = 12 * np.einsum("eab,ab->e", P, W * (T - 0.5))
            c2 = 12 * np.einsum("eab,ab->e", P, W * (S - 0.5))
            x[self.n_velocity + self._pdofs[0]] = c0
            x[self.n_velocity + self._pdofs[1]] = c1
            x[self.n_velocity + self._pdofs[2]] = c2
        return x
