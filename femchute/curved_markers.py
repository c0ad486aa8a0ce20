"""Markers of equal physical area on a curved bed (docs/theory-curved-bed.md, "Markers carry
physical area").

The flow is incompressible in the physical plane, so its flow map keeps physical area: every
marker stands for the same physical area a, and a region of the logical (s, n) grid holds
∫∫ (1 − κ n) ds dn of it.  Seeded on a curved part of the bed, the markers' logical density
must therefore be ∝ 1 − κ n: here each marker column (width s_x in s) is cut into rows of the
same physical area s_z per unit s (:func:`~femchute.bed_geometry.slot_height`), so every
marker carries a = s_x s_z.  On a straight part (κ = 0) the rows are the logical lattice
(b + 1/2) s_z to the bit.

A seeded region is the part of each marker column below a logical height (its *top*): a layer
or a column (n < depth), a pool (below a horizontal level).  Column c holds the physical area
A_c = s_x (top_c − κ_c top_c²/2); a whole number of markers cannot match every A_c, so the
counts are rounded with the error carried from column to column (error diffusion): the
cumulative count of columns 0 … c is the cumulative A/a rounded to the nearest integer.  The
seeded area N a is then the region's exact physical area to a/2 (plus the midpoint rule of
each column's footprint, O(s_x²)), and every column within one marker of its own area; where
A_c is a whole number of markers (a straight part whose top is a multiple of s_z, as
:func:`femchute.surface.seed_region` makes it) the markers are those of the logical lattice.
"""
from __future__ import annotations

import math

import numpy as np

from .bed_geometry import BedCurve, logical_depth, physical_area
from .markers import MarkerSet, OverlayGrid

__all__ = ["seed_equal_area", "seed_grid_equal_area", "level_top", "diffused_counts"]


def diffused_counts(rows) -> np.ndarray:
    """Whole numbers n_c (int) with Σ_{c' ≤ c} n_c' = round(Σ_{c' ≤ c} rows_c') for every c
    (``rows``: the wanted real numbers of markers per column, ≥ 0): each n_c within one of
    rows_c, the total within 1/2 of Σ rows.  Whole ``rows`` (to 1e-9) are kept as they are."""
    rows = np.asarray(rows, dtype=float)
    whole = np.abs(rows - np.rint(rows)) <= 1e-9 * np.maximum(1.0, rows)
    frac = np.where(whole, 0.0, rows - np.floor(rows))
    base = np.where(whole, np.rint(rows), np.floor(rows)).astype(np.int64)
    # the fractional parts are diffused: cumulative fraction rounded half up
    cum = np.floor(np.cumsum(frac) + 0.5).astype(np.int64)
    extra = np.diff(np.concatenate([[0], cum]))
    return base + extra


def seed_equal_area(bed: BedCurve, x, sx: float, sz: float, height: float,
                    top) -> MarkerSet:
    """Markers in columns at arc lengths ``x`` (m; the centres of footprints of width ``sx``)
    and rows of physical area ``sz`` per unit s (m), each of area a = sx sz (m²), filling
    each column from the bed up to the logical height ``top`` (m, one per column, or one for
    all; clipped to [0, ``height``], the domain's: whole rows only).

    Column c has the mean curvature κ_c of its footprint (:meth:`BedCurve.mean_curvature`,
    so its cells' physical area is exact); row b spans the logical heights with
    ∫_0^n (1 − κ_c n') dn' = b s_z … (b + 1) s_z and its marker sits at the middle of its
    area, n = :func:`~femchute.bed_geometry.logical_depth` (κ_c, (b + 1/2) s_z).  Column c
    holds its lowest n_c rows, n_c the error-diffused (:func:`diffused_counts`)
    physical_area(κ_c, 0, top_c)/s_z (see the module docstring).  The order is that of
    ``np.meshgrid(x, rows, indexing="ij")`` (s outer, n inner), as
    :func:`femchute.surface.seed_region` and :meth:`MarkerSet.seed`; with κ = 0 and whole
    top/s_z the positions are theirs to the bit."""
    x = np.asarray(x, dtype=float)
    kappa = bed.mean_curvature(x - 0.5 * sx, x + 0.5 * sx)
    room = physical_area(kappa, 0.0, height)                   # per unit s, up to the top
    nrow = max(1, int(math.ceil(float(np.max(room, initial=0.0)) / sz * (1 + 1e-12))))
    rows = np.arange(nrow, dtype=float)
    tops = logical_depth(kappa[:, None], ((rows + 1.0) * sz)[None, :])
    fits = np.sum(tops <= height * (1 + 1e-12), axis=1)        # whole rows below the top
    top = np.clip(np.broadcast_to(np.asarray(top, dtype=float), x.shape), 0.0, height)
    count = np.minimum(diffused_counts(physical_area(kappa, 0.0, top) / sz), fits)
    Z = logical_depth(kappa[:, None], ((rows + 0.5) * sz)[None, :])
    X = np.broadcast_to(x[:, None], Z.shape)
    keep = rows[None, :] < count[:, None]
    return MarkerSet(np.column_stack([X[keep], Z[keep]]), sx * sz, spacing=(sx, sz))


def seed_grid_equal_area(grid: OverlayGrid, k: int, bed: BedCurve, top) -> MarkerSet:
    """:meth:`MarkerSet.seed` (k × k per cell, on a graded grid the lattice of
    :meth:`OverlayGrid.marker_spacing`) on a curved bed: the same columns in s, the rows of
    :func:`seed_equal_area` (physical area dz/k per unit s each) up to ``top(x)`` (m, the
    region's logical top at arc lengths x; vectorised); every marker carries the physical
    area (dx/k)(dz/k)."""
    if grid.graded:
        sx, sz = grid.marker_spacing(k)
        xs = (np.arange(round(grid.length / sx)) + 0.5) * sx
    else:
        sx, sz = grid.dx / k, grid.dz / k
        xs = (np.arange(grid.nx * k) + 0.5) * sx
    return seed_equal_area(bed, xs, sx, sz, grid.height, top(xs))


def level_top(bed: BedCurve, level: float):
    """The logical top n(s) = (level − height of B(s))/cos ζ(s) (m) of the material below
    the horizontal ``level`` (m above the start of the bed, in the true vertical;
    :meth:`BedCurve.vertical_height` is linear in n with slope cos ζ(s)), as a function of
    arc lengths s (vectorised; ≤ 0 where the bed is above the level)."""
    def top(s):
        s = np.asarray(s, dtype=float)
        return ((level - bed.vertical_height(s, 0.0))
                / np.cos(np.radians(bed.inclination_deg_at(s))))
    return top
