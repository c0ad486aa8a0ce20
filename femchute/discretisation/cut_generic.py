"""Cut cells for every pair on the structured grid, through the pair's own scikit-fem elements.

A step on a :class:`~femchute.cutcell.FluidRegion` with cut cells is assembled as

* the full cells: scikit-fem's generic assembly (:meth:`StructuredLattice.assemble_generic`);
* the cut cells' fluid parts: the weak form of docs/theory-fem.md integrated with the sub-cell
  rule of :mod:`femchute.cutcell`, the velocity and pressure elements' reference bases
  (``gbasis``) evaluated at the rule's points; a pair whose grid cell is made of several mesh
  elements splits the rule among them (:meth:`StructuredLattice.cut_groups`, the two
  triangles of a P2–P1 cell);
* the wet part {η > 0} of the cut cells' bed edges (bed pressure, normal viscous stress,
  friction and drag as on whole cells);
* the CutFEM ghost penalty, velocity and pressure, on the faces of the cut cells' mesh
  elements (docs/theory-surface.md, "Cut cells"; h the element's height over the face,
  Δx Δz/|F| on the structured grid, the mean of the two cells' heights on a graded one).

The second normal derivative is the difference of first normal derivatives at the face and at
a point ½ h inside the element along the normal: exact for the shipped elements, whose first
normal derivative is at most linear along the normal (Q2, P2).  Pressure dofs are kept when a
mesh element holding them has a fluid fraction of at least the region's floor
(``CutQuadrature.min_fraction``): a triangle of a cut cell may be dry, and its pressure vertex
would then have an empty row.  :class:`~femchute.discretisation.taylor_hood_q2q1.TaylorHoodQ2Q1`
has a faster assembly of the same terms, tested against this one to round-off.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..rheology import strain_rate_norm
from ..cutcell import FluidRegion, require_region
from .assembly import at_points, bed_coefficients, effective_viscosity, has_bed_terms, sorted_union
from .system import StepSystem

__all__ = ["assemble_cut", "basis_at", "ghost_penalty_matrix", "reference_points"]


def reference_points(disc, elems, xg):
    """Reference coordinates (2, m, nq) of the global points ``xg`` (2, m, nq) in the mesh
    elements ``elems`` (m,), by the affine map of the element (triangles; the quads of the
    grid are rectangles, whose bilinear map is affine); points may lie outside the element
    (its polynomials are then extended), unlike scikit-fem's clipped Newton ``invF``."""
    mesh = disc.logical_mesh        # the grid's cells (mapped by the mesh on a curved bed)
    inv = np.linalg.inv(_logical_affine(disc, elems))                  # (m, 2, 2)
    origin = mesh.p[:, mesh.t[0, elems]]                               # (2, m)
    return np.einsum("mij,jmq->imq", inv, xg - origin[:, :, None])


def basis_at(disc, elems, xg):
    """Velocity values Φ (m, nl, 2, nq), physical gradients ∂Φ (m, nl, 2, 2, nq) ([.., c, d,
    ..] = ∂_d of component c) and pressure values Ψ (m, np, nq) of the local basis functions
    of mesh elements ``elems`` at global points ``xg`` (2, m, nq), in the local order of the
    pair's full bases (``element_dofs``)."""
    X = reference_points(disc, elems, xg)
    mapping = disc.velocity_basis.mapping
    ue, pe = disc.velocity_element, disc.pressure_element
    fields = [ue.gbasis(mapping, X, k, tind=elems)[0] for k in range(disc.velocity_basis.Nbfun)]
    Phi = np.stack([np.asarray(f) for f in fields]).transpose(2, 0, 1, 3)
    dPhi = np.stack([np.asarray(f.grad) for f in fields]).transpose(3, 0, 1, 2, 4)
    Psi = np.stack([np.asarray(pe.gbasis(mapping, X, k, tind=elems)[0])
                    for k in range(disc.pressure_basis.Nbfun)]).transpose(1, 0, 2)
    return Phi, dPhi, Psi


def _global_points(disc, cells, s, t):
    """(2, m, nq) coordinates of the local cell coordinates s, t (m, nq) of grid cells."""
    i, j = cells // disc.nz, cells % disc.nz
    if disc.graded:
        return np.stack([disc.x_lines[i][:, None] + s * disc.hx[i][:, None],
                         disc.z_lines[j][:, None] + t * disc.hz[j][:, None]])
    return np.stack([(i[:, None] + s) * disc.dx, (j[:, None] + t) * disc.dz])


