"""The bed as a curve: straight inclines joined by circular arcs, and the bed-fitted map.

Coordinates (docs/theory-curved-bed.md): the computational frame is the frame of the first
incline (x down its slope, z normal to it), in which gravity is the constant vector
g (sin ζ₁, −cos ζ₁).  The bed is the curve B(s) of arc length s with B(0) = 0 and tangent
angle θ(s) from the x axis: θ = 0 on the first incline, θ = ζ₁ − ζ on an incline of angle
ζ, and θ changes linearly with s along a circular arc of radius R (curvature κ = dθ/ds =
±1/R, positive where the bed turns towards a flatter slope).  A point at arc length s and
bed-normal distance n is

    X(s, n) = B(s) + n N(s),   T = (cos θ, sin θ),   N = (−sin θ, cos θ),

so ∂X/∂s = (1 − κ n) T and ∂X/∂n = N: the map is one-to-one while κ n < 1, i.e. the domain
is thinner than every concave arc's radius.  A straight bed (no bends) is the identity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Bend", "BedCurve", "bed_curve_of"]


@dataclass(frozen=True)
class Bend:
    """One circular arc: starts at arc length ``start`` (m), radius ``radius`` (m), and
    leaves the bed at inclination ``inclination_deg`` (the next incline's angle ζ)."""
    start: float
    radius: float
    inclination_deg: float


class BedCurve:
    """The bed of an incline of angle ζ₁ (``inclination_deg``) with the arcs ``bends``.

    Segments in s: incline, arc, incline, …; arc k runs over [start_k, start_k + R_k |Δθ_k|].
    Raises ValueError when the arcs overlap or a bend does not change the inclination."""

    def __init__(self, inclination_deg: float, bends=()):
        self.inclination_deg = float(inclination_deg)
        self.bends = tuple(bends)
        # per arc: start s0, end s1, angle at start th0, curvature kappa, start point B0
        self._arcs = []
        s_prev, th, B = 0.0, 0.0, np.zeros(2)
        for k, b in enumerate(self.bends):
            if b.start < s_prev:
                raise ValueError(f"bend {k} starts at s = {b.start} m, inside the previous "
                                 f"arc (ends at s = {s_prev} m)")
            if not b.radius > 0:
                raise ValueError(f"bend {k}: radius {b.radius} m must be > 0")
            th_next = math.radians(self.inclination_deg - b.inclination_deg)
            if th_next == th:
                raise ValueError(f"bend {k} does not change the inclination")
            B = B + (b.start - s_prev) * np.array([math.cos(th), math.sin(th)])
            kappa = math.copysign(1.0 / b.radius, th_next - th)
            s1 = b.start + b.radius * abs(th_next - th)
            self._arcs.append((b.start, s1, th, kappa, B.copy()))
            B = B + np.array([math.sin(th_next) - math.sin(th),
                              math.cos(th) - math.cos(th_next)]) / kappa
            s_prev, th = s1, th_next
        self._end = (s_prev, th, B)

    @property
    def straight(self) -> bool:
        """Whether the bed is the single incline (the map is the identity)."""
        return not self.bends

    def arcs(self) -> list[tuple[float, float, float]]:
        """(start, end, curvature) of each arc: s in m, κ in 1/m."""
        return [(s0, s1, k) for s0, s1, _, k, _ in self._arcs]

    def max_concave_curvature(self) -> float:
        """The largest κ > 0 of the arcs (1/m; 0 if none): the map needs n < 1/κ."""
        return max([k for _, _, _, k, _ in self._arcs if k > 0], default=0.0)

    # ------------------------------------------------------------------ the curve
    def _pieces(self, s):
        """For each s: (angle θ, curvature κ, point B) of the bed, arrays of s's shape."""
        s = np.asarray(s, dtype=float)
        theta = np.zeros_like(s)
        kappa = np.zeros_like(s)
        bx, bz = s.copy(), np.zeros_like(s)                 # first incline: B = (s, 0)
        for s0, s1, th0, k, B0 in self._arcs:
            on = s >= s0
            ds = np.clip(s - s0, 0.0, s1 - s0)
            th = th0 + k * ds
            after = s - s1
            th1 = th0 + k * (s1 - s0)
            x_arc = B0[0] + (np.sin(th) - math.sin(th0)) / k
            z_arc = B0[1] + (math.cos(th0) - np.cos(th)) / k
            x = np.where(after > 0, x_arc + after * math.cos(th1), x_arc)
            z = np.where(after > 0, z_arc + after * math.sin(th1), z_arc)
            bx, bz = np.where(on, x, bx), np.where(on, z, bz)
            theta = np.where(on, th, theta)
            kappa = np.where(on & (s < s1), k, np.where(on, 0.0, kappa))
        return theta, kappa, bx, bz

    def angle(self, s) -> np.ndarray:
        """Tangent angle θ(s) (rad) of the bed from the first incline's x axis."""
        return self._pieces(s)[0]

    def curvature(self, s) -> np.ndarray:
        """Curvature κ(s) = dθ/ds (1/m), +1/R on a concave arc, −1/R on a convex one."""
        return self._pieces(s)[1]

    def inclination_deg_at(self, s) -> np.ndarray:
        """The bed's inclination ζ(s) = ζ₁ − θ(s) (deg) to the horizontal."""
        return self.inclination_deg - np.degrees(self.angle(s))

    def map(self, s, n) -> tuple[np.ndarray, np.ndarray]:
        """X(s, n) = B(s) + n N(s): the point (x, z) (m) in the first incline's frame."""
        theta, _, bx, bz = self._pieces(s)
        n = np.asarray(n, dtype=float)
        return bx - n * np.sin(theta), bz + n * np.cos(theta)

    def metric(self, s, n) -> np.ndarray:
        """1 − κ(s) n: |∂X/∂s|, the stretch of arc length at distance n from the bed (and
        the Jacobian determinant of the map)."""
        return 1.0 - self.curvature(s) * np.asarray(n, dtype=float)

    def vertical_height(self, s, n, inclination_deg: float | None = None) -> np.ndarray:
        """Height (m) of X(s, n) above the start of the bed along the true vertical."""
        x, z = self.map(s, n)
        zeta = math.radians(self.inclination_deg if inclination_deg is None
                            else inclination_deg)
        return -x * math.sin(zeta) + z * math.cos(zeta)


def bed_curve_of(geometry) -> BedCurve:
    """The bed of a case's ``[geometry]`` (a straight one without bends)."""
    starts = geometry.bend_starts or []
    return BedCurve(geometry.inclination_deg,
                    [Bend(float(s), float(r), float(a)) for s, r, a in
                     zip(starts, geometry.bend_radii or [], geometry.bend_inclinations_deg or [])])
