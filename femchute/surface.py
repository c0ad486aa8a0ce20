"""Free-surface strategies: where the material is, what the inlet imposes, its depth and mass.

A strategy answers, for the simulation (docs/theory-surface.md):

* ``fluid_cells()``: the overlay-grid cells the step system is assembled on;
* ``inlet_conditions(disc)``: Dirichlet velocity dofs and values the material region imposes
  (the silo inflow), besides the bed law's;
* ``initial_solution(disc)``: the unknown vector at t = 0;
* ``extend(disc, x, solved_dofs, fixed)``: values for velocity dofs that touch no fluid cell,
  so that material entering a cell in the next step finds a velocity there;
* ``move(velocity_at, dt)``: carry the material one step (advect, outflow, inflow);
* ``column_depth()``, ``mass_balance()``, ``flux_in``, ``flux_out``: diagnostics;
* ``state()`` / ``load_state(state)``: what a checkpoint needs to continue exactly.

Three strategies, one per case kind: :class:`SiloFedChute` (the paper's MAC markers with a silo
inflow, kind "chute"), :class:`ReleasedMaterial` (markers released from a layer or a column,
no inflow, kind "release") and :class:`FixedLayer` (an x-periodic layer of fixed depth, kind
"layer").  The first two share the marker tracking of :class:`MarkerTrackedSurface`.
"""
from __future__ import annotations

import time
from abc import ABC, abstractmethod
from typing import Callable

import numpy as np

from .bed_geometry import logical_depth
from .cutcell import FluidRegion, fluid_region
from .markers import Injector, MarkerSet, OverlayGrid, inflow_profile
from .redistribution import redistribute

__all__ = ["FreeSurface", "MarkerTrackedSurface", "SiloFedChute", "ReleasedMaterial",
           "FixedLayer", "make_surface", "seed_region"]


class FreeSurface(ABC):
    """Interface of a free-surface treatment (see the module docstring)."""

    #: whether material moves through the grid (markers): the Courant guard applies
    moves_material: bool = False
    # the MarkerSet carrying the material (None: no markers; Simulation.markers reads it)
    markers: MarkerSet | None = None
    #: a silo's gate: open while it feeds (SiloFedChute; the kinetic-energy stop waits for it
    #: to close), the time it closes (s, None: never) and whether it has just closed (the
    #: simulation then takes the new inlet conditions and clears it)
    gate_open: bool = False
    closes_at: float | None = None
    inlet_changed: bool = False

    def __init__(self, grid: OverlayGrid):
        self.grid = grid
        #: wall time (s) spent flagging cells and moving markers
        self.wall_time = 0.0

    @abstractmethod
    def fluid_cells(self) -> FluidRegion:
        """The cells holding material now, as the :class:`~femchute.cutcell.FluidRegion` the
        step is assembled on (the cells e = i nz + j and the cut cells' quadrature; whole
        cells only: :meth:`FluidRegion.whole <femchute.cutcell.FluidRegion.whole>`)."""

    def inlet_conditions(self, disc) -> tuple[np.ndarray, np.ndarray]:
        """(dofs, values): Dirichlet velocity conditions imposed by the inflow (none here)."""
        return np.zeros(0, dtype=np.int64), np.zeros(0)

    @abstractmethod
    def initial_solution(self, disc) -> np.ndarray:
        """The full unknown vector at t = 0."""

    def extend(self, disc, x: np.ndarray, solved_dofs: np.ndarray,
               fixed: np.ndarray) -> np.ndarray:
        """x with values for the velocity dofs outside the solved set (here: unchanged)."""
        return x

    def move(self, velocity_at: Callable, dt: float) -> None:
        """Carry the material over a step of dt (s) in the velocity ``velocity_at(points)``."""

    @abstractmethod
    def column_depth(self) -> np.ndarray:
        """Flow depth (m) at each grid-column centre."""

    @abstractmethod
    def mass_balance(self) -> dict:
        """Material volumes per unit width (m²): inflow, outflow, in domain, error, ..."""

    @property
    def flux_in(self) -> float:
        """Inflow flux per unit width (m²/s)."""
        return 0.0

    @property
    def flux_out(self) -> float:
        """Outflow flux per unit width over the last step (m²/s)."""
        return 0.0

    def inflow_speed(self) -> float:
        """Largest velocity the inflow imposes (m/s): a floor for the CFL step."""
        return 0.0

    #: extra timeseries.csv columns of this strategy (values from :meth:`series_values`)
    series_columns: tuple[str, ...] = ()

    def series_values(self) -> dict:
        """Values of :attr:`series_columns` now (also written to summary.json)."""
        return {}

    def summary(self) -> dict:
        """Extra summary.json entries of this strategy."""
        return self.series_values()

    def state(self) -> dict:
        """Everything needed to continue exactly (a checkpoint's part)."""
        return {}

    def load_state(self, state: dict) -> None:
        """Restore a :meth:`state`."""


