"""Markers carry physical area on a curved bed (docs/theory-curved-bed.md, "Markers carry
physical area"; femchute/bed_geometry.py, femchute/curved_markers.py).

The tolerances are derived, not tuned:

* the closed forms (physical_area, slot_height, logical_depth) are a few floating-point
  operations each; their round trips are exact up to a few ulps amplified by the inverse
  Jacobian 1/(1 − κ n) ≤ 1/(1 − κ H) (here ≤ 1.5): 1e-14 relative is ~45 ulps, far above
  that and far below any modelling effect;
* error diffusion gives a total number of markers within 1/2 of the wanted real number, so
  N a is within a/2 of Σ_c s_x A_c (A_c the column's physical area per unit s at its
  footprint's centre); that sum is the exact ∫ A ds when A is constant on each footprint
  (a layer, a column: physical_area is linear in κ and the footprint's mean curvature is
  exact), else it is the midpoint rule, whose error is −L s_x² A''/24 for a quadratic A;
* the kernel depth of a layer whose column counts are diffused: the count errors have
  cumulative sums E_c within a/2 and the hat weights a total variation of 2, so each
  column's physical depth is within a/Δx of the exact one, and its logical depth within
  (a/Δx)/(1 − κ h⁺) (dh/dd = 1/(1 − κ h), h⁺ the largest logical depth in reach).
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from femchute.bed_geometry import BedCurve, Bend, logical_depth, physical_area, slot_height
from femchute.curved_markers import diffused_counts, seed_equal_area
from femchute.markers import MarkerSet, OverlayGrid
from femchute.redistribution import redistribute
from femchute.surface import ReleasedMaterial, seed_region

K = 3
ROUND_OFF = 1e-14          # relative; see the module docstring
#: a bed whose first arc (R = 0.5 m, κ = 2/m, 40° → 0°, arc length 0.349 m) starts at s = 0
#: and covers the whole grid below (L = 0.3 m): every column has κ = 2 to round-off
ARC = BedCurve(40.0, [Bend(0.0, 0.5, 0.0)])
KAPPA = 2.0


def _arc_grid(nx=30, nz=5, length=0.3, height=0.15):
    return OverlayGrid(length, height, nx, nz)


def _release(grid, depth, bed, width=None):
    shape = "layer" if width is None else "column"
    initial = SimpleNamespace(shape=shape, depth=depth, width=width, velocity=0.0)
    return ReleasedMaterial(grid, K, initial, "walls", bed=bed)


# ------------------------------------------------------------------ the closed forms
def test_physical_area_slot_height_and_logical_depth_round_trip():
    """κ of both signs, n0 from the bed up, areas up to most of what the normal line holds
    below the domain's top: physical_area(slot_height(A)) = A and slot_height(physical_area)
    = n1 to ROUND_OFF (relative to the largest magnitude in the expression)."""
    rng = np.random.default_rng(0)
    H = 0.15
    kappa = np.concatenate([[0.0, 2.0, -2.0, 1 / 0.3], rng.uniform(-3.0, 3.0, 200)])
    n0 = rng.uniform(0.0, 0.5 * H, kappa.size)
    n1 = n0 + rng.uniform(0.0, 0.5 * H, kappa.size)
    area = physical_area(kappa, n0, n1)
    assert np.all(area >= 0)
    back = slot_height(kappa, n0, area)
    assert np.allclose(back, n1, rtol=0, atol=ROUND_OFF * H)
    assert np.allclose(physical_area(kappa, n0, back), area, rtol=0, atol=ROUND_OFF * H)
    # from the bed: logical_depth is slot_height with n0 = 0, and h − κ h²/2 = d
    d = rng.uniform(0.0, 0.1, kappa.size)
    h = logical_depth(kappa, d)
    assert np.array_equal(h, slot_height(kappa, 0.0, d))
    assert np.allclose(h - 0.5 * kappa * h * h, d, rtol=0, atol=ROUND_OFF * H)
    # the closed form of the integral: ∫ (1 − κ n) dn
    assert physical_area(2.0, 0.01, 0.05) == pytest.approx(
        0.04 - 2.0 * (0.05 ** 2 - 0.01 ** 2) / 2, rel=ROUND_OFF)


def test_kappa_zero_is_the_identity_to_the_bit():
    rng = np.random.default_rng(1)
    n0, a = rng.uniform(0, 0.1, 100), rng.uniform(0, 0.1, 100)
    assert np.array_equal(slot_height(0.0, n0, a), n0 + a)
    assert np.array_equal(logical_depth(np.zeros(100), a), a)
    assert np.array_equal(physical_area(0.0, n0, n0 + a), (n0 + a) - n0)


def test_more_area_than_the_normal_line_holds_stops_at_the_centre_of_curvature():
    """A concave column of κ holds J0²/(2κ) above n0 up to n = 1/κ."""
    kappa, n0 = 2.0, 0.1
    full = (1 - kappa * n0) ** 2 / (2 * kappa)
    assert slot_height(kappa, n0, 1.01 * full) == 1 / kappa
    assert slot_height(-kappa, n0, 10 * full) < np.inf          # convex: always a root


def test_the_mean_curvature_of_a_column_is_exact():
    """Over an arc κ; over its end the part of the column on the arc times κ; on an incline
    exactly 0 (θ constant)."""
    bed = BedCurve(40.0, [Bend(0.1, 0.5, 0.0)])
    (s0, s1, kappa), = bed.arcs()
    assert bed.mean_curvature(0.0, 0.05) == 0.0
    assert bed.mean_curvature(0.15, 0.2) == pytest.approx(kappa, rel=1e-13)
    assert bed.mean_curvature(0.08, 0.12) == pytest.approx(kappa * 0.02 / 0.04, rel=1e-12)
    lines = np.linspace(0.0, 0.5, 11)
    assert np.allclose(bed.column_curvature(lines) * np.diff(lines),
                       np.diff(bed.angle(lines)), rtol=0, atol=1e-15)


def test_diffused_counts_follow_the_cumulative_sum():
    rng = np.random.default_rng(3)
    rows = rng.uniform(0, 12, 500)
    n = diffused_counts(rows)
    assert np.all(np.abs(n - rows) < 1)
    assert np.array_equal(np.cumsum(n), np.floor(np.cumsum(rows - np.floor(rows)) + 0.5)
                          + np.cumsum(np.floor(rows)))
    assert abs(n.sum() - rows.sum()) <= 0.5
    whole = np.array([3.0, 5.0 * (1 + 1e-12), 7.0])
    assert diffused_counts(whole).tolist() == [3, 5, 7]


# --------------------------------------------------------------------- the seeding
def _exact_layer_area(bed, length, h):
    """∫_0^L (h − κ h²/2) ds = L h − (h²/2)(θ(L) − θ(0))."""
    return length * h - 0.5 * h * h * float(bed.angle(length) - bed.angle(0.0))


@pytest.mark.parametrize("bed", [ARC, BedCurve(40.0, [Bend(0.1, 0.5, 0.0)]),
                                 BedCurve(20.0, [Bend(0.12, 0.4, 35.0)])],
                         ids=["arc", "arc-end-inside", "convex"])
@pytest.mark.parametrize("h", [0.1, 0.07, 0.043])
def test_a_seeded_layer_holds_its_exact_physical_area(bed, h):
    """A layer of depth h over [0, L] on a bed with an arc: N a = ∫ (h − κ h²/2) ds to a/2
    (A is constant on every footprint: no midpoint term), and every marker column within one
    marker of its own physical area."""
    grid = _arc_grid()
    m = seed_region(grid, K, h, None, bed=bed)
    a = m.area
    exact = _exact_layer_area(bed, grid.length, h)
    assert abs(m.volume - exact) <= 0.5 * a + ROUND_OFF * exact
    sx, sz = m.spacing
    assert a == sx * sz
    xs = np.unique(m.positions[:, 0])
    kappa = bed.mean_curvature(xs - 0.5 * sx, xs + 0.5 * sx)
    counts = np.array([np.sum(m.positions[:, 0] == x) for x in xs])
    assert np.all(np.abs(counts * a - sx * physical_area(kappa, 0.0, h)) < a)
    # each marker sits at the middle of its row's physical area: the n-th lowest of a
    # column at logical_depth(κ, (n + 1/2) s_z)
    for x, k in zip(xs[::7], kappa[::7]):
        z = np.sort(m.positions[m.positions[:, 0] == x, 1])
        assert np.allclose(physical_area(k, 0.0, z), (np.arange(len(z)) + 0.5) * sz,
                           rtol=0, atol=ROUND_OFF * h)


def test_a_seeded_column_across_an_arc_end_holds_its_exact_physical_area():
    """A release column of width w = 0.2 m whose footprints straddle an arc's start
    (s = 0.1): N a = depth w − (depth²/2)(θ(w) − θ(0)) to a/2."""
    bed = BedCurve(40.0, [Bend(0.1, 0.5, 0.0)])
    grid = _arc_grid()
    depth, w = 0.08, 0.2
    m = seed_region(grid, K, depth, w, bed=bed)
    exact = depth * w - 0.5 * depth ** 2 * float(bed.angle(w) - bed.angle(0.0))
    assert abs(m.volume - exact) <= 0.5 * m.area + ROUND_OFF * exact
    assert m.positions[:, 0].max() < w


def test_a_sloping_top_on_an_arc_carries_the_midpoint_rule_term():
    """top(s) = h0 + g s on the arc (κ constant): A(s) = top − κ top²/2 is quadratic with
    A'' = −κ g², so Σ_c s_x A(x_c) = ∫ A ds + L s_x² κ g²/24 (the midpoint rule on each
    footprint) and N a lies within a/2 of it, i.e. within a/2 + L s_x² κ g²/24 of ∫ A ds."""
    L, sx, sz, h0, g = 0.3, 0.004, 0.003, 0.02, 0.25
    xs = (np.arange(round(L / sx)) + 0.5) * sx
    m = seed_equal_area(ARC, xs, sx, sz, 0.15, h0 + g * xs)
    a = m.area
    t1 = h0 + g * L
    exact = h0 * L + 0.5 * g * L * L - 0.5 * KAPPA * (t1 ** 3 - h0 ** 3) / (3 * g)
    midpoint = L * sx * sx * KAPPA * g * g / 24
    # the wanted real number of markers is the midpoint sum, which is ∫ A + the term
    target = float(np.sum(sx * physical_area(ARC.mean_curvature(xs - 0.5 * sx, xs + 0.5 * sx),
                                             0.0, h0 + g * xs)))
    assert target == pytest.approx(exact + midpoint, rel=0, abs=1e-12 * midpoint + 1e-17)
    assert midpoint > 1e-3 * a
    assert abs(m.volume - (exact + midpoint)) <= 0.5 * a + ROUND_OFF * exact
    assert abs(m.volume - exact) <= 0.5 * a + midpoint + ROUND_OFF * exact


def test_a_straight_bed_seeds_the_logical_lattice_to_the_bit():
    """No bend, or a bend beyond the grid (κ = 0 in every column, through seed_equal_area):
    the markers of the straight seeding, in its order, to the bit."""
    grid = _arc_grid()
    far = BedCurve(40.0, [Bend(5.0, 0.5, 0.0)])
    for depth, width in ((0.05, None), (0.08, 0.2), (0.043, None)):
        plain = seed_region(grid, K, depth, width)
        for bed in (BedCurve(40.0), far):
            m = seed_region(grid, K, depth, width, bed=bed)
            assert np.array_equal(m.positions, plain.positions)
            assert m.area == plain.area and m.spacing == plain.spacing


# ------------------------------------------------------------------ the depth
def test_a_uniform_layer_has_its_logical_depth_on_an_arc():
    """h = 0.1 m, s_z = 0.01 m (10 logical rows), κ h = 0.2: every marker column holds
    (1 − κ h/2) 10 = 9 rows exactly, so the kernel depth is 9 s_z = h − κ h²/2 in every
    column and column_depth inverts it to h (ROUND_OFF)."""
    grid = _arc_grid()
    s = _release(grid, 0.1, ARC)
    s.column_curvature = ARC.column_curvature(grid.x_lines)
    assert np.allclose(s.column_curvature, KAPPA, rtol=1e-12)
    d = s.material_depth()
    assert np.allclose(d, 0.1 - 0.5 * KAPPA * 0.01, rtol=ROUND_OFF)
    assert np.allclose(s.column_depth(), 0.1, rtol=0, atol=ROUND_OFF * 0.1)


@pytest.mark.parametrize("h", [0.07, 0.043])
def test_a_uniform_layer_with_diffused_counts_has_its_depth_within_a_marker(h):
    """Whole rows do not fit (7 (1 − 0.07) = 6.51 rows): the counts are error-diffused and
    each column's logical depth is within (a/Δx)/(1 − κ h⁺) of h (module docstring); the
    depths' area Σ Δx physical_area(κ, 0, h_i) is the markers' N a (mass-consistent kernel,
    exact inversion)."""
    grid = _arc_grid()
    s = _release(grid, h, ARC)
    s.column_curvature = ARC.column_curvature(grid.x_lines)
    a = s.markers.area
    hd = s.column_depth()
    bound = (a / grid.dx) / (1 - KAPPA * (h + 2 * a / grid.dx))
    assert np.abs(hd - h).max() <= bound
    assert np.abs(hd - h).max() > 0                       # the counts are not all whole
    area = float(np.sum(grid.widths * physical_area(s.column_curvature, 0.0, hd)))
    assert area == pytest.approx(s.markers.volume, rel=ROUND_OFF)


def test_a_straight_bed_depth_is_unchanged_to_the_bit():
    grid = _arc_grid()
    s = _release(grid, 0.043, BedCurve(40.0))
    plain = s.column_depth()
    s.column_curvature = np.zeros(grid.nx)
    assert np.array_equal(s.column_depth(), plain)


# ------------------------------------------------------------ the redistribution
def _arc_slots(kappa):
    return lambda cols, d: logical_depth(kappa[cols], d)


def test_redistribution_on_an_arc_stacks_equal_physical_area():
    """Markers at random in the columns of a layer on the arc, lifted off the bed: the count
    is kept, every column keeps its markers (no body: two columns) and each bin's r-th of n
    markers sits where the physical area below it is (r + 1/2) d/n, d the column's physical
    depth (the markers' kernel depth, per unit s), i.e. logically higher than on a straight
    bed (concave)."""
    grid = OverlayGrid(0.02, 0.15, 2, 5)
    kappa = ARC.column_curvature(grid.x_lines)
    rng = np.random.default_rng(2)
    sx, sz = grid.dx / K, grid.dz / K
    n = 2 * K * 12
    p = np.column_stack([rng.uniform(0, grid.length, n), rng.uniform(0.015, 0.06, n)])
    d = MarkerSet(p, sx * sz, spacing=(sx, sz)).kernel_depth(grid)
    new, _ = redistribute(p, sx * sz, grid, sx, slot_height=_arc_slots(kappa))
    assert len(new) == n
    assert np.array_equal(new[:, 0], p[:, 0])
    b = np.floor(new[:, 0] / sx).astype(int)
    for k in range(2 * K):
        z = np.sort(new[b == k, 1])
        c = k // K
        slots = (np.arange(len(z)) + 0.5) / len(z) * d[c]
        assert np.allclose(physical_area(kappa[c], 0.0, z), slots, rtol=0,
                           atol=ROUND_OFF * 0.15)
        assert np.allclose(z, logical_depth(kappa[c], slots), rtol=0, atol=ROUND_OFF * 0.15)
        assert np.all(z > slots)                  # concave: higher than the straight slots
        assert np.array_equal(np.argsort(new[b == k, 1]), np.argsort(p[b == k, 1]))


def test_a_seeded_layer_on_an_arc_is_stacked_in_equal_physical_area():
    """A seeded layer on the arc: every column keeps its count, x is kept (the
    error-diffused counts are whole markers of the smooth depth: no count would change) and
    each bin's n markers fill its column's physical depth d (the kernel depth) in n slots of
    equal physical area."""
    grid = _arc_grid()
    kappa = ARC.column_curvature(grid.x_lines)
    m = seed_region(grid, K, 0.07, None, bed=ARC)
    d = m.kernel_depth(grid)
    new, info = redistribute(m.positions, m.area, grid, m.spacing[0],
                             slot_height=_arc_slots(kappa))
    assert info["columns"] == grid.nx and len(new) == m.n and info["remapped"] == 0
    assert np.array_equal(new[:, 0], m.positions[:, 0])
    sx = m.spacing[0]
    b = np.floor(new[:, 0] / sx).astype(int)
    i, _ = grid.locate(new)
    for k in np.unique(b):
        z = np.sort(new[b == k, 1])
        c = i[b == k][0]
        slots = (np.arange(len(z)) + 0.5) / len(z) * d[c]
        assert np.allclose(physical_area(kappa[c], 0.0, z), slots, rtol=0,
                           atol=ROUND_OFF * 0.15)


def test_redistribution_on_a_straight_bed_is_unchanged_to_the_bit():
    """slot_height of κ = 0 columns is the identity: the same positions as without it."""
    grid = OverlayGrid(0.4, 0.1, 40, 10)
    rng = np.random.default_rng(5)
    m = seed_region(grid, K, 0.05, None)
    p = m.positions + rng.normal(0, 2e-3, m.positions.shape)
    p[:, 1] = np.clip(p[:, 1], 1e-4, None)
    plain, _ = redistribute(p, m.area, grid, m.spacing[0])
    zero, _ = redistribute(p, m.area, grid, m.spacing[0],
                           slot_height=_arc_slots(np.zeros(grid.nx)))
    assert np.array_equal(plain, zero)


def test_the_simulation_wires_the_physical_area_on_a_curved_bed_only():
    """On the shipped curved release the surface has the grid's column curvature and a
    slot_height that inverts it; on a straight case neither is set."""
    from femchute.cases import load_case
    from femchute.simulation import Simulation
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "cases"
    case = load_case(root / "curved" / "release-runout.toml",
                     overrides=["mesh.nx=50", "mesh.nz=4"])
    sim = Simulation(case)
    kappa = sim.surface.column_curvature
    assert kappa is not None and kappa.shape == (50,)
    assert np.array_equal(kappa, sim.disc.bed_curve.column_curvature(sim.grid.x_lines))
    cols = np.arange(50)
    d = np.full(50, 0.03)
    assert np.array_equal(sim.surface.slot_height(cols, d), logical_depth(kappa, d))
    assert math.isclose(sim.surface.markers.volume,
                        0.08 * 0.3 - 0.5 * 0.08 ** 2 * float(
                            sim.disc.bed_curve.angle(0.3) - sim.disc.bed_curve.angle(0.0)),
                        rel_tol=0, abs_tol=0.5 * sim.surface.markers.area + 1e-15)
    straight = Simulation(load_case(root / "verification" / "gravity-current.toml"))
    assert straight.surface.column_curvature is None and straight.surface.slot_height is None
