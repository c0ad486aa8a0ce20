"""Element pairs behind one small protocol, and the registry that maps a name to a class.

The stepper, the free surface and the diagnostics use only this protocol:

* ``n_velocity``, ``n_pressure``, ``n_dofs``: sizes of the global unknown vector
  ``x = [velocity dofs | pressure dofs]``;
* ``assemble(active_cells, x_adv, x_old, dt, gravity, viscosity_of, friction_of)`` -> a
  :class:`StepSystem` (full-size matrices; rows/columns of inactive dofs are empty);
* ``bed_dofs()``, ``dofs_on(predicate)``: dof sets for boundary conditions;
* ``velocity_at(x, points)``, ``gradient_at(x, points)``, ``pressure_at(x, points)``;
* ``extend_velocity(x, known)``: values for dofs that had none (new fluid cells);
* ``vertex_fields(x)`` and ``vertices``/``quads``: fields on the output grid.

A new pair is one new class with these members, registered with :func:`register`.
"""
from __future__ import annotations

import hashlib
from typing import Callable

import numpy as np
import scipy.sparse as sp
from skfem import (Basis, ElementQuad1, ElementQuad2, ElementVector, FacetBasis, MeshQuad,
                   asm)

from . import forms
from .registry import Registry
from .rheology import strain_rate_norm

SCHEMES = Registry("discretisation.scheme")
#: class decorator: make a discretisation available under ``cls.name``
register = SCHEMES.register
#: the discretisation class registered under a name (KeyError lists the known ones)
get_scheme = SCHEMES.get
#: all registered discretisations, name -> class
schemes = SCHEMES.all


class StepSystem:
    """One step's linear system on the full dof vector.

    ``matrix = base + friction``; ``base`` holds everything but the bed friction term,
    ``friction`` the Coulomb term ∫_bed c_F N v_x ds, ``normal_force`` the operator
    x ↦ (∫_bed N φ_i ds)_i (the bed term with c_F = 1), for the stick/slip checks; it may be
    given as a function that builds it, and is then built on first use.
    ``active`` lists the dofs that touch a fluid cell.
    """

    def __init__(self, base, friction, normal_force, rhs, active):
        self.base, self.friction, self.rhs, self.active = base, friction, rhs, active
        self._normal = normal_force
        self._matrix = None

    @property
    def normal_force(self) -> sp.csr_matrix:
        if callable(self._normal):
            self._normal = self._normal()
        return self._normal

    @property
    def matrix(self) -> sp.csr_matrix:
        if self._matrix is None:
            self._matrix = self.base + self.friction if self.friction.nnz else self.base
        return self._matrix


def _sorted_union(n, *index_arrays) -> np.ndarray:
    """Sorted distinct values of integer arrays with values in [0, n) (a mask, no sort)."""
    mask = np.zeros(n, dtype=bool)
    for a in index_arrays:
        mask[np.ravel(a)] = True
    return np.flatnonzero(mask)


# 1-D quadratic Lagrange basis on [0, 1] with nodes 0, 1/2, 1, and its derivative
def _lagrange2(s):
    return np.stack([2.0 * (s - 0.5) * (s - 1.0), -4.0 * s * (s - 1.0), 2.0 * s * (s - 0.5)])


def _lagrange2_d(s):
    return np.stack([4.0 * s - 3.0, -8.0 * s + 4.0, 4.0 * s - 1.0])


