"""What every assembly of a step system shares (the generic, the cut-cell and the fast one):
the union of dof sets and the bed law's friction value split into its two terms.

Imported by :mod:`~femchute.discretisation.lattice`,
:mod:`~femchute.discretisation.cut_generic` and
:mod:`~femchute.discretisation.taylor_hood_q2q1`; it imports none of them.
"""
from __future__ import annotations

import numpy as np

__all__ = ["sorted_union", "friction_parts", "has_bed_terms"]


def sorted_union(n, *index_arrays) -> np.ndarray:
    """Sorted distinct values of integer arrays with values in [0, n) (a mask, no sort)."""
    mask = np.zeros(n, dtype=bool)
    for a in index_arrays:
        mask[np.ravel(a)] = True
    return np.flatnonzero(mask)


def friction_parts(value):
    """(c_F, k_D) from what a bed law's friction callable returns at the bed quadrature
    points: c_F alone (the Coulomb factor, dimensionless) or the pair (c_F, k_D) with k_D
    (m/s) the coefficient of the linear drag term ∫_bed k_D u_x v_x ds (the lagged Voellmy
    drag g |u_b| u_b/ξ, docs/theory-bed.md); k_D is None when not given."""
    if isinstance(value, tuple):
        c, k = value
        return np.asarray(c, dtype=float), None if k is None else np.asarray(k, dtype=float)
    return np.asarray(value, dtype=float), None


def has_bed_terms(c, k) -> bool:
    """Whether a friction factor c_F or a drag coefficient k_D (or None) is non-zero."""
    return bool(np.any(c != 0.0) or (k is not None and np.any(k != 0.0)))
