"""The curved bed (docs/theory-curved-bed.md): the bed curve and its map, and the element pair
on the bed-fitted (isoparametric) grid.

* The curve is parametrised by arc length, its arcs end where the closed form puts them, and
  |∂X/∂s| = 1 − κ n off the bed.
* A rigid rotation about the centre of a concave arc is a Stokes flow with D(u) = 0 and
  constant pressure that is tangent to every circle about that centre: with the bed's normal
  velocity set to zero in the local components of the nodes (free slip) and the exact velocity
  at the two ends, the discrete solution is the rotation to round-off (it is linear in X, so it
  lies in the isoparametric Q2 space, and it is tangent to the arc at every bed node).
* A manufactured Oseen solution on an arc keeps the rates of the straight grid: 3, 2, 2
  without bed friction; with the pressure-coupled Coulomb term the velocity L2 rate falls to 2
  as on the straight bed (tests/test_manufactured.py explains why).
"""
import math

import numpy as np
import pytest
import sympy as sy
from skfem import Basis, FacetBasis, LinearForm, asm

from femchute.bed_geometry import BedCurve, Bend
from femchute.discretisation import get_scheme
from femchute.discretisation.mapped import bed_tangent
from femchute.stepper import solve_constrained

PAIR = "taylor-hood-q2q1"


# ----------------------------------------------------------------------- the curve
def test_the_curve_is_parametrised_by_arc_length_and_stretches_as_one_minus_kappa_n():
    """Central differences of X(s, n) with ds = 1e-5 m: truncation ds² |X'''|/6 ~ 1e-10 on
    the arcs (|X'''| = κ² ≤ 4); the steps straddling an arc's ends (where κ jumps) are left
    out."""
    bed = BedCurve(45.0, [Bend(0.6, 0.5, 10.0), Bend(1.5, 0.8, 25.0)])
    ds = 1e-5
    s = np.linspace(0.01, 2.5, 2001)
    ends = np.array([e for a in bed.arcs() for e in a[:2]])
    s = s[np.min(np.abs(s[:, None] - ends[None, :]), axis=1) > 2 * ds]
    for n in (0.0, 0.3):
        xp, zp = bed.map(s + ds, n)
        xm, zm = bed.map(s - ds, n)
        stretch = np.hypot(xp - xm, zp - zm) / (2 * ds)
        assert np.abs(stretch - bed.metric(s, n)).max() < 1e-8
    theta = bed.angle(s)
    xp, zp = bed.map(s + ds, 0.0)
    xm, zm = bed.map(s - ds, 0.0)
    assert np.abs(np.arctan2(zp - zm, xp - xm) - theta).max() < 1e-8


def test_an_arc_ends_where_the_closed_form_puts_it():
    """Incline of 45° from s = 0 to 1 m, an arc of R = 0.5 m to 0°: it ends at s = 1 + R π/4
    at B(1) + R (sin θ₁ − sin θ₀, cos θ₀ − cos θ₁) with θ₀ = 0, θ₁ = π/4, then runs
    horizontally (ζ = 0, θ = π/4)."""
    R = 0.5
    bed = BedCurve(45.0, [Bend(1.0, R, 0.0)])
    (s0, s1, kappa), = bed.arcs()
    assert (s0, kappa) == (1.0, 1 / R) and s1 == pytest.approx(1 + R * math.pi / 4, rel=1e-15)
    x1, z1 = bed.map(s1, 0.0)
    assert x1 == pytest.approx(1 + R * math.sin(math.pi / 4), abs=1e-15)
    assert z1 == pytest.approx(R * (1 - math.cos(math.pi / 4)), abs=1e-15)
    assert bed.inclination_deg_at(np.array([0.5, s1 + 1.0])) == pytest.approx([45.0, 0.0])
    assert bed.max_concave_curvature() == 1 / R
    # the vertical drop from the start to the run-out, in the true vertical
    h = bed.vertical_height(np.array([s1 + 1.0]), 0.0)[0]
    assert h == pytest.approx(-(math.sin(math.pi / 4) + R * (1 - math.cos(math.pi / 4))),
                              rel=1e-14)