@register
class TaylorHoodQ2Q1:
    """Taylor–Hood Q2–Q1 on a structured MeshQuad of [0, length] × [0, height].

    Velocity: ElementVector(ElementQuad2()) (biquadratic, 9 nodes), pressure ElementQuad1.
    Quadrature: intorder = 4 (3×3 Gauss), exact for mass and stiffness on rectangles.
    Points are located by arithmetic on the structured grid, and the Q2/Q1 fields are
    evaluated there as tensor products of 1-D Lagrange polynomials on the node lattice
    ((2 nx + 1) × (2 nz + 1) velocity nodes, (nx + 1) × (nz + 1) pressure nodes).
    """

    name = "taylor-hood-q2q1"
    expected_rates = {"velocity_L2": 3.0, "velocity_H1": 2.0, "pressure_L2": 2.0}
    intorder = 4

    def __init__(self, length: float, height: float, nx: int, nz: int,
                 periodic_x: bool = False):
        self.length, self.height, self.nx, self.nz = float(length), float(height), nx, nz
        self.dx, self.dz = self.length / nx, self.height / nz
        self.mesh = MeshQuad.init_tensor(np.linspace(0.0, length, nx + 1),
                                         np.linspace(0.0, height, nz + 1))
        self.velocity_element = ElementVector(ElementQuad2())
        self.pressure_element = ElementQuad1()
        self._full_u = Basis(self.mesh, self.velocity_element, intorder=self.intorder)
        self._full_p = self._full_u.with_element(self.pressure_element)
        self.n_velocity = self._full_u.N
        self.n_pressure = self._full_p.N
        self.n_dofs = self.n_velocity + self.n_pressure
        self.ncells = self.mesh.t.shape[1]

        # node lattices: scalar Q2 node k sits at lattice (I, J) = (2x/dx, 2z/dz)
        loc = self._full_u.doflocs[:, ::2]
        I = np.rint(loc[0] / (0.5 * self.dx)).astype(int)
        J = np.rint(loc[1] / (0.5 * self.dz)).astype(int)
        self._q2 = np.full((2 * nx + 1, 2 * nz + 1), -1, dtype=np.int64)
        self._q2[I, J] = np.arange(loc.shape[1])
        assert (self._q2 >= 0).all()
        ploc = self._full_p.doflocs
        Ip = np.rint(ploc[0] / self.dx).astype(int)
        Jp = np.rint(ploc[1] / self.dz).astype(int)
        self._q1 = np.full((nx + 1, nz + 1), -1, dtype=np.int64)
        self._q1[Ip, Jp] = np.arange(ploc.shape[1])
        assert (self._q1 >= 0).all()
        self._velocity_locs = self._full_u.doflocs
        self._pressure_locs = ploc

        self.bed_facets = self.mesh.facets_satisfying(lambda x: np.isclose(x[1], 0.0))
        self.periodic = periodic_x
        self._rep = self._periodic_map() if periodic_x else None
        self._cache: dict = {}
        self._gather_cache: dict = {}

    # ---------------------------------------------------------------- dof sets and maps
    @property
    def representative(self) -> np.ndarray | None:
        """For x-periodic grids: dof -> the dof it is identified with (x = L -> x = 0)."""
        return self._rep

    def _periodic_map(self):
        rep = np.arange(self.n_dofs)
        q2, q1 = self._q2, self._q1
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

    def bed_dofs(self, component: int | None = None):
        """Velocity dofs on the bed z = 0."""
        return self.velocity_dofs_where(lambda x, z: np.isclose(z, 0.0), component)

    def velocity_dofs_of_cells(self, cells) -> np.ndarray:
        """Sorted velocity dofs that touch the given cells."""
        return _sorted_union(self.n_velocity,
                             self._full_u.element_dofs[:, np.asarray(cells, dtype=np.int64)])

    def cells_containing(self, points: np.ndarray) -> np.ndarray:
        """Cell index e = i nz + j of each point (MeshQuad.init_tensor ordering)."""
        i, j, _, _ = self._locate(points)
        return i * self.nz + j

    # --------------------------------------------------------------------- assembly
    def _bases(self, active_cells: np.ndarray):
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
        else:
            fbu = fbp = None
        M = asm(forms.mass, ub)
        G = asm(forms.divergence, ub, pb)
        active = np.union1d(np.unique(ub.element_dofs),
                            self.n_velocity + np.unique(pb.element_dofs))
        entry = dict(ub=ub, pb=pb, fbu=fbu, fbp=fbp, M=M.tocsr(), G=G.tocsr(), active=active,
                     loads={})
        self._cache[keyb] = entry
        return entry

    @property
    def velocity_basis(self) -> Basis:
        """scikit-fem basis of the velocity on the whole mesh (for verification forms)."""
        return self._full_u

    @property
    def pressure_basis(self) -> Basis:
        return self._full_p

    def assemble_generic(self, active_cells, x_adv, x_old, dt, gravity, viscosity_of,
                         friction_of=None, viscosity_field=None) -> StepSystem:
        """Assemble one step with scikit-fem's generic ``asm`` and the forms of
        :mod:`femchute.forms`: the reference that :meth:`assemble` is tested against.

        x_adv: full vector supplying the advecting velocity and ν_eff (lagged);
        x_old: full vector with uⁿ (for the mass term); gravity: (g_x, g_z) (m/s²);
        viscosity_of(|D|) -> ν_eff (m²/s); friction_of(x_q, u_b) -> c_F at the bed
        quadrature points (x_q, u_b arrays of shape (nfacets, nqp)), or None.
        """
        active_cells = np.asarray(active_cells, dtype=np.int64)
        e = self._bases(active_cells)
        ub, fbu, fbp = e["ub"], e["fbu"], e["fbp"]
        nu, npr = self.n_velocity, self.n_pressure

        def viscosity_at_quadrature(basis):
            """ν_eff at the quadrature points of ``basis`` (from x_adv), or the given field."""
            if viscosity_field is not None:
                X = np.array(basis.global_coordinates())
                return viscosity_field(X[0], X[1])
            g = basis.interpolate(x_adv[:nu]).grad
            return viscosity_of(strain_rate_norm(g[0][0], g[0][1], g[1][0], g[1][1]))

        ua = ub.interpolate(x_adv[:nu])
        nu_q = viscosity_at_quadrature(ub)
        A = asm(forms.viscous, ub, nu=nu_q) + asm(forms.convection, ub, a=np.array(ua))
        A = A + e["M"] / dt
        base = sp.bmat([[A, -e["G"].T], [-e["G"], None]], format="csr")
        gkey = (float(gravity[0]), float(gravity[1]))
        if gkey not in e["loads"]:
            e["loads"][gkey] = asm(forms.body_force, ub, gx=gkey[0], gz=gkey[1])
        rhs = np.zeros(nu + npr)
        rhs[:nu] = e["loads"][gkey] + e["M"] @ x_old[:nu] / dt
        zero = sp.csr_matrix((nu + npr, nu + npr))
        if fbu is None:
            return StepSystem(base, zero, zero, rhs, e["active"])
        nu_f = viscosity_at_quadrature(fbu)
        ones = np.ones_like(nu_f)

        def bed_operator(c):
            Bp = asm(forms.bed_pressure, fbp, fbu, c=c)
            Bv = asm(forms.bed_normal_viscous, fbu, c=c, nu=nu_f)
            return sp.bmat([[Bv, Bp], [sp.csr_matrix((npr, nu)), None]], format="csr")

        normal = bed_operator(ones)
        if friction_of is None:
            return StepSystem(base, zero, normal, rhs, e["active"])
        xq = np.array(fbu.global_coordinates())[0]
        ubed = np.array(fbu.interpolate(x_old[:nu]))[0]
        c = np.asarray(friction_of(xq, ubed), dtype=float)
        friction = bed_operator(c) if np.any(c != 0.0) else zero
        return StepSystem(base, friction, normal, rhs, e["active"])

    # ------------------------------------------------------ structured fast assembly
    def _reference(self):
        """Element matrices shared by all cells (every cell is the same dx × dz rectangle).

        From scikit-fem's basis on cell 0: values Φ[i, c, q] and gradients dΦ[i, c, d, q]
        of the 18 local velocity functions, Ψ[k, q] of the 4 pressure functions, weights
        w[q] (3 × 3 Gauss); the same on the bed edge of cell 0.  A cell's matrices are then
        contractions with per-quadrature-point coefficients (ν_eff, advecting velocity)."""
        if hasattr(self, "_ref"):
            return self._ref
        ub, pb = self._full_u, self._full_p
        Phi = np.array([np.array(b[0])[:, 0, :] for b in ub.basis])            # (18, 2, 9)
        dPhi = np.array([np.array(b[0].grad)[:, :, 0, :] for b in ub.basis])   # (18, 2, 2, 9)
        Psi = np.array([np.array(b[0])[0, :] for b in pb.basis])               # (4, 9)
        w = np.array(ub.dx[0])                                                  # (9,)
        sym = 0.5 * (dPhi + dPhi.transpose(0, 2, 1, 3))
        ref = dict(
            Phi=Phi, dPhi=dPhi, w=w,
            mass=np.einsum("icq,jcq,q->ij", Phi, Phi, w),
            div=np.einsum("kq,jccq,q->kj", Psi, dPhi, w),
            visc=2.0 * np.einsum("icdq,jcdq,q->qij", sym, sym, w),             # (9, 18, 18)
            conv=np.einsum("icq,jcdq,q->dqij", Phi, dPhi, w),                  # (2, 9, 18, 18)
            load=np.einsum("icq,q->ci", Phi, w),                                # (2, 18)
            udofs=ub.element_dofs, pdofs=pb.element_dofs,
        )
        cell0_bed = self.bed_facets[self.mesh.f2t[0, self.bed_facets] == 0]
        fb = FacetBasis(self.mesh, self.velocity_element, facets=cell0_bed,
                        intorder=self.intorder)
        fp = fb.with_element(self.pressure_element)
        assert (fb.element_dofs[:, 0] == ub.element_dofs[:, 0]).all()
        ref.update(
            bPhi=np.array([np.array(b[0])[0, 0, :] for b in fb.basis]),           # (18, 3) u_x
            bdPhi=np.array([np.array(b[0].grad)[:, :, 0, :] for b in fb.basis]),  # (18,2,2,3)
            bPsi=np.array([np.array(b[0])[0, :] for b in fp.basis]),              # (4, 3)
            bw=np.array(fb.dx[0]),
            bx=np.array(fb.global_coordinates())[0, 0, :],                        # (3,) in cell 0
        )
        self._ref = ref
        return ref

    def cache_state(self) -> dict:
        """The assembly's cached scatter map (part of a checkpoint: the cached and the
        uncached sums differ in round-off, so a resumed run must continue with the cache)."""
        return dict(getattr(self, "_gather_cache", {}))

    def load_cache_state(self, state: dict) -> None:
        self._gather_cache = dict(state)

    def _gather(self, cells, rows_cols, vals, n):
        """Sum element entries into a CSR matrix; ``rows_cols()`` gives their COO indices.
        When the fluid cell set is the one of the previous call (layers, a quiet surface, the
        whole grid) a cached scatter map turns this into one bincount; otherwise scipy's
        COO -> CSR (building a map costs a sort, worth it only once the set repeats)."""
        key = (len(cells), hashlib.blake2b(cells.tobytes(), digest_size=16).digest())
        cache = self._gather_cache
        if cache.get("key") == key:
            if "map" not in cache:
                rows, cols = rows_cols()
                lin = rows.astype(np.int64) * n + cols.astype(np.int64)
                uniq, inverse = np.unique(lin, return_inverse=True)
                indptr = np.zeros(n + 1, dtype=np.int64)
                np.cumsum(np.bincount(uniq // n, minlength=n), out=indptr[1:])
                cache["map"] = (inverse, (uniq % n).astype(np.int32),
                                indptr.astype(np.int32), len(uniq))
            inverse, indices, indptr, nnz = cache["map"]
            data = np.bincount(inverse, weights=vals, minlength=nnz)
            return sp.csr_matrix((data, indices, indptr), shape=(n, n))
        self._gather_cache = {"key": key}
        rows, cols = rows_cols()
        return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))

    def assemble(self, active_cells, x_adv, x_old, dt, gravity, viscosity_of,
                 friction_of=None, viscosity_field=None) -> StepSystem:
        """Assemble one backward-Euler/Oseen step on the cells ``active_cells``.

        Same system as :meth:`assemble_generic` (tested to round-off) from the shared element
        matrices of :meth:`_reference`: K_e = Σ_q ν_eq K_q + Σ_{q,d} a_{d,eq} C_{dq} + M/Δt,
        gathered into one sparse matrix.  Arguments as for :meth:`assemble_generic`.
        """
        if viscosity_field is not None:
            return self.assemble_generic(active_cells, x_adv, x_old, dt, gravity,
                                         viscosity_of, friction_of, viscosity_field)
        r = self._reference()
        cells = np.asarray(active_cells, dtype=np.int64)
        nu, npr = self.n_velocity, self.n_pressure
        n = nu + npr
        ud = r["udofs"][:, cells]                                  # (18, ne)
        pd = r["pdofs"][:, cells] + nu                             # (4, ne)
        xe = x_adv[ud]                                             # (18, ne)
        grad = np.einsum("ie,icdq->ecdq", xe, r["dPhi"])          # (ne, 2, 2, 9)
        adv = np.einsum("ie,icq->ecq", xe, r["Phi"])              # (ne, 2, 9)
        nu_q = viscosity_of(strain_rate_norm(grad[:, 0, 0], grad[:, 0, 1], grad[:, 1, 0],
                                             grad[:, 1, 1]))      # (ne, 9)
        inv_dt = 0.0 if not np.isfinite(dt) else 1.0 / dt
        ne, nl = len(cells), r["mass"].shape[0]
        Ae = (nu_q @ r["visc"].reshape(-1, nl * nl)                      # Σ_q ν_eq K_q
              + adv.reshape(ne, -1) @ r["conv"].reshape(-1, nl * nl)    # Σ_dq a_deq C_dq
              ).reshape(ne, nl, nl) + inv_dt * r["mass"][None]
        De = np.broadcast_to(-r["div"], (len(cells),) + r["div"].shape)     # (ne, 4, 18)
        def rows_cols():
            ne = len(cells)
            rows = np.concatenate([np.broadcast_to(ud.T[:, :, None], Ae.shape).ravel(),
                                   np.broadcast_to(ud.T[:, :, None], (ne, 18, 4)).ravel(),
                                   np.broadcast_to(pd.T[:, :, None], De.shape).ravel()])
            cols = np.concatenate([np.broadcast_to(ud.T[:, None, :], Ae.shape).ravel(),
                                   np.broadcast_to(pd.T[:, None, :], (ne, 18, 4)).ravel(),
                                   np.broadcast_to(ud.T[:, None, :], De.shape).ravel()])
            return rows, cols

        vals = np.concatenate([Ae.ravel(), De.transpose(0, 2, 1).ravel(), De.ravel()])
        base = self._gather(cells, rows_cols, vals, n)
        rhs = np.zeros(n)
        fe = gravity[0] * r["load"][0] + gravity[1] * r["load"][1]             # (18,)
        rhs[:nu] = np.bincount(ud.ravel(), weights=np.broadcast_to(fe[:, None], ud.shape).ravel(),
                               minlength=nu)
        if inv_dt:
            me = inv_dt * (r["mass"] @ x_old[ud])                                 # (18, ne)
            rhs[:nu] += np.bincount(ud.ravel(), weights=me.ravel(), minlength=nu)
        active = self._gather_cache.get("active")
        if active is None:
            active = _sorted_union(n, ud, pd)
            self._gather_cache["active"] = active
        zero = sp.csr_matrix((n, n))
        bed_cells = cells[cells % self.nz == 0]
        if len(bed_cells) == 0:
            return StepSystem(base, zero, zero, rhs, active)
        bud = r["udofs"][:, bed_cells]                              # (18, nb)
        bpd = r["pdofs"][:, bed_cells] + nu
        bg = np.einsum("ie,icdq->ecdq", x_adv[bud], r["bdPhi"])     # (nb, 2, 2, 3)
        nu_b = viscosity_of(strain_rate_norm(bg[:, 0, 0], bg[:, 0, 1], bg[:, 1, 0],
                                             bg[:, 1, 1]))          # (nb, 3)

        def bed_operator(c):
            # ∫ c (p + 2 ν ∂x u) v_x ds on each bed edge: (nb, 18, 4) and (nb, 18, 18)
            cw = c * r["bw"][None, :]
            Bp = np.einsum("eq,iq,kq->eik", cw, r["bPhi"], r["bPsi"])
            Bv = np.einsum("eq,iq,jq->eij", 2.0 * cw * nu_b, r["bPhi"], r["bdPhi"][:, 0, 0, :])
            nb = len(bed_cells)
            rr = np.concatenate([np.broadcast_to(bud.T[:, :, None], Bv.shape).ravel(),
                                 np.broadcast_to(bud.T[:, :, None], Bp.shape).ravel()])
            cc = np.concatenate([np.broadcast_to(bud.T[:, None, :], Bv.shape).ravel(),
                                 np.broadcast_to(bpd.T[:, None, :], (nb, 18, 4)).ravel()])
            return sp.csr_matrix((np.concatenate([Bv.ravel(), Bp.ravel()]), (rr, cc)),
                                 shape=(n, n))

        def normal():
            return bed_operator(np.ones_like(nu_b))
        if friction_of is None:
            return StepSystem(base, zero, normal, rhs, active)
        xq = (bed_cells // self.nz)[:, None] * self.dx + r["bx"][None, :]
        ubed = np.einsum("ie,iq->eq", x_old[bud], r["bPhi"])
        c = np.asarray(friction_of(xq, ubed), dtype=float)
        friction = bed_operator(c) if np.any(c != 0.0) else zero
        return StepSystem(base, friction, normal, rhs, active)

    # ------------------------------------------------------------ evaluation at points
    def _locate(self, points):
        pts = np.asarray(points, dtype=float)
        sx, sz = pts[:, 0] / self.dx, pts[:, 1] / self.dz
        i = np.clip(np.floor(sx).astype(np.int64), 0, self.nx - 1)
        j = np.clip(np.floor(sz).astype(np.int64), 0, self.nz - 1)
        return i, j, sx - i, sz - j

    def _q2_values(self, x, comp, i, j):
        """(3, 3, n) nodal values of velocity component ``comp`` in cells (i, j)."""
        Ia = 2 * i[None, None, :] + np.arange(3)[:, None, None]
        Jb = 2 * j[None, None, :] + np.arange(3)[None, :, None]
        return x[2 * self._q2[Ia, Jb] + comp]

    def velocity_at(self, x, points) -> np.ndarray:
        """(n, 2) velocity (u, w) (m/s) at points (n, 2); points outside are clamped to the
        nearest cell (the polynomial of that cell is evaluated)."""
        i, j, s, t = self._locate(points)
        ls, lt = _lagrange2(s), _lagrange2(t)
        out = np.empty((len(i), 2))
        for comp in (0, 1):
            vals = self._q2_values(x, comp, i, j)
            out[:, comp] = np.einsum("abn,an,bn->n", vals, ls, lt)
        return out

    def gradient_at(self, x, points) -> np.ndarray:
        """(n, 2, 2) velocity gradient, [:, a, b] = ∂u_a/∂x_b (1/s), x_b in (x, z)."""
        i, j, s, t = self._locate(points)
        ls, lt = _lagrange2(s), _lagrange2(t)
        ds, dt_ = _lagrange2_d(s) / self.dx, _lagrange2_d(t) / self.dz
        out = np.empty((len(i), 2, 2))
        for comp in (0, 1):
            vals = self._q2_values(x, comp, i, j)
            out[:, comp, 0] = np.einsum("abn,an,bn->n", vals, ds, lt)
            out[:, comp, 1] = np.einsum("abn,an,bn->n", vals, ls, dt_)
        return out

    def pressure_at(self, x, points) -> np.ndarray:
        """(n,) kinematic pressure (m²/s²) at points, bilinear in each cell."""
        i, j, s, t = self._locate(points)
        p = x[self.n_velocity:]
        q1 = self._q1
        return ((1 - s) * (1 - t) * p[q1[i, j]] + s * (1 - t) * p[q1[i + 1, j]]
                + (1 - s) * t * p[q1[i, j + 1]] + s * t * p[q1[i + 1, j + 1]])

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
        K = kv[self._q2]
        U = [x[2 * self._q2 + c] for c in (0, 1)]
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
            x[2 * self._q2 + c] = U[c]
        known = np.zeros(self.n_velocity, dtype=bool)
        known[2 * self._q2[K]] = True
        known[2 * self._q2[K] + 1] = True
        return x, known

    # ------------------------------------------------------------------ output grid
    @property
    def vertices(self) -> np.ndarray:
        """(n_vertices, 2) vertex coordinates of the output grid (the mesh vertices)."""
        return self.mesh.p.T

    @property
    def quads(self) -> np.ndarray:
        """(ncells, 4) vertex indices of each cell, counter-clockwise for ParaView."""
        t = self.mesh.t.T
        return t[:, ::-1] if self._clockwise(t[0]) else t

    def _clockwise(self, quad) -> bool:
        p = self.mesh.p[:, quad]
        area = 0.5 * np.sum(p[0] * np.roll(p[1], -1) - np.roll(p[0], -1) * p[1])
        return area < 0

    def vertex_fields(self, x, viscosity_of) -> dict[str, np.ndarray]:
        """u, w, p, nu_eff at the mesh vertices (order of ``vertices``)."""
        pts = self.vertices
        vel = self.velocity_at(x, pts)
        grad = self.gradient_at(x, pts)
        nrm = strain_rate_norm(grad[:, 0, 0], grad[:, 0, 1], grad[:, 1, 0], grad[:, 1, 1])
        return {"u": vel[:, 0], "w": vel[:, 1], "p": self.pressure_at(x, pts),
                "nu_eff": viscosity_of(nrm)}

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
        uh = qb.interpolate(x[:self.n_velocity])
        pq = qb.with_element(self.pressure_element).interpolate(x[self.n_velocity:])
        return {"velocity_L2": np.sqrt(eu.assemble(qb, uh=uh)),
                "velocity_H1": np.sqrt(egu.assemble(qb, uh=uh)),
                "pressure_L2": np.sqrt(ep.assemble(qb, ph=pq))}


# further element pairs register themselves on import
import importlib.util as _ilu  # noqa: E402

if _ilu.find_spec("femchute.pairs") is not None:
    from . import pairs  # noqa: E402,F401