class FixedLayer(FreeSurface):
    """An x-periodic layer of fixed depth filling the whole grid: every cell is fluid, the flat
    top z = height is traction free, nothing enters or leaves (docs/theory-fem.md)."""

    def __init__(self, grid: OverlayGrid, initial_velocity: float):
        super().__init__(grid)
        self.initial_velocity = initial_velocity
        self._region = FluidRegion.whole(np.arange(grid.ncells))

    def fluid_cells(self) -> FluidRegion:
        """Every cell of the grid, whole."""
        return self._region

    def initial_solution(self, disc) -> np.ndarray:
        u0 = self.initial_velocity
        return disc.interpolate(velocity=lambda X, Z: (np.full_like(X, u0), np.zeros_like(X)))

    def column_depth(self) -> np.ndarray:
        return np.full(self.grid.nx, self.grid.height)

    def mass_balance(self) -> dict:
        v = self.grid.length * self.grid.height
        return {"inflow": 0.0, "outflow": 0.0, "escaped": 0.0, "in_domain": v,
                "initial": v, "error": 0.0, "relative_error": 0.0}


class MarkerTrackedSurface(FreeSurface):
    """Material carried by marker particles (docs/theory-surface.md): the fluid region, the
    velocity extension, the motion of the markers and their mass balance.  With
    ``cut_cells`` the region is the :class:`~femchute.cutcell.FluidRegion` below the height
    function of the markers' kernel depth (partly filled cells integrated over their fluid
    part), else every cell holding a marker (the paper's staircase).  ``outflow``: markers
    leave at x = L; ``periodic``: they re-enter at x = 0."""

    moves_material = True

    def __init__(self, grid: OverlayGrid, markers: MarkerSet, cut_cells: bool = True,
                 min_fraction: float = 0.01, outflow: bool = True, periodic: bool = False):
        super().__init__(grid)
        self.markers = markers
        self.cut_cells = cut_cells
        self.min_fraction = min_fraction
        self.outflow, self.periodic = outflow, periodic
        self.outflow_volume = 0.0
        self.escaped_volume = 0.0
        self._flux_out = 0.0

    #: surface height at x = 0 the strategy guarantees (m): the gate opening of a silo
    inlet_height = 0.0
    #: marker_rate(points, velocity) -> the rate of the markers' grid coordinates, on the
    #: grid of a curved bed (the discretisation's ``marker_rate``, set by the simulation);
    #: None: the velocity itself
    marker_rate = None
    #: on a curved bed the mean curvature κ_i (1/m) of each grid column
    #: (BedCurve.column_curvature, set by the simulation), None on a straight one: the
    #: markers carry physical area, their depth is inverted to the logical one
    column_curvature = None
    #: cut cells: multi-valued columns take the markers' fraction instead of the height
    #: function (``discretisation.overhang = "marker-fraction"``; cutcell.fluid_region)
    overhang_marker_fraction = False
    #: walls across the flow (a femchute.walls.WallSet with walls, :meth:`attach_walls`),
    #: or None
    walls = None
    #: every how many moves the markers are redistributed over the material
    #: (femchute.redistribution; ``discretisation.redistribute_every``, set by
    #: :func:`make_surface`); 0: never
    redistribute_every = 0
    #: whether x = 0 and x = L are closed (walls, or periodic): the end of a run of
    #: material there is no front (femchute.redistribution.redistribute)
    closed_ends = (False, False)
    #: moves made (the redistribution's clock, part of the state)
    moves = 0
    #: slot_height(columns, d) of femchute.redistribution.redistribute (a curved bed's map),
    #: None: the logical height is the area per unit length
    slot_height = None
    #: the Courant number of the markers' substeps (MarkerSet.advect_in_substeps) on a
    #: graded grid with ``time.marker_substeps``, set by the simulation; None: one RK2 step
    substep_courant = None

    def attach_walls(self, walls) -> None:
        """Keep the material out of the walls of ``walls`` (a femchute.walls.WallSet): the
        height function mirrored at their faces, their cells never fluid, markers put back
        out of them after each move (docs/theory-walls.md)."""
        self.walls = walls if walls is not None and len(walls) else None

    def _solid_columns(self):
        return None if self.walls is None else self.walls.solid_columns

    def marker_fraction(self) -> np.ndarray:
        """(nx, nz) the markers' area in each cell over the cell's area."""
        g = self.grid
        counts = self.markers.cell_counts(g).reshape(g.nx, g.nz)
        if g.graded:
            return counts * self.markers.area / g.cell_areas()
        return counts * self.markers.area / (g.dx * g.dz)

    def fluid_cells(self) -> FluidRegion:
        """The cut-cell :class:`~femchute.cutcell.FluidRegion`, or the whole cells holding a
        marker."""
        t0 = time.perf_counter()
        g = self.grid
        if self.cut_cells:
            phi = self.marker_fraction() if self.overhang_marker_fraction else None
            cells = fluid_region(self.column_depth(), g.nx, g.nz, g.dx, g.dz,
                                 self.min_fraction, self.inlet_height, self.periodic,
                                 marker_fraction=phi,
                                 lines=(g.x_lines, g.z_lines) if g.graded else None,
                                 solid_columns=self._solid_columns())
        else:
            cells = FluidRegion.whole(np.nonzero(self.markers.fluid_cells(g))[0])
        self.wall_time += time.perf_counter() - t0
        return cells

    def extend(self, disc, x, solved_dofs, fixed):
        """Velocity extension (docs/theory-surface.md): dofs neither solved nor fixed take the
        mean of their valued lattice neighbours, a few node layers outward."""
        n_vel = disc.n_velocity
        known = np.zeros(n_vel, dtype=bool)
        known[solved_dofs[solved_dofs < n_vel]] = True
        known[fixed[fixed < n_vel]] = True
        x_ext, _ = disc.extend_velocity(x, np.flatnonzero(known))
        return x_ext

    def move(self, velocity_at, dt):
        """Advect the markers (RK2 midpoint); wrap them (periodic) or remove those that left
        at x = L (outflow); remove those above z = H; then the inflow of the step."""
        if self.tracks_kinetic_energy:
            self._measure_kinetic_energy(velocity_at)
        t0 = time.perf_counter()
        m, g = self.markers, self.grid
        before = m.positions.copy() if self.walls is not None else None
        pullback = self.marker_rate
        rate = (velocity_at if pullback is None else
                (lambda points: pullback(points, velocity_at(points))))
        if self.substep_courant is None:
            m.advect(rate, dt, grid=g)
        else:
            m.advect_in_substeps(rate, dt, g, self.substep_courant)
        if self.walls is not None:
            self.walls.push_out(before, m.positions)
        out = 0
        if self.periodic:
            m.positions[:, 0] = np.mod(m.positions[:, 0], g.length)
        elif self.outflow:
            out = m.remove_outflow(g)
        else:                                   # a wall at x = L: put back just inside
            over = m.positions[:, 0] >= g.length
            m.positions[over, 0] = g.length * (1 - 1e-12)
        esc = m.remove_escaped(g)
        self.outflow_volume += out * m.area
        self.escaped_volume += esc * m.area
        self._flux_out = out * m.area / dt
        self._inflow(dt)
        self.moves += 1
        if self.redistribute_every and self.moves % self.redistribute_every == 0:
            self.redistribute()
        self.wall_time += time.perf_counter() - t0

    def redistribute(self) -> dict:
        """Stack the markers of the single-valued columns from the bed up to the depth the
        solver sees and, where the filter of the body's column areas changes a column by
        more than half a marker, move them along x to the quantiles of the filtered areas
        (:func:`femchute.redistribution.redistribute`; every marker kept).  Returns its
        counts."""
        m = self.markers
        sx = m.spacing[0] if m.spacing is not None else self.grid.dx
        m.positions, info = redistribute(m.positions, m.area, self.grid, sx,
                                         solid=self._solid_columns(),
                                         slot_height=self.slot_height,
                                         keep_lifted=self.overhang_marker_fraction,
                                         closed_ends=self.closed_ends,
                                         periodic=self.periodic)
        return info

    def _inflow(self, dt: float) -> None:
        """Material entering during a step of dt (none here)."""

    def material_depth(self) -> np.ndarray:
        """(nx,) the material's (physical) area per unit length of each column (m): the
        markers' area spread by a hat kernel of half-width dx (MarkerSet.kernel_depth:
        mass-consistent, Σ d_i Δx_i = N a, smooth as markers cross columns)."""
        return self.markers.kernel_depth(self.grid, periodic=self.periodic,
                                         solid=self._solid_columns())

    def column_depth(self) -> np.ndarray:
        """The flow depth (m) of each column: :meth:`material_depth` d_i, on a curved bed
        (:attr:`column_curvature` set) the logical depth h_i with h − κ_i h²/2 = d_i
        (bed_geometry.logical_depth): the markers carry physical area."""
        d = self.material_depth()
        return d if self.column_curvature is None else logical_depth(self.column_curvature, d)

    @property
    def flux_out(self) -> float:
        return self._flux_out

    def _balance(self, inflow: float, initial: float) -> dict:
        vol = self.markers.volume
        err = initial + inflow - self.outflow_volume - self.escaped_volume - vol
        total = initial + inflow
        return {"inflow": inflow, "outflow": self.outflow_volume,
                "escaped": self.escaped_volume, "in_domain": vol, "initial": initial,
                "error": err, "relative_error": err / total if total > 0 else 0.0}

    #: whether the kinetic energy of the material is tracked (released material, a chute of
    #: a finite silo): the timeseries columns x_front, h_max, kinetic_energy and the
    #: stop criterion of time.stop_kinetic_energy (femchute.run.KineticEnergyStop)
    tracks_kinetic_energy = False
    #: bulk density ρ (kg/m³) of the kinetic energy: the case's material.density
    #: (make_surface)
    density = 1.0

    #: kinetic energy (J per metre width) after the last step, its largest value so far, and
    #: its largest value since :meth:`restart_kinetic_energy_window` (the stop criterion)
    kinetic_energy = 0.0
    kinetic_energy_peak = 0.0
    kinetic_energy_window = 0.0

    def _measure_kinetic_energy(self, velocity_at) -> None:
        """The kinetic energy of the step's velocity over the material it was solved on (the
        markers before they move)."""
        t0 = time.perf_counter()
        m = self.markers
        if m.n:
            u = np.asarray(velocity_at(m.positions), dtype=float)
            ke = 0.5 * self.density * m.area * float(np.einsum("ij,ij->", u, u))
        else:
            ke = 0.0
        self.wall_time += time.perf_counter() - t0
        self.kinetic_energy = ke
        self.kinetic_energy_peak = max(self.kinetic_energy_peak, ke)
        self.kinetic_energy_window = max(self.kinetic_energy_window, ke)
        self.kinetic_energy_window_steps += 1

    #: steps measured since :meth:`restart_kinetic_energy_window`
    kinetic_energy_window_steps = 0

    def restart_kinetic_energy_window(self) -> float:
        """The largest kinetic energy since the last call (J/m); the next window starts."""
        top, self.kinetic_energy_window = self.kinetic_energy_window, 0.0
        self.kinetic_energy_window_steps = 0
        return top

    @property
    def series_columns(self) -> tuple[str, ...]:
        return ("x_front", "h_max", "kinetic_energy") if self.tracks_kinetic_energy else ()

    def series_values(self) -> dict:
        """With the kinetic energy tracked: x_front, the largest x holding material (m);
        h_max, the largest depth (m); kinetic_energy: ρ/2 Σ_p a_p |u(x_p)|² over the markers
        p (area a_p), the material's ρ/2 ∫|u|² (J per metre width) of the last step's
        velocity (0 before the first)."""
        if not self.tracks_kinetic_energy:
            return {}
        pos = self.markers.positions
        return {"x_front": float(pos[:, 0].max()) if len(pos) else 0.0,
                "h_max": float(self.column_depth().max(initial=0.0)),
                "kinetic_energy": self.kinetic_energy}

    def summary(self) -> dict:
        """The markers; with the kinetic energy tracked x_front, h_max and, under
        ``details`` (summary.json's place for what one solver has), the kinetic energy and
        its peak (J/m)."""
        out = dict(self.series_values(), markers=len(self.markers))
        if self.tracks_kinetic_energy:
            details = {"kinetic_energy": out.pop("kinetic_energy"),
                       "kinetic_energy_peak": self.kinetic_energy_peak}
            out = dict(out, details=details)
        return out

    def state(self) -> dict:
        out = {"markers": self.markers.state(), "outflow_volume": self.outflow_volume,
               "escaped_volume": self.escaped_volume, "flux_out": self._flux_out,
               "moves": self.moves}
        if self.tracks_kinetic_energy:
            out.update(kinetic_energy=self.kinetic_energy,
                       kinetic_energy_peak=self.kinetic_energy_peak,
                       kinetic_energy_window=self.kinetic_energy_window,
                       kinetic_energy_window_steps=self.kinetic_energy_window_steps)
        return out

    def load_state(self, state: dict) -> None:
        self.markers.load_state(state["markers"])
        self.outflow_volume = state["outflow_volume"]
        self.escaped_volume = state["escaped_volume"]
        self._flux_out = state["flux_out"]
        self.moves = int(state["moves"])
        if self.tracks_kinetic_energy:
            self.kinetic_energy = float(state["kinetic_energy"])
            self.kinetic_energy_peak = float(state["kinetic_energy_peak"])
            self.kinetic_energy_window = float(state["kinetic_energy_window"])
            self.kinetic_energy_window_steps = int(state["kinetic_energy_window_steps"])


