"""Tensor-product graded meshes (docs/theory-fem.md, "Graded meshes"): the [mesh] grading keys
and their one-line errors, the grid lines they make, and (below) the exact checks of the
discretisation, the free surface and the outputs on graded meshes."""
from pathlib import Path

import numpy as np
import pytest

from femchute.cases import CaseError, load_case
from femchute.grading import grid_lines, mesh_lines, refine_cells, segment_lines

ROOT = Path(__file__).resolve().parents[1]
LAYER = ROOT / "cases" / "verification" / "nusselt-film.toml"


# ------------------------------------------------------------------------- grid lines
def test_a_segment_samples_one_geometric_map():
    # cell k of n is ratio^(1/n) times cell k - 1, whatever n: refining by 2 keeps every edge
    x4 = segment_lines(0.2, 1.0, 4, 5.0)
    x8 = segment_lines(0.2, 1.0, 8, 5.0)
    h = np.diff(x4)
    assert np.allclose(h[1:] / h[:-1], 5.0 ** 0.25, rtol=1e-12)
    assert np.allclose(x8[::2], x4, rtol=0, atol=1e-15)
    assert x4[0] == 0.2 and x4[-1] == 1.0


def test_grid_lines_join_the_segments_and_uniform_is_none():
    assert grid_lines(1.0, 10) is None
    assert grid_lines(1.0, 10, None, None, [1.0]) is None
    xs = grid_lines(1.0, 10, [0.3], [4, 6], [0.5, 1.0])
    assert len(xs) == 11 and xs[0] == 0.0 and xs[-1] == 1.0 and xs[4] == 0.3
    assert np.allclose(np.diff(xs)[4:], 0.7 / 6)          # the uniform second segment


def test_refining_the_counts_keeps_their_shares():
    assert refine_cells([4, 6], 10, 20) == [8, 12]
    assert refine_cells(None, 10, 20) is None
    assert sum(refine_cells([3, 7], 10, 15)) == 15


# ---------------------------------------------------------------------- case keys
GRADED = ["mesh.nz=10", "mesh.z_breaks=[0.01]", "mesh.z_cells=[4,6]",
          "mesh.z_ratios=[1.0,3.0]"]


def test_a_graded_case_loads_and_makes_its_lines():
    case = load_case(LAYER, GRADED)
    xs, zs = mesh_lines(case)
    assert xs is None and len(zs) == 11 and zs[4] == pytest.approx(0.01)


BAD = [
    (["mesh.z_cells=[4,5]"], "mesh.z_cells = [4, 5]: must sum to mesh.nz = 10"),
    (["mesh.z_cells=[10]"], "mesh.z_cells = [10]: must have 2 entries, one per segment"),
    (["mesh.z_cells=[4.0,6]"], "mesh.z_cells = [4.0, 6]: must be a list of integers"),
    (["mesh.z_cells=[0,10]"], "mesh.z_cells = [0, 10]: must be a list of integers > 0"),
    (["mesh.z_breaks=[0.5]"], "mesh.z_breaks = [0.5]: must be increasing and inside (0, "
                              "geometry.height"),
    (["mesh.z_breaks=[0.03,0.02]", "mesh.z_cells=[2,4,4]", "mesh.z_ratios=[1,1,1]"],
     "mesh.z_breaks = [0.03, 0.02]: must be increasing"),
    (["mesh.z_ratios=[1.0]"], "mesh.z_ratios = [1.0]: must have 2 entries, one per segment"),
    (["mesh.z_ratios=[0,1]"], "mesh.z_ratios = [0.0, 1.0]: must be a list of numbers in"),
    (["mesh.z_ratios=['a',1]"], "must be a list of numbers"),
    (["mesh.nz=12"], "mesh.z_cells = [4, 6]: must sum to mesh.nz = 12"),
]


