"""Every registered element pair (``femchute.discretisation.schemes()``) on the interface
checks and the exact layer solutions of rung 2 of the verification ladder (docs/verification.md),
run through ``simulation.build`` with ``[discretisation] scheme = name``, plus one short coarse
chute run per pair.  That every pair implements :class:`femchute.discretisation.Discretisation`
is tests/test_discretisation_interface.py.

Layer: depth h = 0.05 m, ζ = 45° (unless stated), ν = 0.01 m²/s (tests/conftest.py).  The exact
solutions used here lie in every pair's discrete space (velocity quadratic in z, pressure linear
in z), so the checks are to round-off: ROUNDOFF = 1e-9 relative, as in tests/test_layers.py
(SuperLU on ≤ 1e3 unknowns with condition ≲ 1e6, times a margin).
"""
import math
from pathlib import Path

import numpy as np
import pytest
from skfem import Basis

from femchute.run import run_simulation
from femchute.cases import load_case
from femchute.discretisation import get_scheme, schemes
from femchute.simulation import build
from conftest import layer_case

G, H, NU = 9.81, 0.05, 0.01
ROUNDOFF = 1e-9
SCHEMES = sorted(schemes())
ROOT = Path(__file__).resolve().parents[1]


def layer(name, **sections):
    sections.setdefault("discretisation", {})["scheme"] = name
    return build(layer_case(**sections))


def depth_points(n=201, x=0.0123):
    z = np.linspace(0.0, H, n)
    return z, np.column_stack([np.full_like(z, x), z])


def depth_mean(sim):
    p = sim.diagnostics.profiles(sim.x, np.array([0.0123]), np.array([H]))
    return float(p["u_mean"][0])


