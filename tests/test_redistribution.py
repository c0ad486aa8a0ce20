"""The markers redistributed over the material (femchute/redistribution.py,
docs/theory-surface.md, "The markers are the material")."""
from __future__ import annotations

import numpy as np
import pytest

from femchute.markers import MarkerSet, OverlayGrid
from femchute.redistribution import fourth_order_filter, gapped_columns, redistribute, runs
from femchute.surface import seed_region
from femchute.surface_quality import depth_distribution, roughness

K = 3


def _grid(nx=40, nz=10, length=0.4, height=0.1):
    return OverlayGrid(length, height, nx, nz)


def _sorted(p):
    return p[np.lexsort((p[:, 1], p[:, 0]))]


def _counts(grid, p):
    i, _ = grid.locate(p)
    return np.bincount(i, minlength=grid.nx)


def test_runs():
    assert runs([0, 1, 1, 0, 1]) == [(1, 3), (4, 5)]
    assert runs([1, 1, 1]) == [(0, 3)]
    assert runs([0, 0]) == []


def test_filter_keeps_the_area_and_a_quadratic_and_removes_the_one_column_mode():
    """Σ Ã = Σ A to round-off; a quadratic depth (δ²h constant, every flux zero) is kept
    to round-off; the mode (−1)^i (δ⁴ = 16 (−1)^i) vanishes where the stencil is whole
    (columns 2 … n−3: the continued B makes the two faces at each end flux-free)."""
    n, w = 20, np.full(20, 0.01)
    i = np.arange(n)
    quad = (0.05 + 1e-3 * i - 2e-5 * i ** 2) * w
    assert np.allclose(fourth_order_filter(quad, w), quad, rtol=0, atol=1e-17)
    saw = (0.05 + 0.002 * (-1.0) ** i) * w
    out = fourth_order_filter(saw, w)
    assert out.sum() == pytest.approx(saw.sum(), rel=1e-14)
    assert np.allclose(out[2:-2], 0.05 * w[2:-2], rtol=1e-12)
    rng = np.random.default_rng(1)
    a = rng.uniform(0.0, 1.0, n) * w
    out = fourth_order_filter(a, w)
    assert out.sum() == pytest.approx(a.sum(), rel=1e-14)
    assert np.all(out >= 0.5 * a - 1e-18)         # the limiter: at most half given away


def test_filter_keeps_smooth_profiles_kinks_and_edges():
    """The filter acts only where δ²h changes sign between neighbours (an oscillation):
    h = x⁴ (convex, δ⁴ ≠ 0 everywhere: an unlimited δ⁴/16 filter would change it by
    h⁽⁴⁾Δx⁴/16 each time), a ramp meeting a flat (a kink: B ≠ 0 in one column only) and a
    deposit's edge (a linear slope down to a thin film) are kept to round-off (1e-18 m² on
    areas of 5e-4 m²: on the linear parts δ²h is round-off of either sign, and so are the
    fluxes it lets through).  A sawtooth on the ramp is still removed inside."""
    n, w = 20, np.full(20, 0.01)
    x = (np.arange(n) + 0.5) * 0.01
    for h in (0.05 + 10.0 * x ** 4,                     # convex, not a quadratic
              np.maximum(0.05 - 0.2 * (x - 0.1), 0.05),  # a kink at x = 0.1
              np.maximum(0.05 - 0.3 * x, 0.001)):        # an edge
        np.testing.assert_allclose(fourth_order_filter(h * w, w), h * w, rtol=0, atol=1e-18)
    ramp = 0.05 - 0.1 * x
    saw = (ramp + 0.002 * (-1.0) ** np.arange(n)) * w
    assert np.allclose(fourth_order_filter(saw, w)[2:-2], ramp[2:-2] * w[2:-2], rtol=1e-12)


