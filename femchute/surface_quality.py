"""How well the markers stand for the material: their distribution through the depth and the
roughness of the depth they give (docs/theory-surface.md, "The markers are the material").

Numpy only; the markers are (n, 2) positions (m) on an :class:`~femchute.markers.OverlayGrid`,
the depth the height function's column depths (m).  Used by the tests of the markers'
redistribution and by ``bench/marker_quality.py``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["depth_distribution", "roughness", "wet_runs"]


def wet_runs(h: np.ndarray, floor: float = 0.0) -> list[tuple[int, int]]:
    """The maximal runs [a, b) of consecutive columns with h > floor."""
    wet = np.concatenate([[False], np.asarray(h) > floor, [False]])
    edges = np.flatnonzero(np.diff(wet.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def roughness(h, front_columns: int = 2, floor: float = 0.0) -> float:
    """rms of the second difference of the depth over its mean, over the body of the flow:

        R = sqrt(mean_i (h_{i+1} − 2 h_i + h_{i−1})²) / mean_i h_i,

    i over the wet columns (h > floor) of every run of them with ``front_columns`` left out at
    each end of the run (a front's curvature is the flow's, not a sawtooth).  A smooth profile
    of curvature h'' gives R ≈ |h''| Δx² / h; a one-column sawtooth of relative amplitude ε
    gives 4ε.  NaN when no column qualifies."""
    h = np.asarray(h, dtype=float)
    d2, body = [], []
    for a, b in wet_runs(h, floor):
        lo, hi = a + front_columns, b - front_columns
        if hi - lo < 3:
            continue
        seg = h[lo:hi]
        d2.append(seg[2:] - 2 * seg[1:-1] + seg[:-2])
        body.append(seg[1:-1])
    if not d2:
        return float("nan")
    d2, body = np.concatenate(d2), np.concatenate(body)
    return float(np.sqrt(np.mean(d2 ** 2)) / np.mean(body))


def _bottom_quarter(z, eta, half) -> float:
    """The fraction of the markers below η/4, each marker the slot z ± ``half`` (0: a point)."""
    if not z.size:
        return float("nan")
    if half <= 0:
        return float(np.mean(z < 0.25 * eta))
    return float(np.mean(np.clip((0.25 * eta - (z - half)) / (2 * half), 0.0, 1.0)))


def depth_distribution(positions, grid, depth, x_max: float | None = None,
                       spacing_z: float | None = None) -> dict:
    """The markers through the depth, over the columns with x < ``x_max`` (None: all):

    * ``mean_z_over_eta``: the mean of z/η(x) (η the piecewise-linear height function through
      the column-centre ``depth``); 1/2 for material filling [0, η] uniformly;
    * ``above_eta``: the fraction of the markers with z > η(x);
    * ``bottom_quarter``: the fraction of the markers' area below η(x)/4 (1/4 when uniform):
      with ``spacing_z`` each marker stands for the slot z ± s_z/2 and counts with the part
      of it below η/4 (a count of points, z < η/4, is quantised: a stack of 9 slots has 2 of
      them, 22 %, below a quarter of its height); without, the fraction with z < η/4;
    * ``bed_gap_area``: Σ_i max(z_min,i − s_z/2, 0) Δx_i over the wet columns, the area of
      the marker-free layer above the bed (z_min,i the column's lowest marker; s_z/2 where a
      lattice's lowest marker sits, ``spacing_z``), in m², and ``bed_gap_fraction``, that
      area over the markers' area Σ h_i Δx_i."""
    p = np.asarray(positions, dtype=float).reshape(-1, 2)
    depth = np.asarray(depth, dtype=float)
    eta = np.interp(p[:, 0], grid.column_centres(), depth)
    sel = eta > 0
    if x_max is not None:
        sel &= p[:, 0] < x_max
    ratio = p[sel, 1] / eta[sel]
    i, _ = grid.locate(p)
    zmin = np.full(grid.nx, np.inf)
    np.minimum.at(zmin, i, p[:, 1])
    wet = np.isfinite(zmin)
    if x_max is not None:
        wet &= grid.column_centres() < x_max
    half = 0.0 if spacing_z is None else 0.5 * spacing_z
    gap = float(np.sum(np.clip(zmin[wet] - half, 0.0, None) * grid.widths[wet]))
    area = float(np.sum(depth[wet] * grid.widths[wet]))
    return {"mean_z_over_eta": float(ratio.mean()) if ratio.size else float("nan"),
            "above_eta": float(np.mean(ratio > 1.0)) if ratio.size else float("nan"),
            "bottom_quarter": _bottom_quarter(p[sel, 1], eta[sel], half),
            "bed_gap_area": gap, "bed_gap_fraction": gap / area if area > 0 else float("nan")}
