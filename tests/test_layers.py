"""Verification ladder 2: x-periodic uniform layers against exact solutions (docs/verification.md).

Layer of depth h = 0.05 m on a ζ = 45° incline (unless stated), ν = 0.01 m²/s, g = 9.81.
"""
import math

import numpy as np
import pytest

from femchute.run import run_simulation
from femchute.rheology import simple_shear_rate
from femchute.simulation import build

G, H, NU = 9.81, 0.05, 0.01
ROUNDOFF = 1e-9   # relative: SuperLU on ≤ 1e3 unknowns with condition ≲ 1e6, times margin


def depth_points(n=201):
    z = np.linspace(0.0, H, n)
    return z, np.column_stack([np.full_like(z, 0.0123), z])


def depth_mean(sim):
    """(1/h)∫u dz at one x (Gauss, exact for the Q2 profile)."""
    p = sim.diagnostics.profiles(sim.x, np.array([0.0123]), np.array([H]))
    return float(p["u_mean"][0])


def exact_relative_profile(z, stress_at_bed, tau0, m):
    """∫₀ᶻ s(τ(z')) dz' for τ(z) = stress_at_bed (1 − z/h): the steady shear profile of
    a layer whose shear stress falls linearly to zero at the free surface.  s(τ) inverts
    ν s + τ0 (1 − e^{−m s}) = τ; composite 6-point Gauss on 4000 intervals (error ≪ 1e-9)."""
    gp, gw = np.polynomial.legendre.leggauss(6)
    edges = np.linspace(0.0, H, 4001)
    a, b = edges[:-1], edges[1:]
    zq = 0.5 * (b - a)[:, None] * (gp + 1) + a[:, None]
    wq = 0.5 * (b - a)[:, None] * gw
    s = simple_shear_rate(stress_at_bed * (1 - zq / H), NU, tau0, m)
    cum = np.concatenate([[0.0], np.cumsum((s * wq).sum(1))])
    return np.interp(z, edges, cum)


def kink_bound(shear_stress_gradient, nz, tau0):
    """Max-error bound for a profile with a jump in u'' at the yield surface.

    With m = 100 s the regularised transition is ν/(m |dτ/dz|) ≈ 14 μm thick, far below dz,
    so u is C¹ with a jump J = |dτ/dz|/ν in u'' there.  The part (J/2)(z − ξ)₊² that no
    quadratic on the cell contains is at most J dz²/2 on the cell; Galerkin error in the
    maximum norm is a modest multiple of the best approximation, and we allow J dz²/2
    (measured: about J dz²/25).  Without a yield stress the bound is 0 (smooth profile).
    """
    if tau0 == 0.0:
        return 0.0
    J = shear_stress_gradient / NU
    return J * (H / nz) ** 2 / 2


# ---------------------------------------------------------------- b. Nusselt film
def test_nusselt_film_is_exact(make_layer):
    zeta = math.radians(10.0)
    sim = build(make_layer(geometry={"inclination_deg": 10.0}))
    sim.steady_state()
    z, pts = depth_points()
    u = sim.disc.velocity_at(sim.x, pts)[:, 0]
    u_exact = G * math.sin(zeta) / NU * (H * z - z ** 2 / 2)
    p_exact = G * math.cos(zeta) * (H - z)
    assert np.max(np.abs(u - u_exact)) < ROUNDOFF * u_exact.max()
    assert np.max(np.abs(sim.disc.pressure_at(sim.x, pts) - p_exact)) < ROUNDOFF * p_exact.max()
    assert np.max(np.abs(sim.disc.velocity_at(sim.x, pts)[:, 1])) < ROUNDOFF * u_exact.max()


