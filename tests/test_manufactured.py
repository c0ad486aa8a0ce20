"""Verification ladder 1: a manufactured steady Oseen solution with variable viscosity, w = 0
on the bed and the pressure-coupled Coulomb term there (constant c_F, manufactured traction
data), solved on meshes 4, 8, 16, 32.

Expected rates for Q2–Q1 with a smooth solution: ‖u − u_h‖_L2 ~ h³, |u − u_h|_H1 ~ h²,
‖p − p_h‖_L2 ~ h².  Measured (c_F = 0): 3.00, 2.00, 2.00 on every mesh pair.

Finding: with the pressure-coupled Coulomb term (c_F ≠ 0) the velocity L2 rate falls to 2.
The bed traction c_F (p_h + ...) carries the Q1 pressure error, O(h²) and smooth along the
bed, into the tangential momentum equation, and a smooth O(h²) traction error gives an O(h²)
velocity error in every norm.  Measured pair rates 2.93, 2.78, 2.48, 2.19, 2.06 (meshes 4 to
128); with the exact pressure put into the bed term instead of p_h the rate is 3.00 again
(``test_coulomb_rate_loss_comes_from_the_pressure_trace``).  The tests assert that.

Tolerances: a fitted slope within 0.15 of its limit (the measured slopes are within 0.01
for the clean rates; 0.15 leaves room for other element pairs' pre-asymptotic constants and
no room for a lost order).  The absolute bounds are twice the 32×32 errors measured when the
test was written: a regression guard on the constant, stated as such.
"""
import numpy as np
import pytest
import scipy.sparse as sp
import sympy as sy
from skfem import FacetBasis, LinearForm, asm

from femchute import forms
from femchute.discretisation import get_scheme, schemes
from femchute.stepper import solve_constrained

X, Z = sy.symbols("x z")
psi = Z * (1 + Z) * sy.cos(X)                       # stream function, ψ(x, 0) = 0
U = sy.diff(psi, Z)                                 # u = (1 + 2z) cos x, u_b = cos x ≠ 0
W = -sy.diff(psi, X)                                # w = z (1 + z) sin x, w(x, 0) = 0
P = sy.sin(X) * sy.cos(Z) + 2                       # pressure > 0 on the bed
NU = 1 + sy.Rational(1, 2) * sy.sin(X + Z)          # variable viscosity (m²/s)
A = (1 + Z, X)                                      # advecting field, bilinear: exact in Q2
C_F = 0.4                                           # constant friction factor


def _exact(c_f=C_F):
    ux, uz, wx, wz = sy.diff(U, X), sy.diff(U, Z), sy.diff(W, X), sy.diff(W, Z)
    sxx = -P + 2 * NU * ux
    szz = -P + 2 * NU * wz
    sxz = NU * (uz + wx)
    fx = A[0] * ux + A[1] * uz - (sy.diff(sxx, X) + sy.diff(sxz, Z))
    fz = A[0] * wx + A[1] * wz - (sy.diff(sxz, X) + sy.diff(szz, Z))
    # bed z = 0, n_out = (0, -1): traction t = σ n_out, t_x = -σ_xz; the discrete law adds
    # ∫ c_F N v_x with N = p + 2ν ∂x u; data r = t_x + c_F N makes the exact solution satisfy it
    bed = (-sxz + c_f * (P + 2 * NU * ux)).subs(Z, 0)
    top = (sxz, szz)                                 # z = 1, n_out = (0, 1)
    def lam(e):
        return sy.lambdify((X, Z), e, "numpy")
    return dict(u=lam(U), w=lam(W), p=lam(P), nu=lam(NU), fx=lam(fx), fz=lam(fz),
                bed=sy.lambdify(X, bed, "numpy"), tx=lam(top[0]), tz=lam(top[1]),
                grad=[[lam(sy.diff(U, X)), lam(sy.diff(U, Z))],
                      [lam(sy.diff(W, X)), lam(sy.diff(W, Z))]])


EX = _exact()
NS = [4, 8, 16, 32]


def _bc(f, x, z):
    return np.broadcast_to(f(x, z), np.shape(x)).astype(float)