def _viscosity(viscosity_of, viscosity_field, xg, grad, pressure):
    """ν_eff (m²/s) at points: viscosity_field(x, z) if given, else from |D| and p."""
    if viscosity_field is not None:
        return np.broadcast_to(viscosity_field(xg[0], xg[1]), xg.shape[1:])
    return effective_viscosity(viscosity_of, strain_rate_norm(grad[:, 0, 0], grad[:, 0, 1],
                                                              grad[:, 1, 0], grad[:, 1, 1]),
                               pressure, at_points(xg[0], xg[1]))


def _group_terms(disc, group, x_adv, x_old, inv_dt, gravity, visc):
    """Matrix entries, right-hand side and per-element data of one group of cut elements
    (elems, cells, s, t, w) integrated over their fluid parts."""
    elems, cells, s, t, w = group
    n_vel = disc.n_velocity
    ud = disc.velocity_basis.element_dofs[:, elems]                          # (nl, m)
    pd = disc.pressure_basis.element_dofs[:, elems] + n_vel                  # (np, m)
    xg = _global_points(disc, cells, s, t)
    Phi, dPhi, Psi = basis_at(disc, elems, xg)
    if disc.mapped:         # the rule's weights are of the grid cell: times det J/(Δs Δn)
        w = w * _stretch(disc, elems, cells, xg)
    xe = x_adv[ud].T
    grad = np.einsum("ek,ekcdq->ecdq", xe, dPhi)
    adv = np.einsum("ek,ekcq->ecq", xe, Phi)
    nu_q = _viscosity(*visc, xg, grad,
                      lambda: np.einsum("ek,ekq->eq", x_adv[pd].T, Psi))
    sym = 0.5 * (dPhi + dPhi.transpose(0, 1, 3, 2, 4))
    mass = np.einsum("eicq,ejcq,eq->eij", Phi, Phi, w, optimize=True)
    Ae = (2.0 * np.einsum("eq,eicdq,ejcdq->eij", nu_q * w, sym, sym, optimize=True)
          + np.einsum("edq,eicq,ejcdq->eij", adv * w[:, None, :], Phi, dPhi, optimize=True)
          + inv_dt * mass)
    De = -np.einsum("ekq,ejccq,eq->ekj", Psi, dPhi, w, optimize=True)   # (m, np, nl)
    load = np.einsum("eicq,eq->eci", Phi, w, optimize=True)             # (m, 2, nl)
    fe = gravity[0] * load[:, 0] + gravity[1] * load[:, 1]
    if inv_dt:
        fe = fe + inv_dt * np.einsum("eij,je->ei", mass, x_old[ud])
    area = w.sum(axis=1)
    return dict(
        rows=[_rows(ud, ud), _rows(ud, pd), _rows(pd, ud)],
        cols=[_cols(ud, ud), _cols(ud, pd), _cols(pd, ud)],
        vals=[Ae.ravel(), De.transpose(0, 2, 1).ravel(), De.ravel()],
        rhs=(ud.T.ravel(), fe.ravel()), elems=elems, cells=cells, ud=ud, pd=pd, area=area,
        nu_mean=np.sum(nu_q * w, axis=1) / np.maximum(area, 1e-300))


def _stretch(disc, elems, cells, xg):
    """(m, nq) area ratio det J/(Δs Δn) of the mapped mesh at the grid points xg (2, m, nq)
    of mesh elements ``elems`` (grid cells ``cells``)."""
    X = reference_points(disc, elems, xg)
    det = np.abs(np.asarray(disc.velocity_basis.mapping.detDF(X, tind=elems)))
    hx, hz = disc.cell_sizes(cells)
    return det / (hx * hz)[:, None]


def _bed_tangents(disc, elems, cells, xg):
    """(t (2, m, nq), stretch (m, nq)) on the bed edges of a curved bed's grid: the unit
    tangent ∂X/∂s/|∂X/∂s| of the mapped mesh at the grid points xg and the length ratio
    |∂X/∂s| (physical length per unit arc length of the grid; on a straight bed t = (1, 0)
    and the ratio 1).  ∂X/∂s = DF A⁻¹ e_s, A the affine map from the reference element to
    the grid cell (its first reference axis need not be the cell's s axis)."""
    X = reference_points(disc, elems, xg)
    DF = np.asarray(disc.velocity_basis.mapping.DF(X, tind=elems))         # (2, 2, m, nq)
    d_ref = np.linalg.inv(_logical_affine(disc, elems))[:, :, 0]           # (m, 2): A⁻¹ e_s
    d_s = np.einsum("ijmq,mj->imq", DF, d_ref)
    norm = np.linalg.norm(d_s, axis=0)
    return d_s / norm, norm


