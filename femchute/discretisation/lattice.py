"""What the element pairs on the structured grid share: :class:`StructuredLattice`, and its
refinement :class:`Q2Lattice` for the pairs with a biquadratic (Q2) velocity.

All shipped pairs live on the nx × nz grid of [0, length] × [0, height] and put their velocity
nodes on the (2 nx + 1) × (2 nz + 1) lattice of the Q2 nodes (vertices, edge midpoints and
cell centres; the P2 node on a triangle pair's diagonal is the cell centre).  On that lattice
the members that do not depend on the element are written once: points are located by
arithmetic on the grid (never ``basis.probes``), the x-periodic identification, the dof sets,
the velocity extension of docs/theory-surface.md, the nodal interpolant, the output grid, the
error norms, and scikit-fem's generic assembly of the forms of :mod:`femchute.forms` on subset
bases of the active cells (docs/theory-fem.md, "Weak form of one step").
"""
from __future__ import annotations

from abc import abstractmethod
from functools import partial
from typing import Callable

import numpy as np
import scipy.sparse as sp
from skfem import Basis, BilinearForm, ElementQuad2, ElementVector, FacetBasis, MeshQuad, asm

from .. import forms
from ..cutcell import CutQuadrature, FluidRegion, require_region
from ..grading import LineIndex
from ..rheology import strain_rate_norm
from .assembly import at_points, bed_coefficients, effective_viscosity, has_bed_terms
from .base import Discretisation
from .cut_generic import assemble_cut
from .mapped import bed_drag as curved_bed_drag
from .mapped import bed_normal_viscous as curved_bed_normal_viscous
from .mapped import bed_pressure as curved_bed_pressure
from .mapped import bed_tangent, map_mesh, rotation
from .system import StepSystem

__all__ = ["StructuredLattice", "Q2Lattice", "lagrange2", "lagrange2_d"]


@BilinearForm
def bed_drag(u, v, w):
    """∫_bed k_D u_x v_x ds (k_D in m/s: the linearised Voellmy drag of docs/theory-bed.md)."""
    return w["k"] * u[0] * v[0]


