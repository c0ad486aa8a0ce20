"""Redistribution of the markers over the material they stand for (docs/theory-surface.md,
"The markers are the material").

Markers are points of equal area a; advected with the velocity they stay a faithful sample
of the material only in the mean.  Two of their departures from it bias the flow and are
undone here, every few steps, in the columns where the material is one layer on the bed
(single-valued columns; multi-valued ones, overhangs and jets, are left as they are):

1. **through the depth** — on a no-slip bed no marker reaches the bed that a front newly
   wets (the velocity is zero there), so a marker-free layer grows under an advancing front
   and the missing markers sit above the surface, in the fast top of the profile.  The
   n markers of each sub-column (a column cut into max(1, round(w/s_x)) bins, the seeding
   lattice's columns on a uniform grid) are stacked from the bed up in their order in z,
   in n slots of equal area filling the column's depth η (the one the solver sees,
   MarkerSet.kernel_depth): z_r = (r + 1/2) η/n for the r-th lowest.  x is kept.
2. **along the flow** — a spreading flow stretches each lattice column of markers into one
   filament; a grid column then holds a few of them and its count jumps by a filament's
   worth between neighbours: a one-column sawtooth of the depth that the solve barely feels
   (the Q1 pressure lives on the column edges).  In the body of each run of single-valued
   columns (``end_columns`` left alone at each end: fronts, the gate) the column areas A_i
   of the depth the solver sees (MarkerSet.kernel_depth, not the counts, which jump by a
   lattice column's markers as one crosses a column line of a uniform stream) are filtered
   by the mass-exact fourth-order filter
   Ã = A − δ⁴A/16 (δ² the second difference; the one-column mode is removed) where the
   second difference oscillates, and nowhere else (:func:`fourth_order_filter`: a smooth
   profile, a kink, a deposit's edge are kept — the [1 2 1]/4 filter, or an unlimited δ⁴
   one, would wear real features away over many applications), in flux form with no flux
   through the body's ends and its fluxes limited so that no column gives away more than
   half its area (positivity), and
   the markers are put at the quantiles of the filtered area: in their order in x, the r-th
   at the x where the cumulative filtered area reaches (r + 1/2) a, then at the centre of
   its sub-column (each column cut into round(w/s_x) equal bins) — only in the stretches of
   columns whose area the filter changes by more than half a marker, and their neighbours
   (through whose faces the markers cross); elsewhere x is kept, so a deposit at rest, a
   uniform stream, a pool in a curved basin keep their markers' x exactly.

The ends of a run are fronts or the gate, except where the run reaches a closed end of the
domain (a wall, or a periodic side): there the end columns are remapped too.

Both keep every marker, so the volume is exact; both map a uniform layer onto itself in
depth (its stacked slots are the seeding lattice's rows).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .cutcell import multivalued_columns
from .markers import MarkerSet

__all__ = ["redistribute", "runs", "fourth_order_filter", "gapped_columns"]

#: a column is remapped in x only where the filter moves more than this many markers' area
#: into or out of it (the quantiles could not change a count by less)
QUANTUM = 0.5


def runs(mask) -> list[tuple[int, int]]:
    """The maximal runs [a, b) of consecutive True entries of ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def gapped_columns(counts: np.ndarray) -> np.ndarray:
    """(nx,) bool: the columns whose wet cells (``counts`` (nx, nz) > 0) are not one run, a dry
    cell between two wet ones (two layers: an overhang, a jet over a layer).  A column wet
    in one run that starts above the bed (the marker-free layer under a no-slip front, a
    nose lifted off the bed) is not gapped: its material is one layer, the markers have
    only left the bed."""
    wet = np.asarray(counts) > 0
    above_wet = np.cumsum(wet, axis=1) > 0            # a wet cell at or below j
    below_wet_run_end = above_wet & ~wet              # dry, with wet below it
    later_wet = np.cumsum(wet[:, ::-1], axis=1)[:, ::-1] > 0   # a wet cell at or above j
    return np.any(below_wet_run_end & later_wet, axis=1)


