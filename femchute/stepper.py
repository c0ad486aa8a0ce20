"""Time steppers: one step of the saddle-point problem with boundary conditions.

A stepper is bound once to a :class:`StepProblem` (discretisation, Dirichlet dofs, bed law,
gravity, viscosity, Picard settings, linear solver) and then advances a state by
``step(x_old, dt, region)`` on a :class:`~femchute.cutcell.FluidRegion`.  The steppers shipped
are the semi-implicit BDF family of docs/theory-fem.md ("Time discretisation"): advecting
velocity and ν_eff lagged (Oseen/Picard), one linear solve per step unless Picard sweeps or
stick/slip changes (docs/theory-bed.md) ask for more; the re-solves of a stick/slip change keep
the linearisation point and the assembled base matrix of their Picard sweep
(:func:`step_sweeps`).  Each order of :class:`BDF` is one class owning its coefficients and
declaring its history, as Dedalus defines its multistep schemes: order 1 is
:class:`BackwardEuler`, order 2 the variable-step :class:`BDF2`; a step whose history is
missing takes the formula of the order the history allows.  Steppers are registered by name
like the discretisations.
"""
from __future__ import annotations

import copy
import dataclasses
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import scipy.sparse as sp

from .cutcell import FluidRegion, require_region
from .linsolve import LinearSolver, RowUpdatedSolver, resolve_solver, solve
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
    """What one step did (timings in s of wall time)."""
    solves: int = 0
    picard_change: float = 0.0
    active_dofs: int = 0
    active: np.ndarray | None = None         # the dofs that touch a fluid cell (sorted)
    timings: dict = field(default_factory=lambda: {"assembly": 0.0, "solve": 0.0})
    #: the system of the last solve (a StepSystem, which x_new solves): its residual
    #: K x_new − f at Dirichlet dofs is their reaction (the wall forces, femchute.walls)
    system: object = None


@dataclass
class StepProblem:
    """What each step solves: the step system of docs/theory-fem.md ("Weak form of one
    step") on the fluid cells, with the boundary conditions of its "Boundary conditions of
    the chute" and the bed law of docs/theory-bed.md.

    ``disc``: the discretisation (femchute.discretisation); ``fixed``, ``fixed_values``:
    the Dirichlet dofs and their values (m/s); ``bed``: the bed law
    (femchute.basal.BedLaw), whose stick/slip state the steps update; ``gravity``:
    (g_x, g_z) in the bed-aligned frame (m/s²); ``viscosity_of``: |D| (1/s) -> ν_eff
    (m²/s); ``picard_iterations``, ``picard_tolerance``: Picard sweeps per step and the
    relative change of u that ends them early (docs/theory-fem.md, "Time
    discretisation"); ``solver``: a :class:`femchute.linsolve.LinearSolver` or a solver
    name, passed through to :func:`femchute.linsolve.solve`.
    """
    disc: object
    fixed: np.ndarray
    fixed_values: np.ndarray
    bed: object
    gravity: tuple[float, float]
    viscosity_of: Callable
    picard_iterations: int = 1
    picard_tolerance: float = 1e-6
    solver: object = "superlu"
    #: ν (m²/s) of a first linearisation from a strain-free state, or None: at |D| = 0 the
    #: regularised laws give their rigid value ν + τ_y m everywhere, which says nothing about
    #: where the material yields, and lagged from rest it holds a yielding material for its
    #: first steps (docs/theory-model.md, "Starting from rest")
    start_viscosity: float | None = None


def _reduced_system(K, f, active, fixed, values, rep):
    """The reduced system of docs/theory-fem.md ("Linear solver"): (A, b, free, x) with A the
    rows and columns of the ``free`` dofs (active, not fixed) of K, b = f[free] − K[free, fixed]
    values, and x the full vector holding the fixed values; with ``rep`` (periodic
    identification dof -> representative) reduced to representatives first, K' = Pᵀ K P,
    f' = Pᵀ f with P[i, rep[i]] = 1 (``free`` and x are then in representatives)."""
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
    return _columns(Kf, free, n), b, free, x