class SiloFedChute(MarkerTrackedSurface):
    """The paper's chute: markers with a silo inflow (docs/theory-surface.md).

    The inlet x = 0 imposes u = (u_in(z), 0) for z ≤ h_in and u = 0 on the gate wall above;
    markers are injected at exactly the inflow flux, leave at x = L and are counted as
    escaped above z = H; the surface stands at least at h_in at x = 0 (the silo fills the
    gate opening)."""

    def __init__(self, grid: OverlayGrid, markers_per_cell: int, inflow,
                 cut_cells: bool = True, min_fraction: float = 0.01):
        super().__init__(grid, MarkerSet.empty(grid, markers_per_cell), cut_cells,
                         min_fraction, outflow=True)
        self.trace = inflow.trace
        self.inflow_velocity = inflow_profile(inflow.profile, inflow.mean_velocity,
                                              inflow.height, inflow.alpha, inflow.beta)
        self.injector = Injector(grid, markers_per_cell, inflow.height, self.inflow_velocity,
                                 duration=inflow.duration)
        self._gate_height = inflow.height if cut_cells else 0.0
        self.inlet_height = self._gate_height
        #: the time the gate closes (s; inflow.duration), None: never
        self.closes_at = inflow.duration
        self.tracks_kinetic_energy = inflow.duration is not None
        #: whether the gate is open (the silo feeds); set False by the step that reaches
        #: inflow.duration (:meth:`_inflow`)
        self.gate_open = True
        #: set when the gate has just closed: the simulation takes the new inlet
        #: conditions (a wall) and clears it
        self.inlet_changed = False

    def _close_gate(self) -> None:
        """The gate closes: no inflow, the inlet a no-slip wall, no surface guaranteed at
        x = 0, and the kinetic-energy window of the stop starts now."""
        self.gate_open = False
        self.inlet_height = 0.0
        self.inlet_changed = True
        self.restart_kinetic_energy_window()

    def inlet_conditions(self, disc):
        """u = (u_in(z), 0) on the velocity dofs at x = 0: the nodal values of u_in, or
        (trace 'l2') its flux-exact L2 projection onto the quadratic trace; once the gate
        has closed (inflow.duration) u = w = 0 there, a no-slip wall."""
        inlet = disc.velocity_dofs_where(lambda X, Z: np.isclose(X, 0.0))
        if not self.gate_open:
            return inlet, np.zeros(len(inlet))
        loc = disc.velocity_dof_locations()[:, inlet]
        if self.trace == "l2":
            g = self.grid
            if g.graded:
                nodal = l2_trace(self.inflow_velocity, self.injector.inflow_height, g.nz, g.dz,
                                 lines=g.z_lines)
                nodes = np.empty(2 * g.nz + 1)
                nodes[::2] = g.z_lines
                nodes[1::2] = 0.5 * (g.z_lines[:-1] + g.z_lines[1:])
                u = nodal[np.argmin(np.abs(loc[1][:, None] - nodes[None, :]), axis=1)]
            else:
                nodal = l2_trace(self.inflow_velocity, self.injector.inflow_height, g.nz, g.dz)
                u = nodal[np.rint(loc[1] / (0.5 * g.dz)).astype(np.int64)]
        else:
            u = self.inflow_velocity(loc[1])
        return inlet, np.where(inlet % 2 == 0, u, 0.0)

    def initial_solution(self, disc) -> np.ndarray:
        x = np.zeros(disc.n_dofs)
        inlet, values = self.inlet_conditions(disc)
        x[inlet] = values
        return x

    def material_depth(self) -> np.ndarray:
        """The markers' kernel depth (:meth:`MarkerTrackedSurface.material_depth`) with, while
        the gate is open, the inflow not yet emitted as markers in the first column
        (:meth:`Injector.pending_area` / Δx_0): its parcels lie within a marker spacing of
        the inlet, where the kernel puts the whole area in column 0.  Without them the first
        column is short by h_in/(2k) on average, a dip at the gate (docs/theory-surface.md,
        "The partial parcels at the gate").  Σ d_i Δx_i is then the exact inflow volume
        minus the outflow (on a curved bed :meth:`column_depth` inverts it after the
        pending area is added)."""
        h = super().material_depth()
        if self.gate_open:
            h[0] += self.injector.pending_area() / self.grid.widths[0]
        return h

    def _inflow(self, dt):
        """The markers of the step's inflow (none past the closing time: the injector's
        inflow time stops there); the gate closes after the step that reaches it."""
        self.markers.add(self.injector.inject(dt))
        if self.gate_open and self.injector.closed:
            self._close_gate()

    @property
    def flux_in(self) -> float:
        return self.injector.flux if self.gate_open else 0.0

    def inflow_speed(self) -> float:
        if not self.gate_open:
            return 0.0
        return float(np.max(self.inflow_velocity(self.injector.strip_centres)))

    def mass_balance(self) -> dict:
        """in = exact ∫ inflow flux dt; the error is the inflow not yet emitted as markers
        (bounded by one marker per inlet strip)."""
        inj = self.injector
        mb = self._balance(inj.inflow_volume, 0.0)
        return {"inflow": mb["inflow"], "injected": inj.injected_volume,
                "outflow": mb["outflow"], "escaped": mb["escaped"],
                "in_domain": mb["in_domain"], "initial": 0.0, "error": mb["error"],
                "relative_error": mb["relative_error"],
                "bound_injection": inj.nstrips * self.markers.area}

    def state(self) -> dict:
        return dict(super().state(), injector=self.injector.state())

    def load_state(self, state: dict) -> None:
        super().load_state(state)
        self.injector.load_state(state["injector"])
        self.gate_open = not self.injector.closed
        self.inlet_height = self._gate_height if self.gate_open else 0.0
        self.inlet_changed = False


