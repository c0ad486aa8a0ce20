"""Regularised Bingham rheology, paper eq. (4).

    nu_eff(|D|) = nu + tau0 / |D| * (1 - exp(-m |D|)),   |D| = sqrt(2 tr D^2),

with nu the kinematic viscosity (m^2/s), tau0 the yield stress divided by density (m^2/s^2)
and m the regularisation exponent (s).  As |D| -> 0, nu_eff -> nu + tau0 m (finite).
In simple shear u(z), |D| = |du/dz| and the shear stress is nu s + tau0 (1 - exp(-m s)).
"""
from __future__ import annotations

import numpy as np


def strain_rate_norm(dudx, dudz, dwdx, dwdz):
    """|D| = sqrt(2 tr D^2) (1/s) from the velocity gradient components (arrays)."""
    dxz = 0.5 * (dudz + dwdx)
    return np.sqrt(2.0 * (dudx ** 2 + dwdz ** 2 + 2.0 * dxz ** 2))


def effective_viscosity(norm_D, viscosity, yield_stress, regularisation):
    """nu_eff (m^2/s) of eq. (4) at strain-rate norm ``norm_D`` (1/s), finite at |D| = 0.

    (1 - exp(-m s))/s is evaluated as m * expm1(-m s)/(-m s), which is accurate for small
    m s and equals m in the limit.
    """
    s = np.asarray(norm_D, dtype=float)
    ms = regularisation * s
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(ms > 1e-12, -np.expm1(-ms) / np.where(ms > 1e-12, ms, 1.0), 1.0 - 0.5 * ms)
    return viscosity + yield_stress * regularisation * ratio


def max_effective_viscosity(viscosity, yield_stress, regularisation):
    """sup nu_eff = nu + tau0 m (m^2/s), reached at zero strain rate."""
    return viscosity + yield_stress * regularisation


def simple_shear_stress(shear_rate, viscosity, yield_stress, regularisation):
    """tau(s) = nu s + tau0 (1 - exp(-m s)) (m^2/s^2) in simple shear, s = du/dz >= 0."""
    s = np.asarray(shear_rate, dtype=float)
    return viscosity * s + yield_stress * (-np.expm1(-regularisation * s))


def simple_shear_rate(stress, viscosity, yield_stress, regularisation, tol=1e-14):
    """Invert tau(s) = nu s + tau0 (1 - exp(-m s)) for s >= 0 (vectorised Newton).

    tau is strictly increasing and convex-concave free (tau'' < 0), so Newton from
    s0 = tau/(nu + tau0 m) (a lower bound, since tau' <= nu + tau0 m) increases monotonically
    to the root.
    """
    tau = np.asarray(stress, dtype=float)
    s = tau / max_effective_viscosity(viscosity, yield_stress, regularisation)
    for _ in range(200):
        f = simple_shear_stress(s, viscosity, yield_stress, regularisation) - tau
        df = viscosity + yield_stress * regularisation * np.exp(-regularisation * s)
        step = f / df
        s = s - step
        if np.all(np.abs(step) <= tol * (1.0 + np.abs(s))):
            break
    return s
