"""Rheologies: the effective viscosity ν_eff(|D|, p) of docs/theory-model.md, as a registry.

Stresses and pressures are kinematic (m²/s²), viscosities m²/s, strain rates 1/s, with
|D| = sqrt(2 tr D²) (|du/dz| in simple shear).  ``material.rheology`` names a class registered
with :func:`register_rheology`, built by :func:`make_rheology`; the instance is the
``viscosity_of`` callable of the assembly: ``bingham`` (the default, eq. (4)) is called as
``viscosity_of(|D|)``, ``mu-i`` (eq. (4a)) and ``pressure-yield`` (eq. (4b)) have
``needs_pressure = True`` and are called as ``viscosity_of(|D|, p)``.  :func:`viscosity_at` is
the one place that decides which call a callable gets, so a plain function of |D| (tests,
user code) keeps working everywhere.  See docs/theory-model.md, "Regularised Bingham
viscosity" and "Pressure-dependent rheologies", for the laws and the pressure they see.
"""
from __future__ import annotations

import math

import numpy as np

from .registry import Registry

__all__ = ["strain_rate_norm", "effective_viscosity", "max_effective_viscosity",
           "simple_shear_stress", "simple_shear_rate", "Rheology", "Bingham", "MuI",
           "PressureYield", "register_rheology", "get_rheology", "rheologies",
           "make_rheology", "viscosity_at", "needs_pressure"]

RHEOLOGIES = Registry("material.rheology")
#: class decorator: make a rheology available under ``cls.name`` (a ``material.rheology``)
register_rheology = RHEOLOGIES.register
#: the rheology class registered under a ``material.rheology`` name
get_rheology = RHEOLOGIES.get
#: all registered rheologies, ``material.rheology`` name -> class
rheologies = RHEOLOGIES.all


def strain_rate_norm(dudx, dudz, dwdx, dwdz):
    """|D| = sqrt(2 tr D^2) (1/s) from the velocity gradient components (arrays)."""
    dxz = 0.5 * (dudz + dwdx)
    return np.sqrt(2.0 * (dudx ** 2 + dwdz ** 2 + 2.0 * dxz ** 2))