def solve_constrained(K, f, active, fixed, values, rep=None, solver="superlu",
                      ordering="minimum-degree"):
    """Solve K x = f on the ``active`` dofs with x[fixed] = values and x = 0 elsewhere
    (``ordering``: SuperLU's column ordering, :data:`femchute.linsolve.ORDERINGS`): the
    reduced system of :func:`_reduced_system` (dofs touching no fluid cell and Dirichlet
    dofs removed; periodic dofs identified)."""
    A, b, free, x = _reduced_system(K, f, active, fixed, values, rep)
    x[free] = solve(A, b, solver, ordering)
    return x if rep is None else x[rep]


def _solve_with_stuck_removed(system, problem, stuck, rep, ordering):
    """``system`` solved by :func:`solve_constrained` with the problem's Dirichlet dofs and
    the ``stuck`` bed dofs (x = 0) removed."""
    return solve_constrained(system.matrix, system.rhs, system.active,
                             np.concatenate([problem.fixed, stuck]),
                             np.concatenate([problem.fixed_values, np.zeros(len(stuck))]),
                             rep, problem.solver, ordering)


def _row_updater(problem, ordering):
    """A :class:`~femchute.linsolve.RowUpdatedSolver` for the sweeps of one step when its bed
    law has an active set (stuck dofs and friction change between the re-solves) and the
    solver is SuperLU; None otherwise."""
    if not problem.bed.needs_reactions or resolve_solver(problem.solver) != "superlu":
        return None
    stats = problem.solver.stats if isinstance(problem.solver, LinearSolver) else None
    return RowUpdatedSolver(ordering, stats=stats)


def solve_with_stuck_rows(K, f, active, fixed, values, stuck, rep, updater):
    """:func:`solve_constrained` with the Dirichlet dofs ``fixed`` removed and the ``stuck``
    bed dofs (x = 0) kept as identity rows, so that the reduced system of a step keeps its
    unknowns while the active set changes and a re-solve differs from the factorised system
    in the rows of the bed nodes whose friction or stick state changed (solved by
    ``updater``, a :class:`~femchute.linsolve.RowUpdatedSolver`)."""
    A, b, free, x = _reduced_system(K, f, active, fixed, values, rep)
    position = np.full(K.shape[0], -1, dtype=np.int64)
    position[free] = np.arange(len(free))
    rows = position[stuck if rep is None else rep[stuck]]
    rows = rows[rows >= 0]
    keep = np.ones(len(free))
    keep[rows] = 0.0
    A = (sp.diags(keep) @ A + sp.csr_matrix((np.ones(len(rows)), (rows, rows)),
                                            shape=A.shape)).tocsr()
    b[rows] = 0.0
    x[free] = updater.solve(A, b)
    return x if rep is None else x[rep]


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