def test_nusselt_film_time_stepping_reaches_the_exact_profile(make_layer):
    """Backward Euler from rest: the slowest mode decays as e^{−λt}/(1+λΔt)^n; with
    λ = ν(π/2h)² = 9.87 1/s, Δt = 0.02 s, 100 steps: (1.197)^-100 = 1.5e-8 of the start."""
    sim = build(make_layer(time={"end": 2.0, "dt_max": 0.02},
                           geometry={"inclination_deg": 10.0}))
    run_simulation(sim)
    z, pts = depth_points()
    u = sim.disc.velocity_at(sim.x, pts)[:, 0]
    u_exact = G * math.sin(math.radians(10.0)) / NU * (H * z - z ** 2 / 2)
    lam, dt = NU * (math.pi / (2 * H)) ** 2, 0.02
    decay = (1 + lam * dt) ** (-100)
    assert np.max(np.abs(u - u_exact)) < 2 * decay * u_exact.max()


# ------------------------------------------------------ c. regularised Bingham film
@pytest.mark.parametrize("nz", [8, 16])
def test_bingham_film_steady_profile(make_layer, nz):
    tau0, m = 0.04, 100.0
    sim = build(make_layer(material={"yield_stress": tau0, "regularisation": m},
                           mesh={"nz": nz}))
    sim.steady_state(max_iterations=500, tolerance=1e-10)
    z, pts = depth_points(2001)
    u = sim.disc.velocity_at(sim.x, pts)[:, 0]
    zeta = math.radians(45.0)
    u_exact = exact_relative_profile(z, G * math.sin(zeta) * H, tau0, m)
    err = np.max(np.abs(u - u_exact))
    print(f"nz = {nz}: max error {err:.3e} m/s, u_surf {u_exact[-1]:.4f} m/s, bound "
          f"{kink_bound(G * math.sin(zeta), nz, tau0):.3e}")
    assert err < kink_bound(G * math.sin(zeta), nz, tau0)


# ------------------------------------------------------------------- d. free slip
# (free slip: mean acceleration g sin ζ without shear, for every registered element pair,
#  is tests/test_discretisations.py::test_free_slip_accelerates_at_g_sin_zeta_without_shear)


# --------------------------------------------------------------------- e. Coulomb
@pytest.mark.parametrize("model", ["paper", "stick"])
@pytest.mark.parametrize("tau0", [0.0, 0.04])
def test_coulomb_from_a_moving_start(make_layer, model, tau0):
    delta, zeta = math.radians(25.0), math.radians(45.0)
    a = G * (math.sin(zeta) - math.tan(delta) * math.cos(zeta))
    b = G * math.tan(delta) * math.cos(zeta)
    nz = 16
    dt = 5e-3
    sim = build(make_layer(basal={"law": "coulomb", "friction_angle_deg": 25.0,
                                  "coulomb_model": model},
                           material={"yield_stress": tau0}, initial={"velocity": 1.0},
                           mesh={"nz": nz}))
    z, pts = depth_points(2001)
    prev = depth_mean(sim)
    for _ in range(100):
        sim.advance(dt)
        mean = depth_mean(sim)
        # every step gains exactly a dt: the bed friction tan δ N with N the hydrostatic
        # load integrates to tan δ g cos ζ h for any rheology
        assert abs((mean - prev) - a * dt) < ROUNDOFF * mean
        prev = mean
    u = sim.disc.velocity_at(sim.x, pts)[:, 0]
    rel_exact = exact_relative_profile(z, b * H, tau0, 100.0)
    # the relative profile has relaxed: slowest mode of the sheared layer decays like
    # (1 + ν (π/h)² Δt)^-n = (1.197)^-100 ≈ 1.5e-8 (plug regions relax faster, ν_eff > ν)
    err = np.max(np.abs((u - u[0]) - rel_exact))
    bound = kink_bound(b, nz, tau0) + 1e-6 * rel_exact[-1] + ROUNDOFF * u.max()
    print(f"{model} tau0 = {tau0}: u_surf - u_b = {u[-1] - u[0]:.6f} (exact "
          f"{rel_exact[-1]:.6f}), max error {err:.2e}, bound {bound:.2e}")
    assert err < bound
    p_bed = sim.disc.pressure_at(sim.x, pts[:1])[0]
    assert abs(p_bed - G * math.cos(zeta) * H) < ROUNDOFF * G * H


