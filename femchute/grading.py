"""Grid lines of a tensor-product graded mesh (docs/theory-fem.md, "Graded meshes").

An axis is split at its breakpoints into segments whose cell edges sample a geometric map that
does not depend on the cell count, so scaling every count by an integer refines the same mesh
(:func:`refine_cells`, ``femchute converge``).  No grading keys is the uniform grid, for which
:func:`grid_lines` returns ``None`` (the uniform code paths stay as they are).
"""
from __future__ import annotations

import numpy as np

__all__ = ["segment_lines", "grid_lines", "mesh_lines", "is_graded", "refine_cells", "LineIndex"]


def segment_lines(a: float, b: float, n: int, ratio: float) -> np.ndarray:
    """(n + 1,) edges of one segment [a, b] with n cells and geometric ratio ``ratio``."""
    xi = np.arange(n + 1) / n
    if ratio == 1.0:
        x = a + (b - a) * xi
    else:
        x = a + (b - a) * np.expm1(xi * np.log(ratio)) / np.expm1(np.log(ratio))
    x[0], x[-1] = a, b
    return x


def grid_lines(extent: float, n: int, breaks=None, cells=None, ratios=None):
    """The n + 1 grid lines of [0, extent] from one axis' grading keys (as validated by
    :mod:`femchute.cases`: ``cells`` sum to n, one count and one ratio per segment), or None
    when the axis is uniform (no breakpoints and every ratio 1)."""
    breaks = list(breaks or [])
    nseg = len(breaks) + 1
    cells = [int(c) for c in cells] if cells else [int(n)]
    ratios = [float(r) for r in ratios] if ratios else [1.0] * nseg
    if not breaks and all(r == 1.0 for r in ratios):
        return None
    ends = [0.0] + [float(b) for b in breaks] + [float(extent)]
    parts = [segment_lines(ends[s], ends[s + 1], cells[s], ratios[s]) for s in range(nseg)]
    lines = np.concatenate([parts[0]] + [p[1:] for p in parts[1:]])
    assert len(lines) == n + 1 and np.all(np.diff(lines) > 0)
    return lines


def mesh_lines(case):
    """(xs, zs): the grid lines of a case's [mesh] along x and z, each None where uniform."""
    m, g = case.mesh, case.geometry
    return (grid_lines(g.length, m.nx, m.x_breaks, m.x_cells, m.x_ratios),
            grid_lines(g.height, m.nz, m.z_breaks, m.z_cells, m.z_ratios))


def is_graded(case) -> bool:
    """Whether a case's mesh is graded along x or z."""
    return any(lines is not None for lines in mesh_lines(case))


def refine_cells(cells, n_old: int, n_new: int):
    """Per-segment cell counts of an axis refined from n_old to n_new cells in all: each count
    scaled by n_new/n_old and rounded, the rounding remainder given to the largest segments
    so that the counts sum to n_new (exactly the ratio when it is an integer).  None stays
    None (one segment)."""
    if not cells:
        return None
    scaled = [c * n_new / n_old for c in cells]
    out = [max(1, int(round(s))) for s in scaled]
    order = sorted(range(len(out)), key=lambda k: -scaled[k])
    k = 0
    while sum(out) != n_new:
        idx = order[k % len(out)]
        step = 1 if sum(out) < n_new else -1
        if out[idx] + step >= 1:
            out[idx] += step
        k += 1
    return out


class LineIndex:
    """The cell of each coordinate among sorted grid lines, in O(1) a point: what
    ``np.searchsorted(lines, x, side="right") - 1`` gives (the last line at or below x: -1
    below the first line, n at or beyond the last), by a table of buckets of half the
    smallest cell.  A bucket meets at most two cells, so the cell holding its start, moved
    by one where x lies below that cell's line or at or beyond the next, is the answer.
    NaN gives the last cell, n − 1 (searchsorted sorts NaN last: n)."""

    def __init__(self, lines):
        self.lines = np.asarray(lines, dtype=float)
        self.n = len(self.lines) - 1
        if self.n < 1 or not np.all(np.diff(self.lines) > 0):
            raise ValueError("grid lines must be increasing, at least two")
        self.origin = float(self.lines[0])
        self.bucket = 0.5 * float(np.diff(self.lines).min())
        nb = int(np.ceil((self.lines[-1] - self.origin) / self.bucket)) + 1
        starts = self.origin + self.bucket * np.arange(nb)
        self.table = np.clip(np.searchsorted(self.lines, starts, side="right") - 1,
                             0, self.n - 1).astype(np.intp)
        self._last_bucket = nb - 1

    def cells(self, x) -> np.ndarray:
        """(m,) int: the index of the last line at or below each x (see the class)."""
        x = np.asarray(x, dtype=float)
        b = np.clip((x - self.origin) / self.bucket, 0.0, self._last_bucket)
        b = np.nan_to_num(b, nan=self._last_bucket).astype(np.intp)
        i = self.table[b]
        return i - (x < self.lines[i]) + (x >= self.lines[i + 1])
