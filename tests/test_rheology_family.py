"""The rheology registry (``material.rheology``) and its exact checks (docs/theory-model.md,
"Pressure-dependent rheologies").

Exact layer solutions.  In a steady x-periodic layer of depth h on the slope ζ the shear stress
and the pressure are τ(z) = g sin ζ (h − z) and p(z) = g cos ζ (h − z) for any rheology (the
Q1 pressure holds the linear p exactly), so u(z) = ∫₀ᶻ s dz' with s the shear rate the
rheology gives for (τ, p).  Two references are used: the *analytic* solution of the
unregularised law (the Bagnold profile, the pressure-yield film) and the *regularised* one of
the law the code solves (floor ν, exponent m), s from inverting τ(s, p) pointwise
(:meth:`femchute.rheology.Rheology.shear_rate`).  Their difference is the regularisation's
effect, bounded below by a formula; the finite-element error is measured against the second.

Bagnold (the numbers of cases/verification/bagnold-layer.toml): μs = 0.38, Δμ = 0.26,
I0 = 0.3, d = 0.04 m, h = g = 1, ζ = 0.43 rad; μ(I_ζ) = tan ζ gives I_ζ = 0.1300 and
u_surf = (2/3)(I_ζ/d) sqrt(g cos ζ) h^{3/2} = 2.066 m/s.  Floor ν = 1e-5 m²/s, m = 100 s.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation
from femchute.cases import CaseError, load_case, parse_case
from femchute.cutcell import FluidRegion
from femchute.discretisation import TaylorHoodQ2Q1
from femchute.rheology import (Bingham, MuI, PressureYield, effective_viscosity, make_rheology,
                               rheologies, viscosity_at)
from femchute.simulation import build

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"
ZETA = 0.43
#: the Bagnold layer's μ(I) with the floor added, the form whose first-order effect the
#: tests below derive (the default lower bound is checked by
#: test_bagnold_with_the_floor_as_a_lower_bound)
MU_I = {"rheology": "mu-i", "viscosity": 1e-5, "regularisation": 100.0, "mu_s": 0.38,
        "delta_mu": 0.26, "i0": 0.3, "grain_diameter": 0.04, "viscosity_floor": "added"}


def layer(material, zeta=ZETA, nz=8, basal=None, g=1.0, h=1.0, **sections):
    """An x-periodic layer case (2 × nz cells, length h/2) as a parsed case."""
    data = {"case": {"name": "rheology-layer", "kind": "layer"},
            "geometry": {"length": 0.5 * h, "height": h, "inclination_deg": math.degrees(zeta),
                         "gravity": g},
            "material": material, "basal": basal or {"law": "no-slip"},
            "initial": {"velocity": 0.0}, "mesh": {"nx": 2, "nz": nz},
            "time": {"end": 1.0, "dt_max": 0.01}, "output": {"every": 1.0}}
    for sec, table in sections.items():
        data.setdefault(sec, {}).update(table)
    return parse_case(data)


def surface_velocity(sim):
    h = sim.case.geometry.height
    return float(sim.disc.velocity_at(sim.x, np.array([[0.1 * h, h]]))[0, 0])


def regularised_profile(rheology, zeta, z, g=1.0, h=1.0):
    """u(z) (m/s) of the regularised law: ∫₀ᶻ s(τ, p) dz' with s from inverting the simple
    shear stress; composite 8-point Gauss on 4000 intervals graded as (1 − t²) towards the
    surface, where s ~ sqrt(h − z) is not smooth (quadrature error < 1e-9 relative)."""
    gp, gw = np.polynomial.legendre.leggauss(8)
    edges = h * (1 - np.linspace(1, 0, 4001) ** 2)
    a, b = edges[:-1], edges[1:]
    zq = 0.5 * (b - a)[:, None] * (gp + 1) + a[:, None]
    wq = 0.5 * (b - a)[:, None] * gw
    y = h - zq
    s = rheology.shear_rate(g * math.sin(zeta) * y, g * math.cos(zeta) * y)
    cum = np.concatenate([[0.0], np.cumsum((s * wq).sum(1))])
    return np.interp(z, edges, cum)


# ------------------------------------------------------------------------ the registry
def test_registry_and_case_choices():
    from femchute.cases import RHEOLOGIES, reference_rows
    assert tuple(rheologies()) == tuple(RHEOLOGIES) == ("bingham", "mu-i", "pressure-yield")
    rows = {(r[0], r[1]): r for r in reference_rows()}
    assert rows[("material", "rheology")][6] == tuple(rheologies())
    assert rows[("material", "rheology")][4] == "'bingham'"
    case = load_case(CASES / "paper" / "coulomb-d25-coarse.toml")
    assert case.material.rheology == "bingham"
    assert type(make_rheology(case.material)) is Bingham


def test_bingham_is_eq4_bit_for_bit_and_ignores_the_pressure():
    rng = np.random.default_rng(5)
    s = np.abs(rng.normal(size=1000)) * 10.0 ** rng.uniform(-14, 3, 1000)
    b = Bingham(0.01, 0.04, 100.0)
    np.testing.assert_array_equal(b(s), effective_viscosity(s, 0.01, 0.04, 100.0))
    assert not b.needs_pressure
    calls = []
    np.testing.assert_array_equal(viscosity_at(b, s, lambda: calls.append(1)), b(s))
    assert calls == []                   # a pressure-free rheology never evaluates p


def test_mu_i_simple_shear_stress_and_limits():
    """τ = ν_eff |D| = ν s + μ(I) p (1 − e^{−ms}) in simple shear (|D| = |du/dz|, the
    γ̇ = sqrt(2 D:D) of the μ(I) law); I = d s/sqrt(p); p ≤ 0 gives the floor ν; |D| → 0
    gives ν + μs p m (finite).  (The floor added, eq. (4)'s form; MuI's own default is the
    lower bound, test_bagnold_with_the_floor_as_a_lower_bound.)"""
    assert MuI(1e-5, 100.0, 0.38, 0.26, 0.3, 0.04).floor == "lower-bound"
    r = MuI(1e-5, 100.0, 0.38, 0.26, 0.3, 0.04).with_floor("added")
    s, p = np.array([0.5, 2.0, 7.0]), np.array([0.3, 0.9, 0.1])
    I = 0.04 * s / np.sqrt(p)
    mu = 0.38 + 0.26 / (0.3 / I + 1)
    np.testing.assert_allclose(r(s, p) * s, 1e-5 * s + mu * p * (1 - np.exp(-100 * s)),
                               rtol=1e-14)
    np.testing.assert_allclose(r.shear_stress(s, p), r(s, p) * s, rtol=1e-14)
    np.testing.assert_array_equal(r(s, np.array([0.0, -1.0, -1e-9])), 1e-5)
    np.testing.assert_allclose(r(np.zeros(2), np.array([0.5, 0.0])),
                               [1e-5 + 0.38 * 0.5 * 100.0, 1e-5], rtol=1e-14)
    assert r.inertial_number(math.tan(ZETA)) == pytest.approx(0.1300, abs=5e-5)
    np.testing.assert_allclose(r.shear_rate(r.shear_stress(s, p), p), s, rtol=1e-12)


def test_pressure_yield_is_eq4_with_p_sin_phi():
    r = PressureYield(0.01, 100.0, 30.0)
    s, p = np.array([1e-3, 0.5, 20.0]), np.array([0.2, -0.1, 3.0])
    np.testing.assert_allclose(r(s, p), effective_viscosity(s, 0.01, 0.5 * np.maximum(p, 0),
                                                            100.0), rtol=1e-15)


BAD = [
    ([], "material.mu_s", "missing required key material.mu_s (material.rheology = 'mu-i')"),
    (["material.mu_s=0.38", "material.delta_mu=0.26", "material.i0=0",
      "material.grain_diameter=0.001"], "", "material.i0 = 0.0: must be > 0"),
    (["material.mu_s=0.38", "material.delta_mu=-0.1"], "", "material.delta_mu = -0.1: must be "
                                                           ">= 0"),
    (["material.grain_diameter=-1"], "", "material.grain_diameter = -1.0: must be > 0"),
]


@pytest.mark.parametrize("extra,_,message", BAD, ids=[b[2][:30] for b in BAD])
def test_rheology_keys_are_checked_in_one_line(extra, _, message):
    with pytest.raises(CaseError) as err:
        load_case(CASES / "paper" / "coulomb-d25-coarse.toml", ["material.rheology=mu-i"] + extra)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_pressure_yield_and_bingham_keys_are_checked():
    case = CASES / "paper" / "coulomb-d25-coarse.toml"
    with pytest.raises(CaseError, match=r"^missing required key material.internal_friction_"
                                        r"angle_deg \(material.rheology = 'pressure-yield'\)$"):
        load_case(case, ["material.rheology=pressure-yield"])
    with pytest.raises(CaseError, match=r"internal_friction_angle_deg = 90.0: must be in"):
        load_case(case, ["material.rheology=pressure-yield",
                         "material.internal_friction_angle_deg=90"])
    with pytest.raises(CaseError, match=r"material.rheology = 'mu_i': must be one of .* "
                                        r"\(did you mean 'mu-i'\?\)"):
        load_case(case, ["material.rheology=mu_i"])
    text = case.read_text().replace("yield_stress = 0.04\n", "")
    with pytest.raises(CaseError, match=r"missing required key material.yield_stress "
                                        r"\(material.rheology = 'bingham'\)"):
        parse_case(__import__("tomllib").loads(text))


def test_fast_assembly_matches_generic_with_the_pressure():
    """ν_eff(|D|, p) evaluated at the same quadrature points in both assemblies (cells and
    bed edges): the systems agree to the round-off tolerance of tests/test_assembly.py."""
    disc = TaylorHoodQ2Q1(1.0, 0.25, 7, 5, periodic_x=True)
    rng = np.random.default_rng(2)
    x_adv = rng.normal(size=disc.n_dofs)
    x_adv[disc.n_velocity:] = np.abs(x_adv[disc.n_velocity:]) - 0.3   # some p < 0
    x_old = rng.normal(size=disc.n_dofs)
    active = np.union1d(np.sort(rng.choice(disc.ncells, size=20, replace=False)), [0, 5, 10])
    for rheology in (MuI(1e-3, 100.0, 0.38, 0.26, 0.3, 0.04), PressureYield(1e-3, 50.0, 30.0)):
        a = disc.assemble(active, x_adv, x_old, 1e-3, (6.0, -7.0), rheology,
                          lambda xq, ub: 0.4 * np.sign(ub))
        b = disc.assemble_generic(FluidRegion.whole(active), x_adv, x_old, 1e-3, (6.0, -7.0),
                                  rheology, lambda xq, ub: 0.4 * np.sign(ub))
        for name in ("base", "friction", "normal_force"):
            A, B = getattr(a, name), getattr(b, name)
            assert abs(A - B).max() <= 1e-12 * abs(B).max(), name
        ignoring_p = disc.assemble(active, x_adv, x_old, 1e-3, (6.0, -7.0),
                                   lambda s: rheology(s, np.ones_like(s)))
        assert abs(a.base - ignoring_p.base).max() > 1e-3 * abs(a.base).max()


# --------------------------------------------------------------- a. the Bagnold profile
def bagnold_surface_velocity(r, zeta, g=1.0, h=1.0):
    """(2/3)(I_ζ/d) sqrt(g cos ζ) h^{3/2} (m/s), μ(I_ζ) = tan ζ."""
    return 2 / 3 * r.inertial_number(math.tan(zeta)) / r.d * math.sqrt(g * math.cos(zeta)) \
        * h ** 1.5


def floor_effect(r, zeta, g=1.0, h=1.0):
    """First-order change of u_surf by the floor ν: −ν I_ζ² h/(d² μ_I), μ_I = dμ/d ln I
    = Δμ I0 I_ζ/(I0 + I_ζ)² (docs/theory-model.md, "Pressure-dependent rheologies")."""
    i = r.inertial_number(math.tan(zeta))
    mu_i = r.delta_mu * r.i0 * i / (r.i0 + i) ** 2
    return -r.viscosity * i ** 2 * h / (r.d ** 2 * mu_i)


@pytest.fixture(scope="module")
def bagnold_runs():
    """Steady μ(I) layers on a no-slip bed (Picard to 1e-11), nz = 4 … 32."""
    out = {}
    for nz in (4, 8, 16, 32):
        sim = build(layer(MU_I, nz=nz))
        iterations = sim.steady_state(max_iterations=1000, tolerance=1e-11)
        out[nz] = (surface_velocity(sim), iterations, sim)
    return out


def test_bagnold_analytic_numbers_and_regularisation_effect():
    """I_ζ = 0.1300, u_surf = 2.066 (the layer's numbers above).  The regularised reference differs
    from the analytic one by the floor's first-order effect −ν I_ζ² h/(d² μ_I) = −9.33e-4
    relative (the m part, ≤ 4 μ_ζ/(μ_I a² m³) with a = (I_ζ/d) sqrt(g cos ζ), is 1.7e-6):
    the measured −9.30e-4 agrees within 1 % of itself (second-order terms)."""
    r = make_rheology(layer(MU_I).material)
    u_b = bagnold_surface_velocity(r, ZETA)
    assert r.inertial_number(math.tan(ZETA)) == pytest.approx(0.1300, abs=5e-5)
    assert u_b == pytest.approx(2.066, abs=5e-4)
    u_reg = regularised_profile(r, ZETA, np.array([1.0]))[0]
    effect = (u_reg - u_b) / u_b
    predicted = floor_effect(r, ZETA) / u_b
    print(f"regularisation effect on u_surf: {effect:.4e} (first order {predicted:.4e})")
    assert abs(effect - predicted) < 0.01 * abs(predicted)
    assert abs(effect) < 1e-3


def test_bagnold_with_the_floor_as_a_lower_bound():
    """With ν_eff = max(ν, μ(I) p (1 − e^{−m s})/s) (the μ(I) default) the floor acts only
    where μ(I) p (1 − e^{−m s})/s < ν, i.e. where p < ν/(μs m) = 2.6e-7 (units g = h = 1): a
    surface zone whose effect on u_surf is below 1e-9 relative.  So the regularised reference
    differs from the analytic u_surf by the m part alone, ≤ 4 μ_ζ/(μ_I a² m³) = 1.7e-6
    relative (test above), instead of the added floor's −9.33e-4."""
    lower = dict(MU_I, viscosity_floor="lower-bound")
    r = make_rheology(layer(lower).material)
    assert r.floor == "lower-bound"
    assert make_rheology(layer({k: v for k, v in lower.items()
                                if k != "viscosity_floor"}).material).floor == "lower-bound"
    u_b = bagnold_surface_velocity(r, ZETA)
    u_reg = regularised_profile(r, ZETA, np.array([1.0]))[0]
    effect = (u_reg - u_b) / u_b
    print(f"lower-bound floor: regularised vs analytic u_surf {effect:.3e}")
    assert abs(effect) < 2e-6
    s = np.logspace(-6, 2, 50)
    p = np.full_like(s, 0.3)
    np.testing.assert_array_equal(
        r(s, p), np.maximum(1e-5, effective_viscosity(s, 0.0, r.yield_stress(s, p), 100.0)))
    tau = r.shear_stress(s, p)
    assert np.all(np.diff(tau) > 0)
    np.testing.assert_allclose(r.shear_rate(tau, p), s, rtol=1e-12)


def test_bagnold_profile_within_one_percent_and_converging(bagnold_runs):
    """u_surf within 1 % of the analytic 2.066 on every mesh; against the regularised
    reference the error falls with the order 1.5 of the profile's (h − z)^{3/2} singularity
    at the surface (u'' ~ (h − z)^{−1/2} in the top cell), measured 1.50–1.52: each halving
    must gain at least 2^{1.3}."""
    r = make_rheology(layer(MU_I).material)
    u_b = bagnold_surface_velocity(r, ZETA)
    u_reg = regularised_profile(r, ZETA, np.array([1.0]))[0]
    errors = []
    for nz, (u, iterations, _) in sorted(bagnold_runs.items()):
        errors.append(abs(u - u_reg) / u_b)
        print(f"nz = {nz:2d} (dz = {1 / nz:.4f}): u_surf = {u:.6f}, vs analytic "
              f"{(u - u_b) / u_b:+.3e}, vs regularised {(u - u_reg) / u_b:+.3e}, "
              f"{iterations} Picard iterations")
        assert abs(u - u_b) < 0.01 * u_b
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    print("observed orders", np.round(orders, 3))
    assert np.all(orders > 1.3) and np.all(orders < 2.0)


def test_bagnold_profile_through_the_depth(bagnold_runs):
    """The whole profile on nz = 32: max |u − u_reg| below the surface error bound of the
    previous test (the error is largest at the surface)."""
    u_surf, _, sim = bagnold_runs[32]
    r = sim.viscosity_of
    z = np.linspace(0.0, 1.0, 401)
    u = sim.disc.velocity_at(sim.x, np.column_stack([np.full_like(z, 0.1), z]))[:, 0]
    u_ref = regularised_profile(r, ZETA, z)
    analytic = (2 / 3 * r.inertial_number(math.tan(ZETA)) / r.d * math.sqrt(math.cos(ZETA))
                * (1 - (1 - z) ** 1.5))
    err = np.max(np.abs(u - u_ref))
    assert err <= 1.05 * abs(u_surf - u_ref[-1])
    assert np.max(np.abs(u - analytic)) < 0.01 * analytic[-1]
    p = sim.disc.pressure_at(sim.x, np.column_stack([np.full_like(z, 0.1), z]))
    assert np.max(np.abs(p - math.cos(ZETA) * (1 - z))) < 1e-9


def test_bagnold_by_time_stepping_with_the_lagged_pressure():
    """Backward Euler with one solve per step (ν_eff from the previous step's |D| and p) from
    rest reaches the steady Picard solution; the pressure lag costs nothing extra in a layer
    (p is hydrostatic from the first step on).  The slowest mode decays as exp(−λt) with
    λ = (π/2h)² ν_tan, ν_tan = dτ/ds = μ_I d sqrt(p)/I_ζ = 0.0114 m²/s at mid-depth (the
    tangent viscosity, 12 % of ν_eff = μ p/s): λ = 0.028 1/s, measured 0.0277 (a factor 4
    every 50 s: −6.9e-2 at t = 100 s, −2.5e-4 at 300 s with Δt = 0.5 s).  At t = 300 s we allow
    5e-4, twice the measured."""
    steady = build(layer(MU_I, nz=8))
    steady.steady_state(max_iterations=1000, tolerance=1e-11)
    sim = build(layer(MU_I, nz=8))
    for _ in range(600):
        sim.advance(0.5)
    assert sim.solves == 600
    u, u_ref = surface_velocity(sim), surface_velocity(steady)
    print(f"time stepping: u_surf {u:.6f} against steady {u_ref:.6f}")
    assert abs(u - u_ref) < 5e-4 * u_ref


# ------------------------------------------------------ b. below and above the static angle
def creep_bound(tan_zeta, mu_s, m, h=1.0):
    """u_surf ≤ h s_c, s_c = −ln(1 − tan ζ/μs)/m: with μ(I) ≥ μs the regularised stress
    μs p (1 − e^{−ms}) ≤ τ = tan ζ p bounds the shear rate everywhere."""
    return -h * math.log(1 - tan_zeta / mu_s) / m


STICK = {"law": "coulomb", "friction_angle_deg": 25.0, "coulomb_model": "stick"}


@pytest.mark.parametrize("m", [100.0, 1000.0])
def test_mu_i_layer_below_the_static_angle_stays_at_rest(m):
    """tan ζ = 0.35 < μs = 0.38 on a stick bed (δ = 25°): the bed stays stuck (u_b = 0
    exactly) and the material only creeps as the regularisation allows, u_surf ≤ h s_c
    (0.025 m/s at m = 100 s, ten times less at m = 1000 s): at rest as m → ∞."""
    zeta = math.atan(0.35)
    sim = build(layer(dict(MU_I, regularisation=m), zeta=zeta, basal=STICK))
    sim.steady_state(max_iterations=1000, tolerance=1e-10)
    bed = sim.disc.bed_dofs(component=0)
    assert np.all(sim.x[bed] == 0.0) and np.all(sim.bed.node_state == 0)
    u, bound = surface_velocity(sim), creep_bound(0.35, 0.38, m)
    print(f"m = {m}: u_surf = {u:.3e}, bound {bound:.3e}")
    assert 0.0 <= u <= bound


def test_mu_i_layer_just_above_the_static_angle_flows():
    """tan ζ = 0.40 > μs (still < tan δ: the bed stays stuck): the layer flows with the
    Bagnold profile of I_ζ = I0 (tan ζ − μs)/(μs + Δμ − tan ζ) = 0.025, u_surf = 0.4016 m/s
    within 1 % (regularisation: floor −5e-4, m +6e-4 relative), 16 times the creep bound of
    the angle below."""
    zeta = math.atan(0.40)
    sim = build(layer(MU_I, zeta=zeta, basal=STICK, nz=16))
    sim.steady_state(max_iterations=2000, tolerance=1e-10)
    r = sim.viscosity_of
    u_b = bagnold_surface_velocity(r, zeta)
    u = surface_velocity(sim)
    print(f"just above: u_surf = {u:.5f}, Bagnold {u_b:.5f}, rel {(u - u_b) / u_b:+.2e}")
    assert np.all(sim.bed.node_state == 0)
    assert abs(u - u_b) < 0.01 * u_b
    assert u > 10 * creep_bound(0.35, 0.38, 100.0)


# ------------------------------------------------------------------- c. pressure-yield
PY = {"rheology": "pressure-yield", "viscosity": 0.01, "regularisation": 100.0,
      "internal_friction_angle_deg": 30.0}
G, H = 9.81, 0.05


def pressure_yield_film(z, zeta, phi, nu, g=G, h=H):
    """u(z) = g'/ν (h z − z²/2), g' = g (sin ζ − cos ζ sin φ): τ − τ_y = g'(h − z) ≥ 0 at
    every depth when tan ζ > sin φ (both are ∝ h − z), so the whole layer yields and the
    yield surface is the free surface z = h (depth 0)."""
    gp = g * (math.sin(zeta) - math.cos(zeta) * math.sin(phi))
    return gp / nu * (h * z - z ** 2 / 2)


@pytest.mark.parametrize("nz", [4, 8, 16])
def test_pressure_yield_film(nz):
    """ζ = 45°, φ = 30° (tan ζ = 1 > sin φ = 0.5), ν = 0.01, m = 100, h = 0.05 m, g = 9.81:
    u_surf = g' h²/2ν = 0.43354 m/s.  Regularisation: ν s_r = τ − p sin φ (1 − e^{−m s_r})
    ≥ ν s₀ (s₀ the unregularised rate g'(h − z)/ν), so s_r ≥ s₀ and the effect on u_surf,
    ∫ p sin φ e^{−m s_r}/ν dz, lies in (0, g cos ζ sin φ ν/(m² g'²)] = (0, 6.65e-7 u_surf]
    (a stress deficit in the top ν/(m g') = 29 μm; measured 5.5e-7).  Apart from that zone
    the solution is the quadratic the Q2 space holds, so the FE solution is the unregularised
    film to round-off until the mesh starts to resolve the zone (measured 9e-13 at nz = 4
    and 8, 1.2e-9 at nz = 16, moving towards the regularised reference): within the
    regularisation bound of both references on every mesh, 1 % met with six decades to
    spare."""
    zeta, phi = math.radians(45.0), math.radians(30.0)
    sim = build(layer(PY, zeta=zeta, nz=nz, g=G, h=H))
    sim.steady_state(max_iterations=500, tolerance=1e-12)
    z = np.linspace(0.0, H, 201)
    u = sim.disc.velocity_at(sim.x, np.column_stack([np.full_like(z, 0.01), z]))[:, 0]
    exact = pressure_yield_film(z, zeta, phi, 0.01)
    reg = regularised_profile(sim.viscosity_of, zeta, z, g=G, h=H)
    gp = G * (math.sin(zeta) - math.cos(zeta) * math.sin(phi))
    bound = G * math.cos(zeta) * math.sin(phi) * 0.01 / (100.0 ** 2 * gp ** 2)
    effect = reg[-1] - exact[-1]
    print(f"nz = {nz}: u_surf {u[-1]:.9f}, exact {exact[-1]:.9f}, regularised {reg[-1]:.9f} "
          f"(effect {effect / exact[-1]:.2e}, bound {bound / exact[-1]:.2e}); FE error "
          f"{np.max(np.abs(u - exact)) / exact[-1]:.2e} vs exact, "
          f"{np.max(np.abs(u - reg)) / exact[-1]:.2e} vs regularised")
    assert exact[-1] == pytest.approx(0.43354, abs=1e-5)
    assert 0.0 < effect <= bound
    assert np.max(np.abs(u - exact)) <= bound + 1e-9 * exact[-1]
    assert np.max(np.abs(u - reg)) <= bound + 1e-9 * exact[-1]


def test_pressure_yield_below_its_angle_creeps_only_by_the_regularisation():
    """tan ζ < sin φ (ζ = 20°, φ = 30°): no depth yields; u_surf ≤ h s_c with
    s_c = −ln(1 − tan ζ/sin φ)/m (the bound of the μ(I) test with μs → sin φ), and ten
    times m gives ten times less creep."""
    zeta = math.radians(20.0)
    out = []
    for m in (100.0, 1000.0):
        sim = build(layer(dict(PY, regularisation=m), zeta=zeta, g=G, h=H))
        sim.steady_state(max_iterations=500, tolerance=1e-12)
        out.append(surface_velocity(sim))
        assert 0.0 < out[-1] <= creep_bound(math.tan(zeta), 0.5, m, h=H)
    assert out[1] < 0.2 * out[0]


# ------------------------------------------------------------------ d. cut cells, outputs
def test_mu_i_still_pool_stays_at_rest_on_cut_cells():
    """The marker-tracked still pool of cases/release (depth/dz = 4.37, cut cells) with μ(I):
    no shear stress, so u = 0 and the hydrostatic pressure stay exact (round-off) with the
    pressure evaluated at the cut cells' quadrature points; the output fields carry ν_eff
    from |D| and p (at rest: ν + μs p⁺ m)."""
    case = load_case(CASES / "release" / "still-pool.toml",
                     ["material.rheology=mu-i", "material.mu_s=0.38", "material.delta_mu=0.26",
                      "material.i0=0.3", "material.grain_diameter=0.001",
                      "material.viscosity=1e-4", "material.viscosity_floor='added'",
                      "time.end=0.02"])
    sim = build(case)
    run_simulation(sim)
    assert np.max(np.abs(sim.x[:sim.disc.n_velocity])) < 1e-9
    xs = sim.grid.column_centres()
    p_bed = sim.disc.pressure_at(sim.x, np.column_stack([xs, np.zeros_like(xs)]))
    np.testing.assert_allclose(p_bed, 9.81 * 0.0437, rtol=1e-9)
    point, _ = sim.fields()
    expected = 1e-4 + 0.38 * np.maximum(point["p"], 0.0) * 100.0
    np.testing.assert_allclose(point["nu_eff"], expected, rtol=1e-6)
