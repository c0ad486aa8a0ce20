"""The linear system of one time step, as every discretisation returns it from ``assemble``."""
from __future__ import annotations

from typing import Callable

import scipy.sparse as sp

__all__ = ["StepSystem"]


class StepSystem:
    """One step's linear system on the full dof vector.

    ``matrix = base + friction``; ``base`` holds everything but the bed friction term,
    ``friction`` the Coulomb term ∫_bed c_F N v_x ds, ``normal_force`` the operator
    x ↦ (∫_bed N φ_i ds)_i (the bed term with c_F = 1), for the stick/slip checks; it may be
    given as a function that builds it, and is then built on first use.
    ``active`` lists the dofs that touch a fluid cell.  ``friction_for``: a pair's fast
    friction rebuild, friction_of -> the friction matrix of the same assembly with another
    bed friction (None: :meth:`with_friction` assembles anew).  (docs/theory-fem.md, "Weak
    form of one step" and "The bed term and its sign".)
    """

    def __init__(self, base, friction, normal_force, rhs, active,
                 friction_for: Callable | None = None):
        self.base, self.friction, self.rhs, self.active = base, friction, rhs, active
        self._normal = normal_force
        self._matrix = None
        self._friction_for = friction_for

    @property
    def normal_force(self) -> sp.csr_matrix:
        """(n_dofs, n_dofs) bed operator with c_F = 1: x ↦ (∫_bed N φ_i ds)_i (m³/s² per
        unit width, kinematic)."""
        if callable(self._normal):
            self._normal = self._normal()
        return self._normal

    @property
    def matrix(self) -> sp.csr_matrix:
        """The step matrix ``base + friction`` (built on first use)."""
        if self._matrix is None:
            self._matrix = self.base + self.friction if self.friction.nnz else self.base
        return self._matrix

    def with_friction(self, friction_of, reassemble: Callable | None = None) -> "StepSystem":
        """The system ``assemble`` returns for the same arguments but the bed friction
        ``friction_of`` (the active-set sweeps of one step, :func:`femchute.stepper.step_sweeps`,
        change only the friction and the stuck dofs).

        With the pair's fast rebuild (``friction_for``) the base, right-hand side and
        normal-force operator are this one's (shared, not copied: ``base`` is the same
        object) and the friction matrix is rebuilt from this assembly's bed data; without
        it, ``reassemble(friction_of)``, the whole assembly again (a new ``base``)."""
        if self._friction_for is not None:
            return StepSystem(self.base, self._friction_for(friction_of),
                              lambda: self.normal_force, self.rhs, self.active,
                              self._friction_for)
        if reassemble is None:
            raise ValueError("StepSystem.with_friction: this system has no fast friction "
                             "rebuild; pass reassemble(friction_of) -> StepSystem")
        return reassemble(friction_of)
