"""The interface every element pair implements, and the registry that maps a name to a pair.

:class:`Discretisation` lists every member that the rest of femchute (the time steppers, the
bed laws, the free surface, the diagnostics, the output writers, the simulation) and the
verification tests use on a discretisation object; nothing outside a pair's own module uses
anything else.  A new pair subclasses it (in practice
:class:`~femchute.discretisation.lattice.StructuredLattice`, which implements most of it for
pairs on the structured grid) and is made available under its ``name`` by :func:`register`.
The method is described in docs/theory-fem.md; the free-surface side (active cells, velocity
extension) in docs/theory-surface.md.

Conventions shared by all pairs:

* the unknown vector is ``x = [velocity dofs | pressure dofs]`` (length ``n_dofs``), velocity
  components interleaved (dof 2k is u, 2k + 1 is w of velocity node k);
* *cells* are the nx × nz rectangles of the overlay grid, indexed e = i nz + j (column i,
  row j, as ``MeshQuad.init_tensor``), whatever the mesh elements of the pair are;
* where the fluid is, the cells a step is assembled on with the quadrature of their cut
  parts, is one type, :class:`femchute.cutcell.FluidRegion` (:meth:`Discretisation.assemble`);
* points are (n, 2) arrays of (x, z) in m; velocities in m/s, kinematic pressures and
  stresses in m²/s² (divided by the density), viscosities in m²/s.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Callable

import numpy as np
from skfem import Element, Mesh

from ..cutcell import FluidRegion
from ..registry import Registry
from ..rheology import strain_rate_norm, viscosity_at
from .system import StepSystem

__all__ = ["Discretisation", "SCHEMES", "register", "get_scheme", "schemes"]

SCHEMES = Registry("discretisation.scheme")
#: class decorator: make a discretisation available under ``cls.name``
register = SCHEMES.register
#: the discretisation class registered under a name (KeyError lists the known ones)
get_scheme = SCHEMES.get
#: all registered discretisations, name -> class
schemes = SCHEMES.all


class Discretisation(ABC):
    """An element pair on the structured nx × nz grid of [0, length] × [0, height].

    Construct with ``cls(length, height, nx, nz, periodic_x=False, xs=None, zs=None,
    bed=None)`` (``periodic_x``: the dofs at x = length are identified with those at x = 0,
    for layer cases; ``xs``, ``zs``: the grid lines of a graded grid, None for equal spacing,
    accepted by pairs with ``supports_graded`` only; ``bed``: a curved
    :class:`~femchute.bed_geometry.BedCurve`, accepted by pairs with ``supports_curved_bed``
    only: the grid is then the logical (s, n) lattice of arc length and bed-normal distance,
    mapped onto the first incline's frame, docs/theory-curved-bed.md).  Subclasses
    implement the abstract methods and set the instance attributes below; the base
    constructor sets the grid geometry.  The attributes (class attributes first):

    name
        Registry name, the value of ``discretisation.scheme`` in a case file.
    expected_rates
        Convergence rates the manufactured-solution tests expect
        (keys among ``velocity_L2``, ``velocity_H1``, ``pressure_L2``).
    intorder
        scikit-fem quadrature order of the assembly (exact degree).
    length, height
        Domain size L × H_dom (m).
    nx, nz
        Number of grid cells along x and z.
    graded
        Whether the grid lines were given (``xs``, ``zs``: a tensor-product graded grid,
        docs/theory-fem.md, "Graded meshes") rather than equally spaced.
    x_lines, z_lines
        The nx + 1 and nz + 1 grid lines (m); hx, hz their spacings (the column widths and
        row heights).
    dx, dz
        Cell size (m): length / nx, height / nz; on a graded grid the smallest column width
        and row height.
    periodic
        Whether the dofs at x = length are identified with those at x = 0.
    ncells
        Number of grid cells, nx · nz (the cells ``assemble`` and ``cells_containing``
        refer to, not necessarily the mesh elements).
    n_velocity, n_pressure, n_dofs
        Sizes of the velocity block, the pressure block and the whole vector x.
    mesh
        The scikit-fem mesh the pair is assembled on (for verification forms).
    velocity_element, pressure_element
        The scikit-fem elements of velocity (vector-valued) and pressure on ``mesh``.
    bed_facets
        Indices of the facets of ``mesh`` on the bed z = 0.
    bed_curve, mapped
        The curved bed (None for a straight one) and whether the grid is mapped by it.  On a
        mapped grid every point argument and location is logical (s, n), and velocities are
        in the local components (along the bed, normal to it) at their node or point.
    """

    name: str
    expected_rates: dict[str, float]
    intorder: int
    #: whether the pair runs on a tensor-product graded grid (``xs``, ``zs`` given)
    supports_graded: bool = False
    #: whether the pair runs on the bed-fitted grid of a curved bed (``bed`` given)
    supports_curved_bed: bool = False

    length: float
    height: float
    nx: int
    nz: int
    dx: float
    dz: float
    periodic: bool
    ncells: int
    n_velocity: int
    n_pressure: int
    n_dofs: int
    mesh: Mesh
    velocity_element: Element
    pressure_element: Element
    bed_facets: np.ndarray

    def __init__(self, length: float, height: float, nx: int, nz: int,
                 periodic_x: bool = False, xs=None, zs=None, bed=None):
        self.length, self.height, self.nx, self.nz = float(length), float(height), nx, nz
        self.periodic = periodic_x
        self.bed_curve = None if bed is None or bed.straight else bed
        self.mapped = self.bed_curve is not None
        if self.mapped and not self.supports_curved_bed:
            raise ValueError(f"{type(self).__name__} does not support a curved bed")
        self.graded = xs is not None or zs is not None
        if self.graded and not self.supports_graded:
            raise ValueError(f"{type(self).__name__} does not support a graded mesh")
        self.x_lines = (np.linspace(0.0, self.length, nx + 1) if xs is None
                        else np.asarray(xs, dtype=float))
        self.z_lines = (np.linspace(0.0, self.height, nz + 1) if zs is None
                        else np.asarray(zs, dtype=float))
        if len(self.x_lines) != nx + 1 or len(self.z_lines) != nz + 1:
            raise ValueError("xs and zs must hold nx + 1 and nz + 1 grid lines")
        self.hx, self.hz = np.diff(self.x_lines), np.diff(self.z_lines)
        if self.graded:
            self.dx, self.dz = float(self.hx.min()), float(self.hz.min())
        else:
            self.dx, self.dz = self.length / nx, self.height / nz

    def to_physical(self, points) -> np.ndarray:
        """(n, 2) points of the first incline's frame (m) of the grid points ``points``
        (n, 2): the points themselves on a straight bed; a pair on a curved bed maps them
        with its mesh's map of the cell (docs/theory-curved-bed.md)."""
        if self.mapped:
            raise NotImplementedError(f"{type(self).__name__}.to_physical on a curved bed")
        return np.asarray(points, dtype=float)

    def marker_rate(self, points, velocity) -> np.ndarray:
        """(n, 2) rate of change (m/s) of the grid coordinates of material points at the grid
        points ``points`` moving with ``velocity`` (n, 2), as :meth:`velocity_at` gives it:
        the velocity itself on a straight bed; on a curved one the velocity pulled back by
        the map of the cell (docs/theory-curved-bed.md)."""
        if self.mapped:
            raise NotImplementedError(f"{type(self).__name__}.marker_rate on a curved bed")
        return velocity

    def marker_velocity_at(self, x, points) -> np.ndarray:
        """(n, 2) :meth:`marker_rate` of the velocity of x at ``points`` (m/s)."""
        return self.marker_rate(points, self.velocity_at(x, points))

    def cell_sizes(self, cells) -> tuple[np.ndarray, np.ndarray]:
        """(Δx, Δz) (m) of the grid cells ``cells`` (arrays of their shape)."""
        cells = np.asarray(cells, dtype=np.int64)
        return self.hx[cells // self.nz], self.hz[cells % self.nz]

    # ------------------------------------------------------------------- assembly
    def assemble(self, region: FluidRegion, x_adv, x_old, dt, gravity, viscosity_of,
                 friction_of=None, viscosity_field=None) -> StepSystem:
        """The backward-Euler/Oseen step system on the fluid region ``region``.

        region: a :class:`~femchute.cutcell.FluidRegion`, the grid cells of the step and the
        quadrature of their cut parts (:meth:`FluidRegion.whole
        <femchute.cutcell.FluidRegion.whole>` for whole cells); an integer array of whole
        cells is accepted here, the public entry point, and converted by
        :meth:`FluidRegion.of <femchute.cutcell.FluidRegion.of>` (anything else is a
        TypeError); the pair's :meth:`assemble_region` sees only the FluidRegion.
        x_adv: full vector giving the (lagged) advecting velocity and ν_eff; x_old: full
        vector with uⁿ for the mass term; dt: step (s; ``inf`` drops the mass term, for a
        steady state); gravity: (g_x, g_z) (m/s²); viscosity_of(|D|) -> ν_eff (m²/s) from the
        strain-rate norm (1/s), or viscosity_of(|D|, p) with the kinematic pressure (m²/s²)
        of x_adv at the same points for a rheology with ``needs_pressure``
        (:func:`femchute.rheology.viscosity_at`); friction_of(x_q, u_b) -> c_F
        (dimensionless), or (c_F, k_D) with a bed drag coefficient k_D (m/s, the term
        ∫_bed k_D u_x v_x ds), at bed quadrature points (x_q in m, u_b in m/s, arrays of one
        shape), or None; viscosity_field(x, z) -> ν (m²/s), if given, replaces ν_eff
        (manufactured solutions).  Rows and columns of
        dofs that touch no active cell are empty; ``active`` lists the others."""
        return self.assemble_region(FluidRegion.of(region), x_adv, x_old, dt, gravity,
                                    viscosity_of, friction_of, viscosity_field)

    @abstractmethod
    def assemble_region(self, region: FluidRegion, x_adv, x_old, dt, gravity, viscosity_of,
                        friction_of=None, viscosity_field=None) -> StepSystem:
        """What a pair implements for :meth:`assemble`: the step system on ``region``, always
        a :class:`~femchute.cutcell.FluidRegion` (its ``cut`` None when every cell is
        full); the other arguments as for :meth:`assemble`."""

    def cache_state(self) -> dict:
        """Assembly state that a checkpoint must keep for an identical resumed run (default:
        none)."""
        return {}

    def load_cache_state(self, state: dict) -> None:
        """Restore a :meth:`cache_state` (default: nothing to restore)."""

    # ------------------------------------------------------------------ dof sets
    @abstractmethod
    def velocity_dofs_where(self, predicate: Callable, component: int | None = None
                            ) -> np.ndarray:
        """Velocity dofs whose node (x, z) (m) satisfies ``predicate(x, z)`` (arrays); only
        component 0 (u) or 1 (w), or both (None)."""

    def bed_dofs(self, component: int | None = None) -> np.ndarray:
        """Velocity dofs on the bed z = 0 (component as for :meth:`velocity_dofs_where`)."""
        return self.velocity_dofs_where(lambda x, z: np.isclose(z, 0.0), component)

    @abstractmethod
    def velocity_dof_locations(self) -> np.ndarray:
        """(2, n_velocity) coordinates (m) of the node of each velocity dof."""

    @abstractmethod
    def velocity_dofs_of_cells(self, cells) -> np.ndarray:
        """Sorted velocity dofs that touch the given grid cells."""

    @abstractmethod
    def cells_containing(self, points: np.ndarray) -> np.ndarray:
        """Grid cell e = i nz + j of each point (n, 2) (m); points outside are clamped to the
        nearest cell."""

    @property
    @abstractmethod
    def representative(self) -> np.ndarray | None:
        """For x-periodic grids: (n_dofs,) map dof -> the dof it is identified with
        (x = L -> x = 0, else itself); None if not periodic."""

    # ------------------------------------------------------- evaluation at points
    @abstractmethod
    def velocity_at(self, x, points) -> np.ndarray:
        """(n, 2) velocity (u, w) (m/s) of the vector x at points (n, 2) (m)."""

    @abstractmethod
    def gradient_at(self, x, points) -> np.ndarray:
        """(n, 2, 2) velocity gradient (1/s), [:, a, b] = ∂u_a/∂x_b with x_b in (x, z)."""

    @abstractmethod
    def pressure_at(self, x, points) -> np.ndarray:
        """(n,) kinematic pressure (m²/s²) at points (n, 2) (m)."""

    @abstractmethod
    def extend_velocity(self, x, known_velocity_dofs: np.ndarray):
        """Values for the velocity dofs that have none (cells that just filled), from the
        dofs ``known_velocity_dofs`` (docs/theory-surface.md, "One chute step").  Returns the
        new vector (m/s) and the (n_velocity,) mask of dofs that now have a value."""

    @abstractmethod
    def interpolate(self, velocity: Callable | None = None,
                    pressure: Callable | None = None) -> np.ndarray:
        """A full vector x from velocity(x, z) -> (u, w) (m/s) and pressure(x, z) (m²/s²),
        either may be None (zero)."""

    @abstractmethod
    def errors(self, x, velocity, velocity_grad, pressure) -> dict[str, float]:
        """``velocity_L2`` (m²/s), ``velocity_H1`` (m/s, seminorm) and ``pressure_L2``
        (m³/s²) errors of x against exact callables velocity(x, z) -> (2, ...),
        velocity_grad(x, z) -> (2, 2, ...), pressure(x, z)."""

    # ----------------------------------------------------------------- output grid
    @property
    @abstractmethod
    def vertices(self) -> np.ndarray:
        """(n_vertices, 2) vertex coordinates (m) of the output grid."""

    @property
    @abstractmethod
    def quads(self) -> np.ndarray:
        """(ncells, 4) vertex indices of each grid cell, counter-clockwise (for ParaView)."""

    def vertex_fields(self, x, viscosity_of) -> dict[str, np.ndarray]:
        """u, w (m/s), p (m²/s²), nu_eff (m²/s) at ``vertices`` (in that order);
        viscosity_of(|D|) or viscosity_of(|D|, p) as for :meth:`assemble`."""
        pts = self.vertices
        vel = self.velocity_at(x, pts)
        grad = self.gradient_at(x, pts)
        nrm = strain_rate_norm(grad[:, 0, 0], grad[:, 0, 1], grad[:, 1, 0], grad[:, 1, 1])
        p = self.pressure_at(x, pts)
        return {"u": vel[:, 0], "w": vel[:, 1], "p": p,
                "nu_eff": viscosity_at(viscosity_of, nrm, lambda: p)}