@pytest.mark.parametrize("extra,message", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_grading_keys_name_the_key(extra, message):
    with pytest.raises(CaseError) as err:
        load_case(LAYER, GRADED + extra)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_breaks_need_cells():
    with pytest.raises(CaseError, match="missing required key mesh.x_cells"):
        load_case(LAYER, ["mesh.x_breaks=[0.02]"])


def test_a_single_ratio_grades_the_whole_axis():
    case = load_case(LAYER, ["mesh.x_ratios=[2.0]"])
    xs, _ = mesh_lines(case)
    assert len(xs) == case.mesh.nx + 1


def test_a_pair_without_graded_support_is_refused():
    with pytest.raises(CaseError, match="'taylor-hood-p2p1' does not support a graded mesh"):
        load_case(LAYER, GRADED + ["discretisation.scheme='taylor-hood-p2p1'"])


# ------------------------------------------------------------- the Q2–Q1 discretisation
def graded_disc(length=1.0, height=0.25, nx=7, nz=5, periodic=False):
    """Q2–Q1 on a grid graded both ways: x fine towards x = 0.3 from both sides (ratios 1/4
    and 3), z fine at the bed (ratio 5)."""
    from femchute.discretisation import TaylorHoodQ2Q1
    xs = grid_lines(length, nx, [0.3 * length], [3, nx - 3], [0.25, 3.0])
    zs = grid_lines(height, nz, None, None, [5.0])
    return TaylorHoodQ2Q1(length, height, nx, nz, periodic_x=periodic, xs=xs, zs=zs)


def _nu_eff(s):
    from femchute.rheology import effective_viscosity
    return effective_viscosity(s, 0.01, 0.04, 100.0)


#: the fast and the generic assembly order their sums of ~10² products differently: they
#: agree to ~10² ε of the largest entry (as tests/test_assembly.py and test_cut_pairs.py)
ROUND_OFF = 1e-12


@pytest.mark.parametrize("periodic", [False, True])
def test_fast_assembly_matches_generic_on_a_graded_grid(periodic):
    disc = graded_disc(periodic=periodic)
    assert disc.graded and disc.hx.max() / disc.hx.min() > 3
    rng = np.random.default_rng(1)
    x_adv, x_old = rng.normal(size=disc.n_dofs), rng.normal(size=disc.n_dofs)
    active = np.union1d(np.sort(rng.choice(disc.ncells, size=20, replace=False)), [0, 5, 10])
    g = (9.81 * np.sin(0.7), -9.81 * np.cos(0.7))

    def fr(xq, ub):
        return 0.4 * np.sign(ub) * (1 + xq), 0.1 * np.abs(ub)
    a = disc.assemble(active, x_adv, x_old, 1e-3, g, _nu_eff, fr)
    b = disc.assemble_generic(active, x_adv, x_old, 1e-3, g, _nu_eff, fr)
    for name in ("base", "friction", "normal_force"):
        A, B = getattr(a, name), getattr(b, name)
        assert abs(A - B).max() <= ROUND_OFF * abs(B).max(), name
    assert np.max(np.abs(a.rhs - b.rhs)) <= ROUND_OFF * np.max(np.abs(b.rhs))
    np.testing.assert_array_equal(a.active, b.active)


def test_fast_cut_assembly_matches_generic_on_a_graded_grid():
    """A rough surface over the graded grid: full, cut (flat, sloped, peaked) and thin cells,
    the ghost penalty across faces between cells of different sizes."""
    from femchute.cutcell import fluid_region
    disc = graded_disc(0.6, 0.2, 6, 4)
    rng = np.random.default_rng(1)
    h = rng.uniform(0.02, 0.17, disc.nx)
    h[-1] = 0.004
    region = fluid_region(h, disc.nx, disc.nz, disc.dx, disc.dz, 0.01,
                          lines=(disc.x_lines, disc.z_lines))
    assert 0 < len(region.cut.cells) < len(region.cells)
    x_adv, x_old = rng.normal(size=disc.n_dofs), rng.normal(size=disc.n_dofs)
    args = (x_adv, x_old, 0.01, (3.0, -9.0), lambda D: 0.01 + 0.02 / (D + 0.1),
            lambda xq, ub: 0.4 * np.tanh(ub) + xq)
    fast, generic = disc.assemble(region, *args), disc.assemble_generic(region, *args)
    for name in ("base", "friction", "normal_force"):
        a, b = getattr(fast, name), getattr(generic, name)
        assert abs(a - b).max() <= ROUND_OFF * abs(a).max(), name
    assert np.abs(fast.rhs - generic.rhs).max() <= ROUND_OFF * np.abs(fast.rhs).max()
    np.testing.assert_array_equal(fast.active, generic.active)


def test_points_are_located_and_evaluated_on_the_graded_lattice():
    """The structured point location (a search per axis) reproduces a Q2 field exactly: the
    interpolant of a biquadratic velocity and a bilinear pressure evaluate to themselves,
    with the gradient, at random points (to round-off)."""
    disc = graded_disc()
    x = disc.interpolate(lambda x, z: (x * x * z + z * z, x * z * z - x),
                         lambda x, z: 1 + x * z)
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(0, 1.0, 200), rng.uniform(0, 0.25, 200)])
    X, Z = pts.T
    np.testing.assert_allclose(disc.velocity_at(x, pts),
                               np.column_stack([X * X * Z + Z * Z, X * Z * Z - X]),
                               atol=1e-14)
    G = disc.gradient_at(x, pts)
    np.testing.assert_allclose(G[:, 0, 0], 2 * X * Z, atol=1e-12)
    np.testing.assert_allclose(G[:, 0, 1], X * X + 2 * Z, atol=1e-12)
    np.testing.assert_allclose(G[:, 1, 0], Z * Z - 1, atol=1e-12)
    np.testing.assert_allclose(disc.pressure_at(x, pts), 1 + X * Z, atol=1e-14)
    cells = disc.cells_containing(pts)
    i, j = cells // disc.nz, cells % disc.nz
    assert np.all((disc.x_lines[i] <= X) & (X <= disc.x_lines[i + 1]))
    assert np.all((disc.z_lines[j] <= Z) & (Z <= disc.z_lines[j + 1]))