def _logical_affine(disc, elems):
    """(m, 2, 2) the affine map A of the mesh elements ``elems`` from the reference element to
    the grid cell (triangles; the quads of the grid are rectangles, whose bilinear map is
    affine): its columns are the edges from vertex 0 to the reference (1, 0) and (0, 1)
    vertices, 1 and 2 (triangle) or 1 and 3 (quad)."""
    mesh = disc.logical_mesh
    p = mesh.p[:, mesh.t[:, elems]]                                   # (2, nv, m)
    second = 2 if mesh.t.shape[0] == 3 else 3
    return np.stack([p[:, 1] - p[:, 0], p[:, second] - p[:, 0]], axis=1).transpose(2, 0, 1)


def _rows(a, b):
    return np.broadcast_to(a.T[:, :, None], (a.shape[1], a.shape[0], b.shape[0])).ravel()


def _cols(a, b):
    return np.broadcast_to(b.T[:, None, :], (a.shape[1], a.shape[0], b.shape[0])).ravel()


def _bed_terms(disc, cut, x_adv, x_old, visc, friction_of, n, zero):
    """(friction, normal) of the wet parts of the cut cells' bed edges: ∫ c (p + 2 ν ∂x u_x)
    v_x ds (+ ∫ k u_x v_x ds) with c, k from ``friction_of`` (friction) or c = 1 (normal)."""
    n_vel = disc.n_velocity
    elems = disc.cut_bed_elements(cut.bed_cells)
    ud = disc.velocity_basis.element_dofs[:, elems]
    pd = disc.pressure_basis.element_dofs[:, elems] + n_vel
    xg = _global_points(disc, cut.bed_cells, cut.bed_s, np.zeros_like(cut.bed_s))
    Phi, dPhi, Psi = basis_at(disc, elems, xg)
    grad = np.einsum("ke,ekcdq->ecdq", x_adv[ud], dPhi)
    nu_b = _viscosity(*visc, xg, grad, lambda: np.einsum("ke,ekq->eq", x_adv[pd], Psi))
    if disc.mapped:         # v·t and t·∇u t along the mapped bed, the edge's true length
        t, stretch = _bed_tangents(disc, elems, cut.bed_cells, xg)
        phx = np.einsum("eicq,ceq->eiq", Phi, t)
        dxx = np.einsum("eicdq,ceq,deq->eiq", dPhi, t, t)
        w = cut.bed_w * stretch
    else:
        phx, dxx, w = Phi[:, :, 0, :], dPhi[:, :, 0, 0, :], cut.bed_w

    def operator(c, k=None):
        cw = c * w
        Bv = np.einsum("eq,eiq,ejq->eij", 2.0 * cw * nu_b, phx, dxx)
        if k is not None:
            Bv = Bv + np.einsum("eq,eiq,ejq->eij", k * w, phx, phx)
        Bp = np.einsum("eq,eiq,ekq->eik", cw, phx, Psi)
        return sp.csr_matrix((np.concatenate([Bv.ravel(), Bp.ravel()]),
                              (np.concatenate([_rows(ud, ud), _rows(ud, pd)]),
                               np.concatenate([_cols(ud, ud), _cols(ud, pd)]))), shape=(n, n))

    normal = operator(np.ones_like(w))
    if friction_of is None:
        return zero, normal
    ubed = np.einsum("ke,ekq->eq", x_old[ud], phx)
    c, k = bed_coefficients(friction_of, xg[0], ubed, nu_b)
    return (operator(c, k) if has_bed_terms(c, k) else zero), normal


def _faces(disc, cut_elems, active_elems):
    """Interior faces of the mesh with a cut element on one side and an active element on
    both: (faces, A, B) with the normal of each face oriented from element A to B."""
    mesh = disc.mesh
    faces = np.unique(mesh.t2f[:, cut_elems])
    A, B = mesh.f2t[0, faces], mesh.f2t[1, faces]
    active = np.zeros(mesh.t.shape[1], dtype=bool)
    active[active_elems] = True
    ok = (B >= 0) & active[A] & active[np.maximum(B, 0)]
    return faces[ok], A[ok], B[ok]


