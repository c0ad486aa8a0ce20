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

Physical area (docs/theory-curved-bed.md, "Markers carry physical area"): the logical strip
n0 ≤ n ≤ n1 of a column of curvature κ holds the physical area per unit arc length

    ∫_{n0}^{n1} (1 − κ n) dn = (n1 − n0) (1 − κ (n0 + n1)/2)          (:func:`physical_area`),

and :func:`slot_height` inverts it for n1 (:func:`logical_depth`: from the bed, n0 = 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Bend", "BedCurve", "bed_curve_of", "physical_area", "slot_height", "logical_depth"]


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

    def mean_curvature(self, a, b) -> np.ndarray:
        """The mean curvature (1/m) over [a, b] (arrays of arc lengths, m, a < b):
        (θ(b) − θ(a))/(b − a) = (1/(b − a)) ∫_a^b κ ds.  On a straight piece exactly 0; on
        an arc κ to round-off; over an arc's end the part of the interval on the arc times κ.
        With it the physical area of the logical cell [a, b] × [n0, n1] is exactly
        (b − a) :func:`physical_area` (κ̄, n0, n1)."""
        a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
        return (self.angle(b) - self.angle(a)) / (b - a)

    def column_curvature(self, lines) -> np.ndarray:
        """(len(lines) − 1,) the mean curvature κ_i (1/m) of each grid column
        [lines[i], lines[i+1]] (:meth:`mean_curvature`): the κ of the column's depth
        (:func:`logical_depth`) and of its markers' stacking (:func:`slot_height`).  It is
        the curvature at the column centre except in a column that holds an arc's end."""
        lines = np.asarray(lines, dtype=float)
        return self.mean_curvature(lines[:-1], lines[1:])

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


# ------------------------------------------------------------------ physical area
def physical_area(kappa, n0, n1) -> np.ndarray:
    """∫_{n0}^{n1} (1 − κ n) dn = (n1 − n0)(1 − κ (n0 + n1)/2): the physical area (m² per
    metre of arc length s, i.e. m) of the logical strip n0 ≤ n ≤ n1 (m) of a column of
    curvature ``kappa`` (1/m; arrays broadcast).  κ = 0: n1 − n0."""
    kappa, n0, n1 = (np.asarray(v, dtype=float) for v in (kappa, n0, n1))
    return (n1 - n0) * (1.0 - 0.5 * kappa * (n0 + n1))


def slot_height(kappa, n0, area) -> np.ndarray:
    """The logical height n1 (m) with ∫_{n0}^{n1} (1 − κ n) dn = ``area``: the top of the
    slot that a physical area ``area`` per unit arc length (m² per m, ≥ 0) takes when it is
    stacked on the logical height ``n0`` (m) of a column of curvature ``kappa`` (1/m; the
    column's mean, :meth:`BedCurve.column_curvature`; arrays broadcast).

    With J0 = 1 − κ n0 (the Jacobian at n0) the quadratic (n1 − n0) J0 − κ (n1 − n0)²/2 =
    area has the root

        n1 = n0 + 2 area / (J0 + sqrt(J0² − 2 κ area)),

    the form without cancellation (κ = 0: n1 = n0 + area exactly, to the bit).  On a
    concave column (κ > 0) the whole normal line up to the centre of curvature n = 1/κ
    holds J0²/(2κ); an ``area`` beyond it has no slot on the map (which is one-to-one for
    κ n < 1 only) and gets n1 = 1/κ, the centre.  The case loader keeps the domain below it
    (geometry.height < R on every concave bend), so such a column is full to the top of the
    domain anyway; on a convex column (κ < 0) there is always a root."""
    kappa, n0, area = (np.asarray(v, dtype=float) for v in (kappa, n0, area))
    j0 = 1.0 - kappa * n0
    disc = j0 * j0 - 2.0 * kappa * area
    with np.errstate(divide="ignore", invalid="ignore"):
        n1 = n0 + 2.0 * area / (j0 + np.sqrt(np.maximum(disc, 0.0)))
        centre = np.where(kappa > 0, 1.0 / np.where(kappa > 0, kappa, 1.0), np.inf)
    return np.where(disc > 0, n1, centre)


def logical_depth(kappa, area) -> np.ndarray:
    """The logical (bed-normal) depth h (m) of a column holding the physical area ``area``
    per unit arc length (m² per m: the markers' depth, N a/Δs): h − κ h²/2 = area, i.e.
    h = (1 − sqrt(1 − 2 κ area))/κ = 2 area/(1 + sqrt(1 − 2 κ area)) (:func:`slot_height`
    from the bed, n0 = 0); κ = 0: h = area exactly.  2 κ area ≥ 1 (more than the normal line
    holds up to the centre of curvature): h = 1/κ."""
    return slot_height(kappa, 0.0, area)