def test_bends_that_overlap_or_change_nothing_are_refused():
    with pytest.raises(ValueError, match="inside the previous arc"):
        BedCurve(45.0, [Bend(1.0, 1.0, 20.0), Bend(1.2, 1.0, 0.0)])
    with pytest.raises(ValueError, match="does not change"):
        BedCurve(30.0, [Bend(1.0, 1.0, 30.0)])


def test_a_straight_bed_leaves_the_grid_unmapped():
    disc = get_scheme(PAIR)(1.0, 0.2, 4, 2, bed=BedCurve(30.0))
    assert not disc.mapped and disc.mesh is disc.logical_mesh and disc.rotation is None


def test_a_pair_without_curved_bed_support_refuses_one():
    with pytest.raises(ValueError, match="does not support a curved bed"):
        get_scheme("taylor-hood-p2p1")(1.0, 0.2, 4, 2, bed=BedCurve(30.0, [Bend(0.2, 1, 0)]))


# ------------------------------------------------------------ the pair on the arc
def _cartesian_dofs(disc, u, w):
    """The unknowns (local components) of the Cartesian field (u(X), w(X)) at the nodes."""
    P = disc.velocity_basis.doflocs
    xc = np.zeros(disc.n_dofs)
    xc[0:disc.n_velocity:2] = u(P[0, ::2], P[1, ::2])
    xc[1:disc.n_velocity:2] = w(P[0, ::2], P[1, ::2])
    return disc.rotation.T @ xc


@pytest.mark.parametrize("n", [4, 8])
def test_a_rigid_rotation_over_a_free_slip_arc_is_exact(n):
    R, H, omega = 2.0, 0.5, 1.3
    bed = BedCurve(30.0, [Bend(0.0, R, -30.0)])        # a basin: centre at (0, R)
    L = R * math.pi / 3
    disc = get_scheme(PAIR)(L, H, 2 * n, n, bed=bed)
    zero = np.zeros(disc.n_dofs)
    system = disc.assemble(np.arange(disc.ncells), zero, zero, np.inf, (0.0, 0.0), lambda s: s,
                           viscosity_field=lambda x, z: np.full_like(x, 0.1))
    exact = _cartesian_dofs(disc, lambda x, z: -omega * (z - R), lambda x, z: omega * x)
    ends = disc.velocity_dofs_where(lambda s, nn: np.isclose(s, 0.0) | np.isclose(s, L))
    fixed = np.union1d(ends, disc.bed_dofs(component=1))
    assert np.abs(exact[disc.bed_dofs(component=1)]).max() < 1e-14      # tangent at the bed
    xh = solve_constrained(system.matrix, system.rhs, system.active, fixed, exact[fixed])
    assert np.abs(xh - exact).max() < 1e-12 * omega * R
    # at grid points (mapped by the mesh's geometry, to_physical): the rotation there in the
    # local frame (T, N) of the point's s; ∇u = ω [[0, −1], [1, 0]] in every frame
    pts = np.array([[0.3, 0.1], [1.0, 0.45], [L - 0.01, 0.2]])
    X_ = disc.to_physical(pts)
    u_cart = np.stack([-omega * (X_[:, 1] - R), omega * X_[:, 0]], axis=1)
    theta = bed.angle(pts[:, 0])
    local = np.stack([np.cos(theta) * u_cart[:, 0] + np.sin(theta) * u_cart[:, 1],
                      -np.sin(theta) * u_cart[:, 0] + np.cos(theta) * u_cart[:, 1]], axis=1)
    assert np.allclose(disc.velocity_at(xh, pts), local, atol=1e-12)
    # the mesh's geometry is the curve's to the order of the biquadratic map (h³)
    X_exact = np.stack(bed.map(pts[:, 0], pts[:, 1]), axis=1)
    assert np.abs(X_ - X_exact).max() < (L / (2 * n)) ** 3 / R ** 2
    assert np.allclose(disc.gradient_at(xh, pts), omega * np.array([[0, -1], [1, 0]]),
                       atol=1e-11)
    # grid coordinates move as ds/dt = u_s/(1 − κ n) = ω R, dn/dt = 0 of the exact map, to
    # the order of the biquadratic map's Jacobian, (Δs/R)²: measured 0.083 (Δs/R)² ω R at
    # n = 4, 8, 16 (falling 4x a halving), so the bound (Δs/R)² ω R/4 has a margin of 3
    rate = disc.marker_velocity_at(xh, pts)
    bound = (L / (2 * n) / R) ** 2 * omega * R / 4
    assert np.abs(rate - [omega * R, 0.0]).max() < bound


