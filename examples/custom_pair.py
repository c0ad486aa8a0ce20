"""Define a new element pair outside femchute, register it, and run a layer case with it.

femchute finds element pairs by name in a registry (``femchute.discretisation.register``).
A pair is a class with the members listed in the docstring of femchute/discretisation.py;
the quickest way to a new one is to subclass an existing pair and change what differs.

Here: Taylor–Hood Q2–Q1 with 5 × 5 Gauss points per cell (``intorder = 8``, scikit-fem's
default) instead of the library's 3 × 3 (``intorder = 4``, already exact for the mass and
stiffness matrices on rectangles).  Everything else — the fast structured assembly, the
point evaluation, the bed terms — is inherited.  Run:

    python examples/custom_pair.py
"""
import math

import numpy as np

from femchute.cases import parse_case
from femchute.discretisation import TaylorHoodQ2Q1, register, schemes
from femchute.simulation import build


# 1. The new pair: a name, the rates it should show in tests/test_manufactured.py, and the
#    one change (more quadrature points).
@register
class TaylorHoodQ2Q1Gauss5(TaylorHoodQ2Q1):
    """Taylor–Hood Q2–Q1 with 5 × 5 Gauss points per cell (example of an outside pair)."""
    name = "q2q1-gauss5"
    expected_rates = {"velocity_L2": 3.0, "velocity_H1": 2.0, "pressure_L2": 2.0}
    intorder = 8


print("registered schemes:", ", ".join(sorted(schemes())))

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
