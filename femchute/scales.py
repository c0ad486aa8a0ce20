"""The seed paper's scales (29) and its generalised Froude number (30), in one place.

docs/theory-model.md ("The paper's chute", "Derived quantities"): the scales are the chute
length L, the time T = sqrt(L/g), the velocity U = L/T = sqrt(g L), the depth
H = h_in = 0.15 m (the paper's inflow height, used for every run whatever its own inflow) and
the kinematic pressure P = g H (= p/(rho g H) dimensional); the paper's variables are
x̂ = x/L, ẑ = z/H, t̂ = t/T, û = u/U, p̂ = p/P and γ̄ H/U.  The generalised Froude number is

    Fr = sqrt((u² + w²) / (g [(L − x) sin ζ + z cos ζ] + p))                     (30)

with the kinematic pressure p.  Every module that scales or writes these quantities (the
summary's ``t_end_hat``, the progress bar, the figures, the sweep tables, stations.csv of both
solvers) takes them from here, so the arithmetic (and so the numbers, to the last bit) is the
same everywhere.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["H_REF", "Scales", "time_scale", "velocity_scale", "froude_number"]

#: the paper's depth scale H (inflow height of Sec. 4.1), m
H_REF = 0.15


def time_scale(length: float, gravity: float) -> float:
    """T = sqrt(L/g) (s)."""
    return math.sqrt(length / gravity)


def case_time_scale(case) -> tuple[float, str]:
    """The case's own time scale (s) and the name of t over it: a released column, layer or
    pool falls over √(H0/g), H0 its initial depth (``initial.depth``; t* = t√(g/H0), the
    collapse literature's scale); a chute runs over the paper's T = √(L/g) (t̂ = t/T)."""
    g = case.geometry.gravity
    if case.kind == "release" and getattr(case, "initial", None) is not None \
            and case.initial.depth:
        return math.sqrt(case.initial.depth / g), "t*"
    return time_scale(case.geometry.length, g), "t/T"


def velocity_scale(length: float, gravity: float) -> float:
    """U = sqrt(g L) (m/s), computed as such (not as L/T, which differs in the last bit)."""
    return math.sqrt(gravity * length)


@dataclass(frozen=True)
class Scales:
    """The scales (29) of a chute of length ``length`` (m) under ``gravity`` (m/s²)."""

    length: float
    gravity: float = 9.81
    height: float = H_REF

    @classmethod
    def of(cls, case) -> "Scales":
        """The scales of a :class:`femchute.cases.Case` (its geometry.length and gravity)."""
        return cls(case.geometry.length, case.geometry.gravity)

    @property
    def L(self) -> float:
        """Length scale L = the chute length (m)."""
        return self.length

    @property
    def g(self) -> float:
        return self.gravity

    @property
    def H(self) -> float:
        """Depth scale H (m)."""
        return self.height

    @property
    def T(self) -> float:
        """Time scale T = sqrt(L/g) (s)."""
        return time_scale(self.length, self.gravity)

    @property
    def U(self) -> float:
        """Velocity scale U = sqrt(g L) (m/s)."""
        return velocity_scale(self.length, self.gravity)

    @property
    def P(self) -> float:
        """Kinematic pressure scale P = g H (m²/s²)."""
        return self.gravity * self.height


def froude_number(u, w, p, x, z, length: float, gravity: float, zeta: float):
    """The generalised Froude number (30) at points (x, z) with velocity (u, w) and kinematic
    pressure p, on a chute of length ``length`` inclined at ``zeta`` (radians).

    Arrays (or scalars) broadcast together; NaN where the denominator is negative, inf where
    it is 0 (no warnings)."""
    denom = gravity * ((length - x) * math.sin(zeta) + z * math.cos(zeta)) + p
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt((u ** 2 + w ** 2) / denom)