X, Z = sy.symbols("x z")
PSI = (Z + 1.3) ** 2 * sy.sin(X) / 2
U, W = sy.diff(PSI, Z), -sy.diff(PSI, X)
P = sy.sin(X) * sy.cos(Z) + 2
NU = 1 + sy.sin(X + Z) / 2


def _manufactured():
    ux, uz, wx, wz = sy.diff(U, X), sy.diff(U, Z), sy.diff(W, X), sy.diff(W, Z)
    sxx, szz, sxz = -P + 2 * NU * ux, -P + 2 * NU * wz, NU * (uz + wx)
    a = (1 + Z, X)
    fx = a[0] * ux + a[1] * uz - (sy.diff(sxx, X) + sy.diff(sxz, Z))
    fz = a[0] * wx + a[1] * wz - (sy.diff(sxz, X) + sy.diff(szz, Z))
    exprs = dict(u=U, w=W, p=P, nu=NU, fx=fx, fz=fz, sxx=sxx, szz=szz, sxz=sxz,
                 ux=ux, uz=uz, wx=wx, wz=wz)
    return {k: sy.lambdify((X, Z), v, "numpy") for k, v in exprs.items()}


F = _manufactured()


def _at(f, x, z):
    return np.broadcast_to(f(x, z), np.shape(x)).astype(float)


def _solve_on_arc(n, c_f):
    """The manufactured solution on the arc ζ = 20° -> −20°, R = 2 m, 0 ≤ n ≤ 0.5 m, on
    2n × n cells: exact velocity at both ends, traction data on top, on the bed u_n exact
    and the tangential law ∫ c_F N (v·t) with data t·σn + c_F N (N = p − 2ν n·∇u n)."""
    R, H = 2.0, 0.5
    bed = BedCurve(20.0, [Bend(0.0, R, -20.0)])
    L = R * math.radians(40.0)
    disc = get_scheme(PAIR)(L, H, 2 * n, n, bed=bed)
    exact = _cartesian_dofs(disc, F["u"], F["w"])
    advecting = _cartesian_dofs(disc, lambda x, z: 1 + z, lambda x, z: x)
    zero = np.zeros(disc.n_dofs)
    system = disc.assemble(np.arange(disc.ncells), advecting, zero, np.inf, (0.0, 0.0),
                           lambda s: s, friction_of=lambda xq, ub: np.full_like(xq, c_f),
                           viscosity_field=lambda x, z: _at(F["nu"], x, z))

    def traction(x, z, n_):
        return (_at(F["sxx"], x, z) * n_[0] + _at(F["sxz"], x, z) * n_[1],
                _at(F["sxz"], x, z) * n_[0] + _at(F["szz"], x, z) * n_[1])

    @LinearForm
    def source(v, w):
        return _at(F["fx"], *w.x) * v[0] + _at(F["fz"], *w.x) * v[1]

    @LinearForm
    def top_data(v, w):
        tx, tz = traction(*w.x, w.n)
        return tx * v[0] + tz * v[1]

    @LinearForm
    def bed_data(v, w):
        n_, t = w.n, bed_tangent(w.n)
        tx, tz = traction(*w.x, n_)
        ngn = sum(n_[a] * n_[b] * _at(F[k], *w.x) for (a, b), k in
                  (((0, 0), "ux"), ((0, 1), "uz"), ((1, 0), "wx"), ((1, 1), "wz")))
        N = _at(F["p"], *w.x) - 2 * _at(F["nu"], *w.x) * ngn
        return (tx * t[0] + tz * t[1] + c_f * N) * (v[0] * t[0] + v[1] * t[1])

    top = disc.logical_mesh.facets_satisfying(lambda p: np.isclose(p[1], H))
    load = np.zeros(disc.n_dofs)
    load[:disc.n_velocity] = (
        asm(source, Basis(disc.mesh, disc.velocity_element, intorder=8))
        + asm(top_data, FacetBasis(disc.mesh, disc.velocity_element, facets=top, intorder=8))
        + asm(bed_data, FacetBasis(disc.mesh, disc.velocity_element, facets=disc.bed_facets,
                                   intorder=8)))
    rhs = system.rhs + disc.rotation.T @ load
    ends = disc.velocity_dofs_where(lambda s, nn: np.isclose(s, 0.0) | np.isclose(s, L))
    fixed = np.union1d(ends, disc.bed_dofs(component=1))
    xh = solve_constrained(system.matrix, rhs, system.active, fixed, exact[fixed])
    grads = (("ux", "uz"), ("wx", "wz"))
    return disc.errors(xh, lambda x, z: (F["u"](x, z), F["w"](x, z)),
                       lambda x, z: [[_at(F[k], x, z) for k in row] for row in grads],
                       lambda x, z: F["p"](x, z))