def graded_lines(n):
    """Grid lines of the graded family of the graded-mesh rates: x split at 0.4 into halves
    graded towards the breakpoint (ratios 0.3 and 3: cells there 3.3x smaller than at the
    ends), z graded towards the bed (ratio 4); one fixed map for every n (femchute.grading)."""
    from femchute.grading import grid_lines
    return (grid_lines(1.0, n, [0.4], [n // 2, n - n // 2], [0.3, 3.0]),
            grid_lines(1.0, n, None, None, [4.0]))


def solve_manufactured(scheme_name, n, c_f=C_F, exact_bed_pressure=False, graded=False):
    if graded:
        xs, zs = graded_lines(n)
        disc = get_scheme(scheme_name)(1.0, 1.0, n, n, xs=xs, zs=zs)
    else:
        disc = get_scheme(scheme_name)(1.0, 1.0, n, n)
    x_adv = disc.interpolate(velocity=lambda x, z: (1 + z, x))
    zero = np.zeros(disc.n_dofs)
    ex = EX if c_f == C_F else _exact(c_f)
    system = disc.assemble(np.arange(disc.ncells), x_adv, zero, np.inf, (0.0, 0.0),
                           lambda s: s, friction_of=lambda xq, ub: np.full_like(xq, c_f),
                           viscosity_field=lambda x, z: _bc(ex["nu"], x, z))
    rhs = system.rhs.copy()
    matrix = system.matrix

    @LinearForm
    def source(v, w):
        return _bc(ex["fx"], w.x[0], w.x[1]) * v[0] + _bc(ex["fz"], w.x[0], w.x[1]) * v[1]

    @LinearForm
    def bed_data(v, w):
        return _bc(lambda x, z: ex["bed"](x), w.x[0], w.x[1]) * v[0]

    @LinearForm
    def top_traction(v, w):
        return _bc(ex["tx"], w.x[0], w.x[1]) * v[0] + _bc(ex["tz"], w.x[0], w.x[1]) * v[1]

    mesh = disc.mesh
    fb_bed = FacetBasis(mesh, disc.velocity_element, facets=disc.bed_facets, intorder=8)
    if exact_bed_pressure:
        # replace ∫ c_F p_h v_x by the data ∫ c_F p v_x (diagnoses the rate loss)
        fbu = FacetBasis(mesh, disc.velocity_element, facets=disc.bed_facets,
                         intorder=disc.intorder)
        Bp = asm(forms.bed_pressure, fbu.with_element(disc.pressure_element), fbu, c=c_f)
        matrix = (matrix - sp.bmat([[None, Bp], [sp.csr_matrix((disc.n_pressure,
                                                                  disc.n_velocity)), None]],
                                   format="csr")).tocsr()

        @LinearForm
        def bed_pressure_data(v, w):
            return c_f * _bc(ex["p"], w.x[0], w.x[1]) * v[0]
        rhs[:disc.n_velocity] -= asm(bed_pressure_data, fb_bed)
    fb_top = FacetBasis(mesh, disc.velocity_element,
                        facets=mesh.facets_satisfying(lambda p: np.isclose(p[1], 1.0)),
                        intorder=8)
    from skfem import Basis
    qb = Basis(mesh, disc.velocity_element, intorder=8)
    rhs[:disc.n_velocity] += asm(source, qb) + asm(bed_data, fb_bed) + asm(top_traction, fb_top)
    sides = disc.velocity_dofs_where(lambda x, z: np.isclose(x, 0.0) | np.isclose(x, 1.0))
    bed_w = disc.bed_dofs(component=1)
    fixed = np.union1d(sides, bed_w)
    exact = disc.interpolate(velocity=lambda x, z: (ex["u"](x, z), ex["w"](x, z)))
    xh = solve_constrained(matrix, rhs, system.active, fixed, exact[fixed])
    return disc.errors(xh, lambda x, z: (ex["u"](x, z), ex["w"](x, z)),
                       lambda x, z: [[_bc(ex["grad"][a][b], x, z) for b in (0, 1)]
                                     for a in (0, 1)],
                       lambda x, z: ex["p"](x, z))


def _rates(scheme_name, **kw):
    errs = [solve_manufactured(scheme_name, n, **kw) for n in NS]
    h = 1.0 / np.array(NS)
    out = {}
    for key in errs[0]:
        e = np.array([er[key] for er in errs])
        out[key] = (np.polyfit(np.log(h), np.log(e), 1)[0], e)
        print(f"{scheme_name} {kw} {key}: errors {e}, fitted rate {out[key][0]:.3f}")
    return out


# 2 x the 32 x 32 errors of Q2-Q1 at the time of writing (regression guard on the constant)
BOUNDS = {0.0: {"velocity_L2": 2 * 2.44e-7, "velocity_H1": 2 * 5.06e-5, "pressure_L2": 2 * 2.29e-5},
          C_F: {"velocity_L2": 2 * 4.36e-7, "velocity_H1": 2 * 5.08e-5, "pressure_L2": 2 * 2.42e-5}}


@pytest.mark.parametrize("scheme_name", sorted(schemes()))
def test_rates_without_bed_friction(scheme_name):
    cls = get_scheme(scheme_name)
    rates = _rates(scheme_name, c_f=0.0)
    for key, expected in cls.expected_rates.items():
        slope, e = rates[key]
        assert abs(slope - expected) < 0.15, (key, slope, e)
        if scheme_name == "taylor-hood-q2q1":
            assert e[-1] < BOUNDS[0.0][key], (key, e[-1])


@pytest.mark.parametrize("scheme_name", sorted(schemes()))
def test_rates_with_pressure_coupled_coulomb_term(scheme_name):
    cls = get_scheme(scheme_name)
    rates = _rates(scheme_name, c_f=C_F)
    for key, expected in cls.expected_rates.items():
        slope, e = rates[key]
        if key == "velocity_L2":
            # the pressure trace limits it to order 2; on meshes 4..32 the fit lies between
            pair = np.log2(e[-2] / e[-1])
            assert 2.0 - 0.15 < slope < expected + 0.15, (key, slope, e)
            assert 2.0 - 0.15 < pair < np.log2(e[0] / e[1]), (key, pair, e)
        else:
            assert abs(slope - expected) < 0.15, (key, slope, e)
        if scheme_name == "taylor-hood-q2q1":
            assert e[-1] < BOUNDS[C_F][key], (key, e[-1])


def test_coulomb_rate_loss_comes_from_the_pressure_trace():
    rates = _rates("taylor-hood-q2q1", c_f=C_F, exact_bed_pressure=True)
    slope, e = rates["velocity_L2"]
    assert abs(slope - 3.0) < 0.15, (slope, e)


# On the graded family (graded_lines) the cells are still rectangles, affine images of the
# reference square, on which the Q2-Q1 interpolation and inf-sup estimates hold with constants
# independent of the cell as long as its aspect stays bounded (here <= 4.4): the rates are
# those of the uniform grid, in h = 1/n (the cell size of the map's parameter).  The coarsest
# level is pre-asymptotic (the segment x < 0.4 holds 2 cells): measured pair rates of the
# velocity L2 error 2.70, 2.91, 2.98 (H1 1.85, 1.96, 1.99; pressure 1.96, 2.01, 2.01), the
# deficit shrinking ~3.5x per halving.  So the test reads the rate of the two finest levels,
# within 0.1 of its limit: three times the measured deficit 0.025 of that pair, and a tenth of
# what a lost order would leave.  No absolute bound (the constants differ from the uniform
# grid's and are not what is tested).
RATE_TOL = 0.1


def _finest_pair_rate(e):
    return np.log2(e[-2] / e[-1])


def test_rates_on_a_graded_mesh_without_bed_friction():
    rates = _rates("taylor-hood-q2q1", c_f=0.0, graded=True)
    for key, expected in get_scheme("taylor-hood-q2q1").expected_rates.items():
        _, e = rates[key]
        assert abs(_finest_pair_rate(e) - expected) < RATE_TOL, (key, e)


def test_rates_on_a_graded_mesh_with_the_coulomb_term():
    """As on the uniform grid, the pressure trace in the bed term limits the velocity L2
    rate to 2 (module docstring: on meshes 4..32 its pair rates lie between 2 and 3); with the
    exact bed pressure it is 3 again."""
    rates = _rates("taylor-hood-q2q1", c_f=C_F, graded=True)
    for key, expected in get_scheme("taylor-hood-q2q1").expected_rates.items():
        _, e = rates[key]
        if key == "velocity_L2":
            assert 2.0 - RATE_TOL < _finest_pair_rate(e) < expected + RATE_TOL, (key, e)
        else:
            assert abs(_finest_pair_rate(e) - expected) < RATE_TOL, (key, e)
    _, e = _rates("taylor-hood-q2q1", c_f=C_F, exact_bed_pressure=True,
                  graded=True)["velocity_L2"]
    assert abs(_finest_pair_rate(e) - 3.0) < RATE_TOL, e
