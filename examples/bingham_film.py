"""Steady regularised Bingham film on a no-slip bed: FEM against the exact profile.

The shipped case ``cases/verification/bingham-film.toml`` (h = 5 cm, zeta = 45 deg,
nu = 0.01 m^2/s, tau0/rho = 0.04 m^2/s^2, m = 100 s).  In a steady film the shear stress is
fixed by the weight above, tau(z) = g sin(zeta) (h - z), and the rheology (4) in simple shear,
tau = nu s + tau0 (1 - exp(-m s)), gives the shear rate s(z) pointwise; the exact velocity is
u(z) = int_0^z s dz'.  Near the surface tau < tau0: the almost rigid plug of the Bingham
material, which the regularisation turns into a region of very small shear rate.

The FEM solves the steady problem directly (Picard iteration on nu_eff,
``Simulation.steady_state``) for two meshes.  The shear rate drops sharply at the yield
surface (a near-kink in u), so the error sits there, is carried as a constant offset into the
plug, and falls more slowly than the smooth-solution rate of Q2.  Figure: u(z), exact and FEM,
and the pointwise error.
Run: ``python examples/bingham_film.py`` (figure in $FEMCHUTE_EXAMPLES_OUT or
<tmp>/femchute-examples).
"""
import math
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from femchute.cases import load_case  # noqa: E402
from femchute.rheology import simple_shear_rate  # noqa: E402
from femchute.simulation import build  # noqa: E402

OUT = Path(os.environ.get("FEMCHUTE_EXAMPLES_OUT",
                          Path(tempfile.gettempdir()) / "femchute-examples"))
CASE = Path(__file__).resolve().parent.parent / "cases" / "verification" / "bingham-film.toml"


def exact_profile(case, z):
    """u(z) = int_0^z s(tau(z')) dz' (composite Gauss-Legendre, 8 points per sub-interval)."""
    g, m = case.geometry, case.material
    h, gs = g.height, g.gravity * math.sin(math.radians(g.inclination_deg))
    gp, gw = np.polynomial.legendre.leggauss(8)
    edges = np.linspace(0.0, h, 2001)
    a, b = edges[:-1, None], edges[1:, None]
    zq = 0.5 * (a + b) + 0.5 * (b - a) * gp
    s = simple_shear_rate(gs * (h - zq), m.viscosity, m.yield_stress, m.regularisation)
    pieces = np.concatenate([[0.0], np.cumsum((0.5 * (b - a) * gw * s).sum(axis=1))])
    return np.interp(z, edges, pieces)


def main():
    base = load_case(CASE)
    h = base.geometry.height
    z = np.linspace(0.0, h, 401)
    u_exact = exact_profile(base, z)
    gs = base.geometry.gravity * math.sin(math.radians(base.geometry.inclination_deg))
    z_yield = h - base.material.yield_stress / gs
    fig, (ax, ax_err) = plt.subplots(1, 2, figsize=(8.4, 4.2), sharey=True)
    ax.plot(u_exact, z * 100, "k-", lw=2, label="exact")
    for nz, style in ((8, "--"), (16, ":")):
        sim = build(base.replace(**{"mesh.nz": nz}))
        # Picard converges slowly in the plug (nu_eff is nearly nu + tau0 m there): a loose
        # tolerance such as 1e-10 leaves a plug shear ~1e-4 of u too small; 1e-13 resolves it
        iterations = sim.steady_state(max_iterations=3000, tolerance=1e-13)
        pts = np.column_stack([np.full_like(z, 0.5 * base.geometry.length), z])
        u = sim.disc.velocity_at(sim.x, pts)[:, 0]
        err = np.max(np.abs(u - u_exact)) / np.max(u_exact)
        print(f"nz = {nz:3d}: {iterations} Picard iterations, max relative error {err:.2e}")
        ax.plot(u, z * 100, style, lw=1.5, label=f"FEM Q2–Q1, nz = {nz}")
        ax_err.plot(u - u_exact, z * 100, style, label=f"nz = {nz}")
    for a in (ax, ax_err):
        a.axhline(z_yield * 100, color="grey", lw=0.8)
    ax.text(0.02 * u_exact.max(), z_yield * 100 + 0.1, "yield surface τ = τ0", fontsize=8)
    ax.set_xlabel("u (m/s)")
    ax.set_ylabel("z (cm)")
    ax.set_title("steady Bingham film")
    ax.legend(fontsize=8)
    ax_err.set_xlabel("u_FEM − u_exact (m/s)")
    ax_err.legend(fontsize=8)
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "bingham_film.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
