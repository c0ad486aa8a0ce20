"""Define a new bed law outside femchute, register it, and check a layer on it exactly.

femchute finds bed laws by their ``basal.law`` name in a registry
(``femchute.basal.register_bed_law``).  A law is a subclass of ``femchute.basal.BedLaw``,
whose class attributes declare what the steppers may ask of it (``needs_reactions``,
``uses_gravity``, ``max_iterations``, ...: the defaults are those of a law without an active
set) and whose methods give the Dirichlet dofs of the bed and the friction of the bed
quadrature points (docs/extending.md, "A bed law").

Here: a linear drag bed, w = 0 and a tangential traction −k u_b of the bed on the material
(k in m/s, the coefficient of the term ∫_bed k u_x v_x ds that a law's ``friction()`` gives
as the pair (c_F, k_D) = (0, k)).  On an x-periodic Newtonian layer of depth h on an incline
ζ the steady state balances the weight with the drag, k u_b = g sin ζ h, so

    u(z) = g sin ζ h / k + g sin ζ (h z − z²/2) / ν,   p(z) = g cos ζ (h − z),

a quadratic velocity and a linear pressure, both in the Taylor–Hood Q2–Q1 space: the
discrete steady state is the exact one up to round-off.  Run:

    python examples/custom_bed_law.py
"""
import math

import numpy as np

from femchute.basal import BedLaw, bed_laws, register_bed_law
from femchute.cases import parse_case
from femchute.simulation import build


# 1. The new law.  Its parameter k is a class attribute: the case schema (femchute/cases.py)
#    has no key for it, and a law may only require existing [basal] keys (``required_keys``).
@register_bed_law
class LinearDrag(BedLaw):
    """w = 0 on the bed and the tangential traction −k u_b (example of an outside law)."""

    law = "linear-drag"               # the basal.law value it is registered under
    name = "linear-drag"              # its label in run.log and summary.json
    drag = 0.05                       # k (m/s)
    # declared capabilities, the defaults of BedLaw (no active set, no reactions needed):
    needs_reactions = False
    uses_gravity = False
    max_iterations = 0

    def dirichlet_dofs(self):
        return self.disc.bed_dofs(component=1)          # w = 0; u is free

    def friction(self):
        k = self.drag

        def c_and_drag(xq, ub):                          # (c_F, k_D) at bed points
            return np.zeros(np.shape(xq)), np.full(np.shape(xq), k)
        return c_and_drag


print("registered bed laws:", ", ".join(sorted(bed_laws())))

# 2. A periodic Newtonian layer on the new bed, selected by name.
G, H, NU, ZETA = 9.81, 0.05, 0.01, 10.0
case = parse_case({
    "case": {"name": "linear-drag-layer", "kind": "layer"},
    "geometry": {"length": 0.05, "height": H, "inclination_deg": ZETA},
    "material": {"viscosity": NU, "yield_stress": 0.0, "regularisation": 100.0},
    "basal": {"law": "linear-drag"},
    "initial": {"velocity": 0.0},
    "mesh": {"nx": 2, "nz": 8},
    "time": {"end": 0.01},
    "output": {"every": 0.01},
})

# 3. The steady state (Δt = ∞) against the exact one.
sim = build(case)
sim.steady_state()
zeta = math.radians(ZETA)
z = np.linspace(0.0, H, 201)
pts = np.column_stack([np.full_like(z, 0.0123), z])
u_exact = G * math.sin(zeta) * (H / LinearDrag.drag + (H * z - z ** 2 / 2) / NU)
p_exact = G * math.cos(zeta) * (H - z)
vel = sim.disc.velocity_at(sim.x, pts)
err_u = np.max(np.abs(vel[:, 0] - u_exact)) / u_exact.max()
err_w = np.max(np.abs(vel[:, 1])) / u_exact.max()
err_p = np.max(np.abs(sim.disc.pressure_at(sim.x, pts) - p_exact)) / p_exact.max()
print(f"bed law {sim.bed.name}: u_b = {vel[0, 0]:.12f} m/s "
      f"(exact g sin(zeta) h/k = {u_exact[0]:.12f} m/s)")
print(f"linear-drag layer: relative max error u {err_u:.2e}, w {err_w:.2e}, p {err_p:.2e}")
# round-off: the answer lies in the discrete space, so only the solve's rounding is left
# (~1e-15 times the condition number of a few hundred unknowns); 1e-9 as for custom_pair.py
ok = max(err_u, err_w, err_p) < 1e-9
print("CHECK", "PASSED" if ok else "FAILED")
raise SystemExit(0 if ok else 1)
