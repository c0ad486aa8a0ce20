"""Starting from rest: the Newtonian start predictor of femchute/stepper.py
(docs/theory-model.md, "Starting from rest").

Each step takes ν_eff from the strain rate of the previous step (lagged).  From a strain-free
state (|D| = 0) the regularised Bingham law gives its rigid value ν + τ0 m = 4.01 m²/s
everywhere, so the lagged scheme held a yielding layer nearly rigid for its first steps; a
step whose linearisation point is strain-free can now first solve with the Newtonian ν
and linearise at that predictor: case key time.start_from_rest = "newtonian" (the default
for kind = "release"), which sets ``StepProblem.start_viscosity`` = ν; "rigid" (the default
for the other kinds) sets it to None, exactly the code path before the predictor existed.
The layer runs below set the key explicitly.

Case (the paper's material, tests/conftest.py's layer): a Bingham layer (kind = "layer",
x-periodic, depth h = 0.05 m, flat traction-free top) on a no-slip incline ζ = 45°,
ν = 0.01 m²/s, τ0/ρ = 0.04 m²/s², m = 100 s, released at rest; the driving stress at the bed
g sin ζ h = 0.347 m²/s² is 8.7 τ0.  Being uniform in x, it is the 1-D start-up problem

    u_t = ∂_z τ(∂_z u) + g sin ζ,   u(0, t) = 0,   τ = 0 at z = h,   u(z, 0) = 0,
    τ(s) = ν s + τ0 (1 − e^{−m s}),

solved here independently by finite volumes in z and implicit Euler with Newton
(:func:`reference_start_up`).  Observable: the depth-mean velocity ū at t_end = 0.02 s
(0.094 m/s; the free-fall value g sin ζ t_end is 0.139 m/s).

Measured once (nz = 16, Δt = t_end/n, femchute − reference in ū at t_end; the reference
below is good to 1e-5):

    Δt (s)           5e-3    4e-3    2e-3    1e-3    5e-4    2.5e-4  1.25e-4
    with predictor  -8.18e-3 -7.46e-3 -5.34e-3 -3.53e-3 -2.12e-3 -1.21e-3 -6.7e-4
    without         -5.11e-2 -3.99e-2 -1.81e-2 -8.24e-3 -3.80e-3 -1.79e-3 -8.7e-4

With the predictor the error is the scheme's own: the lagged ν_eff at the yield surface,
which rises through the boundary layer like √(νt), converges pre-asymptotically (observed
order 0.48, 0.60, 0.74, 0.81, 0.85 over 4e-3 … 1.25e-4, tending to the order 1 of
backward Euler; with the Picard sweeps converged, time.picard_iterations = 30, the error is
2.3e-3, 1.2e-3, 6.2e-4, 3.2e-4 at 4e-3 … 5e-4: order 0.93–0.95, and the predictor no longer
matters).  Without it the layer is held for about one step more: an extra error that
shrinks faster than Δt (by 2.5–2.9 a halving, order 1.3–1.6), so it dominates at coarse
steps like those of the paper's chute runs (2e-3 s on average, dt_max = 0.01 s), which is
where the test looks (Δt = 4e-3, five steps).  The mesh error is negligible: nz = 8 and 16
differ by 3e-6.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_banded

from femchute.run import run_simulation
from femchute.cases import load_case
from femchute.simulation import build
from conftest import layer_case

CASES = Path(__file__).resolve().parents[1] / "cases"

G, H, NU, TAU0, M = 9.81, 0.05, 0.01, 0.04, 100.0
ZETA_DEG = 45.0
FORCE = G * math.sin(math.radians(ZETA_DEG))        # g sin ζ (m/s²)
T_END = 0.02
DT = 4e-3                     # the step of the comparison; 2e-3 and 1e-3 for its error
NZ = 16
#: Roache's factor of safety for a grid-convergence index from three levels with the
#: observed order (Celik et al. 2008, J. Fluids Eng. 130, 078001)
SAFETY = 1.25
#: the error budget (m/s) of ū at T_END with Δt = DT, nz = NZ: the discretisation-error
#: estimate of fixture ``tolerance`` measured once with the predictor, SAFETY · 1.41e-2
#: (time, GCI) + 3e-6 (mesh) + 9e-6 (reference) = 1.76e-2, rounded up.  It is recorded
#: here, and the fixture only checks that the estimate still fits in it, because a
#: self-derived estimate adapts to the scheme it is computed from: the lagged scheme without
#: the predictor is consistent too, and the same study of it (observed order 1.14, time
#: error estimate 3.99e-2, tolerance 4.99e-2) covers its own larger error (3.99e-2).
BUDGET = 1.8e-2
ROUNDOFF = 1e-9               # relative, as in tests/test_layers.py


# ------------------------------------------------------------------ the 1-D reference
def reference_start_up(t_end, n_cells=400, dt=1e-5, tau0=TAU0):
    """Depth-mean velocity (m/s) at t_end of the 1-D start-up problem (module docstring).

    Finite volumes: cell averages u_i at z_i = (i + 1/2) dz, the shear rate at the faces
    from the neighbouring cells ((u_0 − 0)/(dz/2) at the bed, u = 0 there), τ = 0 on the
    top face; second order in dz.  Implicit Euler with Newton on the tridiagonal Jacobian
    (τ is strictly increasing, so each step's system is monotone and Newton from the last
    step converges in a few iterations); first order in dt."""
    dz = H / n_cells
    # d(face shear rate)/d(neighbour value): 2/dz at the bed face, 1/dz inside
    c = np.full(n_cells + 1, 1.0 / dz)
    c[0] = 2.0 / dz
    u = np.zeros(n_cells)
    s = np.zeros(n_cells + 1)
    for _ in range(int(round(t_end / dt))):
        u_old = u.copy()
        for _ in range(50):
            s[0] = u[0] * c[0]
            s[1:n_cells] = np.diff(u) / dz
            s[n_cells] = 0.0
            tau = NU * s + tau0 * -np.expm1(-M * s)
            tau[n_cells] = 0.0                       # traction-free top
            slope = (NU + tau0 * M * np.exp(-M * s)) * c / dz
            slope[n_cells] = 0.0
            residual = (u - u_old) / dt - np.diff(tau) / dz - FORCE
            banded = np.zeros((3, n_cells))
            banded[0, 1:] = -slope[1:n_cells]
            banded[1] = 1.0 / dt + slope[:-1] + slope[1:]
            banded[2, :-1] = -slope[1:n_cells]
            du = solve_banded((1, 1), banded, -residual)
            u += du
            if np.max(np.abs(du)) <= 1e-13 * (1.0 + np.max(np.abs(u))):
                break
        else:
            raise RuntimeError("reference: Newton did not converge")
    return float(u.mean())


# ------------------------------------------------------------------------- femchute
def depth_mean(sim):
    """(1/h)∫u dz at one x (Gauss, exact for the Q2 profile), as tests/test_layers.py."""
    p = sim.diagnostics.profiles(sim.x, np.array([0.0123]), np.array([H]))
    return float(p["u_mean"][0])


def femchute_start_up(dt, nz=NZ, predictor=True):
    """ū (m/s) at T_END of the layer released at rest, run by Simulation.run with
    time.dt_max = dt (the Courant limit cfl·dx/max|u| = 0.9·0.025/0.12 = 0.19 s is far
    above), with the predictor (time.start_from_rest = "newtonian") or without it
    ("rigid": the scheme before the fix)."""
    start = "newtonian" if predictor else "rigid"
    sim = build(layer_case(geometry={"height": H, "inclination_deg": ZETA_DEG},
                           material={"viscosity": NU, "yield_stress": TAU0,
                                     "regularisation": M},
                           initial={"velocity": 0.0}, mesh={"nz": nz},
                           time={"end": T_END, "dt_max": dt, "start_from_rest": start},
                           output={"every": T_END}))
    assert sim.stepper.problem.start_viscosity == (NU if predictor else None)
    run_simulation(sim)
    assert sim.steps == round(T_END / dt) and sim.t == pytest.approx(T_END, abs=1e-12)
    return depth_mean(sim), sim


@pytest.fixture(scope="module")
def reference():
    """ū_ref and a bound on its own error: the differences to half the cells and to twice
    the step (second order in dz, first in dt: the first difference is 3 times the space
    error, the second the time error, of the finer run; measured 1.3e-6 and 7.6e-6)."""
    return reference_with_error(TAU0)


def reference_with_error(tau0):
    """(ū_ref, its error bound) of :func:`reference_start_up` with yield stress tau0."""
    u = reference_start_up(T_END, tau0=tau0)
    err = (abs(u - reference_start_up(T_END, n_cells=200, tau0=tau0))
           + abs(u - reference_start_up(T_END, dt=2e-5, tau0=tau0)))
    print(f"reference (tau0 = {tau0}): u_mean {u:.6f} m/s, its error bound {err:.1e}")
    return u, err


def test_reference_matches_the_newtonian_start_up_series():
    """The reference solver without yield stress against the exact start-up of a Newtonian
    film (eigenfunctions sin(λ_n z), λ_n = (2n+1)π/(2h)):

        ū(t) = g sin ζ h²/(3ν) − Σ_n 2 g sin ζ e^{−ν λ_n² t}/(ν h² λ_n⁴),

    within the reference's own error bound (measured: error 5.1e-6, bound 6.8e-6)."""
    u, err = reference_with_error(0.0)
    lam = (2 * np.arange(100_000) + 1) * math.pi / (2 * H)
    exact = FORCE * H ** 2 / (3 * NU) - np.sum(
        2 * FORCE * np.exp(-NU * lam ** 2 * T_END) / (NU * H ** 2 * lam ** 4))
    print(f"Newtonian: reference {u:.8f}, exact {exact:.8f}, error {u - exact:.1e}")
    assert abs(u - exact) < err


