"""Derived quantities along and through the flow (docs/theory-model.md, "Derived quantities"),
from any discretisation.

They see only ``velocity_at``, ``gradient_at`` and ``pressure_at`` of the discretisation and a
flow depth per overlay-grid column, never the element choice.  Stresses and pressures are
kinematic (divided by density, m²/s²).

Definitions, per x column (cell-column centre x_c) with flow depth h:
    u_mean     = (1/h) ∫₀ʰ u(x_c, z) dz  (Gauss–Legendre, 3 points per grid cell crossed)
    u_surf     = u(x_c, h);  u_base = u(x_c, 0)
    gamma_mean = (u_surf − u_base)/h   (1/s)
    tau_base   = ν_eff (∂z u + ∂x w) at (x_c, 0): the bed shear stress of the solution
    p_base     = p(x_c, 0)
Through the depth at a station x_s: p_dyn = p − g cos ζ (h − z) and the generalised Froude
number of eq. (30), Fr = sqrt((u² + w²)/(g[(L − x) sin ζ + z cos ζ] + p))
(:func:`femchute.scales.froude_number`).
Columns without material (h = 0) have NaN for the velocity and stress columns.
"""
from __future__ import annotations

import math

import numpy as np

from .rheology import strain_rate_norm, viscosity_at
from .scales import froude_number


def _depth_points(x_c, h, dz, per_cell=3, z_lines=None):
    """Gauss points and weights of ∫₀ʰ dz in each column (composite over cells of height dz,
    or over the rows [z_k, z_{k+1}] of a graded grid's ``z_lines``)."""
    gp, gw = np.polynomial.legendre.leggauss(per_cell)
    if z_lines is not None:
        # segment k of column c: [z_k, min(z_{k+1}, h_c)], empty if z_k >= h_c
        lo = z_lines[None, :-1]
        hi = np.minimum(z_lines[None, 1:], h[:, None])
        length = np.clip(hi - lo, 0.0, None)
        z = lo[:, :, None] + 0.5 * length[:, :, None] * (gp[None, None, :] + 1.0)
        w = 0.5 * length[:, :, None] * gw[None, None, :]
        xs = np.broadcast_to(np.asarray(x_c)[:, None, None], z.shape)
        return xs, z, w
    nseg = max(1, int(math.ceil(np.max(h) / dz))) if np.max(h) > 0 else 1
    seg = np.arange(nseg)
    # segment k of column c: [k dz, min((k+1) dz, h_c)], empty if k dz >= h_c
    lo = seg[None, :] * dz
    hi = np.minimum((seg[None, :] + 1) * dz, h[:, None])
    length = np.clip(hi - lo, 0.0, None)
    z = lo[:, :, None] + 0.5 * length[:, :, None] * (gp[None, None, :] + 1.0)
    w = 0.5 * length[:, :, None] * gw[None, None, :]
    xs = np.broadcast_to(np.asarray(x_c)[:, None, None], z.shape)
    return xs, z, w


class Diagnostics:
    """Profile and station diagnostics for a discretisation and a case's physics."""

    def __init__(self, disc, case, viscosity_of):
        self.disc = disc
        self.viscosity_of = viscosity_of
        g = case.geometry
        self.length = g.length
        self.g = g.gravity
        self.zeta = math.radians(g.inclination_deg)
        self.stations = np.asarray(case.stations, dtype=float)
        self.points_per_depth = case.output.points_per_depth

    def nu_eff_at(self, x, pts):
        """ν_eff (m²/s) of the case's rheology at points (n, 2): from |D| and, if the rheology
        needs it, the kinematic pressure of x there (docs/theory-model.md, eqs. (4), (4a),
        (4b))."""
        G = self.disc.gradient_at(x, pts)
        return viscosity_at(self.viscosity_of,
                            strain_rate_norm(G[:, 0, 0], G[:, 0, 1], G[:, 1, 0], G[:, 1, 1]),
                            lambda: self.disc.pressure_at(x, pts))

    def profiles(self, x, x_c, h) -> dict[str, np.ndarray]:
        """The profiles.csv columns (without t) at column centres x_c with depths h."""
        disc = self.disc
        h = np.asarray(h, dtype=float)
        xs, z, w = _depth_points(np.asarray(x_c), h, disc.dz,
                                 z_lines=disc.z_lines if disc.graded else None)
        pts = np.column_stack([xs.ravel(), z.ravel()])
        u = disc.velocity_at(x, pts)[:, 0].reshape(z.shape)
        wet = h > 0
        hs = np.where(wet, h, 1.0)
        u_mean = np.where(wet, np.sum(u * w, axis=(1, 2)) / hs, np.nan)
        surf = np.column_stack([x_c, h])
        base = np.column_stack([x_c, np.zeros_like(h)])
        u_surf = np.where(wet, disc.velocity_at(x, surf)[:, 0], np.nan)
        u_base = np.where(wet, disc.velocity_at(x, base)[:, 0], np.nan)
        G = disc.gradient_at(x, base)
        nu_b = self.nu_eff_at(x, base)
        tau = np.where(wet, nu_b * (G[:, 0, 1] + G[:, 1, 0]), np.nan)
        p_base = np.where(wet, disc.pressure_at(x, base), np.nan)
        return {"x": np.asarray(x_c, float), "h": h, "u_mean": u_mean, "u_surf": u_surf,
                "u_base": u_base, "gamma_mean": (u_surf - u_base) / hs, "tau_base": tau,
                "p_base": p_base}

    def station_profiles(self, x, depth_at) -> dict[str, np.ndarray]:
        """The stations.csv columns (without t): points through the depth at each station;
        ``depth_at(x_s)`` gives the flow depth there."""
        disc = self.disc
        rows = []
        for xs in self.stations:
            h = float(depth_at(xs))
            if h <= 0:
                continue
            z = np.linspace(0.0, h, self.points_per_depth)
            rows.append(np.column_stack([np.full_like(z, xs), z, np.full_like(z, h)]))
        if not rows:
            return {k: np.zeros(0) for k in ("x", "z", "u", "w", "p", "p_dyn", "nu_eff",
                                             "froude")}
        pts_h = np.vstack(rows)
        pts = pts_h[:, :2]
        vel = disc.velocity_at(x, pts)
        p = disc.pressure_at(x, pts)
        p_dyn = p - self.g * math.cos(self.zeta) * (pts_h[:, 2] - pts[:, 1])
        froude = froude_number(vel[:, 0], vel[:, 1], p, pts[:, 0], pts[:, 1], self.length,
                               self.g, self.zeta)
        return {"x": pts[:, 0], "z": pts[:, 1], "u": vel[:, 0], "w": vel[:, 1], "p": p,
                "p_dyn": p_dyn, "nu_eff": self.nu_eff_at(x, pts), "froude": froude}