def step_sweeps(problem, region: FluidRegion, x_start, x_mass, dt_mass, friction):
    """The solves of one step of ``problem`` (a :class:`StepProblem`) on the fluid region
    ``region`` (a :class:`femchute.cutcell.FluidRegion`: the cells and the cut cells'
    quadrature).

    Assemble with the lagged fields (advecting velocity, ν_eff) of the linearisation point,
    first ``x_start``, and the mass term (u − x_mass)/dt_mass (docs/theory-fem.md, "Time
    discretisation"), solve with the Dirichlet and stuck bed dofs, update the bed law's
    stick/slip states (docs/theory-bed.md).  While the states change, solve again with the
    same linearisation point: only the friction and the stuck dofs differ, so the system
    keeps its base (:meth:`StepSystem.with_friction
    <femchute.discretisation.StepSystem.with_friction>`: a fast rebuild where the pair
    has one, else the same assembly repeated).  Once they settle, a Picard sweep is done:
    repeat from the new iterate while sweeps remain and the relative change of u from the
    linearisation point is above ``problem.picard_tolerance``.  ``friction()`` gives the bed
    friction callable of the current sweep.  Returns (x_new, StepInfo)."""
    require_region(region, "step_sweeps")
    info = StepInfo()
    disc, bed_law = problem.disc, problem.bed
    rep = disc.representative
    x_lin = x_start                       # the linearisation point of the current sweep
    n_vel = disc.n_velocity
    picard_iterations = problem.picard_iterations
    max_sweeps = picard_iterations + bed_law.max_iterations
    picard_done = 0
    system = solved = None
    ordering = "minimum-degree"           # every fluid region (femchute.linsolve)
    x_new = x_start
    updater = _row_updater(problem, ordering)
    if problem.start_viscosity is not None and _strain_free(x_start, n_vel):
        x_lin = _start_predictor(problem, region, x_start, x_mass, dt_mass, friction,
                                 rep, ordering, info)

    def assemble(friction_of):            # at the linearisation point of the current sweep
        return disc.assemble(region, x_lin, x_mass, dt_mass, problem.gravity,
                             problem.viscosity_of, friction_of)

    for _ in range(max_sweeps):
        t0 = time.perf_counter()
        if system is None:
            renewed = assemble(friction())
        else:                             # same linearisation: rebuild the friction only
            renewed = system.with_friction(friction(), assemble)
        if updater is not None and (system is None or renewed.base is not system.base):
            updater.A = None              # a new base matrix: factorise afresh
        system = renewed
        t1 = time.perf_counter()
        stick = bed_law.stick_dofs()
        if updater is not None:
            x_new = solve_with_stuck_rows(system.matrix, system.rhs, system.active,
                                          problem.fixed, problem.fixed_values, stick, rep,
                                          updater)
        else:
            x_new = _solve_with_stuck_removed(system, problem, stick, rep, ordering)
        t2 = time.perf_counter()
        solved = system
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
        info.picard_change = (_norm(x_new[:n_vel] - x_lin[:n_vel])
                              / max(_norm(x_new[:n_vel]), 1e-300))
        if changed:
            continue                      # same linearisation, new friction / stuck dofs
        picard_done += 1
        if picard_done >= picard_iterations or info.picard_change < problem.picard_tolerance:
            break
        x_lin, system = x_new, None       # a Picard sweep: linearise at the new iterate
    info.system = solved
    return x_new, info


def _strain_free(x, n_velocity) -> bool:
    """Whether the velocity of ``x`` is one uniform translation (|D| = 0 everywhere): the
    velocity dofs interleave the two components."""
    u = x[:n_velocity]
    return bool(np.all(u[0::2] == u[0]) and np.all(u[1::2] == u[1]))


def _start_predictor(problem, region, x_start, x_mass, dt_mass, friction, rep, ordering, info):
    """The step solved with the Newtonian ν_eff = ``problem.start_viscosity`` from a
    strain-free ``x_start``: the linearisation point of the step's first sweep, whose ν_eff
    then comes from a strain rate (a material below its yield stress returns to the rigid
    branch there; one above it starts to flow).  The bed law's states are not updated."""
    nu0 = problem.start_viscosity

    def newtonian(norm_D):
        return np.full(np.shape(norm_D), nu0)
    t0 = time.perf_counter()
    system = problem.disc.assemble(region, x_start, x_mass, dt_mass, problem.gravity,
                                   newtonian, friction())
    t1 = time.perf_counter()
    x = _solve_with_stuck_removed(system, problem, problem.bed.stick_dofs(), rep, ordering)
    info.timings["assembly"] += t1 - t0
    info.timings["solve"] += time.perf_counter() - t1
    info.solves += 1
    return x