def l2_trace(u_in, h_in: float, nz: int, dz: float, lines=None) -> np.ndarray:
    """Nodal values at z = J Δz/2 (J = 0 … 2 nz) of the L2 projection of u_in(z) (zero above
    h_in) onto continuous piecewise quadratics on the cells [j Δz, (j+1) Δz]: M c = b with the
    1-D P2 mass matrix and b_J = ∫ u_in φ_J dz (16 Gauss points on each side of h_in in the cell
    that holds it).  The constant is in the space, so ∫ u_h dz = ∫ u_in dz: the flux is exact.
    ``lines``: the row lines z_0 … z_nz of a graded grid (cells [z_j, z_{j+1}], nodes at the
    lines and their midpoints)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla
    gp, gw = np.polynomial.legendre.leggauss(16)
    n = 2 * nz + 1
    me = dz / 30.0 * np.array([[4.0, 2.0, -1.0], [2.0, 16.0, 2.0], [-1.0, 2.0, 4.0]])
    rows, cols, vals, b = [], [], [], np.zeros(n)
    for j in range(nz):
        nodes = 2 * j + np.arange(3)
        rows += list(np.repeat(nodes, 3))
        cols += list(np.tile(nodes, 3))
        if lines is not None:
            lo, hi = float(lines[j]), float(lines[j + 1])
            dz = hi - lo
            vals += list((dz / 30.0 * np.array([[4.0, 2.0, -1.0], [2.0, 16.0, 2.0],
                                                [-1.0, 2.0, 4.0]])).ravel())
        else:
            vals += list(me.ravel())
            lo, hi = j * dz, (j + 1) * dz
        for a, c in ((lo, min(hi, max(lo, h_in))), (min(hi, max(lo, h_in)), hi)):
            if c <= a:
                continue
            z = 0.5 * (a + c) + 0.5 * (c - a) * gp
            s = (z - lo) / dz
            phi = np.stack([2 * (s - 0.5) * (s - 1), -4 * s * (s - 1), 2 * s * (s - 0.5)])
            b[nodes] += phi @ (u_in(z) * gw) * 0.5 * (c - a)
    M = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    return spla.spsolve(M.tocsc(), b)


def seed_region(grid: OverlayGrid, k: int, depth: float, width: float | None,
                bed=None) -> MarkerSet:
    """Markers filling 0 ≤ z < depth (and 0 ≤ x < width for a column) exactly: rows and
    columns of about k per cell, spaced so that the region is tiled, each marker carrying
    the same area (region area / number of markers), so the kernel depth of a layer is
    ``depth`` in every column, whatever depth/Δz is.  On a curved ``bed`` (a BedCurve) the
    rows have equal physical area (curved_markers.seed_equal_area: the same markers where
    the region is straight; on an arc the error-diffused number of rows that holds the
    physical area depth (1 − κ depth/2) per unit s)."""
    w = grid.length if width is None else width
    ncol = max(1, int(round(w / (grid.dx / k))))
    nrow = max(1, int(round(depth / (grid.dz / k))))
    sx, sz = w / ncol, depth / nrow
    if bed is not None and not bed.straight:
        from .curved_markers import seed_equal_area
        return seed_equal_area(bed, (np.arange(ncol) + 0.5) * sx, sx, sz, grid.height,
                               depth)
    X, Z = np.meshgrid((np.arange(ncol) + 0.5) * sx, (np.arange(nrow) + 0.5) * sz,
                       indexing="ij")
    return MarkerSet(np.column_stack([X.ravel(), Z.ravel()]), sx * sz, spacing=(sx, sz))


def seed_pool(grid: OverlayGrid, k: int, depth: float, bed) -> MarkerSet:
    """k × k markers per cell (MarkerSet.seed) where the point X(s, n) of the bed's map lies
    below the horizontal level ``depth`` (m) above the bed's lowest point (in the true
    vertical; bed a :class:`~femchute.bed_geometry.BedCurve`); on a curved bed in rows of
    equal physical area up to the level (curved_markers.seed_grid_equal_area, level_top)."""
    s = np.linspace(0.0, grid.length, 20 * grid.nx + 1)
    level = bed.vertical_height(s, 0.0).min() + depth
    if not bed.straight:
        from .curved_markers import level_top, seed_grid_equal_area
        return seed_grid_equal_area(grid, k, bed, level_top(bed, level))
    return MarkerSet.seed(grid, k, region=lambda x, z: bed.vertical_height(x, z) < level)


class ReleasedMaterial(MarkerTrackedSurface):
    """Material released at t = 0 from a layer or a column (kind "release"), no inflow.

    ``sides``: "walls" (free-slip walls at x = 0 and x = L: u = 0 there), "periodic"
    (markers leaving at x = L re-enter at x = 0; the discretisation is x-periodic) or
    "outflow" (a wall at x = 0, the chute's traction-free outflow at x = L)."""

    def __init__(self, grid: OverlayGrid, markers_per_cell: int, initial, sides: str,
                 cut_cells: bool = True, min_fraction: float = 0.01, density: float = 1.0,
                 bed=None):
        width = initial.width if initial.shape == "column" else None
        markers = (seed_pool(grid, markers_per_cell, initial.depth, bed)
                   if initial.shape == "pool"
                   else seed_region(grid, markers_per_cell, initial.depth, width, bed))
        super().__init__(grid, markers,
                         cut_cells, min_fraction, outflow=(sides == "outflow"),
                         periodic=(sides == "periodic"))
        self.sides = sides
        # x = 0 is a wall for 'walls' and 'outflow', x = L for 'walls' only
        self.closed_ends = (True, sides != "outflow")
        self.initial_velocity = initial.velocity
        self.initial_volume = self.markers.volume
        self.density = density

    def inlet_conditions(self, disc):
        if self.sides == "periodic":
            return super().inlet_conditions(disc)
        L = self.grid.length
        walls = (lambda X, Z: np.isclose(X, 0.0) | np.isclose(X, L)) if self.sides == "walls" \
            else (lambda X, Z: np.isclose(X, 0.0))
        dofs = disc.velocity_dofs_where(walls, component=0)
        return dofs, np.zeros(len(dofs))

    def initial_solution(self, disc) -> np.ndarray:
        u0 = self.initial_velocity
        x = disc.interpolate(velocity=lambda X, Z: (np.full_like(X, u0), np.zeros_like(X)))
        dofs, values = self.inlet_conditions(disc)
        x[dofs] = values
        return x

    def attach_walls(self, walls) -> None:
        """As :meth:`MarkerTrackedSurface.attach_walls`, and the markers seeded in the walls'
        columns removed: the released volume is what stays outside them."""
        super().attach_walls(walls)
        if self.walls is not None:
            self.walls.remove_seeded(self.markers)
            self.initial_volume = self.markers.volume

    def mass_balance(self) -> dict:
        return self._balance(0.0, self.initial_volume)

    #: the released material's kinetic energy is tracked (time.stop_kinetic_energy)
    tracks_kinetic_energy = True


def make_surface(case, grid: OverlayGrid) -> FreeSurface:
    """The free-surface strategy of a case's kind."""
    if case.kind == "layer":
        return FixedLayer(grid, case.initial.velocity)
    from .cases import surface_of
    cut, floor = surface_of(case) == "cut-cell", case.discretisation.min_cut_fraction
    if case.kind == "release":
        from .bed_geometry import bed_curve_of
        surface = ReleasedMaterial(grid, case.mesh.markers_per_cell, case.initial,
                                   case.geometry.sides or "walls", cut, floor,
                                   density=case.material.density,
                                   bed=bed_curve_of(case.geometry))
    else:
        surface = SiloFedChute(grid, case.mesh.markers_per_cell, case.inflow, cut, floor)
        surface.density = case.material.density
    surface.overhang_marker_fraction = case.discretisation.overhang == "marker-fraction"
    surface.redistribute_every = case.discretisation.redistribute_every
    return surface