@pytest.fixture(scope="module")
def tolerance(reference):
    """The tolerance on femchute's ū at Δt = DT, from femchute's own discretisation error.

    Time: a three-level study Δt, Δt/2, Δt/4 (nz = 16) gives the observed order
    p = log2((u1 − u2)/(u2 − u3)) and the Richardson estimate of the error of the Δt run,
    |u1 − u2|/(1 − 2^−p) (GCI of the coarse level), times the factor of safety SAFETY = 1.25
    of a study with observed order.  The observed order from these differences is low
    (≈ 0.24) because the convergence is pre-asymptotic (module docstring), which makes the
    estimate conservative: measured 1.41e-2 against the true 7.5e-3.  Space: |u(nz) −
    u(nz/2)| at Δt, which bounds the error of the nz run for any order ≥ 1.  Plus the
    reference's own error bound.  Nothing here depends on the reference value.  The
    estimate must fit in the recorded BUDGET (measured 1.76e-2; the scheme without the
    predictor gives 4.99e-2)."""
    u1, _ = femchute_start_up(DT)
    u2, _ = femchute_start_up(DT / 2)
    u3, _ = femchute_start_up(DT / 4)
    d12, d23 = u1 - u2, u2 - u3
    # monotone convergence (the differences shrink with one sign), where Richardson applies
    assert d12 * d23 > 0 and abs(d23) < abs(d12), (d12, d23)
    order = math.log2(d12 / d23)
    time_error = abs(d12) / (1.0 - 2.0 ** -order)
    space_error = abs(u1 - femchute_start_up(DT, nz=NZ // 2)[0])
    tol = SAFETY * time_error + space_error + reference[1]
    print(f"femchute (with predictor): u_mean {u1:.6f}, {u2:.6f}, {u3:.6f} at dt = "
          f"{DT:g}, {DT / 2:g}, {DT / 4:g}; observed order {order:.2f}; time error "
          f"estimate {time_error:.2e}, space {space_error:.1e}; tolerance {tol:.2e} "
          f"(budget {BUDGET:.2e})")
    assert tol <= BUDGET, "the start-up error estimate grew: re-derive BUDGET"
    return tol, u1


def test_layer_released_at_rest_starts_to_flow_like_the_reference(reference, tolerance):
    """With the predictor, ū at t_end is within the tolerance derived from femchute's own
    Δt and mesh refinement (fixture ``tolerance``, at most BUDGET) of the independent 1-D
    reference (measured: error 7.46e-3, tolerance 1.76e-2)."""
    u_ref, _ = reference
    tol, u_fem = tolerance
    err = abs(u_fem - u_ref)
    print(f"with predictor: error {err:.2e} (tolerance {tol:.2e}, ratio {err / tol:.2f})")
    assert err < tol <= BUDGET


def test_without_the_predictor_the_layer_is_held_back(reference, tolerance):
    """The same run with time.start_from_rest = "rigid" (start_viscosity = None, the
    lagged scheme before the fix): the
    layer starts rigid (ν_eff = ν + τ0 m everywhere at |D| = 0), lags about one step and
    misses the reference by more than twice the budget (measured 3.99e-2 = 2.2 BUDGET,
    2.26 times the tolerance), so the test above discriminates.  (With the predictor off
    throughout, as before the fix, the fixture's estimate, 4.99e-2, exceeds BUDGET too.)
    The first step (Δt = 4e-3) shows the cause: its ū is 2.6 % below the reference's with
    the predictor, 94 % below without it."""
    u_ref, _ = reference
    tol, u_with = tolerance
    u_without, _ = femchute_start_up(DT, predictor=False)
    err = abs(u_without - u_ref)
    print(f"without predictor: u_mean {u_without:.6f}, error {err:.2e} = "
          f"{err / tol:.2f} x tolerance = {err / BUDGET:.2f} x budget")
    assert u_without < u_with < u_ref            # held back, and more so without
    assert err > 2.0 * BUDGET


def test_bingham_still_pool_stays_at_rest_with_the_predictor():
    """cases/release/still-pool.toml (released at rest, hydrostatic, cut cells) with the
    Bingham yield stress τ0 = 0.04 m²/s² and time.start_from_rest = "newtonian" (the
    default of kind = "release", set explicitly): the predictor runs (one solve more than the
    steps) and its Newtonian step of a pool at rest is at rest, so the pool stays at rest
    to round-off for its 100 steps: |u| below ROUNDOFF times the free-fall velocity
    g t_end = 1.96 m/s (measured 2e-16 m/s)."""
    case = load_case(CASES / "release" / "still-pool.toml",
                     ["material.yield_stress=0.04", "time.start_from_rest='newtonian'"])
    sim = build(case)
    assert sim.stepper.problem.start_viscosity == case.material.viscosity
    run_simulation(sim)
    assert sim.steps >= 100
    assert sim.solves == sim.steps + 1                       # the predictor, once
    u_max = np.max(np.abs(sim.x[:sim.disc.n_velocity]))
    print(f"still pool: max |u| = {u_max:.1e} m/s after {sim.steps} steps")
    assert u_max < ROUNDOFF * G * case.time.end
