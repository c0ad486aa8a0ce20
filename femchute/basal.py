"""Bed laws at z = 0 (paper Sec. 2.2): ``no-slip``, ``free-slip``, ``coulomb`` and ``voellmy``.

See docs/theory-model.md, "Bed laws", and docs/theory-bed.md: the two Coulomb models
(``basal.coulomb_model``: ``paper``, eq. (12) exactly, and ``stick``, the default, with its
stick state, N⁺ and active-set sweeps) and the Voellmy drag.  Bed laws are registered by
their ``basal.law`` name (:func:`register_bed_law`; a new law: docs/extending.md) and each
owns its checkpoint state (:meth:`BedLaw.state`, :meth:`BedLaw.load_state`).
"""
from __future__ import annotations

import math

import numpy as np

from .registry import Registry

__all__ = ["BedLaw", "NoSlip", "NavierContactLine", "FreeSlip", "Coulomb", "CoulombPaper",
           "CoulombStick", "Voellmy", "CONTACT_LINES", "make_bed_law", "register_bed_law",
           "get_bed_law", "bed_laws",
           "register_coulomb_model", "coulomb_models"]

BED_LAWS = Registry("basal.law", attr="law")
#: class decorator: make a bed law available under ``cls.law`` (a ``basal.law`` value)
register_bed_law = BED_LAWS.register
#: the bed-law class registered under a ``basal.law`` name (KeyError lists the known ones)
get_bed_law = BED_LAWS.get
#: all registered bed laws, ``basal.law`` name -> class
bed_laws = BED_LAWS.all

COULOMB_MODELS = Registry("basal.coulomb_model", attr="model")
#: class decorator: make a Coulomb model available under ``cls.model``
register_coulomb_model = COULOMB_MODELS.register
#: all registered Coulomb models, ``basal.coulomb_model`` name -> class
coulomb_models = COULOMB_MODELS.all


class BedLaw:
    """Interface: fixed bed dofs, a friction factor at bed quadrature points, active set.

    ``law`` is the ``basal.law`` name the class is registered under, ``name`` the label in
    run.log and summary.json; ``required_keys`` are the [basal] keys (unset by default) the
    law needs.  The capabilities below are declared here with the values of a law without
    an active set; the steppers and the simulation read them, never probe for them.
    """
    name = "bed law"
    law = ""
    required_keys: tuple[str, ...] = ()
    #: whether :meth:`update` needs the bed reactions and normal forces (else None is passed)
    needs_reactions = False
    #: whether the law needs the gravity g (m/s²): :meth:`from_case` refuses None then
    uses_gravity = False
    #: active-set sweeps a step may take besides its Picard sweeps (0: no active set)
    max_iterations: int = 0
    #: whether the last step's active-set sweeps returned to a state already solved (and
    #: were ended by the cycle rule of docs/theory-bed.md)
    cycled: bool = False
    #: whether the last step reached ``max_iterations`` sweeps without a fixed point
    limited: bool = False
    #: steps so far whose active set did not settle within ``max_iterations`` sweeps
    unconverged_steps: int = 0

    def __init__(self, disc):
        self.disc = disc

    @classmethod
    def from_case(cls, disc, basal, gravity: float | None = None) -> "BedLaw":
        """The law for the discretisation ``disc``, the case's [basal] table and the
        gravity g (m/s²; None where the caller has none, which a law with
        ``uses_gravity`` refuses).  One signature for every law."""
        return cls(disc)

    def dirichlet_dofs(self) -> np.ndarray:
        """Bed dofs set to zero in every step."""
        raise NotImplementedError

    def start_step(self, x_old: np.ndarray, dt: float | None = None) -> None:
        """Called once per step with the previous solution (and the step, s)."""

    def start_region(self, region) -> None:
        """Called once per step, before :meth:`start_step`, with the step's fluid region (a
        :class:`femchute.cutcell.FluidRegion`): where the material wets the bed.  Nothing
        here; the declared contact line (:class:`NavierContactLine`) finds its fronts."""

    def stick_dofs(self) -> np.ndarray:
        """Additional bed dofs held at zero in this iteration (stuck nodes)."""
        return np.zeros(0, dtype=np.int64)

    def held_dofs(self) -> np.ndarray:
        """Bed dofs besides the Dirichlet dofs that are zero in this step wherever they lie,
        wet or dry: the velocity extension (:meth:`femchute.surface.FreeSurface.extend`)
        takes them as known, as it takes the Dirichlet dofs.  None here (a stuck node of the
        stick Coulomb model is stuck only while it is wet); the tangential bed dofs of a
        no-slip bed outside its slip zone (:class:`NavierContactLine`)."""
        return np.zeros(0, dtype=np.int64)

    def friction(self):
        """Callable (x_q, u_b_old) -> c_F at bed quadrature points, or None; it may return
        (c_F, k_D) with a drag coefficient k_D (m/s) of the term ∫_bed k_D u_x v_x ds, or
        (c_F, k_D, s_N) with a viscous drag s_N (1/m) of ∫_bed s_N ν_eff u_x v_x ds
        (:func:`femchute.discretisation.assembly.friction_parts`)."""
        return None

    def update(self, x, reaction, normal_force, active) -> bool:
        """After a solve: update stick/slip states; True if any changed (solve again)."""
        return False

    # -- checkpoint ----------------------------------------------------------------------
    def state(self) -> dict:
        """What carries from one step to the next, as plain data (copies): none here."""
        return {}

    def load_state(self, state: dict) -> None:
        """Continue from a :meth:`state` of a law built from the same case."""
        if state:
            raise ValueError(f"bed law {self.name!r} has no state; got {sorted(state)}")


