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

_STEPPERS: dict[str, type] = {}


def register_stepper(cls):
    _STEPPERS[cls.name] = cls
    return cls


def get_stepper(name: str):
    try:
        return _STEPPERS[name]
    except KeyError:
        raise KeyError(f"time.scheme = {name!r}: unknown; registered: "
                       + ", ".join(sorted(_STEPPERS))) from None


def steppers() -> dict[str, type]:
    return dict(_STEPPERS)


@dataclass
class StepInfo:
    """What one step did."""
    solves: int = 0
    picard_change: float = 0.0
    active_dofs: int = 0
    timings: dict = field(default_factory=lambda: {"assembly": 0.0, "solve": 0.0})


def solve_constrained(K, f, active, fixed, values, rep=None, solver="superlu"):
    """Solve K x = f on the ``active`` dofs with x[fixed] = values and x = 0 elsewhere.

    With ``rep`` (periodic identification dof -> representative) the system is reduced
    to representatives first, K' = Pᵀ K P, f' = Pᵀ f with P[i, rep[i]] = 1.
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
    fixed = np.unique(fixed)
    free = np.setdiff1d(active, fixed, assume_unique=False)
    Kf = K[free]
    b = f[free] - Kf[:, fixed] @ x[fixed]
    x[free] = solve(Kf[:, free], b, solver)
    if rep is not None:
        x = x[rep]
    return x


def _to_full(vec, rep):
    """Sum a residual over identified dofs and give each dof its representative's value."""
    if rep is None:
        return vec
    summed = np.bincount(rep, weights=vec, minlength=len(vec))
    return summed[rep]


@register_stepper
class BackwardEuler:
    """Semi-implicit backward Euler: (u − uⁿ)/Δt + (a·∇)u − div(2 ν_eff D(u)) + ∇p = g."""
    name = "backward-euler"
    order = 1

    def step(self, disc, x_old, dt, active_cells, fixed, values, bed_law, gravity,
             viscosity_of, picard_iterations=1, picard_tolerance=1e-6, solver="superlu"):
        """Advance x_old by dt; returns (x_new, StepInfo)."""
        import time
        info = StepInfo()
        rep = disc.representative
        bed_law.start_step(x_old)
        x_iter = x_old
        nu = disc.n_velocity
        max_sweeps = picard_iterations + getattr(bed_law, "max_iterations", 0)
        picard_done = 0
        for _ in range(max_sweeps):
            t0 = time.perf_counter()
            system = disc.assemble(active_cells, x_iter, x_old, dt, gravity, viscosity_of,
                                   bed_law.friction())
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
            reaction = _to_full(system.base @ x_new - system.rhs, rep)
            normal = _to_full(system.normal_force @ x_new, rep)
            changed = bed_law.update(x_new, reaction, normal, system.active)
            du = np.linalg.norm(x_new[:nu] - x_iter[:nu])
            info.picard_change = du / max(np.linalg.norm(x_new[:nu]), 1e-300)
            x_iter = x_new
            if not changed:
                picard_done += 1
                if picard_done >= picard_iterations or info.picard_change < picard_tolerance:
                    break
        return x_iter, info
