"""``taylor-hood-p2p1``: Taylor–Hood P2–P1 on the structured triangulation of the grid.

``MeshTri.init_tensor`` cuts every quad cell e = i nz + j along its diagonal from (x_i, z_j)
to (x_{i+1}, z_{j+1}) into the triangles e (upper left) and e + nx nz (lower right).  Velocity
``ElementVector(ElementTriP2())``, pressure ``ElementTriP1()``.  The grid cells (not the
triangles) are what ``active_cells``, ``ncells``, ``cells_containing`` and ``quads`` refer to;
the P2 nodes lie on the Q2 node lattice (the node on a cell's diagonal is the cell centre), so
the lattice members of :class:`~femchute.discretisation.lattice.StructuredLattice` apply
unchanged.  Assembly is the generic scikit-fem one on subset bases of the triangles of the
active cells; a cut cell's fluid part is split between its two triangles
(:func:`femchute.cutcell.triangle_rules`, :mod:`~femchute.discretisation.cut_generic`).
"""
from __future__ import annotations

import numpy as np
from skfem import ElementTriP1, ElementTriP2, ElementVector, MeshTri

from ..cutcell import triangle_rules
from .base import register
from .lattice import StructuredLattice

__all__ = ["TaylorHoodP2P1"]

# Local lattice offsets (half-cell units) of the six P2 nodes of the two triangles of a cell:
# three vertices, then the midpoints of the edges (0, 1), (1, 2), (0, 2).  With local cell
# coordinates s (along x) and t (along z) in [0, 1]:
#   lower right (s ≥ t, mesh element e + nx nz): vertices (0,0), (1,0), (1,1),
#       λ = (1 − s, s − t, t);
#   upper left  (t > s, mesh element e):         vertices (0,0), (0,1), (1,1),
#       λ = (1 − t, t − s, s).
_EDGES = ((0, 1), (1, 2), (0, 2))


def _p2_offsets(vertices):
    v = np.array(vertices) * 2
    return np.array(list(v) + [(v[a] + v[b]) // 2 for a, b in _EDGES])


_OFF_LO, _OFF_UP = _p2_offsets([(0, 0), (1, 0), (1, 1)]), _p2_offsets([(0, 0), (0, 1), (1, 1)])
# dλ_k/ds, dλ_k/dt
_DL_LO = np.array([[-1.0, 0.0], [1.0, -1.0], [0.0, 1.0]])
_DL_UP = np.array([[0.0, -1.0], [-1.0, 1.0], [1.0, 0.0]])


@register
class TaylorHoodP2P1(StructuredLattice):
    """Taylor–Hood P2–P1 on the structured triangulation of the nx × nz grid (2 per cell)."""

    name = "taylor-hood-p2p1"
    expected_rates = {"velocity_L2": 3.0, "velocity_H1": 2.0, "pressure_L2": 2.0}
    intorder = 4

    def make_mesh(self, xs, zs):
        mesh = MeshTri.init_tensor(xs, zs)
        nt = (len(xs) - 1) * (len(zs) - 1)
        # check the layout assumed by the point locator: element e is the upper-left
        # triangle of quad cell e (vertices (i,j), (i,j+1), (i+1,j+1)), e + nt the lower right
        dx, dz = xs[1] - xs[0], zs[1] - zs[0]
        c = mesh.p[:, mesh.t].mean(axis=1)                  # (2, 2 nt) centroids
        e = np.arange(nt)
        i, j = e // (len(zs) - 1), e % (len(zs) - 1)
        assert np.allclose(c[0, :nt], xs[i] + dx / 3) and np.allclose(c[1, :nt], zs[j] + 2 * dz / 3)
        assert np.allclose(c[0, nt:], xs[i] + 2 * dx / 3) and np.allclose(c[1, nt:], zs[j] + dz / 3)
        return mesh

    def make_elements(self):
        return ElementVector(ElementTriP2()), ElementTriP1()

    elements_per_cell = 2

    def mesh_elements(self, cells):
        cells = np.asarray(cells, dtype=np.int64)
        return np.sort(np.concatenate([cells, cells + self.ncells]))

    def cut_groups(self, cut):
        """The cut cells' rule split along the diagonal (:func:`femchute.cutcell.triangle_rules`):
        the lower-right triangles (elements e + nx nz), then the upper-left (elements e)."""
        lower, upper = triangle_rules(cut.tau, self.dx, self.dz)
        if cut.scale is not None:                     # marker fractions (cutcell.fluid_region)
            lower, upper = [(s, t, w * cut.scale[:, None]) for s, t, w in (lower, upper)]
        return [(cut.cells + self.ncells, cut.cells, *lower), (cut.cells, cut.cells, *upper)]

    def cut_bed_elements(self, cells):
        """The bed edge of a cell belongs to its lower-right triangle."""
        return np.asarray(cells, dtype=np.int64) + self.ncells

    def _triangle(self, points):
        """Cell (i, j), barycentric λ (n, 3), dλ/d(s, t) (n, 3, 2), node offsets (n, 6, 2)."""
        i, j, s, t = self.locate(points)
        up = t > s
        lam = np.where(up[:, None], np.column_stack([1 - t, t - s, s]),
                       np.column_stack([1 - s, s - t, t]))
        dlam = np.where(up[:, None, None], _DL_UP[None], _DL_LO[None])
        off = np.where(up[:, None, None], _OFF_UP[None], _OFF_LO[None])
        return i, j, lam, dlam, off

    def _nodal(self, x, comp, i, j, off):
        nodes = self.velocity_nodes[2 * i[:, None] + off[..., 0], 2 * j[:, None] + off[..., 1]]
        return x[2 * nodes + comp]

    @staticmethod
    def _p2_basis(lam):
        a, b = zip(*_EDGES)
        return np.concatenate([lam * (2 * lam - 1), 4 * lam[:, a] * lam[:, b]], axis=1)

    def velocity_at(self, x, points) -> np.ndarray:
        """(n, 2) velocity at points (clamped to the nearest cell like the Q2–Q1 class)."""
        i, j, lam, _, off = self._triangle(points)
        phi = self._p2_basis(lam)
        return np.column_stack([np.sum(phi * self._nodal(x, c, i, j, off), axis=1)
                                for c in (0, 1)])

    def gradient_at(self, x, points) -> np.ndarray:
        """(n, 2, 2) velocity gradient, [:, a, b] = ∂u_a/∂x_b."""
        i, j, lam, dlam, off = self._triangle(points)
        a, b = zip(*_EDGES)
        dvert = (4 * lam - 1)[:, :, None] * dlam                                  # (n, 3, 2)
        dedge = 4 * (lam[:, b, None] * dlam[:, a] + lam[:, a, None] * dlam[:, b])
        dphi = np.concatenate([dvert, dedge], axis=1) / np.array([self.dx, self.dz])
        out = np.empty((len(i), 2, 2))
        for c in (0, 1):
            out[:, c, :] = np.einsum("nk,nkd->nd", self._nodal(x, c, i, j, off), dphi)
        return out

    def pressure_at(self, x, points) -> np.ndarray:
        """(n,) pressure, linear on each triangle."""
        i, j, lam, _, off = self._triangle(points)
        v = off[:, :3] // 2
        p = x[self.n_velocity:][self.pressure_nodes[i[:, None] + v[..., 0], j[:, None] + v[..., 1]]]
        return np.sum(lam * p, axis=1)
