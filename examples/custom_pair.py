"""Define a new element pair outside femchute, register it, and run a layer case with it.

femchute finds element pairs by name in a registry (``femchute.discretisation.register``).
A pair is a subclass of ``femchute.discretisation.Discretisation``, the abstract base that
lists (with units) every member the time steppers, the bed laws, the free surface, the
diagnostics and the output writers call.  Pairs on femchute's structured grid whose velocity
nodes lie on the Q2 node lattice get almost all of it from
``femchute.discretisation.StructuredLattice``: point location, periodic map, dof sets, velocity
extension, interpolation, output grid, error norms and scikit-fem's generic assembly of the
weak form (docs/theory-fem.md).  ``Q2Lattice`` adds the biquadratic velocity on the quad mesh
and its evaluation at points, so a Q2-velocity pair only has to name its pressure element
and evaluate the pressure.

Here: Taylor–Hood Q2–Q1 once more, written on ``Q2Lattice`` with 5 × 5 Gauss points per cell
(``intorder = 8``, scikit-fem's default) instead of the library's 3 × 3 (``intorder = 4``,
already exact for the mass and stiffness matrices on rectangles), and assembled by the generic
assembly (the library's ``TaylorHoodQ2Q1`` has a faster structured one; subclassing it and
setting ``intorder = 8`` would keep that).  Run:

    python examples/custom_pair.py
"""
import inspect
import math

import numpy as np
from skfem import ElementQuad1

from femchute.cases import parse_case
from femchute.discretisation import Discretisation, Q2Lattice, register, schemes
from femchute.simulation import build


# 1. The new pair: a name, the rates it should show in tests/test_manufactured.py, the
#    quadrature, the pressure element, and the pressure at points (bilinear in each cell of
#    the point, which ``locate`` finds, on the (nx + 1) × (nz + 1) lattice
#    ``pressure_nodes`` of pressure nodes that StructuredLattice builds for a continuous
#    vertex-based pressure).  Every member used is public and documented on the bases.
@register
class Q2Q1Gauss5(Q2Lattice):
    """Taylor–Hood Q2–Q1 with 5 × 5 Gauss points per cell (example of an outside pair)."""

    name = "q2q1-gauss5"
    expected_rates = {"velocity_L2": 3.0, "velocity_H1": 2.0, "pressure_L2": 2.0}
    intorder = 8

    def make_pressure_element(self):
        return ElementQuad1()

    def pressure_at(self, x, points) -> np.ndarray:
        """(n,) kinematic pressure (m²/s²) at points (n, 2) (m), bilinear in each cell."""
        i, j, s, t = self.locate(points)
        p = x[self.n_velocity:][self.pressure_nodes]            # (nx + 1, nz + 1) values
        return ((1 - s) * (1 - t) * p[i, j] + s * (1 - t) * p[i + 1, j]
                + (1 - s) * t * p[i, j + 1] + s * t * p[i + 1, j + 1])


print("registered schemes:", ", ".join(sorted(schemes())))
assert issubclass(Q2Q1Gauss5, Discretisation) and not inspect.isabstract(Q2Q1Gauss5)

# 2. A layer case that selects the pair by name: the Nusselt film on a 10° incline, whose
#    exact solution u = g sin ζ (h z − z²/2)/ν, p = g cos ζ (h − z) lies in the Q2–Q1 space.
G, H, NU, ZETA = 9.81, 0.05, 0.01, 10.0
case = parse_case({
    "case": {"name": "custom-pair-film", "kind": "layer"},
    "geometry": {"length": 0.05, "height": H, "inclination_deg": ZETA},
    "material": {"viscosity": NU, "yield_stress": 0.0, "regularisation": 100.0},
    "basal": {"law": "no-slip"},
    "initial": {"velocity": 0.0},
    "mesh": {"nx": 2, "nz": 8},
    "time": {"end": 0.01},
    "output": {"every": 0.01},
    "discretisation": {"scheme": "q2q1-gauss5"},
})

# 3. Build and solve the steady state; compare with the exact film.
sim = build(case)
sim.steady_state()
z = np.linspace(0.0, H, 201)
pts = np.column_stack([np.full_like(z, 0.0123), z])
zeta = math.radians(ZETA)
u_exact = G * math.sin(zeta) / NU * (H * z - z ** 2 / 2)
p_exact = G * math.cos(zeta) * (H - z)
err_u = np.max(np.abs(sim.disc.velocity_at(sim.x, pts)[:, 0] - u_exact)) / u_exact.max()
err_p = np.max(np.abs(sim.disc.pressure_at(sim.x, pts) - p_exact)) / p_exact.max()
print(f"scheme {sim.disc.name}: intorder {sim.disc.intorder}, {sim.disc.n_dofs} dofs")
print(f"Nusselt film: relative max error u {err_u:.2e}, p {err_p:.2e}")
ok = err_u < 1e-9 and err_p < 1e-9
print("CHECK", "PASSED" if ok else "FAILED")
raise SystemExit(0 if ok else 1)
