"""Time steppers: one step of the saddle-point problem with boundary conditions.

``BackwardEuler`` is the semi-implicit scheme of DESIGN.md §3: first order in time,
advecting velocity and ν_eff lagged (Oseen/Picard), one linear solve per step unless Picard
sweeps or stick/slip changes ask for more.  Steppers are registered by name like the
discretisations.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .linsolve import solve
from .registry import Registry

STEPPERS = Registry("time.scheme")
#: class decorator: make a time stepper available under ``cls.name``
register_stepper = STEPPERS.register
#: the stepper class registered under a name (KeyError lists the known ones)
get_stepper = STEPPERS.get
#: all registered steppers, name -> class
steppers = STEPPERS.all


@dataclass
class StepInfo:
    """What one step did."""
    solves: int = 0
    picard_change: float = 0.0
    active_dofs: int = 0
    active: np.ndarray | None = None         # the dofs that touch a fluid cell (sorted)
    timings: dict = field(default_factory=lambda: {"assembly": 0.0, "solve": 0.0})


def solve_constrained(K, f, active, fixed, values, rep=None, solver="superlu",
                      sticky=False):
    """Solve K x = f on the ``active`` dofs with x[fixed] = values and x = 0 elsewhere.

    With ``rep`` (periodic identification dof -> representative) the system is reduced
    to representatives first, K' = Pᵀ K P, f' = Pᵀ f with P[i, rep[i]] = 1.
    ``sticky`` passes the free dofs to the solver so that it may embed the system in a
    pattern over global dofs (see femchute.linsolve.LinearSolver; measured no faster, off).
    """
    n = K.shape[0]
    if rep is not None:
        P = sp.csr_matrix((np.ones(n), (np.arange(n), rep)), shape=(n, n))
        K = (P.T @ K @ P).tocsr()
        f = P.T @ f
        active = np.unique(rep[active])
        fixed = rep[fixed]
    x = np.zeros(n)
    x[fixed] = values
    is_free = np.zeros(n, dtype=bool)
    is_free[active] = True
    is_free[fixed] = False
    free = np.flatnonzero(is_free)                 # sorted active dofs that are not fixed
    Kf = sp.csr_matrix(K)[free]
    b = f[free] - Kf @ x                 # x holds the fixed values and zeros elsewhere
    x[free] = solve(_columns(Kf, free, n), b, solver, dofs=free if sticky else None)
    if rep is not None:
        x = x[rep]
    return x


def _columns(A, keep, n):
    """A[:, keep] for a CSR matrix and sorted ``keep`` (numpy filtering of the entries;
    several times faster than scipy's column fancy-indexing, same matrix)."""
    position = np.full(n, -1, dtype=np.int64)
    position[keep] = np.arange(len(keep))
    col = position[A.indices]
    inside = col >= 0
    kept_before = np.concatenate([[0], np.cumsum(inside)])    # kept entries before each
    indptr = kept_before[A.indptr]
    return sp.csr_matrix((A.data[inside], col[inside], indptr), shape=(A.shape[0], len(keep)))


def _to_full(vec, rep):
    """Sum a residual over identified dofs and give each dof its representative's value."""
    if rep is None:
        return vec
    summed = np.bincount(rep, weights=vec, minlength=len(vec))
    return summed[rep]


def _norm(v) -> float:
    """Euclidean norm without BLAS (threaded BLAS calls cost more than they save here)."""
    return float(np.sqrt(np.add.reduce(v * v)))


def step_sweeps(disc, x_start, x_mass, dt_mass, active_cells, fixed, values, bed_law, gravity,
                viscosity_of, picard_iterations, picard_tolerance, solver, friction):
    """The solves of one step: assemble with the lagged fields of the current iterate (first
    ``x_start``) and the mass term (u − x_mass)/dt_mass, solve with the Dirichlet and stuck
    bed dofs, update the bed law's stick/slip states; repeat while a state changed or Picard
    sweeps remain (relative change of u above ``picard_tolerance``).
    ``friction()`` gives the bed friction callable of the current sweep.
    Returns (x_new, StepInfo)."""
    import time
    info = StepInfo()
    rep = disc.representative
    x_iter = x_start
    nu = disc.n_velocity
    max_sweeps = picard_iterations + getattr(bed_law, "max_iterations", 0)
    picard_done = 0
    for _ in range(max_sweeps):
        t0 = time.perf_counter()
        system = disc.assemble(active_cells, x_iter, x_mass, dt_mass, gravity, viscosity_of,
                               friction())
        t1 = time.perf_counter()
        stick = bed_law.stick_dofs()
        all_fixed = np.concatenate([fixed, stick])
        all_values = np.concatenate([values, np.zeros(len(stick))])
        x_new = solve_constrained(system.matrix, system.rhs, system.active, all_fixed,
                                  all_values, rep, solver)
        t2 = time.perf_counter()
        info.timings["assembly"] += t1 - t0
        info.timings["solve"] += t2 - t1
        info.solves += 1
        info.active_dofs = len(system.active)
        info.active = system.active
        reaction = normal = None
        if bed_law.needs_reactions:
            reaction = _to_full(system.base @ x_new - system.rhs, rep)
            normal = _to_full(system.normal_force @ x_new, rep)
        changed = bed_law.update(x_new, reaction, normal, system.active)
        info.picard_change = (_norm(x_new[:nu] - x_iter[:nu])
                              / max(_norm(x_new[:nu]), 1e-300))
        x_iter = x_new
        if not changed:
            picard_done += 1
            if picard_done >= picard_iterations or info.picard_change < picard_tolerance:
                break
    return x_iter, info


@register_stepper
class BackwardEuler:
    """Semi-implicit backward Euler: (u − uⁿ)/Δt + (a·∇)u − div(2 ν_eff D(u)) + ∇p = g."""
    name = "backward-euler"
    order = 1

    def step(self, disc, x_old, dt, active_cells, fixed, values, bed_law, gravity,
             viscosity_of, picard_iterations=1, picard_tolerance=1e-6, solver="superlu"):
        """Advance x_old by dt; returns (x_new, StepInfo)."""
        bed_law.start_step(x_old)
        return step_sweeps(disc, x_old, x_old, dt, active_cells, fixed, values, bed_law,
                           gravity, viscosity_of, picard_iterations, picard_tolerance, solver,
                           bed_law.friction)


def _bdf2_coefficients(dt, dt_prev):
    """Variable-step BDF2 written as one backward-Euler-like step.

    With ω = Δtₙ/Δtₙ₋₁ the BDF2 derivative through uⁿ⁻¹, uⁿ, uⁿ⁺¹ at tₙ₊₁ is

        u'ₙ₊₁ ≈ [ (1+2ω)/(1+ω) uⁿ⁺¹ − (1+ω) uⁿ + ω²/(1+ω) uⁿ⁻¹ ] / Δtₙ
              = (uⁿ⁺¹ − x_eff) / Δt_eff,
        Δt_eff = Δtₙ (1+ω)/(1+2ω),   x_eff = [(1+ω)² uⁿ − ω² uⁿ⁻¹] / (1+2ω),

    so the step system of ``disc.assemble`` with (Δt_eff, x_eff) in place of (Δt, uⁿ) is the
    BDF2 system.  ω = 1: Δt_eff = 2Δt/3, x_eff = (4uⁿ − uⁿ⁻¹)/3.  The lagged fields (advecting
    velocity, ν_eff, the sign of the bed slip) come from the linear extrapolation
    u* = (1+ω) uⁿ − ω uⁿ⁻¹ (ω = 1: 2uⁿ − uⁿ⁻¹), second-order accurate at tₙ₊₁.
    Returns (Δt_eff, c_n, c_nm1, e_n, e_nm1): x_eff = c_n uⁿ − c_nm1 uⁿ⁻¹, u* = e_n uⁿ − e_nm1 uⁿ⁻¹.
    """
    w = dt / dt_prev
    return dt * (1 + w) / (1 + 2 * w), (1 + w) ** 2 / (1 + 2 * w), w * w / (1 + 2 * w), 1 + w, w


@register_stepper
class BDF2:
    """Semi-implicit BDF2 (variable step): second order in time, extrapolated lagged fields."""
    name = "bdf2"
    order = 2

    #: see :func:`_bdf2_coefficients`; the stepper keeps its own history (uⁿ⁻¹, Δtₙ₋₁)
    def __init__(self):
        self._history = None
        self.restarts = 0           # steps taken as backward Euler (first step, restarts)

    def reset(self):
        """Forget the history: the next step is a backward-Euler step."""
        self._history = None

    def _history_usable(self, disc, x_old, dt, active_cells):
        """The history applies if the last step ended in x_old on the same fluid cells.

        A change of the fluid cell set (chute front, surface flicker) gives dofs without a
        value at tₙ₋₁ (their uⁿ comes from ``extend_velocity``): the step restarts with
        backward Euler rather than mixing a history that does not exist.  So does any x_old
        that is not the last result (the caller reset or edited the state) and Δt = ∞."""
        h = self._history
        if h is None or not np.isfinite(dt) or not np.isfinite(h["dt"]):
            return False
        if not (dt > 0 and h["dt"] > 0):
            return False
        if not np.array_equal(h["cells"], active_cells):
            return False
        dofs = h["dofs"]
        return bool(np.array_equal(x_old[dofs], h["x_new"][dofs]))

    def step(self, disc, x_old, dt, active_cells, fixed, values, bed_law, gravity,
             viscosity_of, picard_iterations=1, picard_tolerance=1e-6, solver="superlu"):
        """Advance x_old by dt; returns (x_new, StepInfo).  The first step (and every step
        after a restart, see :meth:`_history_usable`) is :class:`BackwardEuler`'s step."""
        active_cells = np.asarray(active_cells)
        if not self._history_usable(disc, x_old, dt, active_cells):
            self.restarts += 1
            x_new, info = BackwardEuler().step(disc, x_old, dt, active_cells, fixed, values,
                                               bed_law, gravity, viscosity_of,
                                               picard_iterations, picard_tolerance, solver)
            self._remember(disc, x_old, x_new, dt, active_cells)
            return x_new, info
        h = self._history
        dt_eff, c_n, c_nm1, e_n, e_nm1 = _bdf2_coefficients(dt, h["dt"])
        x_eff = c_n * x_old - c_nm1 * h["x_old"]
        x_star = e_n * x_old - e_nm1 * h["x_old"]
        bed_law.start_step(x_old)
        x_iter, info = step_sweeps(
            disc, x_star, x_eff, dt_eff, active_cells, fixed, values, bed_law, gravity,
            viscosity_of, picard_iterations, picard_tolerance, solver,
            lambda: self._friction(disc, bed_law.friction(), x_star))
        self._remember(disc, x_old, x_iter, dt, active_cells)
        return x_iter, info

    @staticmethod
    def _friction(disc, friction_of, x_star):
        """The bed law's c_F with the slip velocity taken from u* (``assemble`` would pass the
        bed values of x_eff, which is not a velocity at any time)."""
        if friction_of is None:
            return None

        def c_at(xq, ub):
            pts = np.column_stack([np.ravel(xq), np.zeros(np.size(xq))])
            return friction_of(xq, disc.velocity_at(x_star, pts)[:, 0].reshape(np.shape(xq)))
        return c_at

    def _remember(self, disc, x_old, x_new, dt, active_cells):
        self._history = dict(x_old=x_old.copy(), x_new=x_new.copy(), dt=float(dt),
                             cells=active_cells.copy(),
                             dofs=disc.velocity_dofs_of_cells(active_cells))
