"""Released material (kind = "release") against exact and asymptotic answers, one ingredient
each (docs/theory-release.md, where every number and tolerance below is derived):

1. a Newtonian viscous gravity current on a no-slip bed (Huppert 1982): viscosity, the no-slip
   bed and the marker surface, against the lubrication similarity solution
   x_N = 1.4112 (g A³ t / 3ν)^(1/5) (cases/verification/gravity-current.toml);
2. a Bingham slump to rest: the yield stress against the plastic limit of the deposit,
   h² = 2 (τ0/g)(x_f − x) with its first correction h² − π(τ0/g)h = 2 (τ0/g)(x_f − x)
   (cases/verification/bingham-slump.toml);
3. a low-viscosity dam break on a free-slip bed: inertia and pressure, against the exact
   initial (potential-flow) acceleration of the column and Ritter's shallow-water front
   2 √(g h0) t (cases/verification/dam-break.toml).

The tolerances are budgets of the stated modelling and discretisation errors and are not to
be widened to make a check pass: a failure is a finding (the closing report of the work that
added this file lists the measured numbers).  Each run is a module fixture, so a test file
run costs one run per check (about 20–40 s each on this 2-core machine).
"""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.run import run_simulation, simulation_loop
from femchute.cases import load_case
from femchute.rundir import read_run
from femchute.simulation import build

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases" / "verification"
G = 9.81


def _run(name, out, *overrides):
    """Build and run a verification case into ``out`` as the other release tests do; the
    simulation (its final state) and the run directory read back."""
    sim = build(load_case(CASES / f"{name}.toml", list(overrides)))
    run_simulation(sim, out)
    return sim, read_run(out)


def _at(profiles, t):
    sel = np.isclose(profiles["t"], t, rtol=0, atol=1e-9)
    assert sel.any(), f"no profiles at t = {t}"
    return profiles["x"][sel], profiles["h"][sel]


# =============================================================== 1. viscous gravity current
AREA = 0.05 * 0.05                      # released area per unit width (m²)
NU = 0.01                                # kinematic viscosity (m²/s)
#: η_N of the planar similarity solution, ((10/3)^(1/3) / I)^(3/5), I = ∫0^1 (1 − s²)^(1/3) ds
ETA_N = 1.4112447737714358
LATE = (2.0, 4.0, 6.0, 8.0)              # output times at which the current is compared
#: |x_moment / x_N − 1| for t ≥ 2 s: the memory of the initial column (virtual time origin
#: |t0| ≤ 0.1 s, so |t0|/5t ≤ 1 %), the Stokes (non-lubrication) correction of the spreading
#: rate (≤ 0.8 % in x, computed on the similarity surface) and the time step (0.1 %)
TOL_EXTENT = 0.02
#: |p − 1/5| for the fitted exponent over 2 ≤ t ≤ 8 s: ±0.0056 from |t0| ≤ 0.1 s, +0.0032 from
#: the decay of the Stokes correction
TOL_EXPONENT = 0.009


def huppert_front(t, nu=NU, area=AREA, g=G):
    """x_N(t) = η_N (g A³ t / 3ν)^(1/5) (m)."""
    return ETA_N * (g * area ** 3 * t / (3 * nu)) ** 0.2


def nose_length(t, nu=NU):
    """ℓ = √(9 ν U / g), U = dx_N/dt: where the similarity profile's slope reaches 1/3 and
    lubrication fails at the front (m)."""
    return math.sqrt(9 * nu * (0.2 * huppert_front(t) / t) / G)


def moment_extent(x, h):
    """√(11/3 ⟨x²⟩), ⟨x²⟩ = Σ x² h / Σ h over the columns: x_N for the similarity profile."""
    return math.sqrt(11 / 3 * np.sum(x * x * h) / np.sum(h))


@pytest.fixture(scope="module")
def gravity_current(tmp_path_factory):
    return _run("gravity-current", tmp_path_factory.mktemp("gravity-current") / "run")


def test_similarity_constants():
    """η_N = 1.4112 and ⟨x²⟩ = (3/11) x_N² from the profile h ∝ (1 − (x/x_N)²)^(1/3)."""
    from scipy.integrate import quad
    from scipy.special import gamma
    integral = math.sqrt(math.pi) * gamma(4 / 3) / (2 * gamma(11 / 6))
    assert integral == pytest.approx(quad(lambda s: (1 - s * s) ** (1 / 3), 0, 1)[0],
                                     rel=1e-10)
    assert ETA_N == pytest.approx(((10 / 3) ** (1 / 3) / integral) ** 0.6, rel=1e-14)
    m2 = quad(lambda s: s * s * (1 - s * s) ** (1 / 3), 0, 1)[0] / integral
    assert m2 == pytest.approx(3 / 11, rel=1e-10)
    case = load_case(CASES / "gravity-current.toml")
    assert case.material.rheology == "bingham" and case.material.yield_stress == 0.0