def effective_viscosity(norm_D, viscosity, yield_stress, regularisation):
    """nu_eff (m^2/s) of eq. (4) at strain-rate norm ``norm_D`` (1/s), finite at |D| = 0.

    (1 - exp(-m s))/s is evaluated as m * expm1(-m s)/(-m s), which is accurate for small
    m s and equals m in the limit.  ``yield_stress`` (m^2/s^2) may be an array of the shape
    of ``norm_D`` (the pressure-dependent yield stresses of eqs. (4a), (4b)).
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


# ------------------------------------------------------------------------- the registry
def needs_pressure(viscosity_of) -> bool:
    """Whether the callable ``viscosity_of`` takes the pressure (``needs_pressure`` set)."""
    return bool(getattr(viscosity_of, "needs_pressure", False))


def viscosity_at(viscosity_of, norm_D, pressure):
    """ν_eff (m²/s) at points with strain-rate norm ``norm_D`` (1/s).

    ``pressure`` is a function of no arguments giving the kinematic pressure (m²/s²) at the
    same points; it is called only when ``viscosity_of`` needs it (:func:`needs_pressure`),
    so a pressure-free rheology costs nothing extra and is called as ``viscosity_of(|D|)``.
    """
    if needs_pressure(viscosity_of):
        return viscosity_of(norm_D, pressure())
    return viscosity_of(norm_D)


class Rheology:
    """Interface: ν_eff(|D|, p) (m²/s) of docs/theory-model.md and its simple-shear stress.

    ``name`` is the ``material.rheology`` value the class is registered under;
    ``required_keys`` the [material] keys (unset by default) it needs; ``needs_pressure``
    whether :meth:`__call__` uses the pressure.  Every shipped rheology has the Newtonian
    floor ν (``material.viscosity``) and the regularisation exponent m
    (``material.regularisation``) of eq. (4).
    """
    name = ""
    required_keys: tuple[str, ...] = ()
    needs_pressure = False

    #: how ν enters ν_eff unless told (``with_floor``, ``material.viscosity_floor``): "added",
    #: ν + τ_y(1 − e^{−m|D|})/|D| (eq. (4)), or "lower-bound", max(ν, τ_y(1 − e^{−m|D|})/|D|)
    default_floor = "added"

    def __init__(self, viscosity: float, regularisation: float):
        self.viscosity = float(viscosity)
        self.regularisation = float(regularisation)
        self.floor = self.default_floor

    @classmethod
    def from_case(cls, material) -> "Rheology":
        """The rheology of the case's [material] table."""
        return cls(material.viscosity, material.regularisation)

    def with_floor(self, floor: str) -> "Rheology":
        """This rheology with ν entering as ``floor`` ("added" or "lower-bound")."""
        if floor not in ("added", "lower-bound"):
            raise ValueError(f"viscosity floor {floor!r}: expected 'added' or 'lower-bound'")
        self.floor = floor
        return self

    def yield_stress(self, norm_D, pressure):
        """τ_y(|D|, p) (m²/s²) that replaces τ0 in eq. (4)."""
        raise NotImplementedError

    def __call__(self, norm_D, pressure=None):
        """ν_eff (m²/s), finite at |D| = 0: ν + τ_y(|D|, p) (1 − exp(−m |D|))/|D| with the
        floor "added", max(ν, τ_y(|D|, p) (1 − exp(−m |D|))/|D|) with "lower-bound"."""
        tau_y = self.yield_stress(norm_D, pressure)
        if self.floor == "lower-bound":
            return np.maximum(self.viscosity,
                              effective_viscosity(norm_D, 0.0, tau_y, self.regularisation))
        return effective_viscosity(norm_D, self.viscosity, tau_y, self.regularisation)

    def shear_stress(self, shear_rate, pressure):
        """τ(s, p) (m²/s²) in simple shear, s = du/dz ≥ 0: ν s + τ_y(s, p)(1 − exp(−m s))
        with the floor "added", max(ν s, τ_y(s, p)(1 − exp(−m s))) with "lower-bound"."""
        s = np.asarray(shear_rate, dtype=float)
        plastic = self.yield_stress(s, pressure) * (-np.expm1(-self.regularisation * s))
        if self.floor == "lower-bound":
            return np.maximum(self.viscosity * s, plastic)
        return self.viscosity * s + plastic

    def shear_rate(self, stress, pressure, tol=1e-15):
        """Invert :meth:`shear_stress` for s ≥ 0 at the given stress and pressure (arrays).

        τ(s, p) is strictly increasing in s (each term is non-decreasing and ν s strictly),
        so bisection on [0, τ/ν] (τ(τ/ν) ≥ τ) converges to the unique root; 200 halvings
        reach the relative tolerance ``tol`` for any representable bracket."""
        tau, p = np.broadcast_arrays(np.asarray(stress, float), np.asarray(pressure, float))
        lo, hi = np.zeros_like(tau), np.maximum(tau, 0.0) / self.viscosity
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            below = self.shear_stress(mid, p) < tau
            lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
            if np.all(hi - lo <= tol * np.maximum(hi, 1e-300)):
                break
        return 0.5 * (lo + hi)


@register_rheology
class Bingham(Rheology):
    """Eq. (4): the regularised Bingham law with the constant yield stress τ0; no pressure.

    :meth:`__call__` is :func:`effective_viscosity` with the case's ν, τ0, m (the same
    arithmetic as before rheologies were registered, so Bingham cases are unchanged)."""
    name = "bingham"
    required_keys = ("yield_stress",)

    def __init__(self, viscosity, yield_stress, regularisation):
        super().__init__(viscosity, regularisation)
        self.tau0 = float(yield_stress)

    @classmethod
    def from_case(cls, material):
        return cls(material.viscosity, material.yield_stress, material.regularisation)

    def yield_stress(self, norm_D, pressure=None):
        """τ0 (m²/s²), whatever |D| and p."""
        return self.tau0

    def __call__(self, norm_D, pressure=None):
        """ν_eff of eq. (4) (m²/s); ``pressure`` is ignored."""
        return effective_viscosity(norm_D, self.viscosity, self.tau0, self.regularisation)


