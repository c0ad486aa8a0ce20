"""Further element pairs behind the protocol of :mod:`femchute.discretisation`.

* ``taylor-hood-p2p1``: Taylor–Hood P2–P1 on the structured triangulation of the nx × nz grid
  (``MeshTri.init_tensor``: every quad cell e = i nz + j is cut along its diagonal from
  (x_i, z_j) to (x_{i+1}, z_{j+1}) into the triangles e (upper left) and e + nx nz (lower
  right)).  Velocity ``ElementVector(ElementTriP2())``, pressure ``ElementTriP1()``.
* ``q2-p1disc``: Q2 velocity with a discontinuous *linear* pressure, span{1, x, z} per cell
  (:class:`ElementQuadP1Disc`, three interior dofs).  scikit-fem's ``ElementQuadDG(
  ElementQuadP(1))`` (= ``ElementQuad1DG``) is a discontinuous *bilinear* pressure (4 dofs per
  cell, Q2–Q1disc), which is not the classical inf-sup stable Q2–P1disc pair, so the P1 space is
  written here (a dozen lines).

Both pairs keep the overlay-grid conventions of the Q2–Q1 class: ``active_cells``, ``ncells``,
``cells_containing`` and the output ``quads`` refer to the nx × nz quad cells; the velocity
nodes of both pairs lie on the same (2 nx + 1) × (2 nz + 1) lattice as the Q2 nodes (the P2
node on a cell's diagonal is the cell centre), so the lattice-based members (``extend_velocity``,
``representative``, ``interpolate``, ``velocity_dofs_where``) are inherited unchanged.  Points
are located by arithmetic on the structured grid (never ``basis.probes``).  Assembly is
scikit-fem's generic ``asm`` on subset bases of the active cells (``assemble`` =
``assemble_generic`` of the Q2–Q1 class, which these classes reuse by mapping quad cells to
mesh elements in ``_bases``).
"""
from __future__ import annotations

import numpy as np
from skfem import (Basis, ElementQuad2, ElementTriP1, ElementTriP2, ElementVector, MeshQuad,
                   MeshTri)
from skfem.element.element_h1 import ElementH1
from skfem.refdom import RefQuad

from .discretisation import StepSystem, TaylorHoodQ2Q1, register

__all__ = ["ElementQuadP1Disc", "LatticePair", "TaylorHoodP2P1", "Q2P1Disc"]


class ElementQuadP1Disc(ElementH1):
    """Discontinuous linear element on quadrilaterals: 1, X0 − ½, X1 − ½ (reference coords).

    All three dofs are interior (no inter-element continuity).  On rectangles (affine map) the
    reference linears are the physical linears span{1, x, z}: the pressure of Q2–P1disc."""

    interior_dofs = 3
    maxdeg = 1
    dofnames = ["u", "u_X0", "u_X1"]
    doflocs = np.array([[0.5, 0.5], [0.5, 0.5], [0.5, 0.5]])
    refdom = RefQuad

    def lbasis(self, X, i):
        one, zero = np.ones(X.shape[1:]), np.zeros(X.shape[1:])
        if i == 0:
            return one, np.array([zero, zero])
        if i == 1:
            return X[0] - 0.5, np.array([one, zero])
        if i == 2:
            return X[1] - 0.5, np.array([zero, one])
        self._index_error()


class LatticePair(TaylorHoodQ2Q1):
    """Shared base of pairs whose velocity nodes lie on the Q2 node lattice of the grid.

    Subclasses give ``_make_mesh`` and ``_make_elements``, and evaluate their fields at points
    (``velocity_at``, ``gradient_at``, ``pressure_at``).  ``_mesh_elements(cells)`` maps quad
    cells of the overlay grid to elements of ``mesh`` (identity for quad meshes).  Not
    registered itself."""

    name = "lattice-pair (abstract)"
    intorder = 4

    def __init__(self, length: float, height: float, nx: int, nz: int,
                 periodic_x: bool = False):
        self.length, self.height, self.nx, self.nz = float(length), float(height), nx, nz
        self.dx, self.dz = self.length / nx, self.height / nz
        xs, zs = np.linspace(0.0, length, nx + 1), np.linspace(0.0, height, nz + 1)
        self.mesh = self._make_mesh(xs, zs)
        self._grid = MeshQuad.init_tensor(xs, zs)          # the overlay/output grid
        self.velocity_element, self.pressure_element = self._make_elements()
        self._full_u = Basis(self.mesh, self.velocity_element, intorder=self.intorder)
        self._full_p = self._full_u.with_element(self.pressure_element)
        self.n_velocity = self._full_u.N
        self.n_pressure = self._full_p.N
        self.n_dofs = self.n_velocity + self.n_pressure
        self.ncells = nx * nz                               # quad cells, not mesh elements

        loc = self._full_u.doflocs
        assert np.allclose(loc[:, ::2], loc[:, 1::2])       # components interleave
        loc = loc[:, ::2]
        I = np.rint(loc[0] / (0.5 * self.dx)).astype(int)
        J = np.rint(loc[1] / (0.5 * self.dz)).astype(int)
        self._q2 = np.full((2 * nx + 1, 2 * nz + 1), -1, dtype=np.int64)
        self._q2[I, J] = np.arange(loc.shape[1])
        assert (self._q2 >= 0).all() and loc.shape[1] == self._q2.size
        self._velocity_locs = self._full_u.doflocs
        self._pressure_locs = self._full_p.doflocs
        self._setup_pressure()

        self.bed_facets = self.mesh.facets_satisfying(lambda x: np.isclose(x[1], 0.0))
        self.periodic = periodic_x
        self._rep = self._periodic_map() if periodic_x else None
        self._cache: dict = {}

    # hooks ---------------------------------------------------------------------------
    def _make_mesh(self, xs, zs):
        raise NotImplementedError

    def _make_elements(self):
        raise NotImplementedError

    def _setup_pressure(self):
        """Pressure node lattice ``_q1`` for vertex-based (continuous) pressures."""
        ploc = self._pressure_locs
        Ip = np.rint(ploc[0] / self.dx).astype(int)
        Jp = np.rint(ploc[1] / self.dz).astype(int)
        self._q1 = np.full((self.nx + 1, self.nz + 1), -1, dtype=np.int64)
        self._q1[Ip, Jp] = np.arange(ploc.shape[1])
        assert (self._q1 >= 0).all()

    def _mesh_elements(self, cells) -> np.ndarray:
        return np.asarray(cells, dtype=np.int64)

    # shared members ------------------------------------------------------------------
    def _bases(self, active_cells):
        # the Q2–Q1 implementation builds subset bases on *mesh elements*
        return super()._bases(self._mesh_elements(active_cells))

    def assemble(self, active_cells, x_adv, x_old, dt, gravity, viscosity_of,
                 friction_of=None, viscosity_field=None) -> StepSystem:
        """One step's system by scikit-fem's generic assembly on subset bases of the active
        cells (arguments as for :meth:`TaylorHoodQ2Q1.assemble_generic`)."""
        return self.assemble_generic(active_cells, x_adv, x_old, dt, gravity, viscosity_of,
                                     friction_of, viscosity_field)

    def velocity_dofs_of_cells(self, cells) -> np.ndarray:
        return np.unique(self._full_u.element_dofs[:, self._mesh_elements(cells)])

    @property
    def quads(self) -> np.ndarray:
        """(ncells, 4) vertex indices of the overlay quad cells, counter-clockwise."""
        assert np.array_equal(self._grid.p, self.mesh.p)
        t = self._grid.t.T
        p = self._grid.p[:, t[0]]
        area = 0.5 * np.sum(p[0] * np.roll(p[1], -1) - np.roll(p[0], -1) * p[1])
        return t[:, ::-1] if area < 0 else t