class Stepper(ABC):
    """A time stepper bound to one :class:`StepProblem` (docs/theory-fem.md, "Time
    discretisation").  Subclasses set ``name`` (the ``time.scheme`` they are registered
    under) and ``order`` (the temporal order of accuracy, checked by
    tests/test_time_order.py) and implement :meth:`step`; a multistep stepper keeps its
    history in the stepper and gives it to checkpoints through :meth:`state`."""
    name: str
    order: int

    def __init__(self, problem: StepProblem):
        self.problem = problem

    @abstractmethod
    def step(self, x_old, dt, region: FluidRegion, *, picard_iterations=None,
             picard_tolerance=None) -> tuple[np.ndarray, StepInfo]:
        """Advance x_old by dt (s; math.inf: the steady problem) on the fluid region
        ``region`` (a :class:`~femchute.cutcell.FluidRegion`; an integer array of whole cells
        is accepted at this public entry point and converted by
        :meth:`FluidRegion.of <femchute.cutcell.FluidRegion.of>`, anything else is a
        TypeError); returns (x_new, StepInfo).  ``picard_iterations``, ``picard_tolerance``:
        None for the problem's values."""

    def reset(self) -> None:
        """Forget the history (a one-step stepper has none)."""

    def state(self) -> dict:
        """Plain data (numpy arrays, numbers, None, lists/dicts of those) that
        :meth:`load_state` turns back into this stepper's state, for checkpoints."""
        return {}

    def load_state(self, state: dict) -> None:
        """Restore a :meth:`state`."""

    def _problem_for(self, picard_iterations, picard_tolerance) -> StepProblem:
        """The bound problem with the Picard settings of this step (None: the problem's)."""
        p = self.problem
        if picard_iterations is None and picard_tolerance is None:
            return p
        return dataclasses.replace(
            p, picard_iterations=(p.picard_iterations if picard_iterations is None
                                  else picard_iterations),
            picard_tolerance=p.picard_tolerance if picard_tolerance is None else picard_tolerance)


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
    (docs/theory-fem.md, "Second order".)
    """
    w = dt / dt_prev
    return dt * (1 + w) / (1 + 2 * w), (1 + w) ** 2 / (1 + 2 * w), w * w / (1 + 2 * w), 1 + w, w


def _combine(coefficients, x_old, past):
    """c₀ uⁿ − c₁ uⁿ⁻¹ − … for ``past`` = [uⁿ⁻¹, …]; uⁿ itself (no arithmetic) when the
    formula has one level (c = (1,))."""
    if not past:
        return x_old
    x = coefficients[0] * x_old
    for c, x_past in zip(coefficients[1:], past):
        x = x - c * x_past
    return x


class BDF(Stepper):
    """The semi-implicit BDF family: the step of order k solves (u − x_eff)/Δt_eff + (a·∇)u −
    div(2 ν_eff D(u)) + ∇p = g with x_eff = c₀ uⁿ − c₁ uⁿ⁻¹ − … and the lagged fields (a,
    ν_eff, the sign of the bed slip) from u* = e₀ uⁿ − e₁ uⁿ⁻¹ − … (docs/theory-fem.md,
    "Time discretisation" and "Second order").

    Each order is one subclass (as Dedalus' multistep schemes) that owns its formula and
    declares its history: ``order``, ``history_length`` (the past levels uⁿ⁻¹, … it keeps,
    order − 1), :meth:`formula` (its coefficients through order + 1 levels) and ``lower``
    (the scheme of one order less, whose formula a step takes when the history holds fewer
    levels).  The stepper keeps its own history (the past levels and their steps); a step
    without a usable history (see :meth:`_history_usable`) takes the order-1 formula,
    backward Euler, and a step below the stepper's order counts as a restart.  A new order is
    one new class (:class:`BDF3`: ``order = 3``, ``history_length = 2``, ``lower = BDF2`` and
    its :meth:`formula`)."""
    #: the past levels uⁿ⁻¹, uⁿ⁻², … (and their steps) the formula needs: order − 1
    history_length: int = 0
    #: the scheme of one order less (None for order 1)
    lower: type[BDF] | None = None

    def __init__(self, problem: StepProblem):
        super().__init__(problem)
        if self.history_length != self.order - 1:
            raise ValueError(f"{type(self).__name__}: a BDF formula of order {self.order} "
                             f"keeps {self.order - 1} past levels, not {self.history_length}")
        self._history = None
        self.restarts = 0           # steps taken below the stepper's order (first, restarts)

    @staticmethod
    @abstractmethod
    def formula(dts) -> tuple[float, tuple, tuple]:
        """(Δt_eff, c, e) of this order for the step sizes dts = (Δtₙ, Δtₙ₋₁, …) (``order``
        of them): x_eff = c₀ uⁿ − c₁ uⁿ⁻¹ − …, u* = e₀ uⁿ − e₁ uⁿ⁻¹ − …."""

    @classmethod
    def coefficients(cls, dts):
        """(Δt_eff, c, e) of the formula through len(dts) + 1 levels: this scheme's, or that
        of the lower scheme of order len(dts) (:attr:`lower`)."""
        scheme = cls
        while scheme is not None and scheme.order > len(dts):
            scheme = scheme.lower
        if scheme is None or scheme.order != len(dts):
            raise ValueError(f"no BDF coefficients through {len(dts) + 1} levels")
        return scheme.formula(tuple(dts))

    def step(self, x_old, dt, region, *, picard_iterations=None, picard_tolerance=None):
        """Advance x_old by dt (s; math.inf: the steady problem) on ``region`` (as for
        :meth:`Stepper.step`); returns (x_new, StepInfo).  The first step (and every step
        after a restart, see :meth:`_history_usable`) is a backward-Euler step; the loop of
        solves is :func:`step_sweeps`."""
        problem = self._problem_for(picard_iterations, picard_tolerance)
        region = FluidRegion.of(region)
        active_cells = region.cells
        past = self._past(x_old, dt, active_cells)
        if len(past) < self.order - 1:
            self.restarts += 1
        dt_eff, c, e = self.coefficients((dt,) + tuple(dt_k for _, dt_k in past))
        states = [x_k for x_k, _ in past]
        x_eff = _combine(c, x_old, states)
        x_star = _combine(e, x_old, states)
        bed_law = problem.bed
        if past:
            disc = problem.disc
            friction = lambda: self._friction(disc, bed_law.friction(), x_star)  # noqa: E731
        else:
            friction = bed_law.friction
        bed_law.start_region(region)
        bed_law.start_step(x_old, dt)
        x_new, info = step_sweeps(problem, region, x_star, x_eff, dt_eff, friction)
        if self.history_length:
            self._remember(x_old, x_new, dt, active_cells, past)
        return x_new, info

    def _past(self, x_old, dt, active_cells):
        """The usable history, [(uⁿ⁻¹, Δtₙ₋₁), …] newest first, or [] (order 1, or a
        restart)."""
        if not self.history_length or not self._history_usable(x_old, dt, active_cells):
            return []
        return [(x, dt_k) for x, dt_k in self._history["levels"]]

    def _history_usable(self, x_old, dt, active_cells):
        """The history applies if the last step ended in x_old on the same fluid cells.

        A change of the fluid cell set (chute front, surface flicker) gives dofs without a
        value at tₙ₋₁ (their uⁿ comes from ``extend_velocity``): the step restarts with
        backward Euler rather than mixing a history that does not exist.  So does any x_old
        that is not the last result (the caller reset or edited the state) and Δt = ∞."""
        h = self._history
        if h is None or not np.isfinite(dt):
            return False
        dts = [dt_k for _, dt_k in h["levels"]]
        if not all(np.isfinite(dt_k) for dt_k in dts):
            return False
        if not (dt > 0 and all(dt_k > 0 for dt_k in dts)):
            return False
        if not np.array_equal(h["cells"], active_cells):
            return False
        dofs = h["dofs"]
        return bool(np.array_equal(x_old[dofs], h["x_new"][dofs]))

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

    def _remember(self, x_old, x_new, dt, active_cells, past):
        """Keep uⁿ (x_old) and Δtₙ as the newest past level before the levels this step used
        (at most ``history_length``), with the step's result and fluid cells."""
        levels = ([(x_old.copy(), float(dt))] + list(past))[:self.history_length]
        self._history = dict(levels=levels, x_new=x_new.copy(), cells=active_cells.copy(),
                             dofs=self.problem.disc.velocity_dofs_of_cells(active_cells))

    def reset(self):
        """Forget the history: the next step is a backward-Euler step."""
        self._history = None

    def state(self) -> dict:
        """The history (the past levels [(uⁿ⁻¹, Δtₙ₋₁), …], the last result, its fluid cells
        and their velocity dofs; None before the first step) and the restart count."""
        return {"history": copy.deepcopy(self._history), "restarts": self.restarts}

    def load_state(self, state: dict) -> None:
        """Restore a :meth:`state` (also one saved as attributes, key ``_history``, and a
        one-level history saved as ``x_old``, ``dt``)."""
        history = state["history"] if "history" in state else state.get("_history")
        history = copy.deepcopy(history)
        if history is not None and "levels" not in history:
            history["levels"] = [(history.pop("x_old"), float(history.pop("dt")))]
        if history is not None:
            history["levels"] = [(x, float(dt_k)) for x, dt_k in history["levels"]]
        self._history = history
        self.restarts = int(state.get("restarts", 0))


@register_stepper
class BackwardEuler(BDF):
    """Semi-implicit backward Euler: (u − uⁿ)/Δt + (a·∇)u − div(2 ν_eff D(u)) + ∇p = g.

    The BDF formula of order 1 (docs/theory-fem.md, "Time discretisation"); it keeps no
    history."""
    name = "backward-euler"
    order = 1
    history_length = 0

    @staticmethod
    def formula(dts):
        """(Δtₙ, (1,), (1,)): x_eff = u* = uⁿ."""
        return dts[0], (1.0,), (1.0,)


@register_stepper
class BDF2(BDF):
    """Semi-implicit BDF2 (variable step): second order in time, extrapolated lagged fields.

    The BDF formula of order 2 with the coefficients of :func:`_bdf2_coefficients`
    (docs/theory-fem.md, "Second order"); it keeps one past level, and ``restarts`` counts
    the steps taken as backward Euler (the first step, and steps after the fluid cell set or
    the state changed)."""
    name = "bdf2"
    order = 2
    history_length = 1
    lower = BackwardEuler

    @staticmethod
    def formula(dts):
        """The variable-step BDF2 coefficients of :func:`_bdf2_coefficients` for
        dts = (Δtₙ, Δtₙ₋₁)."""
        dt_eff, c_n, c_nm1, e_n, e_nm1 = _bdf2_coefficients(dts[0], dts[1])
        return dt_eff, (c_n, c_nm1), (e_n, e_nm1)


def _lagrange_bdf(dts):
    """(Δt_eff, c, e) of the variable-step BDF formula through len(dts) + 1 levels, from the
    Lagrange polynomial through t_{n+1} = 0, t_n = −Δtₙ, t_{n−1} = −Δtₙ − Δtₙ₋₁, …: its
    derivative at t_{n+1} gives Δt_eff and x_eff = c₀ uⁿ − c₁ uⁿ⁻¹ − …, the polynomial
    through t_n, t_{n−1}, … at t_{n+1} the extrapolation u* = e₀ uⁿ − e₁ uⁿ⁻¹ − …."""
    t = np.concatenate([[0.0], -np.cumsum(dts)])

    def derivative_weight(j):
        others = np.delete(t, j)
        return (np.sum([np.prod(0.0 - np.delete(others, m)) for m in range(len(others))])
                / np.prod(t[j] - others))

    def extrapolation_weight(j):
        others = np.delete(t[1:], j)
        return np.prod(0.0 - others) / np.prod(t[1:][j] - others)

    a = [derivative_weight(j) for j in range(len(t))]
    w = [extrapolation_weight(j) for j in range(len(t) - 1)]
    c = (-a[1] / a[0],) + tuple(a[j] / a[0] for j in range(2, len(t)))
    e = (w[0],) + tuple(-wj for wj in w[1:])
    return 1.0 / a[0], c, e


@register_stepper
class BDF3(BDF):
    """Semi-implicit BDF3 (variable step): third order in time once its history is full.

    The BDF formula of order 3 from the Lagrange polynomial through four levels
    (:func:`_lagrange_bdf`), the lagged fields from the quadratic extrapolation through
    three; it keeps two past levels and starts, as every order, with backward Euler and then
    BDF2 while its history fills (so from rest the start's O(Δt²) local error bounds the
    observed order by 2; from a third-order history it is 3)."""
    name = "bdf3"
    order = 3
    history_length = 2
    lower = BDF2

    @staticmethod
    def formula(dts):
        """The variable-step BDF3 coefficients for dts = (Δtₙ, Δtₙ₋₁, Δtₙ₋₂)."""
        return _lagrange_bdf(dts)