def test_gravity_current_spreads_as_the_similarity_solution(gravity_current):
    """The extent from the second moment of h (profiles.csv), √(11⟨x²⟩/3), follows x_N(t)
    within TOL_EXTENT at t = 2, 4, 6, 8 s; the area is kept exactly."""
    sim, run = gravity_current
    assert run.summary["mass_balance"]["error"] == 0.0
    ratios = {t: moment_extent(*_at(run.profiles, t)) / huppert_front(t) for t in LATE}
    bad = {t: round(r - 1, 4) for t, r in ratios.items() if abs(r - 1) > TOL_EXTENT}
    assert not bad, f"x_moment/x_N - 1 beyond ±{TOL_EXTENT}: {bad}"


def test_gravity_current_spreads_as_t_to_the_one_fifth(gravity_current):
    """d ln x / d ln t of the moment extent, least squares over 2 ≤ t ≤ 8 s, is 1/5 within
    TOL_EXPONENT (measured 0.2087 on 60 × 12, 0.2081 on 120 × 24: inside the bound by a
    hair; the no-slip front lags early, −1.8 % at 2 s and −0.5 % at 8 s, on both meshes:
    docs/theory-release.md)."""
    _, run = gravity_current
    ts = np.arange(2.0, 8.0 + 1e-9, 0.5)
    xs = [moment_extent(*_at(run.profiles, t)) for t in ts]
    p = np.polyfit(np.log(ts), np.log(xs), 1)[0]
    assert abs(p - 0.2) <= TOL_EXPONENT, f"exponent {p:.4f}"


def test_gravity_current_front_marker_is_near_the_similarity_front(gravity_current):
    """The outermost marker (timeseries.csv x_front) is within TOL_EXTENT x_N plus the nose
    length ℓ(t) (the 2-D nose, where lubrication fails, is not the similarity front) plus a
    marker spacing Δx/k of x_N(t)."""
    sim, run = gravity_current
    ts = run.timeseries
    spacing = sim.grid.dx / sim.case.mesh.markers_per_cell
    for t in LATE:
        front, xn = np.interp(t, ts["t"], ts["x_front"]), huppert_front(t)
        tol = TOL_EXTENT * xn + nose_length(t) + spacing
        assert abs(front - xn) <= tol, (t, front, xn, tol)


def test_gravity_current_markers_stay_uniform_through_the_depth(gravity_current):
    """Markers are material points of an incompressible flow seeded uniformly with equal
    areas, so they stand for the material uniformly: over the bulk (x < 0.6 x_front) at the
    end the mean of z/η (η the height function the solver uses) is 1/2 within 0.01 and the
    bottom quarter of the depth holds 25 % of the markers' area within 1.5 % (slot-weighted,
    femchute.surface_quality.depth_distribution).  The redistribution stacks every bin
    exactly (0.500, 25 %) every 10 moves; what is left is the shear of the ≤ 10 moves since
    the last one and the kernel's smoothing of η (measured 0.4987, 25.1 %).  Without it the
    no-slip bed's marker-free layer put the mean at 0.60."""
    from femchute.surface_quality import depth_distribution
    sim, _ = gravity_current
    pos = sim.markers.positions
    d = depth_distribution(pos, sim.grid, sim.column_depth(), x_max=0.6 * pos[:, 0].max(),
                           spacing_z=sim.markers.spacing[1])
    assert abs(d["mean_z_over_eta"] - 0.5) <= 0.01, d
    assert abs(d["bottom_quarter"] - 0.25) <= 0.015, d


# ===================================================================== 2. Bingham slump
TAU0 = 0.024525                          # yield stress / density (m²/s²)
B_SLUMP = TAU0 / G                       # τ0/(ρ g) = 2.5 mm
NU_SLUMP = 0.003


