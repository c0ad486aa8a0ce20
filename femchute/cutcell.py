"""The fluid region below a reconstructed surface, and quadrature on its cut cells.

The surface is the height function z = η(x) through the column depths of the markers; a cell
is full, empty or cut, and a cut cell is integrated over its fluid part {z < η(x)} with a
sub-cell Gauss rule (per piece on which the fluid height in the cell is linear: 4 points in x,
3 through the fluid height), exact for the integrands of a flat surface.  Cut cells whose fluid
fraction is below ``min_fraction`` are left out.  See docs/theory-surface.md, "Cut cells", for
the construction, its exactness and the choice of the floor.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CutQuadrature", "FluidRegion", "require_region", "surface_heights", "fluid_region",
           "triangle_rules", "multivalued_columns", "wall_surface_heights"]

#: Gauss points per piece along x and through the fluid height
N_S, N_T = 4, 3
#: pieces per cell: 2 halves, each split at most twice (where η crosses the bottom and top)
_PIECES = 6


@dataclass
class CutQuadrature:
    """Quadrature on the fluid parts of cut cells.

    ``cells`` (nc,) cell indices e = i nz + j; ``s``, ``t`` (nc, nq) local coordinates in
    [0, 1] (s along x, t along z); ``w`` (nc, nq) weights (m², zero where padded), summing to
    the fluid area of each cell; ``fraction`` (nc,) fluid area / cell area; for the cut cells
    on the bed (j = 0), ``bed_cells`` (nb,), ``bed_s``, ``bed_w`` (nb, nqb): points on the wet
    part of the bed edge {η > 0} and their weights (m); ``tau`` the surface that made the rule
    (for rules split further, :func:`triangle_rules`)."""
    cells: np.ndarray
    s: np.ndarray
    t: np.ndarray
    w: np.ndarray
    fraction: np.ndarray
    bed_cells: np.ndarray
    bed_s: np.ndarray
    bed_w: np.ndarray
    #: (nc, 3) local surface heights (η − z_j)/Δz at the left edge, centre and right edge
    tau: np.ndarray | None = None
    #: the floor below which a cut cell was left out (an element pair may apply it to the
    #: parts of a cell, e.g. the two triangles of a P2–P1 cell)
    min_fraction: float = 0.0
    #: (nc,) factor on the weights of the rule of ``tau`` (the marker fraction φ of a cell of
    #: a multi-valued column integrated as a whole cell times φ; 1 elsewhere), None for all 1
    scale: np.ndarray | None = None


@dataclass
class FluidRegion:
    """Where the fluid is: the one type a step is assembled on.

    ``cells`` (sorted, distinct grid cells e = i nz + j: full and cut) and the quadrature of
    the cut ones (``cut``, None when every cell is full).  Every free-surface strategy
    returns one (:meth:`femchute.surface.FreeSurface.fluid_cells`), the steppers and the
    element pairs take one (:meth:`femchute.discretisation.Discretisation.assemble`); a
    region of whole cells is :meth:`whole`.  ``len(region)`` is the number of cells and
    ``np.asarray(region)`` its ``cells``."""
    cells: np.ndarray
    cut: CutQuadrature | None = None

    @classmethod
    def whole(cls, cells) -> "FluidRegion":
        """The region of the grid cells ``cells`` (any integer array-like), every one full
        (no cut part); the cells are sorted and made distinct."""
        cells = np.asarray(cells)
        if cells.dtype.kind not in "iu" and cells.size:
            raise TypeError(f"FluidRegion.whole: cell indices must be integers, got "
                            f"dtype {cells.dtype}")
        return cls(np.unique(cells.astype(np.int64).ravel()), None)

    @classmethod
    def of(cls, region) -> "FluidRegion":
        """``region`` itself if it is a FluidRegion; an integer array-like of cell indices as
        :meth:`whole` (the tolerant conversion of the public entry points,
        :meth:`femchute.discretisation.Discretisation.assemble` and
        :meth:`femchute.stepper.Stepper.step`); anything else is a TypeError."""
        if isinstance(region, cls):
            return region
        if isinstance(region, (np.ndarray, list, tuple, range)):
            return cls.whole(region)
        raise TypeError(f"expected a femchute.cutcell.FluidRegion (or an integer array of "
                        f"whole cells), got {type(region).__name__}")

    def __len__(self) -> int:
        return len(self.cells)

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.cells, dtype=dtype)


def require_region(region, where: str) -> FluidRegion:
    """``region`` if it is a :class:`FluidRegion`, else a TypeError naming ``where`` (the
    internal members take only the one type; convert with :meth:`FluidRegion.of`)."""
    if not isinstance(region, FluidRegion):
        raise TypeError(f"{where} takes a femchute.cutcell.FluidRegion "
                        f"(FluidRegion.whole(cells) for whole cells), got "
                        f"{type(region).__name__}")
    return region


def surface_heights(h_centres: np.ndarray, inlet_height: float = 0.0,
                    periodic: bool = False, widths=None) -> np.ndarray:
    """η at x = 0, x_c0, x_1, x_c1, ..., x_L: (2 nx + 1,) values, the centre depths and the
    mean of neighbouring centres at interior cell edges, flat at the ends; at x = 0 at least
    ``inlet_height`` once the first column holds material (m: the silo fills the gate
    opening, where the inflow is prescribed; before the first markers enter there is no fluid
    region, as with whole cells).  ``widths`` (nx,): the column widths of a graded grid, on
    which an edge takes the linear interpolation between its two centres instead of the mean."""
    h = np.asarray(h_centres, dtype=float)
    eta = np.empty(2 * len(h) + 1)
    eta[1::2] = h
    if widths is None:
        eta[2:-1:2] = 0.5 * (h[:-1] + h[1:])
    else:
        wl, wr = widths[:-1], widths[1:]
        eta[2:-1:2] = (h[:-1] * wr + h[1:] * wl) / (wl + wr)
    eta[0], eta[-1] = (max(h[0], inlet_height) if h[0] > 0 else 0.0), h[-1]
    if periodic:                    # x = 0 and x = L are one edge between the end columns
        if widths is None:
            eta[0] = eta[-1] = 0.5 * (h[0] + h[-1])
        else:
            eta[0] = eta[-1] = ((h[0] * widths[-1] + h[-1] * widths[0])
                                / (widths[0] + widths[-1]))
    return eta


def _pieces(tau0, tau1):
    """Break points of [0, 1] (the half cell) where τ(σ) = τ0 + (τ1 − τ0) σ crosses 0 and 1:
    (n, 4) sorted values σ_0 = 0 ≤ ... ≤ σ_3 = 1 (repeated where there is no crossing)."""
    d = tau1 - tau0
    with np.errstate(divide="ignore", invalid="ignore"):
        c0 = np.where(d != 0, -tau0 / d, 0.0)
        c1 = np.where(d != 0, (1.0 - tau0) / d, 0.0)
    c0 = np.clip(np.nan_to_num(c0), 0.0, 1.0)
    c1 = np.clip(np.nan_to_num(c1), 0.0, 1.0)
    return np.sort(np.column_stack([np.zeros_like(c0), c0, c1, np.ones_like(c0)]), axis=1)


def _cut_rule(tau, dx, dz):
    """Quadrature of the fluid parts of cells with local surface heights ``tau`` (n, 3):
    τ = (η − z_j)/Δz at the left edge, the centre and the right edge.  Returns s, t, w of
    shape (n, 6·N_S·N_T), and the bed rule s, w of shape (n, 6·N_S)."""
    gs, gws = np.polynomial.legendre.leggauss(N_S)
    gt, gwt = np.polynomial.legendre.leggauss(N_T)
    gs, gws, gt, gwt = 0.5 * (gs + 1), 0.5 * gws, 0.5 * (gt + 1), 0.5 * gwt
    n = len(tau)
    S, T, W, BS, BW = [], [], [], [], []
    for half in (0, 1):
        t0, t1 = tau[:, half], tau[:, half + 1]
        br = _pieces(t0, t1)
        for k in range(3):
            a, b = br[:, k], br[:, k + 1]
            length = b - a                                          # in half-cell units
            sig = a[:, None] + length[:, None] * gs[None, :]        # (n, N_S)
            top = np.clip(t0[:, None] + (t1 - t0)[:, None] * sig, 0.0, 1.0)
            s = 0.5 * (half + sig)
            ws = 0.5 * length[:, None] * gws[None, :]               # in cell units
            S.append(np.repeat(s, N_T, axis=1))
            T.append((top[:, :, None] * gt[None, None, :]).reshape(n, N_S * N_T))
            W.append((ws[:, :, None] * top[:, :, None] * gwt[None, None, :]).reshape(n, N_S * N_T))
            BS.append(s)
            BW.append(np.where(top > 0.0, ws, 0.0))
    return (np.concatenate(S, 1), np.concatenate(T, 1), np.concatenate(W, 1) * dx * dz,
            np.concatenate(BS, 1), np.concatenate(BW, 1) * dx)


def multivalued_columns(marker_fraction: np.ndarray) -> np.ndarray:
    """Columns whose markers are not a single layer on the bed: some cell holds markers above
    a cell that holds none (an overturning front, a nose lifted off the bed, a jet).
    ``marker_fraction`` (nx, nz); returns a bool (nx,)."""
    wet = np.asarray(marker_fraction) > 0
    below_dry = np.cumsum(~wet, axis=1) > 0          # a dry cell at or below j
    return np.any(wet & below_dry, axis=1)


def wall_surface_heights(eta: np.ndarray, h_centres: np.ndarray,
                         solid_columns: np.ndarray) -> np.ndarray:
    """η of :func:`surface_heights` with walls: at a column edge between a solid column (a
    wall's, femchute.walls) and a fluid one η is the fluid column's centre depth, flat over
    the half column next to the wall face as at x = 0 and x = L (so ∫ η dx over the fluid
    columns is still Σ h_i Δx_i)."""
    eta = eta.copy()
    solid = np.asarray(solid_columns, dtype=bool)
    h = np.asarray(h_centres, dtype=float)
    k = np.arange(1, len(h))                       # interior edge k: columns k − 1 and k
    left = solid[k] & ~solid[k - 1]                # wall on the right: its upstream face
    right = solid[k - 1] & ~solid[k]               # wall on the left: its downstream face
    eta[2 * k[left]] = h[k[left] - 1]
    eta[2 * k[right]] = h[k[right]]
    return eta


def fluid_region(h_centres, nx: int, nz: int, dx: float, dz: float,
                 min_fraction: float, inlet_height: float = 0.0,
                 periodic: bool = False, marker_fraction=None, lines=None,
                 solid_columns=None) -> FluidRegion:
    """The full and cut cells below the surface through the column depths ``h_centres``
    (m, one per column) and the quadrature of the cut ones (see the module docstring).

    With ``marker_fraction`` (nx, nz: the markers' area in each cell / its area), the
    multi-valued columns (:func:`multivalued_columns`) take the markers' fraction instead of
    the height function: a cell with φ ≥ 1 is full, one with ``min_fraction`` ≤ φ < 1 is
    integrated as a whole cell with its weights times φ (its bed edge too), the others are
    left out (docs/theory-surface.md, "Multi-valued columns").

    ``lines`` = (xs, zs): the grid lines of a graded grid (dx, dz are then unused): every
    cell's rule is scaled by its own Δx_i, Δz_j, and the surface between column centres is
    interpolated linearly in x (:func:`surface_heights`).

    ``solid_columns`` (nx,) bool: the columns of walls across the flow (femchute.walls):
    none of their cells is in the region, and η is flat at their faces
    (:func:`wall_surface_heights`)."""
    if lines is not None:
        xs, zs = (np.asarray(v, dtype=float) for v in lines)
        hx, hz = np.diff(xs), np.diff(zs)
        zb, top = zs[:-1], zs[-1] + hz[-1]
    else:
        hx = hz = None
        zb = np.arange(nz) * dz                                            # cell bottoms
        top = None
    eta = surface_heights(h_centres, inlet_height, periodic, widths=hx)
    if solid_columns is not None:
        eta = wall_surface_heights(eta, h_centres, solid_columns)
    i = np.arange(nx)
    ends = np.column_stack([eta[2 * i], eta[2 * i + 1], eta[2 * i + 2]])   # (nx, 3)
    lo, hi = ends.min(axis=1), ends.max(axis=1)
    rows = dz if hz is None else hz[None, :]                               # row heights
    full = lo[:, None] >= zb[None, :] + rows * (1 - 1e-12)                  # (nx, nz)
    touched = hi[:, None] > zb[None, :] + 1e-12 * rows
    scale_of = np.ones((nx, nz))
    if marker_fraction is not None:
        phi = np.asarray(marker_fraction, dtype=float)
        multi = multivalued_columns(phi)
        full[multi] = phi[multi] >= 1.0
        touched[multi] = phi[multi] > 0.0
        # whole-cell rule in these columns
        ends[multi] = zb[-1] + 2 * dz if top is None else top
        scale_of[multi] = np.minimum(phi[multi], 1.0)
    if solid_columns is not None:
        full[solid_columns] = False
        touched[solid_columns] = False
    cut = touched & ~full
    ci, cj = np.nonzero(cut)
    if hx is not None:
        dx, dz = hx[ci][:, None], hz[cj][:, None]
    tau = (ends[ci] - zb[cj][:, None]) / dz
    s, t, w, bs, bw = _cut_rule(tau, dx, dz)
    scale = scale_of[ci, cj]
    w, bw = w * scale[:, None], bw * scale[:, None]
    fraction = w.sum(axis=1) / (dx * dz) if hx is None else w.sum(axis=1) / (dx * dz)[:, 0]
    keep = fraction >= min_fraction
    ci, cj, s, t, w, fraction = ci[keep], cj[keep], s[keep], t[keep], w[keep], fraction[keep]
    bs, bw, tau, scale = bs[keep], bw[keep], tau[keep], scale[keep]
    cut_cells = ci * nz + cj
    fi, fj = np.nonzero(full)
    cells = np.sort(np.concatenate([fi * nz + fj, cut_cells]))
    if len(cut_cells) == 0:
        return FluidRegion(cells, None)
    order = np.argsort(cut_cells)
    on_bed = cj[order] == 0
    cq = CutQuadrature(cells=cut_cells[order], s=s[order], t=t[order], w=w[order],
                       fraction=fraction[order], bed_cells=cut_cells[order][on_bed],
                       bed_s=bs[order][on_bed], bed_w=bw[order][on_bed], tau=tau[order],
                       min_fraction=float(min_fraction),
                       scale=None if marker_fraction is None else scale[order])
    return FluidRegion(cells, cq)


def triangle_rules(tau, dx, dz):
    """The rule of :func:`_cut_rule` split along each cell's diagonal t = s, for pairs on the
    triangulation of the grid (``MeshTri.init_tensor``: the lower-right triangle {t < s} and
    the upper-left {t > s} of a cell): ((s, t, w) of the lower, (s, t, w) of the upper
    triangles' fluid parts), each (n, 8·N_S·N_T).

    Each half cell is broken where τ crosses 0, 1 and the diagonal, so that on each piece the
    fluid height top(s) and m(s) = min(top, s) are linear; the lower triangle's fluid part is
    0 < t < m(s), the upper's m(s) < t < top(s), each integrated like :func:`_cut_rule` (a
    piecewise polynomial on the two triangles is then integrated exactly)."""
    gs, gws = np.polynomial.legendre.leggauss(N_S)
    gt, gwt = np.polynomial.legendre.leggauss(N_T)
    gs, gws, gt, gwt = 0.5 * (gs + 1), 0.5 * gws, 0.5 * (gt + 1), 0.5 * gwt
    n = len(tau)
    out = {"lower": ([], [], []), "upper": ([], [], [])}
    for half in (0, 1):
        t0, t1 = tau[:, half], tau[:, half + 1]
        slope = t1 - t0 - 0.5                    # d(τ − s)/dσ with s = (half + σ)/2
        with np.errstate(divide="ignore", invalid="ignore"):
            cd = np.where(slope != 0, (0.5 * half - t0) / slope, 0.0)
        cd = np.clip(np.nan_to_num(cd), 0.0, 1.0)
        br = np.sort(np.column_stack([_pieces(t0, t1)[:, 1:3], cd,
                                      np.zeros(n), np.ones(n)]), axis=1)   # (n, 5)
        for k in range(4):
            a, b = br[:, k], br[:, k + 1]
            length = b - a
            sig = a[:, None] + length[:, None] * gs[None, :]                 # (n, N_S)
            top = np.clip(t0[:, None] + (t1 - t0)[:, None] * sig, 0.0, 1.0)
            s = 0.5 * (half + sig)
            m = np.minimum(top, s)
            ws = 0.5 * length[:, None] * gws[None, :]
            for name, lo, hi in (("lower", np.zeros_like(m), m), ("upper", m, top)):
                S, T, W = out[name]
                S.append(np.repeat(s, N_T, axis=1))
                T.append((lo[:, :, None] + (hi - lo)[:, :, None] * gt).reshape(n, -1))
                W.append((ws[:, :, None] * (hi - lo)[:, :, None] * gwt).reshape(n, -1))
    return tuple((np.concatenate(S, 1), np.concatenate(T, 1),
                  np.concatenate(W, 1) * dx * dz) for S, T, W in out.values())
