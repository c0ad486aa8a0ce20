"""Define a new rheology outside femchute, register it, and check a film against its exact one.

femchute finds rheologies by their ``material.rheology`` name in a registry
(``femchute.rheology.register_rheology``).  A rheology is a subclass of
``femchute.rheology.Rheology``: an instance is the callable ν_eff(|D|) (m²/s) that the
assembly evaluates at the quadrature points, ``needs_pressure`` declares whether it takes the
pressure as well, and ``viscosity`` is the Newtonian value a start from rest linearises with
(docs/extending.md, "A rheology").

Here: a power-law (dilatant, n = 2) fluid with a Newtonian floor,

    ν_eff = ν + K |D|^(n−1),   shear stress τ(s) = ν s + K s^n in simple shear s = du/dz,

ν from ``material.viscosity``.  In a steady x-periodic film of depth h on an incline ζ on a
no-slip bed the stress is statically determined, τ(z) = G (h − z) with G = g sin ζ, so
s(z) solves ν s + K s² = G (h − z) and, with q(z) = ν² + 4 K G (h − z),

    u(z) = −ν z/(2K) + (q(0)^(3/2) − q(z)^(3/2)) / (12 K² G).

That is not a polynomial, so the Q2 velocity meets it at the interpolation order: the
maximum error falls as Δz³ (docs/theory-fem.md).  The check: the pair rates of the maximum
error over nz = 8, 16, 32 cells lie within 3 ± 0.5 (half an order either side, so that order
2 or 4 fails), and the film differs from the Newtonian one of the same ν by far more than
the error (the rheology is the one in effect).  Run:

    python examples/custom_rheology.py
"""
import math

import numpy as np

from femchute.cases import parse_case
from femchute.rheology import Rheology, register_rheology, rheologies
from femchute.simulation import build


# 1. The new rheology.  K and n are class attributes: the case schema (femchute/cases.py)
#    has no keys for them, and a rheology may only require existing [material] keys.
@register_rheology
class PowerLaw(Rheology):
    """ν_eff = ν + K |D|^(n − 1) (example of an outside rheology)."""

    name = "power-law"                # the material.rheology value it is registered under
    needs_pressure = False            # called as viscosity_of(|D|)
    consistency = 1e-3                # K (m² s^(n−2)); K s^n is a kinematic stress
    exponent = 2.0                    # n

    def __call__(self, norm_D, pressure=None):
        s = np.asarray(norm_D, dtype=float)
        return self.viscosity + self.consistency * s ** (self.exponent - 1.0)

    def shear_stress(self, shear_rate, pressure=None):
        s = np.asarray(shear_rate, dtype=float)
        return self.viscosity * s + self.consistency * s ** self.exponent


print("registered rheologies:", ", ".join(sorted(rheologies())))

G0, H, NU, ZETA = 9.81, 0.05, 0.01, 10.0
G = G0 * math.sin(math.radians(ZETA))
K = PowerLaw.consistency


def exact(z):
    q = NU ** 2 + 4 * K * G * (H - z)
    return -NU * z / (2 * K) + ((NU ** 2 + 4 * K * G * H) ** 1.5 - q ** 1.5) / (12 * K ** 2 * G)


def film(nz):
    """The steady film on nz cells through the depth (Picard on ν_eff from rest)."""
    case = parse_case({
        "case": {"name": "power-law-film", "kind": "layer"},
        "geometry": {"length": 0.05, "height": H, "inclination_deg": ZETA},
        "material": {"rheology": "power-law", "viscosity": NU, "regularisation": 100.0},
        "basal": {"law": "no-slip"},
        "initial": {"velocity": 0.0},
        "mesh": {"nx": 2, "nz": nz},
        "time": {"end": 0.01},
        "output": {"every": 0.01},
    })
    sim = build(case)
    iterations = sim.steady_state()
    return sim, iterations


z = np.linspace(0.0, H, 401)
pts = np.column_stack([np.full_like(z, 0.0123), z])
u_ref = exact(z)
errors = []
for nz in (8, 16, 32):
    sim, iterations = film(nz)
    u = sim.disc.velocity_at(sim.x, pts)[:, 0]
    errors.append(np.max(np.abs(u - u_ref)) / u_ref.max())
    print(f"nz = {nz:2d}: u_surf {u[-1]:.6f} m/s (exact {u_ref[-1]:.6f}), relative max error "
          f"{errors[-1]:.3e}, {iterations} Picard solves")
rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
newtonian = G * (H * z - z ** 2 / 2) / NU
difference = np.max(np.abs(newtonian - u_ref)) / u_ref.max()
print(f"pair rates {np.round(rates, 3)} (expected 3); the Newtonian film differs by "
      f"{difference:.2f} of u_surf")
ok = bool(np.all(np.abs(rates - 3.0) < 0.5) and difference > 100 * errors[0])
print("CHECK", "PASSED" if ok else "FAILED")
raise SystemExit(0 if ok else 1)