# ------------------------------------------------------------------- P2–P1 on triangles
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
class TaylorHoodP2P1(LatticePair):
    """Taylor–Hood P2–P1 on the structured triangulation of the nx × nz grid (2 per cell)."""

    name = "taylor-hood-p2p1"
    expected_rates = {"velocity_L2": 3.0, "velocity_H1": 2.0, "pressure_L2": 2.0}
    intorder = 4

    def _make_mesh(self, xs, zs):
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

    def _make_elements(self):
        return ElementVector(ElementTriP2()), ElementTriP1()

    def _mesh_elements(self, cells):
        cells = np.asarray(cells, dtype=np.int64)
        return np.sort(np.concatenate([cells, cells + self.ncells]))

    def _triangle(self, points):
        """Cell (i, j), barycentric λ (n, 3), dλ/d(s, t) (n, 3, 2), node offsets (n, 6, 2)."""
        i, j, s, t = self._locate(points)
        up = t > s
        lam = np.where(up[:, None], np.column_stack([1 - t, t - s, s]),
                       np.column_stack([1 - s, s - t, t]))
        dlam = np.where(up[:, None, None], _DL_UP[None], _DL_LO[None])
        off = np.where(up[:, None, None], _OFF_UP[None], _OFF_LO[None])
        return i, j, lam, dlam, off

    def _nodal(self, x, comp, i, j, off):
        return x[2 * self._q2[2 * i[:, None] + off[..., 0], 2 * j[:, None] + off[..., 1]] + comp]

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
        p = x[self.n_velocity:][self._q1[i[:, None] + v[..., 0], j[:, None] + v[..., 1]]]
        return np.sum(lam * p, axis=1)


# ----------------------------------------------------------------------- Q2–P1disc
@register
class Q2P1Disc(LatticePair):
    """Q2 velocity with discontinuous linear pressure span{1, x, z} per cell (Q2–P1disc)."""

    name = "q2-p1disc"
    expected_rates = {"velocity_L2": 3.0, "velocity_H1": 2.0, "pressure_L2": 2.0}
    intorder = 4

    def _make_mesh(self, xs, zs):
        mesh = MeshQuad.init_tensor(xs, zs)
        # ElementQuadP1Disc's X0 runs along +z and X1 along +x (MeshQuad.init_tensor's
        # clockwise vertex order): checked here because pressure_at relies on it
        d1 = mesh.p[:, mesh.t[1]] - mesh.p[:, mesh.t[0]]
        d3 = mesh.p[:, mesh.t[3]] - mesh.p[:, mesh.t[0]]
        assert np.allclose(d1[0], 0) and (d1[1] > 0).all()
        assert np.allclose(d3[1], 0) and (d3[0] > 0).all()
        return mesh

    def _make_elements(self):
        return ElementVector(ElementQuad2()), ElementQuadP1Disc()

    def _setup_pressure(self):
        self._pdofs = self._full_p.element_dofs            # (3, ncells): 1, t − ½, s − ½

    def _periodic_map(self):
        rep = np.arange(self.n_dofs)                        # pressure: no shared dofs
        for comp in (0, 1):
            rep[2 * self._q2[-1, :] + comp] = 2 * self._q2[0, :] + comp
        return rep

    def pressure_at(self, x, points) -> np.ndarray:
        """(n,) pressure, linear in each cell (the value of the cell the point is in; points
        on a cell edge take the cell above/right, except at x = L, z = H)."""
        i, j, s, t = self._locate(points)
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
