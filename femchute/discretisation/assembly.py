"""What every assembly of a step system shares (the generic, the cut-cell and the fast one):
the union of dof sets, the bed law's friction value split into its two terms, and the
evaluation of the step's coefficients (ν_eff, c_F, k_D) checked finite before any solve.

Imported by :mod:`~femchute.discretisation.lattice`,
:mod:`~femchute.discretisation.cut_generic` and
:mod:`~femchute.discretisation.taylor_hood_q2q1`; it imports none of them.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..linsolve import LinearSolveError
from ..rheology import viscosity_at

__all__ = ["sorted_union", "friction_parts", "has_bed_terms", "NonFiniteCoefficient",
           "require_finite", "effective_viscosity", "bed_coefficients", "at_points",
           "in_cells"]


def sorted_union(n, *index_arrays) -> np.ndarray:
    """Sorted distinct values of integer arrays with values in [0, n) (a mask, no sort)."""
    mask = np.zeros(n, dtype=bool)
    for a in index_arrays:
        mask[np.ravel(a)] = True
    return np.flatnonzero(mask)


def friction_parts(value):
    """(c_F, k_D, s_N) from what a bed law's friction callable returns at the bed quadrature
    points: c_F alone (the Coulomb factor, dimensionless), the pair (c_F, k_D) with k_D
    (m/s) the coefficient of the linear drag term ∫_bed k_D u_x v_x ds (the lagged Voellmy
    drag g |u_b| u_b/ξ, docs/theory-bed.md), or the triple (c_F, k_D, s_N) with s_N (1/m) the
    coefficient of the viscous drag ∫_bed s_N ν_eff u_x v_x ds (the Navier slip 1/ℓ_s of a
    declared contact line, docs/theory-surface.md); k_D and s_N are None when not given."""
    if isinstance(value, tuple):
        c, k, *rest = value
        s = rest[0] if rest else None
        return (np.asarray(c, dtype=float), None if k is None else np.asarray(k, dtype=float),
                None if s is None else np.asarray(s, dtype=float))
    return np.asarray(value, dtype=float), None, None


def has_bed_terms(c, k) -> bool:
    """Whether a friction factor c_F or a drag coefficient k_D (or None) is non-zero."""
    return bool(np.any(c != 0.0) or (k is not None and np.any(k != 0.0)))


class NonFiniteCoefficient(LinearSolveError):
    """A coefficient of the step system (ν_eff, the bed friction factor c_F or the drag
    coefficient k_D) is not finite where it was evaluated: raised by the assembly, before the
    solve, naming the quantity and where.  A :class:`~femchute.linsolve.LinearSolveError`
    (the step cannot be solved), so the time loop reports it with the time and the step."""


def require_finite(values, quantity: str, where: Callable) -> None:
    """A :class:`NonFiniteCoefficient` unless every value of ``values`` is finite: one line
    naming ``quantity``, the first non-finite value, how many there are, and
    ``where(index)`` (a description of the place of the value at that multi-index)."""
    values = np.asarray(values)
    finite = np.isfinite(values)
    if finite.all():
        return
    bad = np.flatnonzero(~finite.ravel())
    index = np.unravel_index(bad[0], values.shape)
    raise NonFiniteCoefficient(
        f"non-finite {quantity} ({values[index]!r}) at {len(bad)} of {values.size} "
        f"quadrature points, the first {where(index)}: the step system was not solved")


def at_points(x, z) -> Callable:
    """``where`` for values at points with coordinates x, z (m; arrays of the values' shape,
    z may be a number)."""
    def where(index):
        zi = z if np.ndim(z) == 0 else np.asarray(z)[index]
        return f"at (x, z) = ({float(np.asarray(x)[index]):.6g}, {float(zi):.6g}) m"
    return where


def _on_bed(xq, shape) -> Callable:
    """``where`` for bed values of ``shape`` at the bed points x_q (on z = 0)."""
    if np.shape(xq) != tuple(shape):
        return lambda index: "on the bed"
    return at_points(xq, 0.0)


def in_cells(disc, cells) -> Callable:
    """``where`` for values of shape (len(cells), ...): the grid cell of the first axis."""
    def where(index):
        e = int(np.asarray(cells)[index[0]])
        i, j = divmod(e, disc.nz)
        xc = 0.5 * (disc.x_lines[i] + disc.x_lines[i + 1])
        zc = 0.5 * (disc.z_lines[j] + disc.z_lines[j + 1])
        return f"in grid cell (i, j) = ({i}, {j}) with centre (x, z) = ({xc:.6g}, {zc:.6g}) m"
    return where


def effective_viscosity(viscosity_of, norm, pressure, where: Callable) -> np.ndarray:
    """ν_eff (m²/s) of :func:`femchute.rheology.viscosity_at` (from |D| ``norm`` and, if the
    rheology needs it, ``pressure()``), evaluated without numpy's floating-point warnings
    and checked finite (:func:`require_finite`, ``where`` the places of the values)."""
    with np.errstate(all="ignore"):
        nu = viscosity_at(viscosity_of, norm, pressure)
    require_finite(nu, "effective viscosity nu_eff", where)
    return nu


def bed_coefficients(friction_of, xq, ub, nu=None):
    """(c_F, k_D) of :func:`friction_parts` from the bed law's ``friction_of(xq, ub)`` at the
    bed points x_q (m, on z = 0) with the slip velocities u_b (m/s), evaluated without
    numpy's floating-point warnings and checked finite.  A viscous drag s_N (1/m) is added
    to k_D as s_N ν_eff with ``nu`` the lagged ν_eff (m²/s) of the assembly at the same
    points (a law that returns s_N with an assembly that passes no ``nu`` is a ValueError)."""
    with np.errstate(all="ignore"):
        c, k, s = friction_parts(friction_of(xq, ub))
    require_finite(c, "bed friction factor c_F", _on_bed(xq, np.shape(c)))
    if k is not None:
        require_finite(k, "bed drag coefficient k_D", _on_bed(xq, np.shape(k)))
    if s is not None:
        require_finite(s, "bed slip coefficient 1/l_s", _on_bed(xq, np.shape(s)))
        if nu is None:
            raise ValueError("the bed law returns a viscous drag (Navier slip) but this "
                             "assembly passes no nu_eff at the bed points")
        drag = s * np.asarray(nu, dtype=float)
        k = drag if k is None else k + drag
    return c, k