# ------------------------------------------------------------------ protocol checks
@pytest.mark.parametrize("name", SCHEMES)
def test_point_evaluation_matches_scikit_fem(name):
    """velocity_at / gradient_at / pressure_at (arithmetic location on the grid) agree with
    scikit-fem's own evaluation (basis.probes on the full basis) at random points."""
    disc = get_scheme(name)(1.0, 0.5, 5, 3)
    rng = np.random.default_rng(1)
    x = rng.standard_normal(disc.n_dofs)
    pts = rng.random((300, 2)) * [1.0, 0.5]
    ub = Basis(disc.mesh, disc.velocity_element)
    pb = ub.with_element(disc.pressure_element)
    u_ref = (ub.probes(pts.T) @ x[:disc.n_velocity]).reshape(2, -1).T
    p_ref = pb.probes(pts.T) @ x[disc.n_velocity:]
    np.testing.assert_allclose(disc.velocity_at(x, pts), u_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(disc.pressure_at(x, pts), p_ref, rtol=0, atol=1e-12)
    h = 1e-6                      # central differences: error ~ h² |u'''| + 1e-16/h
    g = disc.gradient_at(x, pts)
    for d, e in ((0, [h, 0.0]), (1, [0.0, h])):
        fd = (disc.velocity_at(x, pts + e) - disc.velocity_at(x, pts - e)) / (2 * h)
        np.testing.assert_allclose(g[:, :, d], fd, rtol=0, atol=1e-7)


@pytest.mark.parametrize("name", SCHEMES)
def test_interpolation_is_exact_for_the_layer_fields(name):
    """interpolate() of (z(h − z), z) and a linear pressure is exact; errors() sees zero."""
    disc = get_scheme(name)(0.05, H, 2, 4)
    def vel(x, z):
        return (z * (H - z) + x, z + 0 * x)
    def prs(x, z):
        return 3.0 * (H - z) + 2.0 * x
    xh = disc.interpolate(velocity=vel, pressure=prs)
    pts = np.random.default_rng(2).random((100, 2)) * [0.05, H]
    np.testing.assert_allclose(disc.velocity_at(xh, pts), np.column_stack(vel(*pts.T)),
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(disc.pressure_at(xh, pts), prs(*pts.T), rtol=0, atol=1e-13)
    err = disc.errors(xh, lambda x, z: np.array(vel(x, z)),
                      lambda x, z: [[np.ones_like(x), H - 2 * z],
                                    [np.zeros_like(x), np.ones_like(x)]], prs)
    assert max(err.values()) < 1e-12, err


@pytest.mark.parametrize("name", SCHEMES)
def test_protocol_sizes_sets_and_subset_assembly(name):
    """Sizes, dof sets, cell lookup, periodic identification, output grid, and a step system
    assembled on a subset of cells: ``active`` = dofs touching those cells, all other rows and
    columns empty."""
    nx, nz = 4, 3
    disc = get_scheme(name)(1.0, 0.3, nx, nz, periodic_x=True)
    assert disc.name == name and disc.nx == nx and disc.nz == nz and disc.ncells == nx * nz
    assert disc.n_dofs == disc.n_velocity + disc.n_pressure
    assert math.isclose(disc.dx, 0.25) and math.isclose(disc.dz, 0.1)
    assert set(disc.expected_rates) <= {"velocity_L2", "velocity_H1", "pressure_L2"}
    # cells_containing: e = i nz + j
    pts = np.array([[0.3, 0.15], [0.99, 0.29], [0.01, 0.01]])
    np.testing.assert_array_equal(disc.cells_containing(pts), [1 * nz + 1, 3 * nz + 2, 0])
    # dof sets
    loc = disc.velocity_dof_locations()
    bed = disc.bed_dofs()
    assert np.allclose(loc[1, bed], 0.0) and len(bed) == 2 * (2 * nx + 1)
    assert np.all(disc.bed_dofs(component=1) % 2 == 1)
    left = disc.velocity_dofs_where(lambda x, z: np.isclose(x, 0.0), component=0)
    assert np.all(left % 2 == 0) and np.allclose(loc[0, left], 0.0)
    # periodic identification: x = L nodes map to x = 0 nodes at the same z
    rep = disc.representative
    right = disc.velocity_dofs_where(lambda x, z: np.isclose(x, 1.0))
    assert np.allclose(loc[0, rep[right]], 0.0) and np.allclose(loc[1, rep[right]], loc[1, right])
    assert np.all(rep[rep] == rep)
    # output grid
    assert disc.quads.shape == (nx * nz, 4) and disc.vertices.shape == ((nx + 1) * (nz + 1), 2)
    f = disc.vertex_fields(np.zeros(disc.n_dofs), lambda s: NU + 0 * s)
    assert set(f) == {"u", "w", "p", "nu_eff"} and all(len(v) == len(disc.vertices)
                                                       for v in f.values())
    # subset assembly on the bottom row of cells
    cells = np.arange(nx) * nz
    x0 = np.zeros(disc.n_dofs)
    s = disc.assemble(cells, x0, x0, 1e-3, (1.0, -1.0), lambda d: NU + 0 * d,
                      lambda xq, ub: np.full_like(xq, 0.3))
    vd = disc.velocity_dofs_of_cells(cells)
    assert np.all(np.isin(vd, s.active)) and np.all(s.active[s.active < disc.n_velocity] == vd)
    inactive = np.setdiff1d(np.arange(disc.n_dofs), s.active)
    M = s.matrix.tocsr()
    assert abs(M[inactive]).sum() == 0 and abs(M[:, inactive]).sum() == 0
    assert np.all(s.rhs[inactive] == 0)
    assert s.friction.nnz > 0 and s.normal_force.nnz > 0
    # the bed operators act on bed velocity rows only
    nf = s.normal_force.tocoo()
    rows = np.unique(nf.row[np.abs(nf.data) > 1e-12 * np.abs(nf.data).max()])
    assert np.all(np.isin(rows, disc.bed_dofs(component=0)))


@pytest.mark.parametrize("name", SCHEMES)
def test_extend_velocity_keeps_known_and_extends_constants(name):
    disc = get_scheme(name)(1.0, 0.3, 4, 3)
    x = np.zeros(disc.n_dofs)
    x[0:disc.n_velocity:2], x[1:disc.n_velocity:2] = 0.7, -0.2
    known = disc.velocity_dofs_of_cells(np.arange(4) * 3)        # bottom row
    y = x.copy()
    y[np.setdiff1d(np.arange(disc.n_velocity), known)] = 99.0
    ext, valued = disc.extend_velocity(y, known)
    np.testing.assert_array_equal(ext[known], y[known])
    assert np.all(valued[known])
    np.testing.assert_allclose(ext[:disc.n_velocity][valued], x[:disc.n_velocity][valued])
    assert valued.sum() > len(known)


# -------------------------------------------------------------------- layer checks
def _contains(disc, velocity):
    """True if the nodal interpolant of ``velocity`` reproduces it (the space contains it)."""
    xh = disc.interpolate(velocity=velocity)
    z, pts = depth_points()
    ex = np.array(velocity(pts[:, 0], pts[:, 1])).T
    return np.max(np.abs(disc.velocity_at(xh, pts) - ex)) < 1e-12 * np.max(np.abs(ex))


@pytest.mark.parametrize("name", SCHEMES)
def test_nusselt_film_is_exact(name):
    zeta = math.radians(10.0)
    sim = layer(name, geometry={"inclination_deg": 10.0})
    def film(x, z):
        return (G * math.sin(zeta) / NU * (H * z - z ** 2 / 2), 0 * x)
    if not _contains(sim.disc, film):
        pytest.skip(f"{name}: the velocity space does not contain quadratics in z")
    sim.steady_state()
    z, pts = depth_points()
    u = sim.disc.velocity_at(sim.x, pts)
    u_exact = film(pts[:, 0], z)[0]
    p_exact = G * math.cos(zeta) * (H - z)
    assert np.max(np.abs(u[:, 0] - u_exact)) < ROUNDOFF * u_exact.max()
    assert np.max(np.abs(u[:, 1])) < ROUNDOFF * u_exact.max()
    assert np.max(np.abs(sim.disc.pressure_at(sim.x, pts) - p_exact)) < ROUNDOFF * p_exact.max()


@pytest.mark.parametrize("name", SCHEMES)
def test_free_slip_accelerates_at_g_sin_zeta_without_shear(name):
    sim = layer(name, basal={"law": "free-slip"}, initial={"velocity": 0.5},
                material={"yield_stress": 0.04})
    a = G * math.sin(math.radians(45.0))
    z, pts = depth_points()
    prev = depth_mean(sim)
    for _ in range(5):
        sim.advance(1e-3)
        mean = depth_mean(sim)
        assert abs((mean - prev) - a * 1e-3) < ROUNDOFF * mean
        prev = mean
        assert np.ptp(sim.disc.velocity_at(sim.x, pts)[:, 0]) < ROUNDOFF * mean


def _coulomb_run(name, model, nx, nz, steps=20, dt=5e-3):
    """Per-step deviation of the depth-mean gain from a Δt, the x-variation of the solution
    (ptp of u along x at five depths, and max |w|), and the bed-pressure error."""
    delta, zeta = math.radians(25.0), math.radians(45.0)
    a = G * (math.sin(zeta) - math.tan(delta) * math.cos(zeta))
    sim = layer(name, basal={"law": "coulomb", "friction_angle_deg": 25.0,
                             "coulomb_model": model},
                material={"yield_stress": 0.04}, initial={"velocity": 1.0},
                mesh={"nx": nx, "nz": nz})
    dev, prev = [], depth_mean(sim)
    for _ in range(steps):
        sim.advance(dt)
        mean = depth_mean(sim)
        dev.append(abs((mean - prev) - a * dt) / mean)
        prev = mean
    assert np.all(sim.x[sim.disc.bed_dofs(component=0)] > 0)          # still sliding
    X, Zs = np.meshgrid(np.linspace(0.0, 0.05, 9), np.linspace(0.0, H, 5))
    u = sim.disc.velocity_at(sim.x, np.column_stack([X.ravel(), Zs.ravel()]))
    xvar = max(np.ptp(u[:, 0].reshape(X.shape), axis=1).max(), np.abs(u[:, 1]).max()) / mean
    p_bed = sim.disc.pressure_at(sim.x, np.array([[0.0123, 0.0]]))[0]
    return max(dev), xvar, abs(p_bed - G * math.cos(zeta) * H) / (G * H)


@pytest.mark.parametrize("model", ["paper", "stick"])
@pytest.mark.parametrize("name", SCHEMES)
def test_coulomb_mean_acceleration_is_exact_per_step(name, model):
    """While the bed slides, every step gains exactly g (sin ζ − tan δ cos ζ) Δt in the
    depth-mean velocity, and the bed pressure is hydrostatic; Bingham material (τ0 = 0.04).

    Why exact: testing the x-momentum equation with v = (1, 0) (allowed: periodic, no u
    condition on the bed) leaves the mass term, the convection term, gravity and the bed term
    tan δ ∫_bed (p + 2 ν_eff ∂x u) ds.  If the discrete solution does not depend on x
    (w = 0, ∂x u = 0, convection 0) the z-momentum equation makes p hydrostatic and the bed
    term is tan δ g cos ζ h L exactly.  The quad pairs keep x-independent data x-independent:
    their velocity space is a tensor product Q2(x) ⊗ Q2(z) on a periodic x-grid and the
    x-independent fields (u(z), w = 0, p(z) piecewise linear) lie in both spaces; tested with
    φ_i(x) ψ_j(z), the equations for such a field factor into (∫ φ_i dx or ∫ φ_i' dx = 0) times
    the 1-D equations in z, so the solution of the 1-D problem is the (unique) discrete solution
    and the gain is exact to round-off.

    On the structured triangulation the P2 test functions do not factor in x and z: the
    Galerkin solution of P2–P1 picks up an x-variation of the size of the discretisation
    error once the profile leaves the space (Bingham, transient), and the gain is exact only
    up to that error.  Measured (nx, nz) = (2, 8) → (4, 16): deviation 8e-7 → 1.2e-7 (relative
    to the mean), i.e. order ≈ 2.8; the check for such pairs is that the x-variation is real
    and the deviation falls at least like h² (factor 4) under refinement.
    """
    dev, xvar, perr = _coulomb_run(name, model, 2, 8)
    print(f"{name} {model}: max relative deviation {dev:.2e}, x-variation {xvar:.2e}, "
          f"bed pressure error {perr:.2e}")
    if xvar < ROUNDOFF:
        assert dev < ROUNDOFF and perr < ROUNDOFF
    else:
        dev2, xvar2, perr2 = _coulomb_run(name, model, 4, 16)
        print(f"  refined: deviation {dev2:.2e}, x-variation {xvar2:.2e}, "
              f"bed pressure error {perr2:.2e}")
        assert dev2 < dev / 4 and xvar2 < xvar / 4 and perr2 < perr / 4 + ROUNDOFF


# ---------------------------------------------------------------------- chute run
@pytest.mark.parametrize("name", SCHEMES)
def test_short_coarse_chute_run_finishes(name, tmp_path):
    """The coarse paper case (δ = 25°) to t = 0.05 s: finite solution, closed mass balance,
    the documented output files; the summary names the scheme."""
    case = load_case(ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml",
                     ["time.end=0.05", f"discretisation.scheme='{name}'",
                      "output.every=0.025"])
    sim = build(case)
    summary = run_simulation(sim, tmp_path / "run")
    assert summary["status"] == "finished" and summary["scheme"] == name
    assert np.all(np.isfinite(sim.x)) and len(sim.active_cells) > 0
    assert np.abs(sim.x[:sim.disc.n_velocity]).max() < 10.0         # m/s: no blow-up
    mb = summary["mass_balance"]
    assert abs(mb["error"]) <= mb["bound_injection"] + 1e-12
    for f in ("summary.json", "profiles.csv", "stations.csv", "timeseries.csv"):
        assert (tmp_path / "run" / f).exists()