def fourth_order_filter(area: np.ndarray, widths: np.ndarray,
                        outside: tuple[float | None, float | None] = (None, None)
                        ) -> np.ndarray:
    """The column areas ``area`` (m², a run of adjacent columns of ``widths`` m) filtered by
    Ã = A − δ⁴h w/16 in flux form, where it oscillates: with the depths h = A/w and B = δ²h,
    the flux from column i to i + 1 is F = (B_{i+1} − B_i) w_{i+½}/16 (w_{i+½} the smaller
    width) where B_i and B_{i+1} differ in sign, limited to 2 min(|B_i|, |B_{i+1}|) w_{i+½}/16
    (the full flux of the one-column mode), and zero where B keeps its sign, so a smooth
    deposit, its kinks and its edges are not worn away by repeated applications (an
    unlimited δ⁴ filter is a hyperdiffusion that keeps a deposit at rest moving).  None
    goes through the run's two ends, so Σ Ã = Σ A exactly.  ``outside`` holds the depths (m)
    of the columns next to the run's ends (kept as they are, only read: the second
    difference at the end columns is then the true one), None where there is none (B is
    continued constant into the end column).  A quadratic profile (B constant) is kept
    exactly; the one-column mode (−1)^i (δ⁴ = 16 (−1)^i) is removed where the stencil is
    whole and halved in the run's end columns when ``outside`` is given (removed in the
    limit of repeated applications).  The fluxes are scaled down where a column would give
    away more than half its area (positivity)."""
    A = np.asarray(area, dtype=float)
    w = np.asarray(widths, dtype=float)
    n = len(A)
    if n < 3:
        return A.copy()
    h = A / w
    B = np.empty(n)
    B[1:-1] = h[:-2] - 2.0 * h[1:-1] + h[2:]
    left, right = outside
    B[0] = B[1] if left is None else left - 2.0 * h[0] + h[1]
    B[-1] = B[-2] if right is None else h[-2] - 2.0 * h[-1] + right
    # the flux from column i to i + 1 where the second difference changes sign (an
    # oscillation), limited to twice the smaller |B|: the full flux of the one-column mode
    # (B = ∓4ε, B_{i+1} − B_i = 2·4ε), none where B keeps its sign (a quadratic, a convex
    # or concave stretch) or one side is flat (a kink: a deposit's edge, a front's foot)
    dB = np.diff(B)
    turns = B[:-1] * B[1:] < 0
    limited = np.minimum(np.abs(dB), 2.0 * np.minimum(np.abs(B[:-1]), np.abs(B[1:])))
    flux = np.where(turns, np.sign(dB) * limited, 0.0) * np.minimum(w[:-1], w[1:]) / 16.0
    # the outflow of each column: positive fluxes to the right, negative to the left
    out = np.zeros(n)
    out[:-1] += np.clip(flux, 0.0, None)
    out[1:] += np.clip(-flux, 0.0, None)
    scale = np.ones(n)
    over = out > 0.5 * A
    scale[over] = 0.5 * A[over] / out[over]
    donor = np.where(flux > 0, np.arange(n - 1), np.arange(1, n))
    flux = flux * scale[donor]
    new = A.copy()
    new[:-1] -= flux
    new[1:] += flux
    return new


def _quantile_x(x_sorted, area, targets, lefts, widths, spacing):
    """x of the markers (sorted in x) at the quantiles of the filtered column areas: marker
    r goes into the column where Σ Ã up to it reaches (r + 1/2) a, Ã uniform over each
    column, and there to the centre of its sub-column (the column cut into
    n_b = max(1, round(w/``spacing``)) equal bins), so that the markers' spread within a
    column — what the hat kernel of the depth (MarkerSet.kernel_depth) gives the neighbours —
    is the seeding's, the same in every column.  (The nearest points of the global lattice
    (b + 1/2) s_x would not do: a seeded release column's s_x is its own width over a whole
    number of marker columns, a few per cent off Δx/k, so every ~1/(k·that) columns one
    holds a lattice point fewer, and the hat kernel's depth dips there: measured every 8
    columns on the a = 6.26 collapse, s_x = 1.022 Δx/k.)"""
    m = len(x_sorted)
    c = (np.arange(m) + 0.5) * area
    cum = np.concatenate([[0.0], np.cumsum(targets)])
    col = np.clip(np.searchsorted(cum, c, side="right") - 1, 0, len(targets) - 1)
    frac = np.where(targets[col] > 0, (c - cum[col]) / np.where(targets[col] > 0,
                                                                 targets[col], 1.0), 0.5)
    bins = np.maximum(1, np.rint(widths / spacing)).astype(np.int64)[col]
    sub = np.minimum(np.floor(np.clip(frac, 0.0, 1.0) * bins), bins - 1)
    return lefts[col] + (sub + 0.5) / bins * widths[col]


