"""The bed-fitted grid of a curved bed: the mapped mesh, the local velocity components and the
bed term on a curved bed (docs/theory-curved-bed.md).

The pairs keep their structured lattice in the logical coordinates (s, n) of
:class:`~femchute.bed_geometry.BedCurve`; scikit-fem assembles on the isoparametric mesh
whose Q2 nodes are mapped to X(s, n).  The unknowns hold the velocity in local components
(u_s, u_n) along T(s_k) and N(s_k) of each node's arc length s_k, so that the bed laws'
Dirichlet conditions stay "u_n = 0" and "u_s = 0" on the bed dofs: x_cart = R x with the
block-diagonal rotation R, and a system A x_cart = b assembled in Cartesian components becomes
Rᵀ A R x = Rᵀ b.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from skfem import BilinearForm
from skfem.helpers import dot

__all__ = ["map_mesh", "rotation", "bed_pressure", "bed_normal_viscous", "bed_drag",
           "bed_tangent"]


def map_mesh(logical_mesh, bed):
    """The isoparametric scikit-fem mesh of the same topology whose nodes (the vertices, and
    for a quad mesh the edge midpoints and centres of ``MeshQuad2``) are at X(s, n): its cells
    are biquadratic images of the grid's rectangles, so the bed is the piecewise-quadratic
    interpolant of the curve (docs/theory-curved-bed.md, "Why isoparametric")."""
    from skfem import MeshQuad, MeshQuad2
    if isinstance(logical_mesh, MeshQuad):
        q2 = MeshQuad2.from_mesh(logical_mesh)
        x, z = bed.map(q2.doflocs[0], q2.doflocs[1])
        return MeshQuad2(np.vstack([x, z]), q2.t)
    p = logical_mesh.p
    x, z = bed.map(p[0], p[1])
    return type(logical_mesh)(np.vstack([x, z]), logical_mesh.t)


def rotation(bed, node_s, n_velocity: int, n_pressure: int) -> sp.csr_matrix:
    """(n_dofs, n_dofs) R with x_cart = R x: velocity node k (dofs 2k, 2k + 1) at arc length
    node_s[k] (m) has u_x = cos θ u_s − sin θ u_n, u_z = sin θ u_s + cos θ u_n (θ = θ(s_k));
    the identity on the pressure dofs."""
    theta = bed.angle(np.asarray(node_s, dtype=float))
    c, s = np.cos(theta), np.sin(theta)
    k = np.arange(len(theta))
    rows = np.concatenate([2 * k, 2 * k, 2 * k + 1, 2 * k + 1])
    cols = np.concatenate([2 * k, 2 * k + 1, 2 * k, 2 * k + 1])
    vals = np.concatenate([c, -s, s, c])
    rp = n_velocity + np.arange(n_pressure)
    rows, cols = np.concatenate([rows, rp]), np.concatenate([cols, rp])
    vals = np.concatenate([vals, np.ones(n_pressure)])
    n = n_velocity + n_pressure
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))


def bed_tangent(n):
    """The unit tangent t = (−n_z, n_x) of a bed facet with outward normal n (2, ...): down
    the bed (t = (1, 0) on the straight bed, n = (0, −1))."""
    return np.stack([-n[1], n[0]])


@BilinearForm
def bed_pressure(p, v, w):
    """∫_bed c_F p (v·t) ds (trial p, test v), the pressure part of N on a curved bed."""
    return w["c"] * p * dot(v, bed_tangent(w.n))


@BilinearForm
def bed_normal_viscous(u, v, w):
    """∫_bed c_F 2 ν_eff (t·∇u t)(v·t) ds: the viscous part of N = p − 2 ν_eff n·∇u n, with
    n·∇u n = −t·∇u t of a solenoidal u (∂x u on the straight bed, as in
    :data:`femchute.forms.bed_normal_viscous`)."""
    t = bed_tangent(w.n)
    tgt = sum(t[a] * u.grad[a][b] * t[b] for a in (0, 1) for b in (0, 1))
    return 2.0 * w["c"] * w["nu"] * tgt * dot(v, t)


@BilinearForm
def bed_drag(u, v, w):
    """∫_bed k_D (u·t)(v·t) ds (k_D in m/s, the linearised Voellmy drag)."""
    t = bed_tangent(w.n)
    return w["k"] * dot(u, t) * dot(v, t)