# ----------------------------------------------------------------------- f. stick
def test_stick_state_holds_below_the_friction_angle(make_layer):
    """ζ = 20° < δ = 25°, material at rest: the stick model keeps u_b = 0 (the Bingham
    material above creeps as on a no-slip bed); the paper's law (c_F = 0 at u_b = 0) starts
    in free slip, so the layer slides: recorded here as the paper's behaviour."""
    common = dict(geometry={"inclination_deg": 20.0}, material={"yield_stress": 0.04})
    stick = build(make_layer(basal={"law": "coulomb", "friction_angle_deg": 25.0,
                                    "coulomb_model": "stick"}, **common))
    noslip = build(make_layer(basal={"law": "no-slip"}, **common))
    paper = build(make_layer(basal={"law": "coulomb", "friction_angle_deg": 25.0,
                                    "coulomb_model": "paper"}, **common))
    bed = stick.disc.bed_dofs(component=0)
    for _ in range(20):
        for s in (stick, noslip, paper):
            s.advance(1e-3)
        assert np.all(stick.x[bed] == 0.0)
        np.testing.assert_allclose(stick.x[:stick.disc.n_velocity],
                                   noslip.x[:noslip.disc.n_velocity], rtol=0,
                                   atol=ROUNDOFF * max(1e-300, np.abs(noslip.x).max()))
    # the paper's law: step 1 is free slip (u_b = g sin ζ Δt); afterwards friction acts
    # with the sign of the lagged u_b and the bed velocity stays away from zero
    assert np.all(paper.x[bed] != 0.0)
    assert np.max(np.abs(paper.x[bed])) > 1e-4


def test_stick_releases_when_the_bed_stress_reaches_the_friction_bound(make_layer):
    """ζ = 45° > δ = 25° from rest, Newtonian.  A stuck bed takes only the viscous stress of the
    boundary layer that grows from it, so the stick model follows the no-slip solution exactly
    until the no-slip bed reaction first exceeds tan δ N; in that step the bed releases, and
    once sliding everywhere the layer gains exactly g (sin ζ − tan δ cos ζ) Δt per step."""
    tan_d = math.tan(math.radians(25.0))
    stick = build(make_layer(basal={"law": "coulomb", "friction_angle_deg": 25.0,
                                    "coulomb_model": "stick"}))
    noslip = build(make_layer(basal={"law": "no-slip"}))
    a = G * (math.sin(math.radians(45)) - tan_d * math.cos(math.radians(45)))
    disc = noslip.disc
    bed = disc.bed_dofs(component=0)
    dt, released = 2e-3, None
    for step in range(1, 200):
        x_before = noslip.x.copy()
        noslip.advance(dt)
        # the no-slip bed reaction of this step and the Coulomb bound tan δ N
        system = disc.assemble(noslip.active_cells, x_before, x_before, dt, noslip.gravity,
                               noslip.viscosity_of)
        from femchute.stepper import _to_full
        T = _to_full(system.base @ noslip.x - system.rhs, disc.representative)[bed]
        N = _to_full(system.normal_force @ noslip.x, disc.representative)[bed]
        exceeds = np.any(np.abs(T) > tan_d * N)
        prev_mean = depth_mean(stick)
        stick.advance(dt)
        if not exceeds:
            assert np.all(stick.x[bed] == 0.0), step
            np.testing.assert_allclose(stick.x, noslip.x, rtol=0,
                                       atol=ROUNDOFF * np.abs(noslip.x).max())
        else:
            released = step
            assert np.all(stick.x[bed] > 0.0)
            break
    assert released is not None and released > 1
    for _ in range(5):
        prev_mean = depth_mean(stick)
        stick.advance(dt)
        assert np.all(stick.bed.state()["state"] == 1)
        assert abs((depth_mean(stick) - prev_mean) - a * dt) < ROUNDOFF