def redistribute(positions: np.ndarray, area: float, grid, spacing_x: float,
                 solid=None, end_columns: int = 2,
                 slot_height: Callable | None = None,
                 keep_lifted: bool = False,
                 closed_ends: tuple[bool, bool] = (False, False),
                 periodic: bool = False) -> tuple[np.ndarray, dict]:
    """The markers ``positions`` (n, 2) (m; each of area ``area`` m²) redistributed as the
    module docstring says, on the :class:`~femchute.markers.OverlayGrid` ``grid``;
    ``spacing_x`` (m) the markers' lattice spacing along x (the bins' width), ``solid`` (nx,)
    the columns of walls (never part of a run).  ``slot_height(columns, d)`` (None: d): the
    height (m) of the slot centres of markers in the grid ``columns`` whose material from the
    bed up to the slot centre is d per unit length (m; a curved bed inverts its map's
    Jacobian, ∫₀ⁿ (1 − κ n') dn' = d).  Returns the new positions (a new array, the markers
    in their old order) and counts: the single-valued columns and the markers remapped along
    x.  A column is single-valued unless its wet cells are not one run
    (:func:`gapped_columns`); with ``keep_lifted`` (the fluid region takes the markers'
    fraction in multi-valued columns, ``discretisation.overhang = "marker-fraction"``) also
    a column whose markers have left the bed (:func:`femchute.cutcell.multivalued_columns`),
    as the region treats it.  ``closed_ends``: whether x = 0 and x = L are walls (or
    periodic), where a run's end is no front and its end columns are remapped too;
    ``periodic``: the footprints of a graded grid wrap around x = L → 0."""
    p = np.array(positions, dtype=float).reshape(-1, 2)
    nx, nz = grid.nx, grid.nz
    if not len(p):
        return p, {"columns": 0, "remapped": 0}
    i, j = grid.locate(p)
    counts = np.bincount(i * nz + j, minlength=grid.ncells).reshape(nx, nz)
    per_column = counts.sum(axis=1)
    several = multivalued_columns(counts) if keep_lifted else gapped_columns(counts)
    single = (per_column > 0) & ~several
    if solid is not None:
        single &= ~np.asarray(solid, dtype=bool)
    widths, lefts = grid.widths, grid.x_lines[:-1]
    # the column areas the filter smooths: those of the depth the solver sees
    # (MarkerSet.kernel_depth: the hat kernel, a graded grid's footprints), not the counts',
    # which jump by a lattice column's markers each time one crosses a column line of a
    # stream that is uniform (a translating lattice: the counts alternate, the depth does not)
    footprint = MarkerSet(p, area, spacing=(spacing_x, area / spacing_x))
    column_depth = footprint.kernel_depth(grid, periodic=periodic, solid=solid)
    column_area = column_depth * widths
    remapped = 0
    for a, b in runs(single):
        lo = a if (a == 0 and closed_ends[0]) else a + end_columns
        hi = b if (b == nx and closed_ends[1]) else b - end_columns
        if hi - lo < 3:
            continue
        body = np.arange(lo, hi)
        sel = np.flatnonzero((i >= lo) & (i < hi))
        target = fourth_order_filter(column_area[body], widths[body],
                                     outside=(column_depth[lo - 1] if lo > a else None,
                                              column_depth[hi] if hi < b else None))
        # only the stretches of columns whose area the filter changes by more than half a
        # marker (and their neighbours, through whose faces the markers cross) are remapped:
        # elsewhere x is kept (a deposit at rest, a uniform stream)
        need = np.abs(target - column_area[body]) > QUANTUM * area
        if not need.any():
            continue
        grown = need.copy()
        grown[1:] |= need[:-1]
        grown[:-1] |= need[1:]
        for s0, s1 in runs(grown):
            if s1 - s0 < 2:
                continue
            cols = body[s0:s1]
            seg = sel[(i[sel] >= cols[0]) & (i[sel] <= cols[-1])]
            t = target[s0:s1] * (len(seg) * area / target[s0:s1].sum())
            order = seg[np.lexsort((p[seg, 1], p[seg, 0]))]
            p[order, 0] = _quantile_x(p[order, 0], area, t, lefts[cols], widths[cols],
                                      spacing_x)
            remapped += len(seg)
    # the markers moved in x may have changed column: locate them again
    i, _ = grid.locate(p)
    sel = np.flatnonzero(single[i])
    if len(sel):
        # the material each column holds per unit length (m): the depth the solver sees
        # (MarkerSet.kernel_depth: the hat, or a graded grid's footprints; on a curved bed
        # the physical area per unit s, which slot_height maps to logical heights)
        if remapped:                    # x moved: the depth again
            footprint = MarkerSet(p, area, spacing=(spacing_x, area / spacing_x))
            column_depth = footprint.kernel_depth(grid, periodic=periodic, solid=solid)
        # the bins: the markers' lattice along x, spacing s_x from x = 0 (on a graded grid
        # the smallest cell's lattice, which the seeding uses everywhere, so a bin may
        # straddle two columns)
        ci = i[sel]
        n_bins = max(1, int(np.ceil(grid.length / spacing_x - 1e-9)))
        wb = grid.length / n_bins
        bin_id = np.clip(np.floor(p[sel, 0] / wb), 0, n_bins - 1).astype(np.int64)
        order = np.lexsort((p[sel, 1], bin_id))
        bin_sorted = bin_id[order]
        start = np.searchsorted(bin_sorted, bin_sorted, side="left")
        stop = np.searchsorted(bin_sorted, bin_sorted, side="right")
        rank = np.arange(len(order)) - start
        # the bin's n markers fill [0, eta] of their column in n slots of equal area
        col = ci[order]                 # each marker's own column's depth
        z = (rank + 0.5) / (stop - start) * column_depth[col]
        if slot_height is not None:
            z = slot_height(col, z)
        p[sel[order], 1] = z
    return p, {"columns": int(single.sum()), "remapped": remapped}