def shallow_bingham_slump(t_end, nu=NU_SLUMP, b=B_SLUMP, depth=0.05, width=0.05,
                          length=0.25, n=250):
    """The shallow (lubrication) ideal-Bingham slump of the same column from rest to t_end:
    h_t + q_x = 0, q = −sign(h_x) g|h_x| Y²(3h − Y)/(6ν), Y = max(h − b/|h_x|, 0), explicit
    finite volumes (Δx = 1 mm, Δt = 0.4 Δx²/max D).  Its deposit's distance from the arrested
    state is δ(t) of docs/theory-release.md (1/t, Matson & Hogg 2007)."""
    dx = length / n
    x = (np.arange(n) + 0.5) * dx
    h = np.where(x < width, depth, 0.0)
    t = 0.0
    while t < t_end - 1e-12:
        hf, hx = 0.5 * (h[1:] + h[:-1]), np.diff(h) / dx
        s = np.abs(hx) + 1e-30
        y = np.maximum(hf - b / s, 0.0)
        diff = G * y * y * (3 * hf - y) / (6 * nu)
        flux = -np.sign(hx) * s * diff
        dt = min(0.4 * dx * dx / (diff.max() + 1e-12), t_end - t)
        dh = np.zeros_like(h)
        dh[:-1] -= flux / dx
        dh[1:] += flux / dx
        h = np.maximum(h + dt * dh, 0.0)
        t += dt
    return x, h


def deposit_fit(x, h, x_front, dx, b=B_SLUMP):
    """Over the thin part 0.25 x_front < x < x_front − 2Δx: c1 = −(d h²/dx)/2b (shallow
    limit: 1) and c2 = −(d(h² − π b h)/dx)/2b (with the longitudinal-stress correction: 1), by
    least squares, with the standard error of c2; and the mean depth of the window."""
    win = (h > 0) & (x > 0.25 * x_front) & (x < x_front - 2 * dx)
    xw, hw = x[win], h[win]
    c1 = -np.polyfit(xw, hw ** 2, 1)[0] / (2 * b)
    (slope, _), cov = np.polyfit(xw, hw ** 2 - math.pi * b * hw, 1, cov=True)
    return dict(c1=c1, c2=-slope / (2 * b), c2_err=math.sqrt(cov[0, 0]) / (2 * b),
                h_mean=float(hw.mean()), window=(float(xw[0]), float(xw[-1])),
                correction=float(np.mean(1 / (1 - math.pi * b / (2 * hw)))))


@pytest.fixture(scope="module")
def slump(tmp_path_factory):
    return _run("bingham-slump", tmp_path_factory.mktemp("bingham-slump") / "run")


def test_bingham_slump_comes_to_rest_in_the_plastic_limit_shape(slump):
    """The deposit at the stop time t_s (kinetic energy below 1e-5 of its peak for an output
    interval), over its thin part: c2 (the h² − πBh fit) = 1 + δ(t_s) and c1 (the plain h²
    fit) = (1 + δ) ⟨1/(1 − πB/2h)⟩, both within 2ε² + εδ + 0.03 + 2σ, ε = B/h̄ (the neglected
    O(ε²) terms, the O(ε) error of the shallow δ, the cell size, the fit's standard error σ);
    δ(t_s) is the shallow slump's remaining distance from arrest at the same time."""
    sim, run = slump
    summary = run.summary
    assert summary["details"]["stopped_by"] == "kinetic_energy"
    assert summary["mass_balance"]["error"] == 0.0 and summary["mass_balance"]["outflow"] == 0.0
    t_stop = summary["t_end"]
    x, h = _at(run.profiles, np.unique(run.profiles["t"])[-1])
    dx = x[1] - x[0]
    fem = deposit_fit(x, h, run.timeseries["x_front"][-1], dx)
    xs, hs = shallow_bingham_slump(t_stop)
    delta = deposit_fit(xs, hs, xs[hs > 1e-4].max(), dx)["c1"] - 1
    eps = B_SLUMP / fem["h_mean"]
    tol = 2 * eps ** 2 + eps * delta + 0.03 + 2 * fem["c2_err"]
    info = dict(t_stop=t_stop, delta=round(delta, 4), eps=round(eps, 4), tol=round(tol, 4),
                **{k: (round(v, 4) if isinstance(v, float) else v) for k, v in fem.items()})
    assert abs(fem["c2"] - (1 + delta)) <= tol, info
    assert abs(fem["c1"] - (1 + delta) * fem["correction"]) <= tol * fem["correction"], info


# ========================================================================= 3. dam break
H0 = 0.05                                # column height = width a (m)
C0 = math.sqrt(G * H0)
T_SCALE = math.sqrt(H0 / G)


