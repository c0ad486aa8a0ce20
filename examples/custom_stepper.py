"""Define a new time stepper outside femchute, register it, and check it on two layers.

femchute finds time steppers by their ``time.scheme`` name in a registry
(``femchute.stepper.register_stepper``).  A stepper is a subclass of the abstract base
``femchute.stepper.Stepper``: it is bound to a ``StepProblem`` (the discretisation, the
Dirichlet dofs, the bed law, gravity, ν_eff, the Picard settings, the linear solver),
declares ``name`` and its temporal ``order``, and implements ``step(x_old, dt, region)``;
a stepper with a history returns it from ``state()`` for checkpoints.  The solves of one
implicit step are ``femchute.stepper.step_sweeps``: the step system with the mass term
(u − x_mass)/dt_mass, its Picard and active-set sweeps.  This example uses only that
base-class interface, not the BDF classes (docs/extending.md, "A time stepper").

Here: extrapolated backward Euler, the Richardson extrapolation of backward Euler over one
step and over two half steps,

    u^{n+1} = 2 BE(Δt/2)∘BE(Δt/2)(uⁿ) − BE(Δt)(uⁿ),

second order, L-stable and without a history (its amplification factor for u' = −λu is
R(z) = 2/(1 + z/2)² − 1/(1 + z), z = λΔt, = e^{−z} + O(z³), and R → 0 as z → ∞).  Checks:

1. the free-slip layer (cases/verification/free-slip-layer.toml) accelerates at g sin ζ
   with no shear, u(t) = u₀ + g sin ζ t: linear in t, so any consistent scheme is exact
   and the velocity must agree to round-off (1e-10 relative);
2. the Nusselt film (cases/verification/nusselt-film.toml) from rest with Δt = 0.05 s for
   20 steps.  The error u_s − u is a sum of the film's decay modes sin((2k − 1)πz/2h)
   with coefficients 32 U/((2k − 1)³π³) (U the steady surface speed), and each mode is
   multiplied by R(z_k) per step, z_k = (2k − 1)² ν (π/2h)² Δt.  At the surface, after N
   steps, (U − u(h))/U = (32/π³) R(z_1)^N: mode 2 is below 1e-40 of it (R(z_2) = 0.009);
   the Q2 eigenvalue of mode 1 exceeds ν (π/2h)² by about (k Δz)⁴/720 = 2e-6 (quadratic
   elements, k = π/2h, Δz = h/8), which lowers R(z_1)^N by about N z_1 · 2e-6 = 2e-5; the
   steady film lies in the Q2–Q1 space.  The check is that ratio within 1 %, which tells R
   apart from the exact e^{−z} (ratio 0.81) and from backward Euler (ratio 5.1).  Run:

    python examples/custom_stepper.py
"""
import dataclasses
import math
from pathlib import Path

import numpy as np

from femchute.cases import apply_overrides, load_case
from femchute.cutcell import FluidRegion
from femchute.simulation import build
from femchute.stepper import StepInfo, Stepper, register_stepper, step_sweeps, steppers

CASES = Path(__file__).resolve().parent.parent / "cases" / "verification"


# 1. The new stepper: three backward-Euler solves a step through step_sweeps.
@register_stepper
class ExtrapolatedEuler(Stepper):
    """Richardson-extrapolated backward Euler (example of an outside stepper)."""

    name = "extrapolated-euler"       # the time.scheme value it is registered under
    order = 2                         # what tests/test_time_order.py would check

    def step(self, x_old, dt, region, *, picard_iterations=None, picard_tolerance=None):
        problem = self.problem
        if picard_iterations is not None:
            problem = dataclasses.replace(problem, picard_iterations=picard_iterations)
        if picard_tolerance is not None:
            problem = dataclasses.replace(problem, picard_tolerance=picard_tolerance)
        region = FluidRegion.of(region)
        info = StepInfo()

        def euler(x, h):              # one backward-Euler step of length h from x
            problem.bed.start_region(region)
            problem.bed.start_step(x, h)
            x_new, part = step_sweeps(problem, region, x, x, h, problem.bed.friction)
            info.solves += part.solves
            for key in info.timings:
                info.timings[key] += part.timings[key]
            info.active_dofs, info.active = part.active_dofs, part.active
            info.picard_change = part.picard_change
            return x_new

        if not math.isfinite(dt):      # the steady problem: one solve, as backward Euler
            return euler(x_old, dt), info
        # the bed law's state (stick/slip, for laws that have one) as the step found it, so
        # that the half steps start from it too; they leave the law as the step leaves it
        bed_state = problem.bed.state()
        whole = euler(x_old, dt)
        problem.bed.load_state(bed_state)
        halves = euler(euler(x_old, dt / 2), dt / 2)
        return 2.0 * halves - whole, info
    # no history: reset(), state() and load_state() of the base class are right as they are


print("registered time steppers:", ", ".join(sorted(steppers())))


def simulation(name, scheme, *overrides):
    case = apply_overrides(load_case(CASES / name), [f"time.scheme={scheme}", *overrides])
    return build(case)


# 2. Free-slip layer: uniform acceleration, exact for a consistent scheme.
sim = simulation("free-slip-layer.toml", "extrapolated-euler")
g = sim.case.geometry
accel = g.gravity * math.sin(math.radians(g.inclination_deg))
u0, dt, n = sim.case.initial.velocity, 0.005, 20
for _ in range(n):
    sim.advance(dt)
z = np.linspace(0.0, g.height, 101)
pts = np.column_stack([np.full_like(z, 0.0123), z])
u = sim.disc.velocity_at(sim.x, pts)[:, 0]
exact = u0 + accel * n * dt
err_slip = np.max(np.abs(u - exact)) / exact
print(f"free-slip layer after {n} steps: u = {u.mean():.12f} m/s, exact {exact:.12f} m/s, "
      f"relative max error {err_slip:.2e}")

# 3. Nusselt film from rest: the slowest mode decays by R(z_1) per step.
N, DT = 20, 0.05


def surface_deficit(scheme):
    sim = simulation("nusselt-film.toml", scheme)
    for _ in range(N):
        sim.advance(DT)
    c = sim.case
    h, nu = c.geometry.height, c.material.viscosity
    U = c.geometry.gravity * math.sin(math.radians(c.geometry.inclination_deg)) * h * h / (2 * nu)
    u_surf = sim.disc.velocity_at(sim.x, np.array([[0.0123, h]]))[0, 0]
    z1 = nu * (math.pi / (2 * h)) ** 2 * DT
    return (U - u_surf) / U, z1


deficit, z1 = surface_deficit("extrapolated-euler")
R = 2 / (1 + z1 / 2) ** 2 - 1 / (1 + z1)
predicted = 32 / math.pi ** 3 * R ** N
ratio = deficit / predicted
be_ratio = surface_deficit("backward-euler")[0] / predicted
print(f"Nusselt film, {N} steps of {DT} s (z_1 = {z1:.4f}): surface deficit {deficit:.6e}, "
      f"(32/pi^3) R(z_1)^N = {predicted:.6e}, ratio {ratio:.5f}; "
      f"exact-in-time would give {(math.exp(-z1) / R) ** N:.3f}, backward Euler gives "
      f"{be_ratio:.3f}")
ok = err_slip < 1e-10 and abs(ratio - 1.0) < 0.01
print("CHECK", "PASSED" if ok else "FAILED")
raise SystemExit(0 if ok else 1)