def test_gapped_columns_are_two_layers_not_a_lifted_one():
    counts = np.zeros((4, 6), dtype=int)
    counts[0, :3] = 5                   # one layer on the bed
    counts[1, 2:5] = 5                  # one layer lifted off the bed: not gapped
    counts[2, [0, 1, 4]] = 5            # two layers: gapped
    counts[3] = 0                       # dry
    assert gapped_columns(counts).tolist() == [False, False, True, False]


def test_a_uniform_layer_maps_onto_itself():
    """A seeded layer is a fixed point: every column's filtered area is its own (the filter
    keeps a constant exactly), so the quantiles put N markers evenly over each bin, each bin
    holds its k_z markers again, the stack is the seeding's rows (r + 1/2) s_z and the snap
    to the bin's centre is the seeding's x.  Every marker ends where it started, to
    round-off (1e-14 m: a few ulps of x ≤ 0.4 m)."""
    grid = _grid()
    m = seed_region(grid, K, 0.05, None)
    new, info = redistribute(m.positions, m.area, grid, m.spacing[0])
    assert info["columns"] == grid.nx
    assert info["remapped"] == 0           # the filter changes no count: x kept
    np.testing.assert_allclose(new, m.positions, rtol=0, atol=1e-14)

def test_scattered_markers_are_stacked_from_the_bed_and_keep_their_column_counts():
    """Markers at random in a layer's columns, lifted off the bed by a gap: after the
    stacking each sub-column's n markers fill the depth η of their column (the hat-kernel
    depth the solver sees, MarkerSet.kernel_depth: x is kept, so η is unchanged) in n slots
    of equal area, z_r = (r + 1/2) η/n; the number of markers (the volume) is exact; with
    no body (two columns) no marker changes column."""
    grid = OverlayGrid(0.02, 0.1, 2, 10)
    rng = np.random.default_rng(2)
    sx, sz = grid.dx / K, grid.dz / K
    n = 2 * K * 12
    p = np.column_stack([rng.uniform(0, grid.length, n), rng.uniform(0.015, 0.04, n)])
    eta = MarkerSet(p, sx * sz, spacing=(sx, sz)).kernel_depth(grid)
    new, _ = redistribute(p, sx * sz, grid, sx)
    assert len(new) == n
    assert np.array_equal(_counts(grid, new), _counts(grid, p))
    assert np.array_equal(new[:, 0], p[:, 0])            # x kept
    b = np.floor(new[:, 0] / sx).astype(int)
    for k in range(2 * K):
        z = np.sort(new[b == k, 1])
        assert np.allclose(z, (np.arange(len(z)) + 0.5) / len(z) * eta[k // K], rtol=1e-12)
        # the order in z is kept within a bin
        assert np.array_equal(np.argsort(new[b == k, 1]), np.argsort(p[b == k, 1]))


def test_two_layer_columns_are_left_alone():
    grid = OverlayGrid(0.03, 0.1, 3, 10)
    layer = seed_region(grid, K, 0.02, None)
    p = layer.positions.copy()
    jet = (p[:, 0] > 0.01) & (p[:, 0] < 0.02) & (p[:, 1] > 0.013)
    p[jet, 1] += 0.04                                    # column 1: a dry gap in between
    new, info = redistribute(p, layer.area, grid, layer.spacing[0])
    assert info["columns"] == 2
    i, _ = grid.locate(p)
    assert np.array_equal(new[i == 1], p[i == 1])


def _spread_and_sheared_layer():
    """A layer seeded at k = 5, stretched along x by f = 10/7 (thinned by 1/f: the area
    kept) and sheared by x ← x + γ z (γ = 0.02): each lattice column of markers is a
    filament, a grid column holds 3 or 4 of them (k/f = 3.5)."""
    k, f, gamma = 5, 10.0 / 7.0, 0.02
    grid = _grid(nx=40, nz=10, length=0.4, height=0.1)
    layer = seed_region(grid, k, 0.05, None)
    p = layer.positions.copy()
    p[:, 0] *= f
    p[:, 1] /= f
    p[:, 0] += gamma * p[:, 1]
    p = p[p[:, 0] < grid.length]
    spacing = (layer.spacing[0] * f, layer.spacing[1] / f)
    return grid, layer.area, spacing, p


def test_a_spread_and_sheared_layer_loses_its_count_sawtooth():
    """The filaments' counts jump by a filament's worth between neighbours (count
    roughness 0.57).  The filter acts on the depth the solver sees (the hat kernel's, which
    smooths the filaments to a roughness of 0.04) and the quantiles place whole markers, so
    after three applications every column is within about a marker of its filtered area
    and the second difference of the counts' depth is a few markers' worth: bound 4/N of
    the mean (N ≈ 88 markers a column; measured 0.040).  The volume is exact and the
    stacks fill the depth (mean z/η 1/2, a quarter of the area in the bottom quarter)."""
    grid, area, spacing, p = _spread_and_sheared_layer()
    n_col = p.shape[0] / grid.nx
    before = roughness(_counts(grid, p) * area / grid.widths)
    new = p
    for _ in range(3):
        new, _ = redistribute(new, area, grid, spacing[0])
    h_new = _counts(grid, new) * area / grid.widths
    assert before > 0.5
    assert roughness(h_new) <= 4.0 / n_col
    assert len(new) == len(p)
    d = depth_distribution(new, grid, h_new, spacing_z=spacing[1])
    assert d["mean_z_over_eta"] == pytest.approx(0.5, abs=0.02)
    assert d["bottom_quarter"] == pytest.approx(0.25, abs=0.02)


@pytest.mark.xfail(strict=True, reason=(
    "known defect, not yet fixed: applied back to back to the synthetic filaments, the "
    "redistribution roughens the hat-kernel depth (0.040 -> 0.054, 0.074, 0.082): a "
    "remapped column spreads its markers evenly, which changes what the hat gives its "
    "neighbours, remapped or not.  In a run (every 10 moves, the a = 6.26 collapse) the "
    "written depth's roughness falls from 0.14-0.33 to 0.02-0.04 (docs/theory-surface.md)"))
def test_a_spread_and_sheared_layer_keeps_its_kernel_depth_smooth():
    """The depth the solver sees is no rougher after three applications than before."""
    grid, area, spacing, p = _spread_and_sheared_layer()
    kernel = lambda q: MarkerSet(q, area, spacing=spacing).kernel_depth(grid)  # noqa: E731
    before = roughness(kernel(p))
    new = p
    for _ in range(3):
        new, _ = redistribute(new, area, grid, spacing[0])
    assert roughness(kernel(new)) <= before


def test_bottom_quarter_counts_slots_not_points():
    """A stack of 9 slots: 2 of its points lie below a quarter of its height (22 %), a
    quarter of its area does (25 %, the slot-weighted measure)."""
    grid = OverlayGrid(0.01, 0.1, 1, 10)
    sz = 0.001
    z = (np.arange(9) + 0.5) * sz
    p = np.column_stack([np.full(9, 0.005), z])
    d = depth_distribution(p, grid, np.array([9 * sz]), spacing_z=sz)
    assert d["bottom_quarter"] == pytest.approx(0.25, rel=1e-12)
    assert depth_distribution(p, grid, np.array([9 * sz]))["bottom_quarter"] == \
        pytest.approx(2 / 9)


def test_marker_set_area_is_unchanged_by_a_run():
    """Redistribution inside a run keeps the markers' number and area: the volume is exact."""
    from femchute.cases import load_case
    from femchute.simulation import build
    case = load_case("cases/verification/gravity-current.toml",
                     ["time.end=0.5", "discretisation.redistribute_every=2"])
    sim = build(case)
    n0, a0 = len(sim.markers.positions), sim.markers.area
    while sim.t < 0.5 - 1e-12:
        sim.advance(min(sim.stable_dt(), 0.5 - sim.t))
    assert isinstance(sim.markers, MarkerSet)
    assert len(sim.markers.positions) == n0 and sim.markers.area == a0
    assert sim.surface.moves == sim.steps
    assert np.all(sim.markers.positions[:, 1] >= 0)