def _finest_pair_rates(c_f):
    errs = [_solve_on_arc(n, c_f) for n in (8, 16, 32)]
    return {k: np.log2(errs[-2][k] / errs[-1][k]) for k in errs[0]}


def test_manufactured_rates_on_an_arc_without_bed_friction():
    """Measured pair rates (16 -> 32): 3.01, 2.03, 2.00; the deficit falls ~2x a level (the
    isoparametric cells approach parallelograms), so 0.1 (four times the largest deficit,
    a tenth of a lost order) bounds it.  On a mesh with straight (bilinear) cells the
    velocity L2 rate is 2: the nodes' tangential test functions have a normal component on
    the chords, which drops an O(h²) part of ∫ σ_nn v·n (docs/theory-curved-bed.md)."""
    rates = _finest_pair_rates(0.0)
    for key, expected in get_scheme(PAIR).expected_rates.items():
        assert abs(rates[key] - expected) < 0.1, (key, rates)


def test_manufactured_rates_on_an_arc_with_the_coulomb_term():
    """As on the straight bed, the pressure trace limits the velocity L2 rate to 2 (measured
    pair rates 2.42, 2.13, 2.03 from 4 to 32); H1 and pressure keep 2 (2.03, 2.00)."""
    rates = _finest_pair_rates(0.4)
    assert 2.0 - 0.1 < rates["velocity_L2"] < 2.0 + 0.3, rates
    assert abs(rates["velocity_H1"] - 2.0) < 0.1 and abs(rates["pressure_L2"] - 2.0) < 0.1


# -------------------------------------------------------- a pool in a curved basin
def _pool_after(nx, nz, end=0.1):
    """The shipped curved-basin pool on nx × nz cells after ``end`` s: (rms |u|/√(g h),
    rms (p − p_hydrostatic)/(g h)) over the markers, and the simulation."""
    from femchute.bed_geometry import bed_curve_of
    from femchute.cases import load_case
    from femchute.simulation import build
    case = load_case("cases/verification/curved-basin-pool.toml",
                     [f"mesh.nx={nx}", f"mesh.nz={nz}", f"time.end={end}"])
    sim = build(case)
    g, depth = case.geometry.gravity, case.initial.depth
    bed = bed_curve_of(case.geometry)
    level = bed.vertical_height(np.linspace(0, case.geometry.length, 4001), 0.0).min() + depth
    t = 0.0
    while t < end - 1e-12:
        dt = min(sim.stable_dt(), end - t)
        sim.advance(dt)
        t += dt
    m = sim.surface.markers.positions
    u = sim.disc.velocity_at(sim.x, m)
    X = sim.disc.to_physical(m)
    zeta = math.radians(case.geometry.inclination_deg)
    height = -X[:, 0] * math.sin(zeta) + X[:, 1] * math.cos(zeta)
    p_err = sim.disc.pressure_at(sim.x, m) - g * (level - height)
    return (np.sqrt(np.mean(np.sum(u ** 2, axis=1))) / math.sqrt(g * depth),
            np.sqrt(np.mean(p_err ** 2)) / (g * depth), sim)