@register_rheology
class MuI(Rheology):
    """Eq. (4a): the μ(I) rheology, regularised as eq. (4) and with the Newtonian floor ν.

    τ_y = μ(I) p⁺ with μ(I) = μs + Δμ/(I0/I + 1) = μs + Δμ d|D|/(I0 sqrt(p⁺) + d|D|),
    I = d |D|/sqrt(p⁺) (dimensionless; d the grain diameter in m, p⁺ = max(p, 0) the
    kinematic pressure clipped at zero).  Where p⁺ = 0 (at and above the free surface, or
    under tension) τ_y = 0 and ν_eff = ν: the floor."""
    name = "mu-i"
    required_keys = ("mu_s", "delta_mu", "i0", "grain_diameter")
    needs_pressure = True
    #: ν is a regularisation of p → 0, not a viscosity of the grains (docs/theory-model.md)
    default_floor = "lower-bound"

    def __init__(self, viscosity, regularisation, mu_s, delta_mu, i0, grain_diameter):
        super().__init__(viscosity, regularisation)
        self.mu_s, self.delta_mu = float(mu_s), float(delta_mu)
        self.i0, self.d = float(i0), float(grain_diameter)

    @classmethod
    def from_case(cls, material):
        m = material
        return cls(m.viscosity, m.regularisation, m.mu_s, m.delta_mu, m.i0, m.grain_diameter)

    def friction(self, inertial_number):
        """μ(I) = μs + Δμ/(I0/I + 1) = μs + Δμ I/(I0 + I) (dimensionless), I ≥ 0."""
        i = np.asarray(inertial_number, dtype=float)
        return self.mu_s + self.delta_mu * i / (self.i0 + i)

    def yield_stress(self, norm_D, pressure):
        """μ(I) p⁺ (m²/s²), from d|D|/(I0 sqrt(p⁺) + d|D|) = I/(I0 + I) (no division by
        p⁺; where p⁺ = |D| = 0, μ = μs and τ_y = 0)."""
        p = np.maximum(np.asarray(pressure, dtype=float), 0.0)
        ds = self.d * np.asarray(norm_D, dtype=float)
        den = self.i0 * np.sqrt(p) + ds
        frac = np.where(den > 0.0, ds / np.where(den > 0.0, den, 1.0), 0.0)
        return (self.mu_s + self.delta_mu * frac) * p

    def inertial_number(self, friction_coefficient):
        """I with μ(I) = the given μ (μs < μ < μs + Δμ): I = I0 (μ − μs)/(μs + Δμ − μ)."""
        mu = float(friction_coefficient)
        if not self.mu_s < mu < self.mu_s + self.delta_mu:
            raise ValueError(f"mu = {mu}: no inertial number outside (mu_s, mu_s + delta_mu)")
        return self.i0 * (mu - self.mu_s) / (self.mu_s + self.delta_mu - mu)


@register_rheology
class PressureYield(Rheology):
    """Eq. (4b): eq. (4) with τ0 replaced by the Coulomb yield stress p⁺ sin φ.

    φ is the internal friction angle, p⁺ = max(p, 0) the kinematic pressure clipped at zero."""
    name = "pressure-yield"
    required_keys = ("internal_friction_angle_deg",)
    needs_pressure = True

    def __init__(self, viscosity, regularisation, internal_friction_angle_deg):
        super().__init__(viscosity, regularisation)
        self.sin_phi = math.sin(math.radians(internal_friction_angle_deg))

    @classmethod
    def from_case(cls, material):
        return cls(material.viscosity, material.regularisation,
                   material.internal_friction_angle_deg)

    def yield_stress(self, norm_D, pressure):
        """p⁺ sin φ (m²/s²), whatever |D|."""
        return np.maximum(np.asarray(pressure, dtype=float), 0.0) * self.sin_phi


def make_rheology(material) -> Rheology:
    """The ``viscosity_of`` callable of the case's [material] table (the class registered
    as ``material.rheology``; a pressure-dependent one with ``material.viscosity_floor``,
    Bingham always with its ν added as in eq. (4))."""
    rheology = RHEOLOGIES.get(material.rheology).from_case(material)
    if rheology.needs_pressure:
        rheology.with_floor(material.viscosity_floor or rheology.default_floor)
    return rheology