def _normal_derivatives(disc, elems, xq, normal, inward):
    """First and second normal derivatives (m, nl, 2, nq) of the velocity basis of ``elems``
    at face points xq (2, m, nq), along ``normal`` (2, m); the second by the difference with
    the first at xq + inward·normal (inward a signed distance into the element)."""
    def first(points):
        _, dPhi, _ = basis_at(disc, elems, points)
        return np.einsum("elcdq,de->elcq", dPhi, normal)
    d1 = first(xq)
    d1_in = first(xq + inward[None, :, None] * normal[:, :, None])
    return d1, (d1_in - d1) / inward[:, None, None, None]


def _element_areas(disc, elems):
    """Areas (m²) of mesh elements (the rectangles of a quad grid)."""
    hx, hz = disc.cell_sizes(elems)
    return hx * hz


def ghost_penalty_matrix(disc, cut_elems, active_elems, nu_of, inv_dt, n):
    """The ghost-penalty matrix (docs/theory-surface.md, "Cut cells"): velocity block
    γ Σ_F Σ_k (ν_F h^{2k−1} + h^{2k+1}/Δt) ∫_F [∂ⁿᵏu]·[∂ⁿᵏv] ds, k = 1, 2, and the pressure
    block, on the faces of ``cut_elems``; ``nu_of`` (n_elements,) the mean ν_eff of the cut
    elements' fluid parts, NaN elsewhere."""
    faces, A, B = _faces(disc, cut_elems, active_elems)
    if len(faces) == 0:
        return sp.csr_matrix((n, n))
    mesh = disc.logical_mesh        # the faces in grid coordinates (as the rule's points)
    p0, p1 = mesh.p[:, mesh.facets[0, faces]], mesh.p[:, mesh.facets[1, faces]]
    length = np.linalg.norm(p1 - p0, axis=0)
    normal = np.array([p1[1] - p0[1], p0[0] - p1[0]]) / length
    towards_b = mesh.p[:, mesh.t[:, B]].mean(axis=1) - mesh.p[:, mesh.t[:, A]].mean(axis=1)
    normal = normal * np.sign(np.sum(normal * towards_b, axis=0))
    gp, gw = np.polynomial.legendre.leggauss(3)
    gp, gw = 0.5 * (gp + 1), 0.5 * gw
    xq = p0[:, :, None] + (p1 - p0)[:, :, None] * gp
    if disc.graded:         # quads of a graded grid: the mean of the two heights over the face
        h = 0.5 * (_element_areas(disc, A) + _element_areas(disc, B)) / length
    else:
        h = disc.dx * disc.dz / length
    dA1, dA2 = _normal_derivatives(disc, A, xq, normal, -0.5 * h)
    dB1, dB2 = _normal_derivatives(disc, B, xq, normal, 0.5 * h)
    nA, nB = nu_of[A], nu_of[B]
    nu_f = 0.5 * (np.where(np.isnan(nA), nB, nA) + np.where(np.isnan(nB), nA, nB))
    nu_f = np.nan_to_num(nu_f)
    gamma = disc.ghost_penalty_coefficient
    udofs = disc.velocity_basis.element_dofs
    dofs = np.concatenate([udofs[:, A], udofs[:, B]])
    G = 0.0
    for k, jA, jB in ((1, dA1, dB1), (2, dA2, dB2)):
        J = np.concatenate([jA, -jB], axis=1)                          # (nf, 2 nl, 2, nq)
        c = gamma * (nu_f * h ** (2 * k - 1) + h ** (2 * k + 1) * inv_dt)
        G = G + np.einsum("f,facq,fbcq,q->fab", c * length, J, J, gw, optimize=True)
    G = sp.csr_matrix((np.ravel(G), (_rows(dofs, dofs), _cols(dofs, dofs))), shape=(n, n))
    return G + _pressure_ghost_penalty_matrix(disc, A, B, xq, normal, h, length, gw, nu_f,
                                              inv_dt, n)


