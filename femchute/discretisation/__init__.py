"""Element pairs behind one interface, and the registry that maps a name to a pair.

The time steppers, the bed laws, the free surface, the diagnostics and the output writers see a
discretisation only through :class:`Discretisation` (members, units and conventions are listed
there); where the fluid is reaches a pair as one type, :class:`femchute.cutcell.FluidRegion`.
The case key ``discretisation.scheme`` selects a registered pair by name (see
docs/theory-fem.md for the method, docs/case-reference.md for the registered names).

Modules:

* :mod:`~femchute.discretisation.base`: :class:`Discretisation` and the registry
  (:func:`register`, :func:`get_scheme`, :func:`schemes`);
* :mod:`~femchute.discretisation.system`: :class:`StepSystem`, what ``assemble`` returns;
* :mod:`~femchute.discretisation.assembly`: what every assembly shares (dof-set union, the
  bed law's friction value split into c_F and k_D);
* :mod:`~femchute.discretisation.cut_generic`: the cut cells of every lattice pair through
  the pair's declared cut-cell members (:class:`StructuredLattice`);
* :mod:`~femchute.discretisation.lattice`: :class:`StructuredLattice`, the shared
  implementation for pairs on the structured grid (node lattices, point location, periodic
  map, dof sets, velocity extension, interpolation, output grid, errors, generic assembly),
  and :class:`Q2Lattice` for pairs with a Q2 velocity;
* :mod:`~femchute.discretisation.taylor_hood_q2q1`: :class:`TaylorHoodQ2Q1` (the default, with
  its structured fast assembly);
* :mod:`~femchute.discretisation.taylor_hood_p2p1`: :class:`TaylorHoodP2P1`;
* :mod:`~femchute.discretisation.q2_p1disc`: :class:`Q2P1Disc`, with its pressure element
  :class:`ElementQuadP1Disc` from :mod:`~femchute.discretisation.elements`.

A new pair is one subclass of :class:`Discretisation` (usually of :class:`StructuredLattice`),
registered with :func:`register`; examples/custom_pair.py is a complete one.
"""
from __future__ import annotations

from .base import SCHEMES, Discretisation, get_scheme, register, schemes
from .system import StepSystem
from .lattice import Q2Lattice, StructuredLattice
from .elements import ElementQuadP1Disc
# the pairs register themselves on import, in this order (``schemes()`` lists them so)
from .taylor_hood_q2q1 import TaylorHoodQ2Q1
from .taylor_hood_p2p1 import TaylorHoodP2P1
from .q2_p1disc import Q2P1Disc

__all__ = ["Discretisation", "StepSystem", "StructuredLattice", "Q2Lattice",
           "TaylorHoodQ2Q1", "TaylorHoodP2P1", "Q2P1Disc", "ElementQuadP1Disc",
           "SCHEMES", "register", "get_scheme", "schemes"]
