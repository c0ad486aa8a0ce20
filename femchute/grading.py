"""Grid lines of a tensor-product graded mesh (docs/theory-fem.md, "Graded meshes").

An axis is split at its breakpoints into segments whose cell edges sample a geometric map that
does not depend on the cell count, so scaling every count by an integer refines the same mesh
(:func:`refine_cells`, ``femchute converge``).  No grading keys is the uniform grid, for which
:func:`grid_lines` returns ``None`` (the uniform code paths stay as they are).
"""
from __future__ import annotations

import numpy as np

__all__ = ["segment_lines", "grid_lines", "mesh_lines", "is_graded", "refine_cells"]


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