def _pressure_ghost_penalty_matrix(disc, A, B, xq, normal, h, length, gw, nu_f, inv_dt, n):
    """The pressure block of the ghost penalty, −γ_p Σ_F Σ_j h^{2j+1}/(ν_F + h²/Δt)
    ∫_F [∂ⁿʲp][∂ⁿʲq] ds: j = 1 for a continuous pressure (its jump is zero), j = 0, 1 for a
    discontinuous one.  The first normal derivative is the difference quotient of the values
    at the face and ½ h inside, exact for the shipped pressures (linear along the normal)."""
    gamma = disc.pressure_ghost_penalty_coefficient
    if not gamma:
        return sp.csr_matrix((n, n))

    def values(elems, points):
        return basis_at(disc, elems, points)[2]                         # (nf, np, nq)

    def inside(sign):
        return xq + sign * 0.5 * h[None, :, None] * normal[:, :, None]

    pA, pB = values(A, xq), values(B, xq)
    dA = (values(A, inside(-1.0)) - pA) / (-0.5 * h[:, None, None])
    dB = (values(B, inside(1.0)) - pB) / (0.5 * h[:, None, None])
    jumps = [(3, dA, dB)] if disc.pressure_continuous else [(1, pA, pB), (3, dA, dB)]
    G = 0.0
    for power, jA, jB in jumps:
        J = np.concatenate([jA, -jB], axis=1)                            # (nf, 2 np, nq)
        c = -gamma * h ** power / (nu_f + h ** 2 * inv_dt)
        G = G + np.einsum("f,faq,fbq,q->fab", c * length, J, J, gw, optimize=True)
    n_vel = disc.n_velocity
    pdofs = disc.pressure_basis.element_dofs
    dofs = np.concatenate([pdofs[:, A], pdofs[:, B]]) + n_vel
    return sp.csr_matrix((np.ravel(G), (_rows(dofs, dofs), _cols(dofs, dofs))), shape=(n, n))


def assemble_cut(disc, region: FluidRegion, x_adv, x_old, dt, gravity, viscosity_of,
                 friction_of=None, viscosity_field=None) -> StepSystem:
    """One step's system on a fluid region with cut cells (module docstring); arguments as
    for :meth:`StructuredLattice.assemble_generic`."""
    cut = require_region(region, "assemble_cut").cut
    cells = np.asarray(region.cells, dtype=np.int64)
    full = cells[~np.isin(cells, cut.cells)]
    n = disc.n_dofs
    zero = sp.csr_matrix((n, n))
    inv_dt = 0.0 if not np.isfinite(dt) else 1.0 / dt
    visc = (viscosity_of, viscosity_field)
    if len(full):
        whole = disc.assemble_whole(FluidRegion.whole(full), x_adv, x_old, dt, gravity,
                                    viscosity_of, friction_of, viscosity_field)
        base, friction, normal, rhs = whole.base, whole.friction, whole.normal_force, whole.rhs
        active = [whole.active]
    else:
        base, friction, normal, rhs, active = zero, zero, zero, np.zeros(n), []
    groups = [_group_terms(disc, g, x_adv, x_old, inv_dt, gravity, visc)
              for g in disc.cut_groups(cut)]
    rows = np.concatenate([r for g in groups for r in g["rows"]])
    cols = np.concatenate([c for g in groups for c in g["cols"]])
    vals = np.concatenate([v for g in groups for v in g["vals"]])
    base = base + sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    rhs = rhs + np.bincount(np.concatenate([g["rhs"][0] for g in groups]),
                            weights=np.concatenate([g["rhs"][1] for g in groups]),
                            minlength=n)
    nu_of = np.full(disc.mesh.t.shape[1], np.nan)
    floor = max(cut.min_fraction, 1e-12)
    for g in groups:
        wet = g["area"] > 0.0
        nu_of[g["elems"][wet]] = g["nu_mean"][wet]
        cell_area = (np.prod(disc.cell_sizes(g["cells"]), axis=0) if disc.graded
                     else disc.dx * disc.dz)
        kept = g["area"] >= floor * cell_area / disc.elements_per_cell
        active += [g["ud"], g["pd"][:, kept]]
    cut_elems = np.concatenate([g["elems"] for g in groups])
    base = base + ghost_penalty_matrix(disc, cut_elems, disc.mesh_elements(cells), nu_of, inv_dt, n)
    if len(cut.bed_cells):
        fc, nc = _bed_terms(disc, cut, x_adv, x_old, visc, friction_of, n, zero)
        friction, normal = friction + fc, normal + nc
    return StepSystem(base, friction, normal, rhs, sorted_union(n, *active))