def test_a_pool_in_a_curved_basin_stays_at_rest_and_keeps_its_mass():
    """The pool is at rest up to the error of the free surface's reconstruction.  Measured
    after 0.1 s on 16×3, 32×6, 64×12 cells, with the markers carrying physical area
    (docs/theory-curved-bed.md, "Markers carry physical area") and redistributed every 10
    moves: rms |u|/√(g h) = 0.0032, 0.0019, 0.00067 (pair orders 0.73, 1.52) and rms
    pressure error/(g h) = 0.0058, 0.0016, 0.00046 (1.84, 1.81).  Before the markers carried
    physical area the coarse levels were 4× and 2.7× worse (0.0134, 0.0051, 0.0017: orders
    1.4, 1.6); the coarse error fell most, so the first pair's velocity order dropped.  The
    same pool on a straight 10° incline (no map) gives velocity orders 1.9, 0.5, 1.2: the
    order is the cut-cell surface's, about 3/2, erratic between single pairs.  The test
    reads: the errors fall at every refinement, the velocity's order over 16 -> 64 above
    1.0 (a first-order scheme's limit of failure; measured 1.12), each pressure order above
    1.2, and the 64×12 errors below twice their measured values.  Markers never leave the
    closed basin: their number and volume are those of the start exactly."""
    (u1, p1, _), (u2, p2, _), (u3, p3, sim) = [_pool_after(n, n // 16 * 3) for n in (16, 32, 64)]
    assert u1 > u2 > u3 and math.log2(u1 / u3) / 2 > 1.0, (u1, u2, u3)
    assert math.log2(p1 / p2) > 1.2 and math.log2(p2 / p3) > 1.2, (p1, p2, p3)
    assert u3 < 2 * 0.00067 and p3 < 2 * 0.00046
    balance = sim.mass_balance()
    assert balance["error"] == 0.0 and balance["escaped"] == 0.0
    assert balance["in_domain"] == balance["initial"]


@pytest.mark.parametrize("override, message", [
    (["geometry.bend_radii=[1.5, 2.0]"], "must have 1 entries"),
    (["geometry.bend_radii=[0.2]"], "needs a radius > geometry.height"),
    (["geometry.bend_starts=[0.5]"], "must lie inside"),
    (["geometry.bend_inclinations_deg=[30.0]"], "does not change the inclination"),
    (["discretisation.scheme=taylor-hood-p2p1"], "does not support a curved bed"),
])
def test_bend_keys_are_checked_with_one_line_errors(override, message):
    from femchute.cases import CaseError, load_case
    with pytest.raises(CaseError, match=message) as err:
        load_case("cases/verification/curved-basin-pool.toml", override)
    assert "\n" not in str(err.value)


def test_a_missing_bend_key_is_named():
    from femchute.cases import CaseError, parse_case
    import tomllib
    data = tomllib.loads(open("cases/verification/curved-basin-pool.toml").read())
    del data["geometry"]["bend_radii"]
    with pytest.raises(CaseError, match="missing required key geometry.bend_radii"):
        parse_case(data)


@pytest.mark.parametrize("depth", [0.2, 0.1, 0.05])
def test_the_bed_normal_stress_of_a_layer_turning_on_an_arc_has_the_centripetal_term(depth):
    """A layer of depth h in rigid rotation ω about the centre of a concave arc (R = 1 m, no
    gravity, free-slip bed, traction-free top n = h) is a steady Navier–Stokes flow with
    D(u) = 0 and p = ω² (r² − (R − h)²)/2: the bed normal stress is N = ω² h (2R − h)/2.  The
    thin-layer theory of a curved bed gives N = h κ ū² (ū = ω (R − h/2) the depth mean, κ =
    1/R), which differs by N/(h κ ū²) − 1 = (κh/2)/(1 − κh/2) = κh/2 + O((κh)²): the layer's
    order.  Measured on 20×2, 40×4, 80×8 cells: the FEM bed pressure's error falls 4x a
    halving (−1.1e-3, −5.5e-4, −2.7e-4 relative on 40×4 for h = 0.2, 0.1, 0.05 m); the test
    asks 40×4 for 3e-3 (three times the largest) and the thin-layer difference within
    (κh)²/2 + 3e-3 of κh/2."""
    R, omega = 1.0, 2.0
    bed = BedCurve(20.0, [Bend(0.0, R, -20.0)])
    L = R * math.radians(40.0)
    disc = get_scheme(PAIR)(L, depth, 40, 4, bed=bed)
    rotation = _cartesian_dofs(disc, lambda x, z: -omega * (z - R), lambda x, z: omega * x)
    zero = np.zeros(disc.n_dofs)
    system = disc.assemble(np.arange(disc.ncells), rotation, zero, np.inf, (0.0, 0.0),
                           lambda s: s, viscosity_field=lambda x, z: np.full_like(x, 0.01))
    ends = disc.velocity_dofs_where(lambda s, n: np.isclose(s, 0.0) | np.isclose(s, L))
    fixed = np.union1d(ends, disc.bed_dofs(component=1))
    xh = solve_constrained(system.matrix, system.rhs, system.active, fixed, rotation[fixed])
    n_bed = disc.pressure_at(xh, np.array([[L / 2, 0.0]]))[0]
    exact = omega ** 2 * depth * (2 * R - depth) / 2
    assert abs(n_bed / exact - 1) < 3e-3
    kh = depth / R
    thin_layer = depth * (omega * (R - depth / 2)) ** 2 / R
    assert abs(n_bed / thin_layer - 1 - kh / 2) < kh ** 2 / 2 + 3e-3


def test_a_curved_bed_run_is_written_and_drawn_in_the_physical_plane(tmp_path):
    """The fields hold the mapped vertices (ParaView shows the basin); the snapshots draw the
    bed and the surface in the true horizontal and vertical, where the pool's surface is
    level."""
    from femchute import plots
    from femchute.cases import load_case
    from femchute.rundir import RunDirectory
    from femchute.run import run_case
    case = load_case("cases/verification/curved-basin-pool.toml",
                     ["mesh.nx=16", "mesh.nz=3", "time.end=0.02", "output.every=0.01"])
    run_case(case, tmp_path / "run")
    points, _, _ = RunDirectory(tmp_path / "run").read_fields()
    X = np.stack(BedCurve(30.0, [Bend(0.0, 1.5, -30.0)]).map(
        *plots.Run(tmp_path / "run").grid_points(points, None).T), axis=1)
    assert np.allclose(points[:, :2], X, atol=(1.5708 / 16) ** 3 / 1.5 ** 2)
    written = plots.snapshots(tmp_path / "run", tmp_path / "figs", times=[0.01])
    assert written.is_file() and written.stat().st_size > 0
    r = plots.Run(tmp_path / "run")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    t = r.field_times[-1]
    plots._draw_surface(ax, r, t)
    height = [ln for ln in ax.get_lines() if ln.get_gid() == "surface"][0].get_ydata() * r.L
    # the level is 0.25 m above the lowest point, R (1 − cos 30°) = 0.201 m below the rims:
    # 0.049 m above them (the start of the bed, height 0); drawn from the column depths of a
    # 16 × 3 grid it is level to a cell height (0.1 m) and at the level on average to 0.02 m
    assert np.ptp(height) < 0.1 and abs(height.mean() - (0.25 - 1.5 * (1 - math.cos(
        math.pi / 6)))) < 0.02, height
    plt.close(fig)


@pytest.mark.parametrize("depth_in_cells", [0.35, 2.6])
def test_the_bed_terms_on_a_rotated_straight_part_are_those_of_the_straight_bed(depth_in_cells):
    """A bed that bends at once from 40° to 0° (R = 0.07 m, arc length 0.049 m) and then runs
    straight is, beyond the arc, the horizontal bed turned by 40°: a layer of depth h with
    the hydrostatic pressure g (h − n) there must have the bed terms of the straight
    horizontal bed at every bed node, to round-off (the grids coincide up to the rotation).
    With h = 0.35 cells every bed cell is a cut cell (their wet edges), with 2.6 cells the bed
    row is whole: the normal force Σ_k ∫ N φ_k ds and the friction with c_F = 0.4."""
    from femchute.cutcell import fluid_region
    L, H, nx, nz = 0.6, 0.06, 60, 6
    h = depth_in_cells * H / nz
    straight = get_scheme(PAIR)(L, H, nx, nz)
    bent = get_scheme(PAIR)(L, H, nx, nz, bed=BedCurve(40.0, [Bend(0.0, 0.07, 0.0)]))
    arc_end = bent.bed_curve.arcs()[0][1]
    out = []
    for disc in (straight, bent):
        region = fluid_region(np.full(nx, h), nx, nz, L / nx, H / nz, 0.01)
        x = disc.interpolate(velocity=lambda s, n: (0.5 + 0 * s, 0 * s),
                             pressure=lambda s, n: 9.81 * np.maximum(h - n, 0.0))
        system = disc.assemble(region, x, x, 1e-3, (0.0, -9.81), lambda d: 0.01 + 0 * d,
                               friction_of=lambda xq, ub: np.full_like(xq, 0.4))
        out.append((system.normal_force @ x, system.friction @ x))
    bed_u = straight.bed_dofs(component=0)
    s_nodes = straight.velocity_dof_locations()[0, bed_u]
    beyond = bed_u[s_nodes > arc_end + 2 * L / nx]
    scale = 9.81 * h * L / nx
    for k in (0, 1):
        assert np.abs(out[1][k][beyond] - out[0][k][beyond]).max() < 1e-12 * scale
    assert np.abs(out[0][0][beyond]).min() > 0.1 * scale          # the terms are there


def test_the_force_on_walls_on_the_run_out_of_a_curved_bed_is_hydrostatic(tmp_path):
    """A pool at rest on the horizontal run-out of a bed bending from 30° (R = 0.5 m): its
    depth there is uniform, h = 0.1 m (5 cells), and the run-out is a straight segment whose
    local frame is the physical one, so the end wall at s = L carries ρ g h²/2 and a wall
    standing in the pool (material on both sides) none.  Measured after 0.05 s on 50 × 10
    and 100 × 20: the end wall's force is ρ g h²/2 to 9e-16 and 2e-15 relative (the pressure
    on its face is the exact hydrostatic one: the surface there is flat and on a grid line),
    the inner wall's net force 5.9e-6 and 6.7e-6 of it (the residual motion of the pool in
    the bend, rms ~1e-3 √(g h)).  Bounds: 1e-9 and 1e-4 of ρ g h²/2."""
    from femchute.cases import load_case
    from femchute.simulation import build
    case = load_case("cases/verification/curved-basin-pool.toml", [
        "geometry.length=1.0", "geometry.height=0.2", "geometry.bend_starts=[0.2]",
        "geometry.bend_radii=[0.5]", "geometry.bend_inclinations_deg=[0.0]",
        "initial.depth=0.1", "mesh.nx=50", "mesh.nz=10", "time.end=0.05",
        "output.stations=[0.9]", "walls.positions=[0.8]", "walls.heights=[0.16]"])
    sim = build(case)
    t = 0.0
    while t < case.time.end - 1e-12:
        dt = min(sim.stable_dt(), case.time.end - t)
        sim.advance(dt)
        t += dt
    rho, g, h = case.material.density, case.geometry.gravity, 0.1
    row = sim.walls.series_values()
    hydro = rho * g * h ** 2 / 2
    assert row["end_wall_force_normal_N_per_m"] == pytest.approx(hydro, rel=1e-9)
    assert abs(row["wall1_force_normal_N_per_m"]) < 1e-4 * hydro
