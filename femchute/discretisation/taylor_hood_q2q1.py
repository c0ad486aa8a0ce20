"""``taylor-hood-q2q1``, the default pair: Taylor–Hood Q2–Q1 with a structured fast assembly.

Every cell of the grid is the same dx × dz rectangle, so the element matrices are computed once
on cell 0 (:meth:`TaylorHoodQ2Q1._reference`) and a step's system is a contraction of them with
per-quadrature-point coefficients (ν_eff, advecting velocity), gathered into one sparse matrix
(docs/theory-fem.md, "Mesh and elements" and "Weak form of one step").  The generic
scikit-fem assembly of :class:`~femchute.discretisation.lattice.StructuredLattice` is the
reference it is tested against (tests/test_assembly.py).
"""
from __future__ import annotations

import hashlib
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp
from skfem import ElementQuad1, FacetBasis

from ..cutcell import FluidRegion, require_region
from ..rheology import strain_rate_norm
from .assembly import (at_points, bed_coefficients, effective_viscosity, has_bed_terms, in_cells,
                       sorted_union)
from .base import register
from .lattice import Q2Lattice, lagrange2, lagrange2_d
from .system import StepSystem

__all__ = ["TaylorHoodQ2Q1"]


@register
class TaylorHoodQ2Q1(Q2Lattice):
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
    supports_graded = True
    supports_curved_bed = True

    def __init__(self, length: float, height: float, nx: int, nz: int,
                 periodic_x: bool = False, xs=None, zs=None, bed=None):
        super().__init__(length, height, nx, nz, periodic_x, xs, zs, bed)
        self._gather_cache: dict = {}
        self._ref: dict | None = None           # shared element matrices (_reference)
        self._offsets: tuple | None = None      # local dof offsets (_local_offsets)

    def make_pressure_element(self):
        return ElementQuad1()

    def velocity_dofs_of_cells(self, cells) -> np.ndarray:
        """Sorted velocity dofs that touch the given cells."""
        return sorted_union(self.n_velocity,
                             self.velocity_basis.element_dofs[:, np.asarray(cells, dtype=np.int64)])

    def pressure_at(self, x, points) -> np.ndarray:
        """(n,) kinematic pressure (m²/s²) at points, bilinear in each cell."""
        i, j, s, t = self.locate(points)
        p = x[self.n_velocity:]
        q1 = self.pressure_nodes
        return ((1 - s) * (1 - t) * p[q1[i, j]] + s * (1 - t) * p[q1[i + 1, j]]
                + (1 - s) * t * p[q1[i, j + 1]] + s * t * p[q1[i + 1, j + 1]])

    # ------------------------------------------------------ structured fast assembly
    def _reference(self):
        """Element matrices shared by all cells (every cell is the same dx × dz rectangle).

        From scikit-fem's basis on cell 0: values Φ[i, c, q] and gradients dΦ[i, c, d, q]
        of the 18 local velocity functions, Ψ[k, q] of the 4 pressure functions, weights
        w[q] (3 × 3 Gauss); the same on the bed edge of cell 0.  A cell's matrices are then
        contractions with per-quadrature-point coefficients (ν_eff, advecting velocity);
        Ψ also gives the pressure of ν_eff(|D|, p) at the points."""
        if self._ref is not None:
            return self._ref
        ub, pb = self.velocity_basis, self.pressure_basis
        Phi = np.array([np.array(b[0])[:, 0, :] for b in ub.basis])            # (18, 2, 9)
        dPhi = np.array([np.array(b[0].grad)[:, :, 0, :] for b in ub.basis])   # (18, 2, 2, 9)
        Psi = np.array([np.array(b[0])[0, :] for b in pb.basis])               # (4, 9)
        w = np.array(ub.dx[0])                                                  # (9,)
        sym = 0.5 * (dPhi + dPhi.transpose(0, 2, 1, 3))
        ref = dict(
            Phi=Phi, dPhi=dPhi, Psi=Psi, w=w,
            mass=np.einsum("icq,jcq,q->ij", Phi, Phi, w),
            div=np.einsum("kq,jccq,q->kj", Psi, dPhi, w),
            visc=2.0 * np.einsum("icdq,jcdq,q->qij", sym, sym, w),             # (9, 18, 18)
            conv=np.einsum("icq,jcdq,q->dqij", Phi, dPhi, w),                  # (2, 9, 18, 18)
            load=np.einsum("icq,q->ci", Phi, w),                                # (2, 18)
            udofs=ub.element_dofs, pdofs=pb.element_dofs,
        )
        if self.graded:
            ref.update(self._graded_reference(dPhi, Psi, w))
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

    def _graded_reference(self, dPhi, Psi, w):
        """The parts of cell 0's matrices that scale differently with a cell's size
        (docs/theory-fem.md, "Graded meshes").  With r_x = Δx/Δx_0, r_z = Δz/Δz_0 of a cell
        (an affine image of cell 0), ∂_d Φ scales as 1/r_d and the weights as r_x r_z, so

            viscous   2 Σ_q ν_q [ (r_z/r_x) K^x_q + (r_x/r_z) K^z_q + K^xz_q ],
            convection Σ_q (r_z a_x C^x_q + r_x a_z C^z_q),   divergence r_z D^x + r_x D^z,
            mass and load r_x r_z times cell 0's,

        with K^x = S_xx S_xx + ½ B B, K^z = S_zz S_zz + ½ A A, K^xz = ½ (A B + B A)
        (A = ∂_z φ_x, B = ∂_x φ_z, S the symmetric gradient: S:S = S_xx² + S_zz² + ½ (A + B)²).
        Also the per-column and per-row factors r_x, r_z."""
        Sxx, Szz = dPhi[:, 0, 0], dPhi[:, 1, 1]                             # (18, 9)
        A, B = dPhi[:, 0, 1], dPhi[:, 1, 0]
        kx = np.einsum("iq,jq,q->qij", Sxx, Sxx, w) + 0.5 * np.einsum("iq,jq,q->qij", B, B, w)
        kz = np.einsum("iq,jq,q->qij", Szz, Szz, w) + 0.5 * np.einsum("iq,jq,q->qij", A, A, w)
        kxz = 0.5 * (np.einsum("iq,jq,q->qij", A, B, w) + np.einsum("iq,jq,q->qij", B, A, w))
        return dict(visc_x=2.0 * kx, visc_z=2.0 * kz, visc_xz=2.0 * kxz,
                    div_x=np.einsum("kq,jq,q->kj", Psi, Sxx, w),
                    div_z=np.einsum("kq,jq,q->kj", Psi, Szz, w),
                    rx=self.hx / self.hx[0], rz=self.hz / self.hz[0])

    def _in_cells(self, cells):
        """Where a value of an array of values per cell of ``cells`` (first axis) is."""
        return in_cells(self, cells)

    def _cell_factors(self, r, cells):
        """(r_x, r_z) (ne,) of the cells: their size relative to cell 0 (graded grids)."""
        return r["rx"][cells // self.nz], r["rz"][cells % self.nz]

    def cache_state(self) -> dict:
        """The assembly's cached scatter map (part of a checkpoint: the cached and the
        uncached sums differ in round-off, so a resumed run must continue with the cache)."""
        return dict(self._gather_cache)

    def load_cache_state(self, state: dict) -> None:
        """Restore a :meth:`cache_state`."""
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

    def assemble_region(self, region: FluidRegion, x_adv, x_old, dt, gravity, viscosity_of,
                        friction_of=None, viscosity_field=None) -> StepSystem:
        """Assemble one backward-Euler/Oseen step on the fluid region ``region``.

        Same system as :meth:`assemble_generic` (tested to round-off) from the shared element
        matrices of :meth:`_reference`: K_e = Σ_q ν_eq K_q + Σ_{q,d} a_{d,eq} C_{dq} + M/Δt,
        gathered into one sparse matrix.  Arguments as for :meth:`assemble_generic`.
        """
        if viscosity_field is not None or self.mapped:
            return self.assemble_generic(region, x_adv, x_old, dt, gravity,
                                         viscosity_of, friction_of, viscosity_field)
        r = self._reference()
        cut = require_region(region, "TaylorHoodQ2Q1.assemble_region").cut
        cells = np.asarray(region.cells, dtype=np.int64)
        n_vel, npr = self.n_velocity, self.n_pressure
        n = n_vel + npr
        ud = r["udofs"][:, cells]                                  # (18, ne)
        pd = r["pdofs"][:, cells] + n_vel                          # (4, ne)
        inv_dt = 0.0 if not np.isfinite(dt) else 1.0 / dt
        if self.graded:
            Ae, De = self._graded_cell_matrices(r, x_adv[ud], inv_dt, viscosity_of, x_adv[pd],
                                                cells)
        else:
            Ae, De = self._cell_matrices(r, x_adv[ud], inv_dt, viscosity_of, x_adv[pd], cells)
        cut_terms = None
        if cut is not None:
            idx = np.searchsorted(cells, cut.cells)
            Ac, Dc, Mc, Lc, nu_c = self._cut_matrices(cut, x_adv[ud[:, idx]].T, inv_dt,
                                                      viscosity_of, x_adv[pd[:, idx]].T)
            Ae[idx] = Ac
            De = np.array(De)
            De[idx] = Dc
            cut_terms = (idx, Mc, Lc)

        def rows_cols():
            return self._cell_pattern(ud, pd, Ae.shape, De.shape)

        vals = np.concatenate([Ae.ravel(), De.transpose(0, 2, 1).ravel(), De.ravel()])
        base = self._gather(cells, rows_cols, vals, n)
        if cut is not None:
            base = (base + self._velocity_ghost_penalty_matrix(r, cells, cut.cells, nu_c, inv_dt, n)
                    + self._pressure_ghost_penalty_matrix(r, cells, cut.cells, nu_c, inv_dt, n))
        rhs = (self._cell_rhs(r, ud, x_old, gravity, inv_dt, n, cells) if cut_terms is None
               else self._cut_rhs(r, ud, x_old, gravity, inv_dt, n, *cut_terms, cells=cells))
        active = self._gather_cache.get("active")
        if active is None:
            active = sorted_union(n, ud, pd)
            self._gather_cache["active"] = active
        zero = sp.csr_matrix((n, n))
        bed_cells = cells[cells % self.nz == 0]
        if len(bed_cells) == 0:
            return StepSystem(base, zero, zero, rhs, active, lambda friction_of: zero)
        if (cut is not None and len(cut.bed_cells)) or self.graded:
            friction_for, normal = self._cut_bed_terms(r, bed_cells, cut, x_adv, x_old,
                                                       viscosity_of, n, zero)
        else:
            friction_for, normal = self._bed_terms(r, bed_cells, x_adv, x_old, viscosity_of,
                                                   n, zero)
        return StepSystem(base, friction_for(friction_of), normal, rhs, active, friction_for)

    def _cut_bed_terms(self, r, bed_cells, cut, x_adv, x_old, viscosity_of, n, zero):
        """:meth:`_bed_terms` with the bed edges of cut cells integrated over their wet part
        {η > 0} only (the rule of :mod:`femchute.cutcell`): the bed friction of a thin front
        must not see the pressure extrapolated below a dry part of the edge.  (On a graded
        grid also without cut cells, ``cut`` None or without bed cells: the segments carry
        each edge's own length.)"""
        has_cut = cut is not None and len(cut.bed_cells) > 0
        whole = bed_cells[~np.isin(bed_cells, cut.bed_cells)] if has_cut else bed_cells
        segments = []
        if len(whole):
            segments.append(self._bed_segment(r, whole, x_adv, x_old, viscosity_of, None))
        if has_cut:
            segments.append(self._bed_segment(r, cut.bed_cells, x_adv, x_old, viscosity_of,
                                              cut))

        def operator(coefficients):
            return sum((self._segment_operator(seg, c, n, k) for seg, (c, k) in
                        zip(segments, coefficients)), sp.csr_matrix((n, n)))

        def normal():
            return operator([(np.ones_like(seg["nu"]), None) for seg in segments])

        def friction_for(friction_of):
            if friction_of is None:
                return zero
            cks = [bed_coefficients(friction_of, seg["xq"], seg["ubed"], seg["nu"])
                   for seg in segments]
            if not any(has_bed_terms(c, k) for c, k in cks):
                return zero
            return operator(cks)
        return friction_for, normal

    def _bed_segment(self, r, cells, x_adv, x_old, viscosity_of, cut):
        """Bed-edge quadrature data of ``cells``: the reference 3-point rule (``cut`` None) or
        the cut cells' wet-part points: u_x values bPhi (nb, 18, nq), ∂x u_x bdx (nb, 18, nq),
        pressure values bPsi (nb, 4, nq), weights bw (nb, nq), x_q, uⁿ_b and ν_eff there (from
        |D| and, if the rheology needs it, the pressure of x_adv at the points)."""
        n_vel = self.n_velocity
        bud, bpd = r["udofs"][:, cells], r["pdofs"][:, cells] + n_vel
        nb = len(cells)
        if cut is None and self.graded:         # bed edges of row 0: r_z = 1, r_x per column
            rx = r["rx"][cells // self.nz]
            bPhi = np.broadcast_to(r["bPhi"], (nb,) + r["bPhi"].shape)
            bd = np.array(np.broadcast_to(r["bdPhi"], (nb,) + r["bdPhi"].shape))
            bd[:, :, :, 0] /= rx[:, None, None, None]
            bPsi = np.broadcast_to(r["bPsi"], (nb,) + r["bPsi"].shape)
            bw = rx[:, None] * r["bw"][None, :]
            xq = self.x_lines[cells // self.nz][:, None] + rx[:, None] * r["bx"][None, :]
        elif cut is None:
            bPhi = np.broadcast_to(r["bPhi"], (nb,) + r["bPhi"].shape)
            bd = np.broadcast_to(r["bdPhi"], (nb,) + r["bdPhi"].shape)
            bPsi = np.broadcast_to(r["bPsi"], (nb,) + r["bPsi"].shape)
            bw = np.broadcast_to(r["bw"], (nb, len(r["bw"])))
            xq = (cells // self.nz)[:, None] * self.dx + r["bx"][None, :]
        else:
            points = SimpleNamespace(s=cut.bed_s, t=np.zeros_like(cut.bed_s), cells=cells)
            Phi, bd, bPsi = self._cut_bases(points)
            bPhi, bw = Phi[:, :, 0, :], cut.bed_w
            if self.graded:
                i = cells // self.nz
                xq = self.x_lines[i][:, None] + cut.bed_s * self.hx[i][:, None]
            else:
                xq = ((cells // self.nz)[:, None] + cut.bed_s) * self.dx
        grad = np.einsum("ie,eicdq->ecdq", x_adv[bud], bd)
        nu_b = effective_viscosity(viscosity_of,
                                   strain_rate_norm(grad[:, 0, 0], grad[:, 0, 1],
                                                    grad[:, 1, 0], grad[:, 1, 1]),
                                   lambda: np.einsum("ke,ekq->eq", x_adv[bpd], bPsi),
                                   at_points(xq, 0.0))
        return dict(bud=bud, bpd=bpd, bPhi=bPhi, bdx=bd[:, :, 0, 0, :], bPsi=bPsi, bw=bw,
                    xq=xq, nu=nu_b, ubed=np.einsum("ie,eiq->eq", x_old[bud], bPhi))

    @staticmethod
    def _segment_operator(seg, c, n, k=None):
        """∫ c (p + 2 ν ∂x u) v_x ds (+ ∫ k u_x v_x ds with a drag coefficient k) over one
        bed segment, as an (n, n) matrix."""
        cw = c * seg["bw"]
        Bp = np.einsum("eq,eiq,ekq->eik", cw, seg["bPhi"], seg["bPsi"])
        Bv = np.einsum("eq,eiq,ejq->eij", 2.0 * cw * seg["nu"], seg["bPhi"], seg["bdx"])
        if k is not None:
            Bv = Bv + np.einsum("eq,eiq,ejq->eij", k * seg["bw"], seg["bPhi"], seg["bPhi"])
        return _bed_matrix(Bv, Bp, seg["bud"], seg["bpd"], n)

    def _cell_matrices(self, r, xe, inv_dt, viscosity_of, pe, cells):
        """Element matrices of the active cells from their velocity dof values xe (18, ne)
        and pressure dof values pe (4, ne) (the pressure of ν_eff(|D|, p), read only if the
        rheology needs it): momentum Ae (ne, 18, 18) = Σ_q ν_eq K_q + Σ_dq a_deq C_dq + M/Δt,
        and the divergence block De (ne, 4, 18) (the same in every cell); ``cells`` the grid
        cells of xe (named where ν_eff is not finite)."""
        grad = np.einsum("ie,icdq->ecdq", xe, r["dPhi"])          # (ne, 2, 2, 9)
        adv = np.einsum("ie,icq->ecq", xe, r["Phi"])              # (ne, 2, 9)
        nu_q = effective_viscosity(viscosity_of,
                                   strain_rate_norm(grad[:, 0, 0], grad[:, 0, 1],
                                                    grad[:, 1, 0], grad[:, 1, 1]),
                                   lambda: np.einsum("ke,kq->eq", pe, r["Psi"]),
                                   self._in_cells(cells))                   # (ne, 9)
        ne, nl = xe.shape[1], r["mass"].shape[0]
        Ae = (nu_q @ r["visc"].reshape(-1, nl * nl)                      # Σ_q ν_eq K_q
              + adv.reshape(ne, -1) @ r["conv"].reshape(-1, nl * nl)    # Σ_dq a_deq C_dq
              ).reshape(ne, nl, nl) + inv_dt * r["mass"][None]
        De = np.broadcast_to(-r["div"], (ne,) + r["div"].shape)            # (ne, 4, 18)
        return Ae, De

    def _graded_cell_matrices(self, r, xe, inv_dt, viscosity_of, pe, cells):
        """:meth:`_cell_matrices` on a graded grid: cell 0's matrices scaled by each cell's
        r_x, r_z (:meth:`_graded_reference`)."""
        rx, rz = self._cell_factors(r, cells)
        scale = np.stack([1.0 / rx, 1.0 / rz])                     # ∂_d scales as 1/r_d
        grad = np.einsum("ie,icdq->ecdq", xe, r["dPhi"]) * scale.T[:, None, :, None]
        adv = np.einsum("ie,icq->ecq", xe, r["Phi"])              # (ne, 2, 9)
        nu_q = effective_viscosity(viscosity_of,
                                   strain_rate_norm(grad[:, 0, 0], grad[:, 0, 1],
                                                    grad[:, 1, 0], grad[:, 1, 1]),
                                   lambda: np.einsum("ke,kq->eq", pe, r["Psi"]),
                                   self._in_cells(cells))                   # (ne, 9)
        ne, nl = xe.shape[1], r["mass"].shape[0]
        flat = nl * nl
        adv = adv * np.stack([rz, rx], axis=1)[:, :, None]         # r_x r_z / r_d
        Ae = ((nu_q * (rz / rx)[:, None]) @ r["visc_x"].reshape(-1, flat)
              + (nu_q * (rx / rz)[:, None]) @ r["visc_z"].reshape(-1, flat)
              + nu_q @ r["visc_xz"].reshape(-1, flat)
              + adv.reshape(ne, -1) @ r["conv"].reshape(-1, flat)
              ).reshape(ne, nl, nl) + (inv_dt * rx * rz)[:, None, None] * r["mass"][None]
        De = -(rz[:, None, None] * r["div_x"][None] + rx[:, None, None] * r["div_z"][None])
        return Ae, De

    @staticmethod
    def _cell_pattern(ud, pd, ae_shape, de_shape):
        """COO rows and columns of the entries [Ae, De^T, De] of the step matrix, in the
        order of the values passed to :meth:`_gather`."""
        ne = ud.shape[1]
        rows = np.concatenate([np.broadcast_to(ud.T[:, :, None], ae_shape).ravel(),
                               np.broadcast_to(ud.T[:, :, None], (ne, 18, 4)).ravel(),
                               np.broadcast_to(pd.T[:, :, None], de_shape).ravel()])
        cols = np.concatenate([np.broadcast_to(ud.T[:, None, :], ae_shape).ravel(),
                               np.broadcast_to(pd.T[:, None, :], (ne, 18, 4)).ravel(),
                               np.broadcast_to(ud.T[:, None, :], de_shape).ravel()])
        return rows, cols

    def _cell_rhs(self, r, ud, x_old, gravity, inv_dt, n, cells=None):
        """Right-hand side: body force ∫ g·v and, for finite Δt, M uⁿ/Δt."""
        n_vel = self.n_velocity
        rhs = np.zeros(n)
        fe = gravity[0] * r["load"][0] + gravity[1] * r["load"][1]             # (18,)
        if self.graded:                                     # r_x r_z times cell 0's
            area = np.prod(self._cell_factors(r, cells), axis=0)              # (ne,)
            fe = fe[:, None] * area[None, :]
            rhs[:n_vel] = np.bincount(ud.ravel(), weights=fe.ravel(), minlength=n_vel)
            if inv_dt:
                me = inv_dt * (r["mass"] @ x_old[ud]) * area[None, :]
                rhs[:n_vel] += np.bincount(ud.ravel(), weights=me.ravel(), minlength=n_vel)
            return rhs
        rhs[:n_vel] = np.bincount(ud.ravel(),
                                  weights=np.broadcast_to(fe[:, None], ud.shape).ravel(),
                                  minlength=n_vel)
        if inv_dt:
            me = inv_dt * (r["mass"] @ x_old[ud])                                 # (18, ne)
            rhs[:n_vel] += np.bincount(ud.ravel(), weights=me.ravel(), minlength=n_vel)
        return rhs

    # ------------------------------------------------------------------ cut cells
    def _local_offsets(self):
        """Lattice offsets of the local dofs, the same in every cell: (a, b, comp) of the 18
        velocity dofs (Q2 node (2i + a, 2j + b), component comp) and (a, b) of the 4 pressure
        dofs (Q1 node (i + a, j + b)), in scikit-fem's local order."""
        if self._offsets is not None:
            return self._offsets
        r = self._reference()
        inv2 = np.empty((self.velocity_nodes.size, 2), dtype=np.int64)
        inv2[self.velocity_nodes.ravel()] = np.argwhere(np.ones(self.velocity_nodes.shape,
                                                                dtype=bool))
        ud0 = r["udofs"][:, 0]
        a, b = inv2[ud0 // 2].T                                   # cell 0: i = j = 0
        inv1 = np.empty((self.pressure_nodes.size, 2), dtype=np.int64)
        inv1[self.pressure_nodes.ravel()] = np.argwhere(np.ones(self.pressure_nodes.shape,
                                                                dtype=bool))
        pa, pb = inv1[r["pdofs"][:, 0]].T
        self._offsets = (a, b, ud0 % 2, pa, pb)
        return self._offsets

    def _cut_bases(self, cut):
        """Φ (nc, 18, 2, nq), ∂Φ (nc, 18, 2, 2, nq) (physical gradient, [.., c, d, ..] =
        ∂_d of component c) and Ψ (nc, 4, nq) at the cut cells' quadrature points."""
        a, b, comp, pa, pb = self._local_offsets()
        ls, lt = lagrange2(cut.s), lagrange2(cut.t)                       # (3, nc, nq)
        ds, dt_ = lagrange2_d(cut.s) / self._hx(cut), lagrange2_d(cut.t) / self._hz(cut)
        nc, nq = cut.s.shape
        Phi = np.zeros((nc, 18, 2, nq))
        dPhi = np.zeros((nc, 18, 2, 2, nq))
        k = np.arange(18)
        Phi[:, k, comp] = (ls[a] * lt[b]).transpose(1, 0, 2)
        dPhi[:, k, comp, 0] = (ds[a] * lt[b]).transpose(1, 0, 2)
        dPhi[:, k, comp, 1] = (ls[a] * dt_[b]).transpose(1, 0, 2)
        ms, mt = np.stack([1 - cut.s, cut.s]), np.stack([1 - cut.t, cut.t])
        Psi = (ms[pa] * mt[pb]).transpose(1, 0, 2)
        return Phi, dPhi, Psi

    def _hx(self, cut):
        """Δx of the cells of a rule (a scalar, or (nc, 1) on a graded grid)."""
        return self.hx[cut.cells // self.nz][:, None] if self.graded else self.dx

    def _hz(self, cut):
        """Δz of the cells of a rule (a scalar, or (nc, 1) on a graded grid)."""
        return self.hz[cut.cells % self.nz][:, None] if self.graded else self.dz

    def _cut_scalar_bases(self, cut):
        """The 9 scalar Q2 functions φ_m (m = 3a + b for the node offset (a, b)) at the cut
        cells' quadrature points: φ (nc, 9, nq), physical gradient ∂φ (nc, 9, 2, nq), and
        the pressure functions Ψ (nc, 4, nq).  Local velocity dof k is φ_{m_k} e_{c_k}
        (:meth:`_scalar_index`)."""
        _, _, _, pa, pb = self._local_offsets()
        ls, lt = lagrange2(cut.s), lagrange2(cut.t)                       # (3, nc, nq)
        ds, dt_ = lagrange2_d(cut.s) / self._hx(cut), lagrange2_d(cut.t) / self._hz(cut)
        nc, nq = cut.s.shape
        phi = (ls[:, None] * lt[None, :]).reshape(9, nc, nq).transpose(1, 0, 2)
        dphi = np.stack([(ds[:, None] * lt[None, :]).reshape(9, nc, nq),
                         (ls[:, None] * dt_[None, :]).reshape(9, nc, nq)]).transpose(2, 1, 0, 3)
        ms, mt = np.stack([1 - cut.s, cut.s]), np.stack([1 - cut.t, cut.t])
        Psi = (ms[pa] * mt[pb]).transpose(1, 0, 2)
        return phi, dphi, Psi

    def _scalar_index(self):
        """(m, comp): the scalar function m_k = 3 a_k + b_k and the component c_k of each of
        the 18 local velocity dofs (:meth:`_local_offsets`)."""
        a, b, comp, _, _ = self._local_offsets()
        return 3 * a + b, comp

    def _cut_matrices(self, cut, xe, inv_dt, viscosity_of, pe):
        """Element matrices of the cut cells integrated over their fluid parts (the rule of
        :mod:`femchute.cutcell`), from their velocity dof values xe (nc, 18) and pressure dof
        values pe (nc, 4) (read only if the rheology needs the pressure): momentum Ae,
        divergence De, mass M (nc, 18, 18) and load (nc, 2, 18).

        Contracted on the 9 scalar functions and scattered to the 18 vector dofs (dof
        k = φ_{m_k} e_{c_k}): mass δ_{c_i c_j} ∫φ_a φ_b, viscous 2 ∫ν D(φ_i):D(φ_j) =
        ∫ν (δ_{c_i c_j} ∇φ_a·∇φ_b + ∂_{c_j}φ_a ∂_{c_i}φ_b), convection
        δ_{c_i c_j} ∫φ_a (a·∇)φ_b, divergence −∫ψ_k ∂_{c_j}φ_b (a = m_i, b = m_j)."""
        phi, dphi, Psi = self._cut_scalar_bases(cut)
        m, comp = self._scalar_index()
        w = cut.w
        nc = len(w)
        xs = np.zeros((nc, 2, 9))
        xs[:, comp, m] = xe                                     # nodal values per component
        grad = np.einsum("ecm,emdq->ecdq", xs, dphi)
        adv = np.einsum("ecm,emq->ecq", xs, phi)
        nu_q = effective_viscosity(viscosity_of,
                                   strain_rate_norm(grad[:, 0, 0], grad[:, 0, 1],
                                                    grad[:, 1, 0], grad[:, 1, 1]),
                                   lambda: np.einsum("ek,ekq->eq", pe, Psi),
                                   self._in_cells(cut.cells))               # (nc, nq)
        pw = phi * w[:, None, :]
        mass_s = np.einsum("eaq,ebq->eab", pw, phi)
        visc_s = np.einsum("eadq,ebfq->edfab", dphi * (nu_q * w)[:, None, None, :], dphi)
        conv_s = np.einsum("eaq,ebq->eab", pw, np.einsum("edq,ebdq->ebq", adv, dphi))
        div_s = np.einsum("ekq,ebdq->ekdb", Psi * w[:, None, :], dphi)      # (nc, 4, 2, 9)
        mi, mj = m[:, None], m[None, :]
        same = comp[:, None] == comp[None, :]
        mass = np.where(same, mass_s[:, mi, mj], 0.0)
        Ae = (np.where(same, (visc_s[:, 0, 0] + visc_s[:, 1, 1])[:, mi, mj] + conv_s[:, mi, mj],
                       0.0)
              + visc_s[:, comp[None, :], comp[:, None], mi, mj]
              + inv_dt * mass)
        De = -div_s[:, :, comp, m]
        load = np.zeros((nc, 2, 18))
        load[:, comp, np.arange(18)] = pw.sum(axis=2)[:, m]
        nu_mean = np.sum(nu_q * w, axis=1) / np.maximum(np.sum(w, axis=1), 1e-300)
        return Ae, De, mass, load, nu_mean

    def _face_jumps(self, normal: int):
        """Reference ghost-penalty matrices of a face between cell A and its neighbour B
        across x (normal 0) or z (normal 1): (36, 36) arrays G_k = ∫_F [∂ⁿᵏφ_α][∂ⁿᵏφ_β] ds
        for k = 1, 2 (local dofs of A then B; the same for every face of the grid)."""
        key = ("_faces", normal)
        if key in self.__dict__:
            return self.__dict__[key]
        a, b, comp, _, _ = self._local_offsets()
        gp, gw = np.polynomial.legendre.leggauss(3)
        gp, gw = 0.5 * (gp + 1), 0.5 * gw
        h, length = (self.dx, self.dz) if normal == 0 else (self.dz, self.dx)
        if self.graded:                 # unit sizes, scaled per face (_graded_face_values)
            h = length = 1.0
        along, across = (b, a) if normal == 0 else (a, b)
        tang = lagrange2(gp)[along]                                  # (18, 3)
        d1 = [lagrange2_d(np.array([1.0]))[across, 0], lagrange2_d(np.array([0.0]))[across, 0]]
        d2 = np.array([4.0, -8.0, 4.0])[across]
        out = []
        for k, dA, dB in ((1, d1[0] / h, d1[1] / h), (2, d2 / h**2, d2 / h**2)):
            J = np.concatenate([-dA[:, None] * tang, dB[:, None] * tang])   # (36, 3)
            same = np.equal.outer(np.tile(comp, 2), np.tile(comp, 2))
            out.append(np.einsum("aq,bq,q->ab", J, J, gw * length) * same)
        self.__dict__[key] = out
        return out

    def _cut_faces(self, cells, cut_cells, nu_cut):
        """The faces of the ghost penalty: for each direction (normal 0: across x, 1: across
        z) the cells A whose face with B = A + step has a cut cell on one side and an active
        cell on both, with h and ν_F, the mean ν_eff of the face's cut cells (one or two)."""
        nz = self.nz
        active = np.zeros(self.ncells, dtype=bool)
        active[cells] = True
        is_cut = np.zeros(self.ncells, dtype=bool)
        is_cut[cut_cells] = True
        nu_cell = np.zeros(self.ncells)
        nu_cell[cut_cells] = nu_cut
        for normal, step, h in ((0, nz, self.dx), (1, 1, self.dz)):
            A = np.concatenate([cut_cells, cut_cells - step])
            ok = (A >= 0) & (A + step < self.ncells)
            if normal == 1:
                ok &= (A % nz) != nz - 1
            A = np.unique(A[ok])
            A = A[active[A] & active[A + step]]
            if len(A) == 0:
                continue
            B = A + step
            nu_a = np.where(is_cut[A], nu_cell[A], nu_cell[B])    # one of the two is cut
            nu_b = np.where(is_cut[B], nu_cell[B], nu_cell[A])
            yield normal, h, A, B, 0.5 * (nu_a + nu_b)

    def _velocity_ghost_penalty_matrix(self, r, cells, cut_cells, nu_cut, inv_dt, n):
        """Ghost penalty on the faces of cut cells with their active neighbours:
        γ Σ_F Σ_k (ν_F h^{2k−1} + h^{2k+1}/Δt) ∫_F [∂ⁿᵏu]·[∂ⁿᵏv] ds (k = 1, 2), which
        controls the velocity polynomial of a cell with a small fluid part from its
        neighbours and vanishes on fields that are one polynomial across the face (so the
        layer, film and still-pool solutions are unchanged).  ν_F is the mean ν_eff of the
        face's cut cells (one or two).  Vectorised over the faces; only the entries of the
        same velocity component (those the face matrices do not zero) are scattered."""
        rows, cols, vals = [], [], []
        for normal, h, A, B, nu_f in self._cut_faces(cells, cut_cells, nu_cut):
            a_idx, b_idx, g1, g2 = self._face_jump_entries(normal)
            dofs = np.concatenate([r["udofs"][:, A], r["udofs"][:, B]]).T   # (nf, 36)
            if self.graded:
                vals.append(self._graded_face_values(normal, A, B, a_idx, b_idx, g1, g2,
                                                     nu_f, inv_dt))
                rows.append(dofs[:, a_idx].ravel())
                cols.append(dofs[:, b_idx].ravel())
                continue
            c1 = self.ghost_penalty_coefficient * (nu_f * h + h**3 * inv_dt)
            c2 = self.ghost_penalty_coefficient * (nu_f * h**3 + h**5 * inv_dt)
            vals.append((c1[:, None] * g1[None, :] + c2[:, None] * g2[None, :]).ravel())
            rows.append(dofs[:, a_idx].ravel())
            cols.append(dofs[:, b_idx].ravel())
        if not vals:
            return sp.csr_matrix((n, n))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))), shape=(n, n))

    def _pressure_ghost_penalty_matrix(self, r, cells, cut_cells, nu_cut, inv_dt, n):
        """The pressure block of the ghost penalty on the same faces,
        −γ_p Σ_F h³/(ν_F + h²/Δt) ∫_F [∂ₙp][∂ₙq] ds (the Q1 pressure is continuous, so
        only its normal derivative jumps); it vanishes on a pressure linear across the face
        (hydrostatic).  Equal to the generic assembly's (``cut_generic``) to round-off."""
        if not self.pressure_ghost_penalty_coefficient:
            return sp.csr_matrix((n, n))
        rows, cols, vals = [], [], []
        for normal, h, A, B, nu_f in self._cut_faces(cells, cut_cells, nu_cut):
            G = self._pressure_face_jump(normal)                              # (8, 8)
            if self.graded:             # unit sizes: scale by the cells' own (see below)
                hA, hB, length, h = self._face_sizes(normal, A, B)
                sc = np.concatenate([np.repeat(1.0 / hA[:, None], 4, 1),
                                     np.repeat(1.0 / hB[:, None], 4, 1)], axis=1)
                G = G[None] * sc[:, :, None] * sc[:, None, :] * length[:, None, None]
            c = -self.pressure_ghost_penalty_coefficient * h**3 / (nu_f + h**2 * inv_dt)
            dofs = np.concatenate([r["pdofs"][:, A], r["pdofs"][:, B]]).T + self.n_velocity
            vals.append((c[:, None, None] * G[None]).ravel())
            rows.append(np.repeat(dofs, 8, axis=1).ravel())
            cols.append(np.tile(dofs, (1, 8)).ravel())
        if not vals:
            return sp.csr_matrix((n, n))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))), shape=(n, n))

    def _pressure_face_jump(self, normal: int):
        """(8, 8) ∫_F [∂ₙψ_α][∂ₙψ_β] ds of the Q1 pressure functions of cells A then B across
        a face of normal x (0) or z (1)."""
        key = ("_pfaces", normal)
        if key in self.__dict__:
            return self.__dict__[key]
        _, _, _, pa, pb = self._local_offsets()
        gp, gw = np.polynomial.legendre.leggauss(2)
        gp, gw = 0.5 * (gp + 1), 0.5 * gw
        h, length = (self.dx, self.dz) if normal == 0 else (self.dz, self.dx)
        if self.graded:                 # unit sizes, scaled per face
            h = length = 1.0
        along, across = (pb, pa) if normal == 0 else (pa, pb)
        tang = np.stack([1 - gp, gp])[along]                          # (4, 2)
        d = np.array([-1.0, 1.0])[across] / h                         # (4,)
        J = np.concatenate([-d[:, None] * tang, d[:, None] * tang])   # (8, 2)
        out = np.einsum("aq,bq,q->ab", J, J, gw * length)
        self.__dict__[key] = out
        return out

    def _face_sizes(self, normal, A, B):
        """Per face between cells A and B across x (normal 0) or z (1) of a graded grid: the
        heights hA, hB of the two cells over the face, the face length and h_F = (hA + hB)/2
        (the size of the penalty's coefficients, as in the generic assembly)."""
        if normal == 0:
            hA, hB, length = self.hx[A // self.nz], self.hx[B // self.nz], self.hz[A % self.nz]
        else:
            hA, hB, length = self.hz[A % self.nz], self.hz[B % self.nz], self.hx[A // self.nz]
        return hA, hB, length, 0.5 * (hA + hB)

    def _graded_face_values(self, normal, A, B, a_idx, b_idx, g1, g2, nu_f, inv_dt):
        """The velocity ghost-penalty entries of faces of a graded grid: the face matrices of
        unit size (:meth:`_face_jumps` on a grid with h = |F| = 1) with the k-th normal
        derivative of each side scaled by its own height, 1/h_A^k, 1/h_B^k, times |F|, and
        the coefficients of h_F."""
        hA, hB, length, h = self._face_sizes(normal, A, B)
        side_a, side_b = a_idx >= 18, b_idx >= 18                 # local dof of cell B?
        out = 0.0
        for k, g, coef in ((1, g1, nu_f * h + h**3 * inv_dt),
                           (2, g2, nu_f * h**3 + h**5 * inv_dt)):
            sa = np.where(side_a[None, :], hB[:, None] ** -k, hA[:, None] ** -k)
            sb = np.where(side_b[None, :], hB[:, None] ** -k, hA[:, None] ** -k)
            gamma = self.ghost_penalty_coefficient
            out = out + (gamma * coef * length)[:, None] * g[None, :] * sa * sb
        return out.ravel()

    def _face_jump_entries(self, normal: int):
        """The entries of the face matrices :meth:`_face_jumps` that are not zero by the
        component mask: local indices (a, b) into the 36 dofs of the face's two cells and
        the values G_1[a, b], G_2[a, b] (row-major order)."""
        key = ("_face_entries", normal)
        if key not in self.__dict__:
            G1, G2 = self._face_jumps(normal)
            a_idx, b_idx = np.nonzero((G1 != 0.0) | (G2 != 0.0))
            self.__dict__[key] = (a_idx, b_idx, G1[a_idx, b_idx], G2[a_idx, b_idx])
        return self.__dict__[key]

    def _cut_rhs(self, r, ud, x_old, gravity, inv_dt, n, idx, mass_cut, load_cut, cells=None):
        """:meth:`_cell_rhs` with the cut cells' load and mass over their fluid parts."""
        n_vel = self.n_velocity
        fe = np.repeat((gravity[0] * r["load"][0] + gravity[1] * r["load"][1])[:, None],
                       ud.shape[1], axis=1)                                  # (18, ne)
        area = np.prod(self._cell_factors(r, cells), axis=0) if self.graded else None
        if area is not None:
            fe = fe * area[None, :]
        fe[:, idx] = (gravity[0] * load_cut[:, 0] + gravity[1] * load_cut[:, 1]).T
        if inv_dt:
            me = inv_dt * (r["mass"] @ x_old[ud])                               # (18, ne)
            if area is not None:
                me = me * area[None, :]
            me[:, idx] = inv_dt * np.einsum("eij,je->ie", mass_cut, x_old[ud[:, idx]])
            fe = fe + me
        rhs = np.zeros(n)
        rhs[:n_vel] = np.bincount(ud.ravel(), weights=fe.ravel(), minlength=n_vel)
        return rhs

    def _bed_terms(self, r, bed_cells, x_adv, x_old, viscosity_of, n, zero):
        """(friction_for, normal): a function friction_of -> the bed friction matrix
        (``zero`` without friction) and a function that builds the normal-force operator (the
        bed term with c_F = 1), both from the bed data (ν_eff, x_q, uⁿ_b) of this assembly."""
        n_vel = self.n_velocity
        bud = r["udofs"][:, bed_cells]                              # (18, nb)
        bpd = r["pdofs"][:, bed_cells] + n_vel
        bg = np.einsum("ie,icdq->ecdq", x_adv[bud], r["bdPhi"])     # (nb, 2, 2, 3)
        nu_b = effective_viscosity(viscosity_of,
                                   strain_rate_norm(bg[:, 0, 0], bg[:, 0, 1],
                                                    bg[:, 1, 0], bg[:, 1, 1]),
                                   lambda: np.einsum("ke,kq->eq", x_adv[bpd], r["bPsi"]),
                                   self._in_cells(bed_cells))               # (nb, 3)

        def normal():
            return self._bed_operator(r, np.ones_like(nu_b), nu_b, bud, bpd, n)
        points = []

        def friction_for(friction_of):
            if friction_of is None:
                return zero
            if not points:
                points.extend([(bed_cells // self.nz)[:, None] * self.dx + r["bx"][None, :],
                               np.einsum("ie,iq->eq", x_old[bud], r["bPhi"])])
            c, k = bed_coefficients(friction_of, *points, nu_b)
            return (self._bed_operator(r, c, nu_b, bud, bpd, n, k) if has_bed_terms(c, k)
                    else zero)
        return friction_for, normal

    @staticmethod
    def _bed_operator(r, c, nu_b, bud, bpd, n, k=None):
        """∫ c (p + 2 ν ∂x u) v_x ds (+ ∫ k u_x v_x ds with a drag coefficient k) on each
        bed edge: (nb, 18, 4) and (nb, 18, 18), summed into an (n, n) matrix."""
        cw = c * r["bw"][None, :]
        Bp = np.einsum("eq,iq,kq->eik", cw, r["bPhi"], r["bPsi"])
        Bv = np.einsum("eq,iq,jq->eij", 2.0 * cw * nu_b, r["bPhi"], r["bdPhi"][:, 0, 0, :])
        if k is not None:
            Bv = Bv + np.einsum("eq,iq,jq->eij", k * r["bw"][None, :], r["bPhi"], r["bPhi"])
        return _bed_matrix(Bv, Bp, bud, bpd, n)


def _bed_matrix(Bv, Bp, bud, bpd, n):
    """The (n, n) matrix of bed-edge blocks Bv (nb, 18, 18: velocity–velocity) and
    Bp (nb, 18, 4: velocity–pressure) of the edges with velocity dofs bud (18, nb) and
    pressure dofs bpd (4, nb)."""
    nb = bud.shape[1]
    rr = np.concatenate([np.broadcast_to(bud.T[:, :, None], Bv.shape).ravel(),
                         np.broadcast_to(bud.T[:, :, None], Bp.shape).ravel()])
    cc = np.concatenate([np.broadcast_to(bud.T[:, None, :], Bv.shape).ravel(),
                         np.broadcast_to(bpd.T[:, None, :], (nb, 18, 4)).ravel()])
    return sp.csr_matrix((np.concatenate([Bv.ravel(), Bp.ravel()]), (rr, cc)), shape=(n, n))