class StructuredLattice(Discretisation):
    """Base of the pairs whose velocity nodes lie on the Q2 node lattice of the grid.

    A subclass gives the mesh and the elements (:meth:`make_mesh`, :meth:`make_elements`)
    and evaluates its fields at points (``velocity_at``, ``gradient_at``, ``pressure_at``,
    usually through :meth:`locate`).  Hooks with defaults: :meth:`mesh_elements` maps grid
    cells to elements of ``mesh`` (identity for quad meshes), :meth:`overlay_grid` gives the
    quad grid of the output, :meth:`setup_pressure` builds the pressure node lattice
    ``pressure_nodes`` of a vertex-based (continuous) pressure, :meth:`periodic_map` the
    x-periodic identification.  :meth:`assemble_region` is scikit-fem's generic assembly
    (:meth:`assemble_generic`); a pair may override it with a faster one.  Not registered.

    Lattices: ``velocity_nodes[I, J]`` is the scalar velocity node at (I dx/2, J dz/2) (its
    dofs are 2 k and 2 k + 1); ``pressure_nodes[I, J]`` the pressure node at (I dx, J dz)
    (pressure dof n_velocity + k); on a graded grid the grid lines and their midpoints take
    the place of I dx/2, J dz/2.

    The cut-cell interface, what :mod:`~femchute.discretisation.cut_generic` uses of a pair
    (and nothing else of it besides the members of :class:`Discretisation`):
    ``velocity_basis``, ``pressure_basis`` (the scikit-fem bases on the whole mesh, for
    ``element_dofs``, ``Nbfun`` and the mapping), :meth:`mesh_elements`, :meth:`cut_groups`,
    :meth:`cut_bed_elements`, ``elements_per_cell``, ``ghost_penalty_coefficient``,
    ``pressure_ghost_penalty_coefficient`` and ``pressure_continuous``
    (docs/theory-surface.md, "Cut cells").
    """

    intorder = 4

    def __init__(self, length: float, height: float, nx: int, nz: int,
                 periodic_x: bool = False, xs=None, zs=None, bed=None):
        super().__init__(length, height, nx, nz, periodic_x, xs, zs, bed)
        xs, zs = self.x_lines, self.z_lines
        if self.graded:
            self._x_index, self._z_index = LineIndex(xs), LineIndex(zs)
        #: the mesh of the grid lines in grid coordinates (logical (s, n) on a curved bed)
        self.logical_mesh = self.make_mesh(xs, zs)
        self.mesh = (map_mesh(self.logical_mesh, self.bed_curve) if self.mapped
                     else self.logical_mesh)               # the mesh assembled on
        self._grid = self.overlay_grid(xs, zs)             # the overlay/output grid
        self.velocity_element, self.pressure_element = self.make_elements()
        self._full_u = Basis(self.mesh, self.velocity_element, intorder=self.intorder)
        self._full_p = self._full_u.with_element(self.pressure_element)
        self.n_velocity = self._full_u.N
        self.n_pressure = self._full_p.N
        self.n_dofs = self.n_velocity + self.n_pressure
        self.ncells = nx * nz                               # quad cells, not mesh elements
        logical_u = (Basis(self.logical_mesh, self.velocity_element, intorder=self.intorder)
                     if self.mapped else self._full_u)

        # node lattices: scalar velocity node k sits at lattice (I, J) = (2x/dx, 2z/dz)
        loc = logical_u.doflocs
        assert np.allclose(loc[:, ::2], loc[:, 1::2])       # components interleave
        loc = loc[:, ::2]
        if self.graded:
            I = _nearest(_with_midpoints(xs), loc[0])
            J = _nearest(_with_midpoints(zs), loc[1])
        else:
            I = np.rint(loc[0] / (0.5 * self.dx)).astype(int)
            J = np.rint(loc[1] / (0.5 * self.dz)).astype(int)
        self.velocity_nodes = np.full((2 * nx + 1, 2 * nz + 1), -1, dtype=np.int64)
        self.velocity_nodes[I, J] = np.arange(loc.shape[1])
        assert (self.velocity_nodes >= 0).all() and loc.shape[1] == self.velocity_nodes.size
        cells = np.arange(nx * nz)
        #: (3, 3, nx nz) the velocity node numbers of each cell's 3 x 3 Q2 nodes, by cell
        #: e = i nz + j (one gather per point instead of two lattice lookups)
        self._cell_velocity_nodes = self.velocity_nodes[_cell_lattice(cells // nz, cells % nz)]
        self._velocity_locs = logical_u.doflocs
        self._pressure_locs = logical_u.with_element(self.pressure_element).doflocs
        self.setup_pressure()

        self.bed_facets = self.logical_mesh.facets_satisfying(lambda x: np.isclose(x[1], 0.0))
        #: x_cart = R x on a curved bed (mapped.rotation), None on a straight one
        self.rotation = (rotation(self.bed_curve, self._velocity_locs[0, ::2], self.n_velocity,
                                  self.n_pressure) if self.mapped else None)
        if self.mapped:         # X(s, n) of the Q2 node lattice [I, J] (curved bed)
            S, N = np.meshgrid(_with_midpoints(xs), _with_midpoints(zs), indexing="ij")
            self._mapped_nodes = np.stack(self.bed_curve.map(S, N), axis=-1)
        self._rep = self.periodic_map() if periodic_x else None
        self._cache: dict = {}

    # hooks ---------------------------------------------------------------------------
    @abstractmethod
    def make_mesh(self, xs, zs):
        """The scikit-fem mesh on the grid lines xs (nx + 1,), zs (nz + 1,) (m)."""

    @abstractmethod
    def make_elements(self):
        """(velocity element, pressure element) on ``mesh``."""

    def overlay_grid(self, xs, zs) -> MeshQuad:
        """The nx × nz quad grid of the output (``MeshQuad.init_tensor`` ordering)."""
        return MeshQuad.init_tensor(xs, zs)

    def setup_pressure(self):
        """Build the (nx + 1) × (nz + 1) lattice ``pressure_nodes`` of the pressure nodes of
        a vertex-based (continuous) pressure: ``pressure_nodes[I, J]`` is the pressure node
        (its dof is n_velocity + that) at the grid vertex (x_I, z_J).  A pair with another
        pressure (cell-interior dofs) overrides it."""
        ploc = self._pressure_locs
        if self.graded:
            Ip, Jp = _nearest(self.x_lines, ploc[0]), _nearest(self.z_lines, ploc[1])
        else:
            Ip = np.rint(ploc[0] / self.dx).astype(int)
            Jp = np.rint(ploc[1] / self.dz).astype(int)
        self.pressure_nodes = np.full((self.nx + 1, self.nz + 1), -1, dtype=np.int64)
        self.pressure_nodes[Ip, Jp] = np.arange(ploc.shape[1])
        assert (self.pressure_nodes >= 0).all()

    def mesh_elements(self, cells) -> np.ndarray:
        """Elements of ``mesh`` that make up the grid cells ``cells`` (sorted)."""
        return np.asarray(cells, dtype=np.int64)

    # ---------------------------------------------------------------- dof sets and maps
    @property
    def representative(self) -> np.ndarray | None:
        """For x-periodic grids: dof -> the dof it is identified with (x = L -> x = 0)."""
        return self._rep

    def periodic_map(self) -> np.ndarray:
        """(n_dofs,) dof -> the dof it is identified with on an x-periodic grid: the
        velocity and pressure nodes at x = L -> those at x = 0 (itself elsewhere)."""
        rep = np.arange(self.n_dofs)
        q2, q1 = self.velocity_nodes, self.pressure_nodes
        for comp in (0, 1):
            rep[2 * q2[-1, :] + comp] = 2 * q2[0, :] + comp
        rep[self.n_velocity + q1[-1, :]] = self.n_velocity + q1[0, :]
        return rep

    def velocity_dofs_where(self, predicate: Callable, component: int | None = None):
        """Global velocity dofs whose node satisfies ``predicate(x, z)``; component 0 (u),
        1 (w) or both (None)."""
        loc = self._velocity_locs
        idx = np.nonzero(predicate(loc[0], loc[1]))[0]
        if component is not None:
            idx = idx[idx % 2 == component]
        return idx

    def velocity_dof_locations(self) -> np.ndarray:
        """(2, n_velocity) node coordinates of the velocity dofs (components interleaved)."""
        return self._velocity_locs

    def velocity_dofs_of_cells(self, cells) -> np.ndarray:
        """Sorted velocity dofs that touch the given grid cells."""
        return np.unique(self._full_u.element_dofs[:, self.mesh_elements(cells)])

    def cells_containing(self, points: np.ndarray) -> np.ndarray:
        """Cell index e = i nz + j of each point (MeshQuad.init_tensor ordering)."""
        i, j, _, _ = self.locate(points)
        return i * self.nz + j

    def locate(self, points):
        """(i, j, s, t): the grid cell (column i, row j) of each point (n, 2) (m), clamped
        to the grid, and the point's local coordinates s, t in the cell ([0, 1] inside:
        (x − x_i)/Δx_i, (z − z_j)/Δz_j), arrays (n,), by arithmetic on the grid lines (never
        ``basis.probes``); what ``velocity_at``, ``gradient_at`` and ``pressure_at`` evaluate
        the element polynomials with."""
        pts = np.asarray(points, dtype=float)
        if self.graded:         # a table lookup per axis (points outside: the end cells)
            i = np.clip(self._x_index.cells(pts[:, 0]), 0, self.nx - 1)
            j = np.clip(self._z_index.cells(pts[:, 1]), 0, self.nz - 1)
            return (i, j, (pts[:, 0] - self.x_lines[i]) / self.hx[i],
                    (pts[:, 1] - self.z_lines[j]) / self.hz[j])
        sx, sz = pts[:, 0] / self.dx, pts[:, 1] / self.dz
        i = np.clip(np.floor(sx).astype(np.int64), 0, self.nx - 1)
        j = np.clip(np.floor(sz).astype(np.int64), 0, self.nz - 1)
        return i, j, sx - i, sz - j

    # --------------------------------------------------------------------- assembly
    def _bases(self, active_cells: np.ndarray):
        """Subset bases, mass and divergence matrices of the active cells (cached by cell
        set, at most 9 sets)."""
        active_cells = self.mesh_elements(active_cells)
        keyb = active_cells.tobytes()
        hit = self._cache.get(keyb)
        if hit is not None:
            return hit
        if len(self._cache) > 8:
            self._cache.clear()
        ub = Basis(self.mesh, self.velocity_element, intorder=self.intorder,
                   elements=active_cells)
        pb = ub.with_element(self.pressure_element)
        bed = self.bed_facets[np.isin(self.mesh.f2t[0, self.bed_facets], active_cells)]
        if len(bed):
            fbu = FacetBasis(self.mesh, self.velocity_element, facets=bed,
                             intorder=self.intorder)
            fbp = fbu.with_element(self.pressure_element)
            bed_s = (np.array(FacetBasis(self.logical_mesh, self.velocity_element, facets=bed,
                                         intorder=self.intorder).global_coordinates())[0]
                     if self.mapped else None)      # arc length s of the bed points
        else:
            fbu = fbp = bed_s = None
        M = asm(forms.mass, ub)
        G = asm(forms.divergence, ub, pb)
        active = np.union1d(np.unique(ub.element_dofs),
                            self.n_velocity + np.unique(pb.element_dofs))
        entry = dict(ub=ub, pb=pb, fbu=fbu, fbp=fbp, M=M.tocsr(), G=G.tocsr(), active=active,
                     loads={}, bed_s=bed_s)
        self._cache[keyb] = entry
        return entry

    @property
    def velocity_basis(self) -> Basis:
        """scikit-fem basis of the velocity on the whole mesh (for verification forms)."""
        return self._full_u

    @property
    def pressure_basis(self) -> Basis:
        """scikit-fem basis of the pressure on the whole mesh."""
        return self._full_p

    #: ghost-penalty coefficient γ of the cut cells, shared by the generic and the fast
    #: assembly (docs/theory-surface.md, "Cut cells")
    ghost_penalty_coefficient = 0.1
    #: coefficient γ_p of the pressure ghost penalty −γ_p Σ_F h³/(ν_F + h²/Δt) ∫_F [∂ₙp][∂ₙq]
    #: on the same faces (docs/theory-surface.md, "Cut cells"): without it the pressure dofs
    #: of a small cut are held only by its sliver of fluid and take extrapolated values of
    #: several ρ g H (which a pressure-dependent yield stress then sees)
    pressure_ghost_penalty_coefficient = 0.1
    #: whether the pressure is continuous (its face jump is zero, so only the jump of its
    #: normal derivative is penalised)
    pressure_continuous = True
    #: mesh elements per grid cell (a cut cell's pressure floor is split among them)
    elements_per_cell = 1

    def cut_groups(self, cut: CutQuadrature) -> list[tuple]:
        """The cut cells' fluid-part rule per mesh element: a list of (mesh elements (m,),
        grid cells (m,), s, t, w (m, nq)), s, t the local cell coordinates in [0, 1] and w
        the weights (m²) of the rule of :mod:`femchute.cutcell`.  One group on a quad mesh,
        where element = cell; a pair whose cell is made of several mesh elements splits the
        rule among them (the two triangles of a P2–P1 cell)."""
        return [(cut.cells, cut.cells, cut.s, cut.t, cut.w)]

    def cut_bed_elements(self, cells) -> np.ndarray:
        """The mesh element holding the bed edge of each grid cell ``cells`` (on row 0):
        the cell itself on a quad mesh."""
        return np.asarray(cells, dtype=np.int64)

    def assemble_region(self, region: FluidRegion, x_adv, x_old, dt, gravity, viscosity_of,
                        friction_of=None, viscosity_field=None) -> StepSystem:
        """One step's system by scikit-fem's generic assembly on subset bases of the cells of
        ``region``, cut cells included (:meth:`assemble_generic`)."""
        return self.assemble_generic(region, x_adv, x_old, dt, gravity, viscosity_of,
                                     friction_of, viscosity_field)

    def _viscosity_at_quadrature(self, basis, pbasis, x_adv, viscosity_of, viscosity_field):
        """ν_eff (m²/s) at the quadrature points of ``basis``: from |D| of x_adv and, if the
        rheology needs it, the pressure of x_adv on ``pbasis`` at the same points
        (:func:`femchute.rheology.viscosity_at`); or ``viscosity_field(x, z)`` if given."""
        if viscosity_field is not None:
            X = np.array(basis.global_coordinates())
            return viscosity_field(X[0], X[1])
        n_vel = self.n_velocity
        g = basis.interpolate(x_adv[:n_vel]).grad
        def where(index):
            X = np.array(basis.global_coordinates())
            return at_points(X[0], X[1])(index)
        return effective_viscosity(viscosity_of,
                                   strain_rate_norm(g[0][0], g[0][1], g[1][0], g[1][1]),
                                   lambda: np.array(pbasis.interpolate(x_adv[n_vel:])), where)

    def assemble_generic(self, region: FluidRegion, x_adv, x_old, dt, gravity, viscosity_of,
                         friction_of=None, viscosity_field=None) -> StepSystem:
        """Assemble one step with scikit-fem's generic ``asm`` and the forms of
        :mod:`femchute.forms`: the reference that a structured fast assembly is tested
        against.

        region: a :class:`~femchute.cutcell.FluidRegion` (its cut cells are assembled by
        :func:`~femchute.discretisation.cut_generic.assemble_cut`); x_adv: full vector
        supplying the advecting velocity, |D| and the pressure of ν_eff (lagged or the Picard
        iterate); x_old: full vector with uⁿ (for the mass term); gravity: (g_x, g_z)
        (m/s²); viscosity_of(|D|) or viscosity_of(|D|, p) -> ν_eff (m²/s), called by
        :func:`femchute.rheology.viscosity_at` with the velocity gradient and the pressure of
        x_adv at the same quadrature points; friction_of(x_q, u_b) -> c_F, or (c_F, k_D)
        with a drag coefficient k_D (m/s,
        :func:`~femchute.discretisation.assembly.friction_parts`), at the bed quadrature
        points (x_q, u_b arrays of shape (nfacets, nqp)), or None.
        """
        cut = require_region(region, "assemble_generic").cut is not None
        assemble = (partial(assemble_cut, self) if cut else self.assemble_whole)
        if self.mapped:
            R = self.rotation
            return _rotated(assemble(region, R @ x_adv, R @ x_old, dt, gravity, viscosity_of,
                                     friction_of, viscosity_field), R)
        return assemble(region, x_adv, x_old, dt, gravity, viscosity_of, friction_of,
                        viscosity_field)

    def assemble_whole(self, region: FluidRegion, x_adv, x_old, dt, gravity, viscosity_of,
                       friction_of=None, viscosity_field=None) -> StepSystem:
        """:meth:`assemble_generic` on the whole cells of ``region`` (its cut part ignored),
        in the Cartesian velocity components of the mesh: those of the unknowns on a
        straight bed, R x on a curved one (what the cut-cell assembly adds its cut cells
        to)."""
        active_cells = np.asarray(region.cells, dtype=np.int64)
        e = self._bases(active_cells)
        ub, fbu, fbp = e["ub"], e["fbu"], e["fbp"]
        n_vel, npr = self.n_velocity, self.n_pressure
        visc = (x_adv, viscosity_of, viscosity_field)
        ua = ub.interpolate(x_adv[:n_vel])
        nu_q = self._viscosity_at_quadrature(ub, e["pb"], *visc)
        A = asm(forms.viscous, ub, nu=nu_q) + asm(forms.convection, ub, a=np.array(ua))
        A = A + e["M"] / dt
        base = sp.bmat([[A, -e["G"].T], [-e["G"], None]], format="csr")
        gkey = (float(gravity[0]), float(gravity[1]))
        if gkey not in e["loads"]:
            e["loads"][gkey] = asm(forms.body_force, ub, gx=gkey[0], gz=gkey[1])
        rhs = np.zeros(n_vel + npr)
        rhs[:n_vel] = e["loads"][gkey] + e["M"] @ x_old[:n_vel] / dt
        zero = sp.csr_matrix((n_vel + npr, n_vel + npr))
        if fbu is None:
            return StepSystem(base, zero, zero, rhs, e["active"])
        nu_f = self._viscosity_at_quadrature(fbu, fbp, *visc)
        ones = np.ones_like(nu_f)

        bed_forms = ((curved_bed_pressure, curved_bed_normal_viscous, curved_bed_drag)
                     if self.mapped else (forms.bed_pressure, forms.bed_normal_viscous,
                                          bed_drag))

        def bed_operator(c, k=None):
            Bp = asm(bed_forms[0], fbp, fbu, c=c)
            Bv = asm(bed_forms[1], fbu, c=c, nu=nu_f)
            if k is not None:
                Bv = Bv + asm(bed_forms[2], fbu, k=k)
            return sp.bmat([[Bv, Bp], [sp.csr_matrix((npr, n_vel)), None]], format="csr")

        normal = bed_operator(ones)
        if friction_of is None:
            return StepSystem(base, zero, normal, rhs, e["active"])
        if self.mapped:         # arc length of the points, slip velocity u·t
            xq = e["bed_s"]
            ubed = np.einsum("cfq,cfq->fq", np.array(fbu.interpolate(x_old[:n_vel])),
                             bed_tangent(np.array(fbu.normals)))
        else:
            xq = np.array(fbu.global_coordinates())[0]
            ubed = np.array(fbu.interpolate(x_old[:n_vel]))[0]
        c, k = bed_coefficients(friction_of, xq, ubed, nu_f)
        friction = bed_operator(c, k) if has_bed_terms(c, k) else zero
        return StepSystem(base, friction, normal, rhs, e["active"])

    # ------------------------------------------------------------- velocity extension
    def extend_velocity(self, x, known_velocity_dofs: np.ndarray, sweeps: int = 6):
        """Give velocity dofs without a value the mean of their valued lattice neighbours.

        The rule: on the Q2 node lattice, a node without a value takes the mean of the values
        at its valued 4-neighbours (left, right, below, above); this is repeated sweep by
        sweep outward (``sweeps`` node layers = sweeps/2 cells), so values are extended
        constantly from the nearest valued nodes.  Nodes valued on entry never change; a
        constant field is extended exactly and extended values lie within the range of the
        values they come from.  Returns the new vector and the mask of valued dofs.
        """
        x = x.copy()
        kv = np.zeros(self.n_velocity // 2, dtype=bool)
        kv[known_velocity_dofs[known_velocity_dofs % 2 == 0] // 2] = True
        K = kv[self.velocity_nodes]
        U = [x[2 * self.velocity_nodes + c] for c in (0, 1)]
        for _ in range(sweeps):
            if K.all():
                break
            cnt = np.zeros(K.shape)
            sums = [np.zeros(K.shape), np.zeros(K.shape)]
            Kf = K.astype(float)
            for sl_dst, sl_src in (((slice(1, None), slice(None)), (slice(None, -1), slice(None))),
                                   ((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
                                   ((slice(None), slice(1, None)), (slice(None), slice(None, -1))),
                                   ((slice(None), slice(None, -1)), (slice(None), slice(1, None)))):
                cnt[sl_dst] += Kf[sl_src]
                for c in (0, 1):
                    sums[c][sl_dst] += (U[c] * Kf)[sl_src]
            new = (~K) & (cnt > 0)
            if not new.any():
                break
            for c in (0, 1):
                U[c][new] = sums[c][new] / cnt[new]
            K = K | new
        for c in (0, 1):
            x[2 * self.velocity_nodes + c] = U[c]
        known = np.zeros(self.n_velocity, dtype=bool)
        known[2 * self.velocity_nodes[K]] = True
        known[2 * self.velocity_nodes[K] + 1] = True
        return x, known

    # ------------------------------------------------------------------ output grid
    @property
    def vertices(self) -> np.ndarray:
        """(n_vertices, 2) vertex coordinates of the output grid (the mesh vertices, in grid
        coordinates)."""
        return self.logical_mesh.p.T

    @property
    def quads(self) -> np.ndarray:
        """(ncells, 4) vertex indices of the overlay quad cells, counter-clockwise."""
        assert np.array_equal(self._grid.p, self.logical_mesh.p)
        t = self._grid.t.T
        return t[:, ::-1] if self._clockwise(t[0]) else t

    def _clockwise(self, quad) -> bool:
        p = self._grid.p[:, quad]
        area = 0.5 * np.sum(p[0] * np.roll(p[1], -1) - np.roll(p[0], -1) * p[1])
        return area < 0

    def interpolate(self, velocity: Callable | None = None, pressure: Callable | None = None):
        """Nodal interpolant: a full vector from velocity(x, z) -> (u, w), pressure(x, z)."""
        x = np.zeros(self.n_dofs)
        if velocity is not None:
            loc = self._velocity_locs[:, ::2]
            u, w = velocity(loc[0], loc[1])
            x[0:self.n_velocity:2] = u
            x[1:self.n_velocity:2] = w
        if pressure is not None:
            x[self.n_velocity:] = pressure(self._pressure_locs[0], self._pressure_locs[1])
        return x

    # --------------------------------------------------------------------- errors
    def errors(self, x, velocity, velocity_grad, pressure):
        """L2 velocity, H1-seminorm velocity and L2 pressure errors against exact callables
        velocity(x, z) -> (2, ...), velocity_grad(x, z) -> (2, 2, ...), pressure(x, z)."""
        from skfem import Functional

        @Functional
        def eu(w):
            ex = velocity(w.x[0], w.x[1])
            return (w["uh"][0] - ex[0]) ** 2 + (w["uh"][1] - ex[1]) ** 2

        @Functional
        def egu(w):
            G = velocity_grad(w.x[0], w.x[1])
            return sum((w["uh"].grad[a][b] - G[a][b]) ** 2 for a in (0, 1) for b in (0, 1))

        @Functional
        def ep(w):
            return (w["ph"] - pressure(w.x[0], w.x[1])) ** 2

        qb = Basis(self.mesh, self.velocity_element, intorder=8)
        if self.mapped:         # the exact callables are Cartesian, on the mapped mesh
            x = self.rotation @ x
        uh = qb.interpolate(x[:self.n_velocity])
        pq = qb.with_element(self.pressure_element).interpolate(x[self.n_velocity:])
        return {"velocity_L2": np.sqrt(eu.assemble(qb, uh=uh)),
                "velocity_H1": np.sqrt(egu.assemble(qb, uh=uh)),
                "pressure_L2": np.sqrt(ep.assemble(qb, ph=pq))}


def _rotated(system: StepSystem, R) -> StepSystem:
    """The system of the unknowns x with x_cart = R x from one in Cartesian components:
    Rᵀ A R and Rᵀ b (docs/theory-curved-bed.md)."""
    RT = R.T.tocsr()

    def rot(M):
        return (RT @ M @ R).tocsr() if M.nnz else M
    return StepSystem(rot(system.base), rot(system.friction),
                      lambda: rot(system.normal_force), RT @ system.rhs, system.active)


def _with_midpoints(lines):
    """Grid lines and their midpoints, in order: the 2 n + 1 Q2 node coordinates of an axis."""
    out = np.empty(2 * len(lines) - 1)
    out[::2] = lines
    out[1::2] = 0.5 * (lines[:-1] + lines[1:])
    return out


def _nearest(sorted_values, x):
    """Index of the nearest entry of ``sorted_values`` to each x."""
    k = np.clip(np.searchsorted(sorted_values, x), 1, len(sorted_values) - 1)
    left = (x - sorted_values[k - 1]) < (sorted_values[k] - x)
    return np.where(left, k - 1, k).astype(np.int64)


def _cell_lattice(i, j):
    """(I, J) (3, 3, n) indices into the Q2 node lattice of the nine nodes of cells (i, j)."""
    return (2 * i[None, None, :] + np.arange(3)[:, None, None],
            2 * j[None, None, :] + np.arange(3)[None, :, None])


def lagrange2(s):
    """(3, ...) the 1-D quadratic Lagrange basis on [0, 1] with nodes 0, 1/2, 1 at s."""
    return np.stack([2.0 * (s - 0.5) * (s - 1.0), -4.0 * s * (s - 1.0), 2.0 * s * (s - 0.5)])


def lagrange2_d(s):
    """(3, ...) the derivatives d/ds of :func:`lagrange2` at s."""
    return np.stack([4.0 * s - 3.0, -8.0 * s + 4.0, 4.0 * s - 1.0])


class Q2Lattice(StructuredLattice):
    """Base of the pairs with a biquadratic velocity ``ElementVector(ElementQuad2())`` on the
    grid's ``MeshQuad`` (which is then the output grid as well).

    The velocity and its gradient are evaluated at points as tensor products of 1-D Lagrange
    polynomials on the node lattice; a subclass gives the pressure element
    (:meth:`make_pressure_element`) and ``pressure_at``.  Not registered."""

    def make_mesh(self, xs, zs):
        """The grid's ``MeshQuad``."""
        return MeshQuad.init_tensor(xs, zs)

    def overlay_grid(self, xs, zs) -> MeshQuad:
        """The mesh itself (the output grid is the quad mesh, in grid coordinates)."""
        return self.logical_mesh

    def make_elements(self):
        """(``ElementVector(ElementQuad2())``, :meth:`make_pressure_element`)."""
        return ElementVector(ElementQuad2()), self.make_pressure_element()

    @abstractmethod
    def make_pressure_element(self):
        """The pressure element on the quad mesh (a scikit-fem ``Element``, e.g.
        ``ElementQuad1()`` for Taylor–Hood Q2–Q1); the only element a Q2-velocity pair
        chooses."""

    def _q2_nodes(self, i, j):
        """(3, 3, n) velocity node numbers of the Q2 nodes of cells (i, j)."""
        return self._cell_velocity_nodes[:, :, i * self.nz + j]

    def _q2_values(self, x, comp, nodes):
        """(3, 3, n) nodal values of velocity component ``comp`` at the nodes ``nodes``
        (:meth:`_q2_nodes`)."""
        return x[2 * nodes + comp]

    def velocity_at(self, x, points) -> np.ndarray:
        """(n, 2) velocity (u, w) (m/s) at points (n, 2); points outside are clamped to the
        nearest cell (the polynomial of that cell is evaluated)."""
        i, j, s, t = self.locate(points)
        out = self._cell_velocity(self.rotation @ x if self.mapped else x, i, j, s, t)
        if self.mapped:         # Cartesian -> (u_s, u_n) at the points: Qᵀ u
            out = np.einsum("nba,nb->na", self._local_frame(points), out)
        return out

    def _cell_velocity(self, x, i, j, s, t):
        """(n, 2) the velocity components of x (as stored) in cells (i, j) at local s, t."""
        ls, lt = lagrange2(s), lagrange2(t)
        out = np.empty((len(i), 2))
        nodes = self._q2_nodes(i, j)
        for comp in (0, 1):
            vals = self._q2_values(x, comp, nodes)
            out[:, comp] = np.einsum("abn,an,bn->n", vals, ls, lt)
        return out

    def marker_rate(self, points, velocity) -> np.ndarray:
        """(n, 2) rate of change (m/s) of the grid coordinates of material points moving with
        ``velocity`` (n, 2, local components): itself on a straight bed; on a curved one the
        Cartesian velocity u pulled back by the biquadratic map of the cell,
        (Δs dξ/dt, Δn dη/dt) with d(ξ, η)/dt = J⁻¹ u (the material moves with the discrete
        velocity in the discrete geometry)."""
        velocity = np.asarray(velocity, dtype=float)
        if not self.mapped:
            return velocity
        i, j, s, t = self.locate(points)
        u = np.einsum("nab,nb->na", self._local_frame(points), velocity)      # Cartesian
        rate = np.einsum("nab,nb->na", self._inverse_jacobian(i, j, s, t), u)
        return rate * np.stack([self.hx[i], self.hz[j]], axis=1)

    def to_physical(self, points) -> np.ndarray:
        """(n, 2) points (m) of the first incline's frame of the grid points ``points``: by
        the biquadratic map of their cell (the mesh's geometry) on a curved bed."""
        pts = np.asarray(points, dtype=float)
        if not self.mapped:
            return pts
        i, j, s, t = self.locate(pts)
        return np.einsum("abnc,an,bn->nc", self._cell_nodes(i, j), lagrange2(s), lagrange2(t))

    def _cell_nodes(self, i, j):
        """(3, 3, n, 2) the mapped Q2 nodes X(s, n) of cells (i, j) (curved bed)."""
        return self._mapped_nodes[_cell_lattice(i, j)]

    def _local_frame(self, points):
        """(n, 2, 2) Q = [T N] of the bed angle θ(s) at the grid points (n, 2) of a curved
        bed: Cartesian = Q local, local = Qᵀ Cartesian."""
        theta = self.bed_curve.angle(np.asarray(points, dtype=float)[:, 0])
        c, sn = np.cos(theta), np.sin(theta)
        return np.stack([np.stack([c, -sn], axis=1), np.stack([sn, c], axis=1)], axis=1)

    def _inverse_jacobian(self, i, j, s, t):
        """(n, 2, 2) ∂(ξ, η)/∂X of the mapped (biquadratic) cells (i, j) at local coordinates
        s, t: the inverse of J = [∂X/∂ξ, ∂X/∂η] from the cell's mapped nodes."""
        nodes = self._cell_nodes(i, j)
        d_xi = np.einsum("abnc,an,bn->nc", nodes, lagrange2_d(s), lagrange2(t))
        d_eta = np.einsum("abnc,an,bn->nc", nodes, lagrange2(s), lagrange2_d(t))
        return np.linalg.inv(np.stack([d_xi, d_eta], axis=2))

    def gradient_at(self, x, points) -> np.ndarray:
        """(n, 2, 2) velocity gradient, [:, a, b] = ∂u_a/∂x_b (1/s), x_b in (x, z)."""
        i, j, s, t = self.locate(points)
        ls, lt = lagrange2(s), lagrange2(t)
        if self.mapped:         # derivatives in (ξ, η) of the Cartesian field R x
            x = self.rotation @ x
            ds, dt_ = lagrange2_d(s), lagrange2_d(t)
        elif self.graded:
            ds, dt_ = lagrange2_d(s) / self.hx[i], lagrange2_d(t) / self.hz[j]
        else:
            ds, dt_ = lagrange2_d(s) / self.dx, lagrange2_d(t) / self.dz
        out = np.empty((len(i), 2, 2))
        nodes = self._q2_nodes(i, j)
        for comp in (0, 1):
            vals = self._q2_values(x, comp, nodes)
            out[:, comp, 0] = np.einsum("abn,an,bn->n", vals, ds, lt)
            out[:, comp, 1] = np.einsum("abn,an,bn->n", vals, ls, dt_)
        if self.mapped:         # ∇_X u = (∂u/∂(ξ, η)) J⁻¹, in the points' frame: Qᵀ ∇_X u Q
            G = np.einsum("nab,nbc->nac", out, self._inverse_jacobian(i, j, s, t))
            Q = self._local_frame(points)
            return np.einsum("nba,nbc,ncd->nad", Q, G, Q)
        return out