#: the values of ``basal.contact_line`` (docs/theory-surface.md, "A declared contact line")
CONTACT_LINES = ("none", "navier-slip", "navier-slip-everywhere")


@register_bed_law
class NoSlip(BedLaw):
    """u = w = 0 on the bed (with ``basal.contact_line``: :class:`NavierContactLine`)."""
    name = "no-slip"
    law = "no-slip"

    @classmethod
    def from_case(cls, disc, basal, gravity=None):
        """The no-slip bed; with ``basal.contact_line`` other than 'none' (for this class
        itself, not a law derived from it) the Navier slip next to the contact lines."""
        if cls is NoSlip and basal.contact_line != "none":
            return NavierContactLine.from_case(disc, basal, gravity)
        return cls(disc)

    def dirichlet_dofs(self):
        return self.disc.bed_dofs()


class NavierContactLine(NoSlip):
    """A no-slip bed with a Navier slip over the wetted bed next to each contact line.

    docs/theory-surface.md, "A declared contact line".  ``basal.law = "no-slip"`` with
    ``basal.contact_line = "navier-slip"``: w = 0 on the whole bed; in the **slip zone** the
    tangential traction of the bed on the material is −(ν_eff/ℓ_s) u_b (kinematic), the
    Robin term +∫_zone (ν_eff/ℓ_s) u_x v_x ds of the weak form (the drag k_D = ν_eff/ℓ_s of
    :func:`~femchute.discretisation.assembly.bed_coefficients`, ν_eff the lagged effective
    viscosity of the step's assembly at the bed points), and u_b = 0 elsewhere (the tangential
    bed dofs outside the zone, wet or dry, are :meth:`stick_dofs` and :meth:`held_dofs`).

    A **contact line** is the end of a run of wet bed cells next to a dry bed cell (x-periodic:
    wrapped; the ends x = 0 and x = L of a bounded domain are walls or an outflow, not contact
    lines); a bed cell is wet where its bed edge has a wet part (a full fluid cell, or a cut
    cell whose bed rule has weight, :class:`femchute.cutcell.CutQuadrature`).  The contact
    point x_c is the end of the wet part of the last wet cell, the zone the wet bed cells of
    that run that reach within ``width`` (m, ``basal.contact_width`` slip lengths) of x_c —
    always the last wet cell itself.  ``everywhere`` (``contact_line =
    "navier-slip-everywhere"``): the zone is the whole wet bed (the classical Navier bed).
    The tangential dofs released are those of the bed nodes of zone cells that touch no wet
    bed cell outside the zone (the no-slip bed stays exactly no-slip).  The zone is found
    anew in every step (:meth:`start_region`) and carries no state.
    """
    name = "no-slip (navier-slip contact line)"

    def __init__(self, disc, slip_length, contact_width=5.0, everywhere=False):
        super().__init__(disc)
        if disc.mapped:
            raise ValueError("basal.contact_line: a curved bed is not supported")
        if not (math.isfinite(slip_length) and slip_length > 0):
            raise ValueError(f"basal.slip_length = {slip_length!r}: must be finite and > 0")
        self.slip_length = float(slip_length)                  # ℓ_s, m
        self.width = float(contact_width) * self.slip_length   # m
        self.everywhere = bool(everywhere)
        if everywhere:
            self.name = "no-slip (navier-slip bed)"
        self.bed_u = disc.bed_dofs(component=0)
        self.periodic = disc.representative is not None
        self._lines = np.asarray(disc.x_lines, dtype=float)
        self._adjacent = self._adjacent_columns(disc.velocity_dof_locations()[0, self.bed_u])
        nx = disc.nx
        #: per bed column: the wet length of its bed edge (m), wet, in the slip zone
        self.wet_length = np.zeros(nx)
        self.zone = np.zeros(nx, dtype=bool)
        #: the contact points of the last :meth:`start_region` (m), and their sides (+1: the
        #: material lies at x < x_c, the front faces +x; −1: it faces −x)
        self.contacts = np.zeros(0)
        self.sides = np.zeros(0, dtype=int)
        self.released = np.zeros(len(self.bed_u), dtype=bool)

    @classmethod
    def from_case(cls, disc, basal, gravity=None):
        return cls(disc, basal.slip_length, basal.contact_width,
                   everywhere=basal.contact_line == "navier-slip-everywhere")

    def dirichlet_dofs(self):
        return self.disc.bed_dofs(component=1)

    def _adjacent_columns(self, xs):
        """(n_bed, 2) the bed columns whose closure holds each bed node (−1: none; an
        x-periodic end node touches the first and the last column)."""
        lines, nx = self._lines, len(self._lines) - 1
        tol = 1e-9 * (lines[-1] - lines[0])
        k = np.searchsorted(lines, xs - tol)            # first line at or right of x
        vertex = np.abs(lines[np.minimum(k, nx)] - xs) <= tol
        left = k - 1                                    # the column left of (or holding) x
        right = np.where(vertex & (k < nx), k, -1)
        if self.periodic:
            left = np.where(vertex & (k == 0), nx - 1, left)
            right = np.where(vertex & (k == nx), 0, right)
        return np.column_stack([left, right])

    def start_region(self, region):
        """The wet bed, the contact points and the slip zone of the step's fluid region, and
        the tangential bed dofs that slip (:attr:`released`)."""
        nz, nx = self.disc.nz, self.disc.nx
        widths = np.diff(self._lines)
        cells = np.asarray(region.cells, dtype=np.int64)
        columns = cells[cells % nz == 0] // nz
        wet_length = np.zeros(nx)
        wet_length[columns] = widths[columns]
        cut = region.cut
        if cut is not None and len(cut.bed_cells):
            wet_length[cut.bed_cells // nz] = np.asarray(cut.bed_w).sum(axis=1)
        wet = wet_length > 0
        zone = wet.copy() if self.everywhere else np.zeros(nx, dtype=bool)
        contacts, sides = [], []
        for i in np.flatnonzero(wet):
            for side in (1, -1):
                j = i + side
                if self.periodic:
                    j %= nx
                elif not 0 <= j < nx:
                    continue
                if wet[j]:
                    continue
                x_c = (self._lines[i] + wet_length[i] if side == 1
                       else self._lines[i + 1] - wet_length[i])
                contacts.append(x_c)
                sides.append(side)
                if not self.everywhere:
                    self._mark_zone(zone, wet, wet_length, widths, i, side)
        self.wet_length, self.zone = wet_length, zone
        self.contacts, self.sides = np.array(contacts), np.array(sides, dtype=int)
        pad = np.append(zone, False)             # index −1: no column
        held = np.append(wet & ~zone, False)
        a, b = self._adjacent[:, 0], self._adjacent[:, 1]
        self.released = (pad[a] | pad[b]) & ~(held[a] | held[b])

    def _mark_zone(self, zone, wet, wet_length, widths, i, side):
        """Mark the wet bed cells of the run that ends in column ``i`` (its front facing
        ``side``) that reach within :attr:`width` of the contact point."""
        nx = len(zone)
        zone[i] = True
        distance = wet_length[i]        # from x_c to the far edge of column i's wet part
        k = i
        for _ in range(nx - 1):
            k = k - side
            if self.periodic:
                k %= nx
            elif not 0 <= k < nx:
                break
            if not wet[k] or k == i or distance >= self.width:
                break
            zone[k] = True
            distance += widths[k]

    def stick_dofs(self):
        return self.bed_u[~self.released]

    def held_dofs(self):
        """The tangential bed dofs outside the slip zone, wet or dry: u_b = 0 there as on the
        no-slip bed, so that the velocity extended into the dry cells ahead of a front is
        that of the no-slip bed (which fixes all the bed dofs)."""
        return self.stick_dofs()

    def friction(self):
        """(c_F, k_D, s_N) at the bed points: no Coulomb factor, no drag, and the viscous
        drag s_N = 1/ℓ_s in the zone's columns (0 elsewhere, where u_b = 0 is held)."""
        lines, nx = self._lines, len(self._lines) - 1
        coefficient = np.where(self.zone, 1.0 / self.slip_length, 0.0)

        def navier(xq, ub=None):
            i = np.clip(np.searchsorted(lines, xq, side="right") - 1, 0, nx - 1)
            s = coefficient[i]
            return np.zeros_like(s), None, s
        return navier


@register_bed_law
class FreeSlip(BedLaw):
    """w = 0 on the bed, no tangential traction (natural)."""
    name = "free-slip"
    law = "free-slip"

    def dirichlet_dofs(self):
        return self.disc.bed_dofs(component=1)


@register_bed_law
class Coulomb(FreeSlip):
    """w = 0 and Coulomb friction −c_F N on the bed, c_F as basal.coulomb_model says.

    The registered ``basal.law = "coulomb"``: :meth:`from_case` builds the model registered
    as ``basal.coulomb_model`` (:func:`register_coulomb_model`), each of which overrides
    :meth:`from_case` to build itself.
    """
    name = "coulomb"
    law = "coulomb"
    required_keys = ("friction_angle_deg",)

    def __init__(self, disc, friction_angle_deg):
        super().__init__(disc)
        self.tan_delta = math.tan(math.radians(friction_angle_deg))

    @classmethod
    def from_case(cls, disc, basal, gravity=None):
        """The model registered as ``basal.coulomb_model``; subclasses build themselves."""
        return COULOMB_MODELS.get(basal.coulomb_model).from_case(disc, basal, gravity)


@register_coulomb_model
class CoulombStick(Coulomb):
    """Stick state (u_b = 0 while |T| ≤ tan δ N⁺), no friction under tension; an active set.

    See docs/theory-bed.md.
    ``node_state`` holds, per bed velocity node (``bed_u``), 0 for stuck and ±1 for the slip
    direction; ``tensile`` marks the nodes with N_i <= 0 (no friction).  A step starts from
    ``sign(uⁿ_b)`` and the last step's tensile flags carried with the bed velocity
    (:meth:`start_step`; dry nodes are compressive, :meth:`update`).  A state repeated
    within one step (the sweeps cycle: the same linear system is solved again) ends the
    sweeps deterministically (:meth:`_end_cycle`); ``cycled`` says whether the last step
    did.
    """
    name = "coulomb (stick)"
    model = "stick"
    needs_reactions = True

    def __init__(self, disc, friction_angle_deg, max_iterations=20):
        super().__init__(disc, friction_angle_deg)
        self.max_iterations = max_iterations
        self.bed_u = disc.bed_dofs(component=0)
        self.node_state = np.zeros(len(self.bed_u))     # 0 stick, ±1 slip direction
        self.tensile = np.zeros(len(self.bed_u), dtype=bool)
        self.iterations = 0
        self.unconverged_steps = 0
        self.cycled = False
        #: whether the last step reached ``max_iterations`` sweeps (it ended, as a cycle
        #: does, with the safe state of the states it solved: :meth:`_end_cycle`)
        self.limited = False
        self._solved: list = []         # (node_state, tensile) of each solve of this step
        self._ended = False             # the states were fixed by _end_cycle
        self._bed_x = self._bed_order = None    # the bed nodes sorted by x (_advected)

    @classmethod
    def from_case(cls, disc, basal, gravity=None):
        return cls(disc, basal.friction_angle_deg, basal.active_set_iterations)

    def start_step(self, x_old, dt=None):
        """The states a step starts from: stuck where uⁿ_b = 0, else slipping with its sign;
        the tensile flags of the last step carried with the bed velocity over ``dt`` (s;
        None or ∞: kept in place), :meth:`_advected`."""
        if dt is not None and np.isfinite(dt):
            self.tensile = self._advected(self.tensile, x_old[self.bed_u], dt)
        self.node_state = np.sign(x_old[self.bed_u])
        self.iterations = 0
        self.cycled = False
        self.limited = False
        self._solved = []
        self._ended = False

    def stick_dofs(self):
        return self.bed_u[self.node_state == 0]

    def _advected(self, flags, u_b, dt):
        """``flags`` (per bed node) moved with the bed velocity ``u_b`` (m/s) over ``dt`` (s):
        node i takes the flag of the node nearest to x_i − u_b,i Δt (clamped to the bed;
        x-periodic: wrapped).  Where the normal stress turns tensile is a feature of the
        flowing material (the stretched flow front), which moves with it: at a front that
        advances by a cell a step the flags of the last step, left in place, are wrong at
        the front nodes in most steps and cost a solve each (docs/theory-bed.md)."""
        if self._bed_x is None:
            xs = self.disc.velocity_dof_locations()[0, self.bed_u]
            self._bed_order = np.argsort(xs, kind="stable")
            self._bed_x = xs[self._bed_order]
        order, xs = self._bed_order, self._bed_x
        depart = xs - u_b[order] * dt
        if self.disc.representative is not None:             # x-periodic
            length = xs[-1] - xs[0]
            depart = xs[0] + np.mod(depart - xs[0], length)
        k = np.clip(np.searchsorted(xs, depart), 1, len(xs) - 1)
        nearest = np.where(depart - xs[k - 1] <= xs[k] - depart, k - 1, k)
        out = np.empty_like(flags)
        out[order] = flags[order][nearest]
        return out

    def friction(self):
        c_nodes = np.where(self.tensile, 0.0, self.node_state * self.tan_delta)
        return self._bed_interpolant(c_nodes)

    def _bed_interpolant(self, nodal):
        """Callable x_q -> the bed-node values ``nodal`` interpolated to the points (x_q, 0)
        (the velocity interpolation of the discretisation on the bed)."""
        vec = np.zeros(self.disc.n_dofs)
        vec[self.bed_u] = nodal
        disc = self.disc

        def c_at(xq, ub=None):
            pts = np.column_stack([xq.ravel(), np.zeros(xq.size)])
            return disc.velocity_at(vec, pts)[:, 0].reshape(xq.shape)
        return c_at

    def update(self, x, reaction, normal_force, active):
        """The primal–dual active-set sweep after a solve (docs/theory-bed.md); True if a
        state changed (solve again).  Dry nodes (not in ``active``) keep their stick state
        and are marked compressive, so that a node that gets wet starts with friction."""
        changed = self._sweep(x, reaction, normal_force, active)
        if not changed:                 # settled: a later solve (a Picard sweep of the same
            self._solved = []           # step) linearises anew, so its states start afresh
            self._ended = False
        return changed

    def _sweep(self, x, reaction, normal_force, active) -> bool:
        """:meth:`update` without the reset of the states solved in this sweep."""
        self.iterations += 1
        on = np.isin(self.bed_u, active)
        old = self.node_state
        solved = (old, self.tensile & on)
        if self._ended:                 # the state _end_cycle chose has been solved: done
            return False
        self._solved.append(solved)
        T = reaction[self.bed_u]
        N = normal_force[self.bed_u]
        scale = np.max(np.abs(N[on])) if on.any() else 1.0
        tol = 1e-10 * max(scale, 1e-300)
        new = old.copy()
        stuck = (old == 0) & on
        release = stuck & (np.abs(T) > self.tan_delta * np.maximum(N, 0.0) + tol)
        new[release] = -np.sign(T[release])
        sliding = (old != 0) & on
        reverse = sliding & (x[self.bed_u] * old < 0)
        new[reverse] = 0.0
        tensile = (N <= 0.0) & on
        changed = bool(np.any(new != old) or np.any(tensile != solved[1]))
        self.node_state, self.tensile = new, tensile
        if not changed:
            return False
        first = next((k for k, (st, te) in enumerate(self._solved)
                      if np.array_equal(st, new) and np.array_equal(te, tensile)), None)
        if first is not None:
            return self._end_cycle(self._solved[first:], on)
        if self.iterations >= self.max_iterations:
            # no fixed point within the sweeps allowed: end, as a cycle ends, with the state
            # on the safe side of every state this step solved and of the one its last
            # solve asks for (then solved once more)
            self.unconverged_steps += 1
            self.limited = True
            cycled = self.cycled
            ended = self._end_cycle(self._solved + [(new, tensile)], on)
            self.cycled = cycled
            return ended
        return True

    def _end_cycle(self, cycle, on) -> bool:
        """The sweeps came back to a state already solved in this step: they would repeat
        ``cycle`` (the states solved since) for ever (with the same linearisation, a state
        gives the same linear system).  Take the state that stays on the safe
        side of the bound in every node that changes within the cycle: no friction where a
        node is tensile in any state of the cycle (friction never pulls), stuck where its
        stick state differs (u_b = 0: friction never reverses the slip); keep the others.
        True if that state still has to be solved (once more, then :meth:`update` ends the
        sweeps), False if it is the state of the last solve (its solution stands).  (For the
        Voellmy bed the lagged drag speed changes between the solves as well; the rule is
        the same.)"""
        self.cycled = True
        states = np.array([st for st, _ in cycle])
        tensile = np.any([te for _, te in cycle], axis=0) & on
        node = np.where(np.all(states == states[0], axis=0), states[0], 0.0)
        self.node_state, self.tensile = node, tensile
        last_state, last_tensile = cycle[-1]
        if np.array_equal(node, last_state) and np.array_equal(tensile, last_tensile):
            return False
        self._ended = True
        return True

    # -- checkpoint ----------------------------------------------------------------------
    def state(self) -> dict:
        """Node states, tensile flags and the count of unconverged steps (``iterations``
        restarts in every :meth:`start_step`, so it does not carry over)."""
        return {"state": self.node_state.copy(), "tensile": self.tensile.copy(),
                "unconverged_steps": int(self.unconverged_steps)}

    def load_state(self, state: dict) -> None:
        node = np.array(state["state"], dtype=float)
        tensile = np.array(state["tensile"], dtype=bool)
        if node.shape != self.bed_u.shape or tensile.shape != self.bed_u.shape:
            raise ValueError(f"bed law {self.name!r}: checkpoint has {node.size} bed nodes, "
                             f"the discretisation {self.bed_u.size}")
        self.node_state, self.tensile = node, tensile
        self.unconverged_steps = int(state["unconverged_steps"])


@register_coulomb_model
class CoulombPaper(Coulomb):
    """Eq. (12): c_F = sign(u_b) tan δ from the previous step, 0 where u_b = 0."""
    name = "coulomb (paper)"
    model = "paper"

    @classmethod
    def from_case(cls, disc, basal, gravity=None):
        return cls(disc, basal.friction_angle_deg)

    def friction(self):
        t = self.tan_delta
        return lambda xq, ub: t * np.sign(ub)


@register_bed_law
class Voellmy(CoulombStick):
    """Voellmy bed: shear stress tan δ N⁺ + g u_b²/ξ against the slip, with a stick state.

    The stick state is that of :class:`CoulombStick` (docs/theory-bed.md, "Voellmy drag").

    The Coulomb part is the stick model's c_F; the drag is the Robin term
    ∫_bed k_D u_x v_x ds, k_D = g |u_b*|/ξ (m/s) with the lagged bed speed |u_b*|: in the
    first solve of a step the slip velocity the assembly passes (uⁿ for backward Euler, the
    extrapolated u* for BDF2), in every later solve of the step (Picard sweeps, active-set
    sweeps, the steady problem) the mean (|u_b*| + |u_b|)/2 of the previous speed (|uⁿ| at
    the first update) and the last iterate's.  Plain Picard on g u|u|/ξ oscillates with
    period 2 in the steady problem (its map is u ↦ C/u); the mean turns it into Heron's
    iteration ū ↦ (ū + C/ū)/2 for sqrt(C), with the same fixed point.  A stuck node
    is released when |T_i| > tan δ N_i⁺ (the drag vanishes at rest), so the stick state is
    the stick Coulomb model's; the drag acts under tension as well (it does not depend on N).
    ``gravity`` g (m/s²), ``turbulence_coefficient`` ξ (m/s²).
    """
    name = "voellmy (stick)"
    law = "voellmy"
    required_keys = ("friction_angle_deg", "turbulence_coefficient")
    uses_gravity = True

    def __init__(self, disc, friction_angle_deg, turbulence_coefficient, gravity,
                 max_iterations=20):
        super().__init__(disc, friction_angle_deg, max_iterations)
        self.drag_factor = gravity / turbulence_coefficient            # g/ξ (1/m)
        self.speed = None       # bed-node speeds of the later solves of a step, m/s

    @classmethod
    def from_case(cls, disc, basal, gravity=None):
        if gravity is None:
            raise ValueError("basal.law = 'voellmy' needs the gravity (make_bed_law(..., "
                             "gravity=g))")
        return cls(disc, basal.friction_angle_deg, basal.turbulence_coefficient, gravity,
                   basal.active_set_iterations)

    def start_step(self, x_old, dt=None):
        super().start_step(x_old, dt)
        self.speed = None
        self._speed_old = np.abs(x_old[self.bed_u])

    def friction(self):
        """(c_F, k_D) at the bed quadrature points: the stick model's c_F and
        k_D = (g/ξ)|u_b*| (m/s)."""
        coulomb = super().friction()
        speed = None if self.speed is None else self._bed_interpolant(self.speed)
        factor = self.drag_factor

        def c_and_drag(xq, ub):
            lagged = np.abs(ub) if speed is None else np.abs(speed(xq))
            return coulomb(xq, ub), factor * lagged
        return c_and_drag

    def update(self, x, reaction, normal_force, active):
        """The stick/slip update of :class:`CoulombStick`, and the bed-node speed of the
        next solve, (|u_b*| + |u_b|)/2."""
        used = self._speed_old if self.speed is None else self.speed
        self.speed = 0.5 * (used + np.abs(x[self.bed_u]))
        return super().update(x, reaction, normal_force, active)


def make_bed_law(disc, basal, gravity=None) -> BedLaw:
    """The bed law object for the case's [basal] table (the class registered as
    ``basal.law``); ``gravity`` g (m/s²) is passed to every law's :meth:`BedLaw.from_case`
    (the laws that set ``uses_gravity``, the Voellmy drag g u²/ξ, need it)."""
    cls = BED_LAWS.get(basal.law)
    if cls.uses_gravity and gravity is None:
        raise ValueError(f"basal.law = {basal.law!r} needs the gravity (make_bed_law(..., "
                         "gravity=g))")
    return cls.from_case(disc, basal, gravity)