def initial_mean_acceleration(width, depth, g=G, terms=200):
    """The mean acceleration (a_x, a_z) over a column 0 < x < width, 0 < z < depth released
    at rest against a wall at x = 0 on a free-slip bed, from the potential-flow pressure at
    t = 0+ (docs/theory-release.md): ā_x = [g d²/2 − (2g/d) Σ (−1)ⁿ/(kₙ³ cosh kₙa)]/(a d),
    ā_z = −(2g/d) Σ tanh(kₙa)/kₙ³/(a d), kₙ = (n + ½)π/d."""
    n = np.arange(terms)
    k = (n + 0.5) * math.pi / depth
    force_x = g * depth ** 2 / 2 - 2 * g / depth * np.sum(
        (-1.0) ** n / (k ** 3 * np.cosh(np.minimum(k * width, 700.0))))
    force_z = -2 * g / depth * np.sum(np.tanh(k * width) / k ** 3)
    return force_x / (width * depth), force_z / (width * depth)


def test_dam_break_initial_acceleration_converges_to_the_potential_flow():
    """The first step from rest (Δt = 1e-4 s, νΔt/Δx² < 0.01, so u¹/Δt is the inviscid
    acceleration) on Δx = h0/10, h0/20, h0/40: the markers' mean acceleration converges to
    (0.29469 g, −0.49999919 g) with an observed order in [0.5, 2] (first order from the
    face, which the height function spreads over about 1.5Δx, less a logarithm from the
    toe's log-singular acceleration), and the exact value lies within the finest mesh's grid
    convergence index (Roache: Fs = 1.25)."""
    exact = initial_mean_acceleration(H0, H0)
    assert exact[0] / G == pytest.approx(0.2946854, abs=1e-7)
    assert exact[1] / G == pytest.approx(-0.4999992, abs=1e-7)
    dt, values = 1e-4, []
    for per_depth in (10, 20, 40):
        dx = H0 / per_depth
        sim = build(load_case(CASES / "dam-break.toml", [
            "geometry.length=0.1", f"mesh.nx={round(0.1 / dx)}", f"mesh.nz={round(0.06 / dx)}",
            f"time.end={dt}", f"time.dt_max={dt}"]))
        loop = simulation_loop(sim)
        start = sim.markers.positions.copy()
        loop.time_step(dt)
        values.append(sim.disc.velocity_at(sim.x, start).mean(axis=0) / dt)
    values = np.array(values)
    for comp in (0, 1):
        f3, f2, f1 = values[:, comp]                       # coarse, medium, fine
        errors = np.abs(values[:, comp] - exact[comp])
        assert errors[0] > errors[1] > errors[2], (comp, values[:, comp], exact[comp])
        order = math.log(abs(f3 - f2) / abs(f2 - f1), 2)
        assert 0.5 <= order <= 2.0, (comp, order)
        gci = 1.25 * abs(f2 - f1) / (2 ** order - 1)
        assert abs(f1 - exact[comp]) <= gci, (comp, f1, exact[comp], gci)


@pytest.fixture(scope="module")
def dam_break(tmp_path_factory):
    return _run("dam-break", tmp_path_factory.mktemp("dam-break") / "run")


def test_dam_break_front_stays_behind_ritter_and_approaches_its_speed(dam_break):
    """Every step: the outermost marker is behind Ritter's front a + 2√(g h0) t (the
    shallow-water limit, in which no signal is faster than 2√(g h0); the full flow starts
    from rest).  Over 2 ≤ t√(g/h0) ≤ 3 the front moves at 1.5 √(g h0) or faster (the floor
    1.5 is this check's, not a published value: docs/theory-release.md)."""
    sim, run = dam_break
    ts = run.timeseries
    t, front = ts["t"], ts["x_front"]
    ritter = H0 + 2 * C0 * t
    assert np.all(front <= ritter), float(np.max(front - ritter))
    late = (t >= 2 * T_SCALE - 1e-9) & (t <= 3 * T_SCALE + 1e-9)
    speed = np.polyfit(t[late], front[late], 1)[0] / C0
    assert speed >= 1.5, speed


def test_dam_break_does_not_gain_energy(dam_break):
    """Kinetic plus potential energy of the markers at the end (the last velocity at their
    final places) is at most the initial potential energy ρ g A h0/2: viscous and
    backward-Euler dissipation only remove energy."""
    sim, run = dam_break
    rho = sim.case.material.density
    area = sim.markers.area
    pe0 = rho * G * H0 * H0 * H0 / 2
    pos = sim.markers.positions
    pe = rho * G * area * float(pos[:, 1].sum())
    ke = 0.5 * rho * area * float(np.sum(sim.disc.velocity_at(sim.x, pos) ** 2))
    assert ke + pe <= pe0, (ke, pe, pe0)
