"""Bed laws at z = 0 (paper Sec. 2.2, DESIGN.md §3).

* ``no-slip``: u = w = 0.
* ``free-slip``: w = 0, zero tangential traction (natural).
* ``coulomb``: w = 0 and the tangential traction of the bed on the material is −c_F N with
  N = p + 2 ν_eff ∂x u (eq. 15), entered as the Robin-type term ∫_bed c_F N v_x ds.
  Two models:

  - ``paper``: exactly eq. (12), c_F = sign(u_b) tan δ with u_b from the previous step and
    c_F = 0 where u_b = 0 (so a material at rest starts in free slip, and a tensile N makes
    friction pull).
  - ``stick`` (the default): a true stick state and no friction under tension.  Each bed
    velocity node is either stuck (u_b = 0 imposed) or slipping in a direction s = ±1 with
    c_F = s tan δ when its normal force N_i = ∫ N φ_i ds is compressive and c_F = 0 when it
    is tensile (N⁺ = max(N, 0)).  After each solve a primal–dual active-set sweep switches
    a stuck node to slip when its consistent reaction T_i = ∫ t_x φ_i ds exceeds
    tan δ N_i⁺ (slipping against T_i), and a slipping node to stick when its velocity turns
    against s.  Sweeps repeat until no state changes (at most ``active_set_iterations``).
    Where the material slides with N > 0 both models coincide.  The stick model is the
    default because it is the Coulomb law as a physical bound (|T| ≤ tan δ N, equality while
    sliding, friction never drives the flow); the paper's cases set ``coulomb_model =
    "paper"`` to reproduce the paper.
"""
from __future__ import annotations

import math

import numpy as np


class BedLaw:
    """Interface: fixed bed dofs, a friction factor at bed quadrature points, active set."""
    name = "bed law"
    #: whether :meth:`update` needs the bed reactions and normal forces (else None is passed)
    needs_reactions = False

    def __init__(self, disc):
        self.disc = disc

    def dirichlet_dofs(self) -> np.ndarray:
        """Bed dofs set to zero in every step."""
        raise NotImplementedError

    def start_step(self, x_old: np.ndarray) -> None:
        """Called once per step with the previous solution."""

    def stick_dofs(self) -> np.ndarray:
        """Additional bed dofs held at zero in this iteration (stuck nodes)."""
        return np.zeros(0, dtype=np.int64)

    def friction(self):
        """Callable (x_q, u_b_old) -> c_F at bed quadrature points, or None."""
        return None

    def update(self, x, reaction, normal_force, active) -> bool:
        """After a solve: update stick/slip states; True if any changed (solve again)."""
        return False


class NoSlip(BedLaw):
    name = "no-slip"

    def dirichlet_dofs(self):
        return self.disc.bed_dofs()


class FreeSlip(BedLaw):
    name = "free-slip"

    def dirichlet_dofs(self):
        return self.disc.bed_dofs(component=1)


class CoulombPaper(FreeSlip):
    """Eq. (12): c_F = sign(u_b) tan δ from the previous step, 0 where u_b = 0."""
    name = "coulomb (paper)"

    def __init__(self, disc, friction_angle_deg):
        super().__init__(disc)
        self.tan_delta = math.tan(math.radians(friction_angle_deg))

    def friction(self):
        t = self.tan_delta
        return lambda xq, ub: t * np.sign(ub)


class CoulombStick(FreeSlip):
    """Coulomb law with a stick state and N⁺ (see the module docstring)."""
    name = "coulomb (stick)"
    needs_reactions = True

    def __init__(self, disc, friction_angle_deg, max_iterations=20):
        super().__init__(disc)
        self.tan_delta = math.tan(math.radians(friction_angle_deg))
        self.max_iterations = max_iterations
        self.bed_u = disc.bed_dofs(component=0)
        self.state = np.zeros(len(self.bed_u))          # 0 stick, ±1 slip direction
        self.tensile = np.zeros(len(self.bed_u), dtype=bool)
        self.iterations = 0
        self.unconverged_steps = 0

    def start_step(self, x_old):
        self.state = np.sign(x_old[self.bed_u])
        self.iterations = 0

    def stick_dofs(self):
        return self.bed_u[self.state == 0]

    def friction(self):
        c_nodes = np.where(self.tensile, 0.0, self.state * self.tan_delta)
        vec = np.zeros(self.disc.n_dofs)
        vec[self.bed_u] = c_nodes
        disc = self.disc

        def c_at(xq, ub):
            pts = np.column_stack([xq.ravel(), np.zeros(xq.size)])
            return disc.velocity_at(vec, pts)[:, 0].reshape(xq.shape)
        return c_at

    def update(self, x, reaction, normal_force, active):
        self.iterations += 1
        on = np.isin(self.bed_u, active)
        T = reaction[self.bed_u]
        N = normal_force[self.bed_u]
        scale = np.max(np.abs(N[on])) if on.any() else 1.0
        tol = 1e-10 * max(scale, 1e-300)
        new = self.state.copy()
        stuck = (self.state == 0) & on
        release = stuck & (np.abs(T) > self.tan_delta * np.maximum(N, 0.0) + tol)
        new[release] = -np.sign(T[release])
        sliding = (self.state != 0) & on
        reverse = sliding & (x[self.bed_u] * self.state < 0)
        new[reverse] = 0.0
        tensile = (N <= 0.0) & on
        changed = bool(np.any(new != self.state) or np.any(tensile != (self.tensile & on)))
        self.state = new
        self.tensile = tensile | (self.tensile & ~on)
        if changed and self.iterations >= self.max_iterations:
            self.unconverged_steps += 1
            return False
        return changed


def make_bed_law(disc, basal) -> BedLaw:
    """The bed law object for the case's [basal] table."""
    if basal.law == "no-slip":
        return NoSlip(disc)
    if basal.law == "free-slip":
        return FreeSlip(disc)
    if basal.coulomb_model == "paper":
        return CoulombPaper(disc, basal.friction_angle_deg)
    return CoulombStick(disc, basal.friction_angle_deg, basal.active_set_iterations)
