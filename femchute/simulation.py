"""A simulation: a case built into a discretisation, a bed law, a free-surface strategy and a
bound time stepper; one step at a time (a time loop runs it to the end: :mod:`femchute.run`).

    sim = build(load_case("cases/paper/coulomb-d25.toml"))
    summary = run_simulation(sim, "runs/coulomb-d25")      # femchute.run

The simulation is the model: it knows nothing of the time loop, the run directory or the
progress line.  Where things live: the element pairs in :mod:`femchute.discretisation`, the
bed laws in :mod:`femchute.basal`, the free surface in :mod:`femchute.surface`, the steppers
in :mod:`femchute.stepper`, the loop and its schedules in :mod:`femchute.loop`, how a run
proceeds in :mod:`femchute.run`, the run directory in :mod:`femchute.rundir` and
:mod:`femchute.writers`.
"""
from __future__ import annotations

import collections
import logging
import math

import numpy as np

from . import __version__
from .basal import make_bed_law
from .bed_geometry import bed_curve_of, logical_depth
from .cases import Case, CaseError, start_from_rest_of
from .cutcell import FluidRegion
from .diagnostics import Diagnostics
from .discretisation import get_scheme
from .linsolve import LinearSolveError, LinearSolver, resolve_solver
from .loop import SimulationError
from .grading import mesh_lines
from .markers import OverlayGrid
from .rheology import make_rheology, needs_pressure
from .scales import case_time_scale, time_scale
from .stepper import StepProblem, get_stepper
from .surface import make_surface
from .walls import make_walls

__all__ = ["Simulation", "SimulationError", "build"]

log = logging.getLogger(__name__)


def build(case: Case, scheme=None, stepper=None) -> "Simulation":
    """Turn a validated case into a ready simulation.  ``scheme`` (element pair) and
    ``stepper`` (time stepper) override the case's choice: a class or a registered name."""
    return Simulation(case, scheme=scheme, stepper=stepper)


def _axis_lines(lines, extent, n):
    """Grid lines of one axis, equally spaced where the case leaves it uniform (None)."""
    return np.linspace(0.0, extent, n + 1) if lines is None else lines


def _resolve(value, default_name, lookup):
    """A class given directly, or the class registered under a name (the case's by default)."""
    if isinstance(value, type):
        return value
    try:
        return lookup(value if value is not None else default_name)
    except KeyError as exc:
        raise CaseError(str(exc).strip("'\"")) from None


class Simulation:
    """State of one run and its step.  ``x`` is the global unknown vector
    [velocity dofs | pressure dofs] of the discretisation ``disc``; ``surface`` knows where
    the material is; ``stepper`` is bound to the step problem (docs/theory-fem.md)."""

    def __init__(self, case: Case, scheme=None, stepper=None):
        self.case = case
        g, m, mesh = case.geometry, case.material, case.mesh
        self.kind = case.kind
        self.zeta = math.radians(g.inclination_deg)
        self.gravity = (g.gravity * math.sin(self.zeta), -g.gravity * math.cos(self.zeta))
        #: ν_eff(|D|) or ν_eff(|D|, p): the case's rheology (femchute.rheology)
        self.viscosity_of = make_rheology(m)
        scheme_cls = _resolve(scheme, case.discretisation.scheme, get_scheme)
        stepper_cls = _resolve(stepper, case.time.scheme, get_stepper)
        try:
            self.solver = resolve_solver(case.discretisation.solver)
        except (KeyError, RuntimeError) as exc:
            raise CaseError(str(exc).strip("'\"")) from None
        self.linear_solver = LinearSolver(self.solver)
        periodic = self.kind == "layer" or (self.kind == "release" and g.sides == "periodic")
        xs, zs = mesh_lines(case)                 # None, None: uniform
        bed_curve = bed_curve_of(g)
        curved = {} if bed_curve.straight else {"bed": bed_curve}
        if xs is None and zs is None:
            self.disc = scheme_cls(g.length, g.height, mesh.nx, mesh.nz, periodic_x=periodic,
                                   **curved)
        else:
            self.disc = scheme_cls(g.length, g.height, mesh.nx, mesh.nz, periodic_x=periodic,
                                   xs=_axis_lines(xs, g.length, mesh.nx),
                                   zs=_axis_lines(zs, g.height, mesh.nz), **curved)
        self.bed = make_bed_law(self.disc, case.basal, gravity=g.gravity)
        if self.disc.graded:
            self.grid = OverlayGrid(g.length, g.height, mesh.nx, mesh.nz,
                                    xs=self.disc.x_lines, zs=self.disc.z_lines)
        else:
            self.grid = OverlayGrid(g.length, g.height, mesh.nx, mesh.nz)
        self.surface = make_surface(case, self.grid)
        if self.disc.mapped:
            self.surface.marker_rate = self.disc.marker_rate
            # the markers carry physical area: their depth is inverted column by column and
            # redistribution stacks them in slots of equal physical area
            kappa = bed_curve.column_curvature(self.grid.x_lines)
            self.surface.column_curvature = kappa
            self.surface.slot_height = lambda cols, d: logical_depth(kappa[cols], d)
        #: graded grid with time.marker_substeps: the flow's Δt keeps the Courant bound of
        #: the mean cell (L/nx, H/nz) and the markers substep in their own cells
        self.marker_substeps = bool(self.grid.graded and case.time.marker_substeps)
        if self.marker_substeps and self.surface.moves_material:
            self.surface.substep_courant = case.time.cfl
        #: walls across the flow (femchute.walls.WallSet), None without [walls]
        self.walls = make_walls(case, self.grid)
        if self.walls is not None:
            self.surface.attach_walls(self.walls)
            self.walls.bind(self.disc)
        self.diagnostics = Diagnostics(self.disc, case, self.viscosity_of)
        fixed, fixed_values = self._dirichlet_conditions()
        self.x = self.surface.initial_solution(self.disc)
        if self.walls is not None:
            self.x[self.walls.dirichlet_dofs(self.disc)] = 0.0
        if needs_pressure(self.viscosity_of):
            self.x = self._with_hydrostatic_pressure(self.x)
        self.stepper = stepper_cls(StepProblem(
            disc=self.disc, fixed=fixed, fixed_values=fixed_values, bed=self.bed,
            gravity=self.gravity, viscosity_of=self.viscosity_of,
            picard_iterations=case.time.picard_iterations,
            picard_tolerance=case.time.picard_tolerance, solver=self.linear_solver,
            start_viscosity=(self.viscosity_of.viscosity
                             if start_from_rest_of(case) == "newtonian" else None)))
        self.region = (self.surface.fluid_cells() if not self.surface.moves_material
                       else FluidRegion.whole(np.zeros(0, dtype=np.int64)))
        self.active_cells = self.region.cells
        self.active_dofs = 0
        self.t = 0.0
        self.steps = 0
        self.solves = 0
        self.courant_retries = 0              # steps repeated with a shorter Δt (_solve_step)
        self.active_set_cycles = 0            # steps whose active set cycled (basal.py)
        #: warnings of the last steps for the run log (the writer takes them, RunWriter)
        self.notes: collections.deque = collections.deque(maxlen=1000)
        self.dt_last = 0.0
        self.step_courant = None    # the last step's Courant number at the markers it moved
        self.dt_range = [math.inf, 0.0]
        self.timings = {"assembly": 0.0, "solve": 0.0, "markers": 0.0, "diagnostics": 0.0,
                        "output": 0.0}
        #: what ended the run early: "kinetic_energy" (time.stop_kinetic_energy, the
        #: callback :class:`femchute.run.KineticEnergyStop`), else None
        self.stopped_by = None

    #: exceptions of :meth:`advance` that mean the step failed (the loop names time and step)
    step_errors = (LinearSolveError,)

    def guards(self) -> list:
        """The callbacks that stop a run that went wrong, run first after every step: the
        finite solution, and the Courant bound where markers move."""
        return ([self.check_finite] + ([self.check_courant] if self.surface.moves_material
                                       else [])
                + ([self.check_walls] if self.walls is not None and len(self.walls) else []))

    def _with_hydrostatic_pressure(self, x):
        """x with the hydrostatic pressure g cos ζ (h(x) − z)⁺ (m²/s², h the surface's
        column depth) of the initial material in its pressure dofs: the lagged pressure that
        the first step's ν_eff(|D|, p) sees (docs/theory-model.md, "Pressure-dependent
        rheologies"); without it a material at rest would start with p = 0, the floor ν."""
        depth = self.surface.column_depth()
        if not np.any(depth > 0):
            return x
        centres = self.grid.column_centres()
        g = self.case.geometry.gravity
        bed = self.disc.bed_curve

        def hydrostatic(X, Z):          # g cos ζ(s) on a curved bed (X = s, Z = n)
            g_cos = g * (math.cos(self.zeta) if bed is None
                         else np.cos(np.radians(bed.inclination_deg_at(X))))
            return g_cos * np.maximum(np.interp(X, centres, depth) - Z, 0.0)
        n_vel = self.disc.n_velocity
        out = x.copy()
        out[n_vel:] = self.disc.interpolate(pressure=hydrostatic)[n_vel:]
        return out

    def _dirichlet_conditions(self):
        """The bed law's fixed dofs (zero) and the surface's inlet conditions; a dof fixed
        twice (the bed corner at the inlet) keeps the inlet's value."""
        bed_fixed = self.bed.dirichlet_dofs()
        inlet, inlet_values = self.surface.inlet_conditions(self.disc)
        fixed = np.concatenate([bed_fixed, inlet])
        values = np.concatenate([np.zeros(len(bed_fixed)), inlet_values])
        if self.walls is not None:            # walls across the flow: zero (femchute.walls)
            wall = self.walls.dirichlet_dofs(self.disc)
            fixed = np.concatenate([fixed, wall])
            values = np.concatenate([values, np.zeros(len(wall))])
        order = np.unique(fixed[::-1], return_index=True)[1]
        return fixed[::-1][order], values[::-1][order]

    @property
    def fixed(self) -> np.ndarray:
        """Dirichlet velocity dofs of the step problem (bed law and inlet)."""
        return self.stepper.problem.fixed

    @fixed.setter
    def fixed(self, dofs) -> None:
        self.stepper.problem.fixed = np.asarray(dofs)

    @property
    def fixed_values(self) -> np.ndarray:
        """Values (m/s) of the :attr:`fixed` dofs."""
        return self.stepper.problem.fixed_values

    @fixed_values.setter
    def fixed_values(self, values) -> None:
        self.stepper.problem.fixed_values = np.asarray(values, dtype=float)

    # ------------------------------------------------------------------- one step
    def stable_dt(self) -> float:
        """Δt = min(dt_max, cfl min(dx/max|u|, dz/max|w|)) over the velocity dofs in use
        (max|u| at least the inflow's largest velocity)."""
        tcfg = self.case.time
        rate = self.courant_rate(self.surface.inflow_speed())
        return min(tcfg.dt_max, tcfg.cfl / rate) if rate > 0 else tcfg.dt_max

    def courant_rate(self, u_floor: float = 0.0, x=None) -> float:
        """max(max|u|/dx, max|w|/dz) (1/s) of the velocity ``x`` (default the current
        solution), with max|u| at least u_floor: Courant number per unit time step.

        Where markers carry the material the maxima are over the velocity at the markers,
        the motion the bound is for; elsewhere (a layer) over the velocity dofs.  The dofs
        of a cut cell's dry part hold the extrapolation of its polynomial from the fluid
        part (up to (1/φ)² times its values for a fluid fraction φ), which moves no
        material: bounding Δt by them let one dry corner shrink Δt by 10⁴ in 50 steps.

        On a graded grid dx and dz are the mean cell's, L/nx and H/nz, when the markers
        substep (``time.marker_substeps``, MarkerSet.advect_in_substeps), else each
        marker's own cell (:meth:`_graded_courant_rate`)."""
        n_vel = self.disc.n_velocity
        x = self.x if x is None else x
        if self.surface.moves_material:
            positions = self.surface.markers.positions
            vel = (np.asarray(self._marker_rate_at(x, positions)) if len(positions)
                   else np.zeros((0, 2)))
            u = max(np.abs(vel[:, 0]).max(initial=0.0), u_floor)
            w = np.abs(vel[:, 1]).max(initial=0.0)
        else:
            u = max(np.abs(x[0:n_vel:2]).max(initial=0.0), u_floor)
            w = np.abs(x[1:n_vel:2]).max(initial=0.0)
        if self.marker_substeps:
            g = self.grid
            return max(u * g.nx / g.length, w * g.nz / g.height)
        if self.disc.graded:
            return self._graded_courant_rate(x, u_floor)
        return max(u / self.disc.dx, w / self.disc.dz)

    def _graded_courant_rate(self, x, u_floor):
        """:meth:`courant_rate` on a graded grid: per cell, max(|u|/Δx_i, |w|/Δz_j) of each
        marker over the cell that holds it (of each velocity node over the smallest cell
        that touches it, for a layer), and the inflow floor over the inlet column."""
        n_vel, g = self.disc.n_velocity, self.grid
        if self.surface.moves_material:
            pts = self.surface.markers.positions
            vel = (np.asarray(self._marker_rate_at(x, pts)) if len(pts)
                   else np.zeros((0, 2)))
            i, j = g.locate(pts)
            hx, hz = g.widths[i], g.heights[j]
        else:
            loc = self.disc.velocity_dof_locations()[:, 0:n_vel:2]
            vel = np.column_stack([x[0:n_vel:2], x[1:n_vel:2]])
            sizes = []
            for eps in (-1e-9, 1e-9):       # the cells on either side of a node on a line
                i, j = g.locate(loc.T + eps * np.array([g.length, g.height]))
                sizes.append((g.widths[i], g.heights[j]))
            hx = np.minimum(sizes[0][0], sizes[1][0])
            hz = np.minimum(sizes[0][1], sizes[1][1])
        rate = max((np.abs(vel[:, 0]) / hx).max(initial=0.0),
                   (np.abs(vel[:, 1]) / hz).max(initial=0.0))
        return max(rate, u_floor / g.widths[0])

    def _velocity_at(self, x, points) -> np.ndarray:
        """disc.velocity_at(x, points) (m/s), remembered for the last ``(x, points)`` pair
        (the same array objects) until the markers have moved: the Courant check after a
        solve, the kinetic energy of a release and the first RK2 stage of the move all ask
        for the new velocity at the markers before they move (one evaluation, not three)."""
        memo = self._velocity_memo
        if memo is not None and memo[0] is x and memo[1] is points:
            return memo[2]
        v = self.disc.velocity_at(x, points)
        self._velocity_memo = (x, points, v)
        return v

    def _marker_rate_at(self, x, points) -> np.ndarray:
        """disc.marker_velocity_at through :meth:`_velocity_at`."""
        return self.disc.marker_rate(points, self._velocity_at(x, points))

    _velocity_memo = None

    def advance(self, dt: float) -> None:
        """One time step of length dt (s):

        1. the surface flags the fluid cells;
        2. the stepper solves the step system on them;
        3. the surface extends the velocity to dofs that touch no fluid cell;
        4. the surface moves the material (advection, outflow, inflow) — unless the solution
           is not finite: then the material stays where it is and the finite-solution guard
           (:meth:`check_finite`, a callback after the step) stops the run.
        """
        self.region = self.surface.fluid_cells()
        self.active_cells = self.region.cells
        self.step_courant = None
        if len(self.active_cells):
            dt = self._solve_step(dt)
        if np.isfinite(self.x).all():
            self.surface.move(lambda pts: self._velocity_at(self.x, pts), dt)
        self._velocity_memo = None
        if self.surface.inlet_changed:          # a finite silo's gate closed
            self.surface.inlet_changed = False
            self.fixed, self.fixed_values = self._dirichlet_conditions()
        self.timings["markers"] = self.surface.wall_time
        self.t += dt
        self.steps += 1
        self.dt_last = dt
        self.dt_range = [min(self.dt_range[0], dt), max(self.dt_range[1], dt)]

    #: how often a step whose new velocity breaks the Courant bound is repeated with a
    #: shorter Δt before the Courant guard (:meth:`check_courant`) stops the run
    COURANT_RETRIES = 3

    def _solve_step(self, dt: float) -> float:
        """Solve the step system and extend the velocity (steps 2 and 3 of :meth:`advance`);
        returns the Δt taken.

        Δt was chosen from the velocity before the step; if the new velocity gives markers a
        Courant number Δt·max(|u|/Δx, |w|/Δz) above 1 (they would cross more than one cell:
        the flow accelerated within the step, as in the first steps of a chute), the stepper's
        and the bed law's states are restored and the step is solved again with
        Δt·cfl/Courant, at most :attr:`COURANT_RETRIES` times (logged), before the guard
        stops the run.  Nothing else has changed before the markers move, so the repeated
        step is the step an initially shorter Δt would have taken."""
        retries = self.COURANT_RETRIES if self.surface.moves_material else 0
        for attempt in range(retries + 1):
            saved = (self.stepper.state(), self.bed.state()) if attempt < retries else None
            x_new, info = self.stepper.step(self.x, dt, self.region)
            for k in ("assembly", "solve"):
                self.timings[k] += info.timings[k]
            self.solves += info.solves
            self.active_dofs = info.active_dofs
            held = self.bed.held_dofs()
            x = self.surface.extend(self.disc, x_new, info.active,
                                    np.concatenate([self.fixed, held]) if len(held)
                                    else self.fixed)
            courant = dt * self.courant_rate(x=x)
            if saved is None or not np.isfinite(courant) or courant <= 1.0:
                break
            shorter = dt * self.case.time.cfl / courant
            note = (f"step {self.steps + 1} at t = {self.t:.6g} s: Courant number "
                    f"{courant:.3g} > 1 with dt = {dt:.3g} s; repeated with dt = {shorter:.3g} s")
            log.warning(note)
            self.notes.append(note)
            self.stepper.load_state(saved[0])
            self.bed.load_state(saved[1])
            self.courant_retries += 1
            dt = shorter
        self.step_courant = courant
        if self.walls is not None:
            self.walls.measure(info.system, x, self.t + dt)
        self.active_set_cycles += bool(self.bed.cycled)
        if self.bed.limited:
            note = (f"step {self.steps + 1} at t = {self.t:.6g} s: the stick active set found "
                    f"no fixed point in basal.active_set_iterations = "
                    f"{self.bed.max_iterations} sweeps; ended with the safe state of its "
                    "sweeps (stuck where a node's state changed, no friction where it was "
                    "tensile in any)")
            log.warning(note)
            self.notes.append(note)
        self.x = x
        return dt

    def steady_state(self, max_iterations: int = 200, tolerance: float = 1e-11) -> int:
        """Solve the steady problem (Δt = ∞) by Picard iteration on ν_eff and the advecting
        velocity, from the current state; returns the number of iterations used."""
        if len(self.active_cells) == 0:
            raise SimulationError("steady_state needs fluid cells")
        self.x, info = self.stepper.step(self.x, math.inf, self.region,
                                         picard_iterations=max_iterations,
                                         picard_tolerance=tolerance)
        return info.solves

    # ---------------------------------------------------------------- diagnostics
    @property
    def markers(self):
        """The marker set of a marker-tracked surface (None for fixed layers)."""
        return self.surface.markers

    def column_depth(self) -> np.ndarray:
        """Flow depth at the grid-column centres (m), from the free-surface strategy."""
        return self.surface.column_depth()

    def depth_at(self, xs: float, depths: np.ndarray | None = None) -> float:
        """Flow depth (m) of the grid column holding x = xs, from ``depths`` (the result of
        :meth:`column_depth`, if already computed) or computed here."""
        if self.grid.graded:
            i = int(self.grid.locate(np.array([[xs, 0.0]]))[0][0])
        else:
            i = min(int(xs / self.grid.dx), self.grid.nx - 1)
        return float((self.column_depth() if depths is None else depths)[i])

    def mass_balance(self) -> dict:
        """Material volumes per unit width (m²): in = exact ∫ inflow flux dt."""
        return self.surface.mass_balance()

    # ------------------------------------------------ outputs (read by the writers)
    @property
    def extra_series_columns(self) -> tuple[str, ...]:
        """The timeseries.csv columns after those of docs/outputs.md: the free-surface
        strategy's own (released material: ``x_front``, ``h_max``)."""
        walls = self.walls.series_columns if self.walls is not None else ()
        return tuple(self.surface.series_columns) + tuple(walls)

    def series_row(self) -> dict:
        """One timeseries.csv row of the current state."""
        mb = self.mass_balance()
        if self.grid.graded:                # the column that holds x = L/2
            i_mid = int(self.grid.locate(np.array([[0.5 * self.grid.length, 0.0]]))[0][0])
        else:
            i_mid = min(int(0.5 * self.grid.nx), self.grid.nx - 1)
        x_mid = self.grid.column_centres()[i_mid]
        h_mid = self.column_depth()[i_mid]
        prof = self.diagnostics.profiles(self.x, np.array([x_mid]), np.array([h_mid]))
        row = dict(t=self.t, dt=self.dt_last, volume=mb["in_domain"],
                   flux_in=self.surface.flux_in, flux_out=self.surface.flux_out,
                   inflow_volume=mb["inflow"], outflow_volume=mb["outflow"],
                   mass_error=mb["error"], h_mid=h_mid, u_mean_mid=prof["u_mean"][0],
                   u_base_mid=prof["u_base"][0], steps=self.steps)
        row.update(self.surface.series_values())
        if self.walls is not None:
            row.update(self.walls.series_values())
        return row

    def output_rows(self) -> tuple[dict, dict]:
        """The profiles.csv and stations.csv rows of the current state."""
        depths = self.column_depth()
        prof = self.diagnostics.profiles(self.x, self.grid.column_centres(), depths)
        st = self.diagnostics.station_profiles(self.x, lambda xs: self.depth_at(xs, depths))
        return dict(t=self.t, **prof), dict(t=self.t, **st)

    def output_mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertices, quads) of the grid the fields are written on: the vertices in the first
        incline's frame (mapped by the curved bed's grid)."""
        return self.disc.to_physical(self.disc.vertices), self.disc.quads

    def fields(self) -> tuple[dict, dict]:
        """Point data at the vertices: u, w, p, nu_eff and ``velocity`` (u, w, 0) as one
        vector (ParaView glyphs and streamlines); cell data: ``fluid`` (1 on the cells the
        step was solved on) and ``fluid_fraction`` (their fluid area / cell area)."""
        fluid = np.zeros(self.disc.ncells)
        fluid[self.active_cells] = 1.0
        fraction = fluid.copy()
        cut = self.region.cut
        if cut is not None:
            fraction[cut.cells] = cut.fraction
        point = self.disc.vertex_fields(self.x, self.viscosity_of)
        point["velocity"] = np.column_stack([point["u"], point["w"], np.zeros_like(point["u"])])
        return point, {"fluid": fluid, "fluid_fraction": fraction}

    def describe(self) -> list[str]:
        """Lines for the run log's header."""
        return [f"scheme {self.disc.name}, time scheme {self.stepper.name}, "
                f"linear solver {self.solver}, bed law {self.bed.name}",
                f"unknowns {self.disc.n_dofs} ({self.disc.ncells} cells)",
                *(self.walls.describe() if self.walls is not None else [])]

    def summary(self, status: str, message: str, wall: float) -> dict:
        """The fields of summary.json (the run checks them against the schema:
        :func:`femchute.rundir.make_summary`)."""
        extra = dict(self.surface.summary())
        if self.case.time.stop_kinetic_energy is not None and status == "finished":
            extra["details"] = dict(extra.get("details", {}), stopped_by=self.stopped_by
                                    or "end", stop_time=self.t)
        if self.courant_retries:
            extra["details"] = dict(extra.get("details", {}),
                                    courant_retries=self.courant_retries)
        if self.active_set_cycles:
            extra["details"] = dict(extra.get("details", {}),
                                    active_set_cycles=self.active_set_cycles)
        if self.bed.max_iterations:                  # a law with an active set (BedLaw)
            extra["active_set_unconverged_steps"] = self.bed.unconverged_steps
        if self.walls is not None:
            extra["walls"] = self.walls.summary()
        own_scale = case_time_scale(self.case)[0]       # the case's own time scale (s)
        return dict(
            status=status, message=message, solver="femchute-fem", scheme=self.disc.name,
            time_scheme=self.stepper.name, linear_solver=self.solver, version=__version__,
            case=self.case.case.name, kind=self.kind, bed_law=self.bed.name, t_end=self.t,
            t_end_hat=self.t / time_scale(self.case.geometry.length, self.case.geometry.gravity),
            time_scale_s=own_scale, t_end_scaled=self.t / own_scale,
            steps=self.steps,
            solves=self.solves, dofs=self.disc.n_dofs, active_dofs=int(self.active_dofs),
            cells=self.disc.ncells, dt_min=self.dt_range[0] if self.steps else None,
            dt_max=self.dt_range[1] if self.steps else None, wall_time_s=wall,
            timings_s=dict(self.timings), mass_balance=self.mass_balance(), **extra)

    # ------------------------------------------------------------- checkpoint state
    def state(self) -> dict:
        """Everything the time loop needs to continue exactly (a checkpoint): the
        simulation's own counters and each component's :meth:`state`."""
        walls = {} if self.walls is None else {"walls": self.walls.state()}
        return {**walls, "t": self.t, "steps": self.steps, "solves": self.solves,
                "courant_retries": self.courant_retries,
                "active_set_cycles": self.active_set_cycles, "dt_last": self.dt_last,
                "dt_range": list(self.dt_range), "x": self.x.copy(),
                "active_cells": np.asarray(self.active_cells).copy(),
                "active_dofs": int(self.active_dofs), "timings": dict(self.timings),
                "bed": self.bed.state(), "stepper": self.stepper.state(),
                "surface": self.surface.state(),
                "assembly_cache": self.disc.cache_state(), "stopped_by": self.stopped_by}

    def load_state(self, st: dict) -> None:
        """Restore a :meth:`state` (same case, same discretisation)."""
        if len(st["x"]) != self.disc.n_dofs:
            raise SimulationError(f"checkpoint has {len(st['x'])} unknowns, the case "
                                  f"{self.disc.n_dofs}: not the same mesh")
        self.t, self.steps, self.solves = st["t"], st["steps"], st["solves"]
        self.courant_retries = int(st["courant_retries"])
        self.active_set_cycles = int(st["active_set_cycles"])
        self.dt_last, self.dt_range = st["dt_last"], list(st["dt_range"])
        self.x = st["x"].copy()
        self.active_cells = st["active_cells"].copy()
        self.region = FluidRegion.whole(self.active_cells)  # the next step recomputes the cuts
        self.active_dofs = st["active_dofs"]
        self.timings = dict(st["timings"])
        self.bed.load_state(st["bed"])
        self.stepper.load_state(st["stepper"])
        self.surface.load_state(st["surface"])
        if self.surface.closes_at is not None:  # the gate's inlet conditions
            self.fixed, self.fixed_values = self._dirichlet_conditions()
        self.surface.wall_time = self.timings["markers"]
        self.disc.load_cache_state(st["assembly_cache"])
        if self.walls is not None:
            self.walls.load_state(st["walls"])
        # a run stopped by time.stop_kinetic_energy stays stopped where it stopped (its
        # checkpoint there is written after the stop; a resume of it must not run on)
        stopped = st["stopped_by"]
        if stopped not in (None, "kinetic_energy"):
            raise SimulationError(f"checkpoint: stopped_by = {stopped!r} is not a stop")
        self.stopped_by = stopped

    def release_caches(self) -> None:
        """Forget what a resumed run would not have (the solver's cached analysis)."""
        self.linear_solver.release()

    # ---------------------------------------------------------------------- guards
    def check_finite(self, _=None) -> None:
        """Stop when the solution is not finite (a callback)."""
        if not np.all(np.isfinite(self.x)):
            raise SimulationError(f"non-finite solution at t = {self.t:.6g} s, "
                                  f"step {self.steps}")

    def check_walls(self, _=None) -> None:
        """Stop when material stands in a wall's columns: it overtopped the wall, which is
        not modelled (a callback; docs/theory-walls.md)."""
        message = self.walls.overtopped(self.surface.markers.positions, self.t)
        if message is not None:
            raise SimulationError(message)

    def check_courant(self, _=None) -> None:
        """Stop when the new velocity would move markers more than one cell in the step
        just taken (the CFL bound the step was chosen by has been broken: a blow-up).

        The Courant number is the one of the step's own solve, at the markers' positions
        before they moved (:meth:`_solve_step`): evaluated after the move, at positions the
        step carried into faster material, it stopped a sound chute (δ = 35°, 1.01 at
        2.1 m/s) whose repeated-step check had passed."""
        courant = self.step_courant
        if courant is None:                     # a step without fluid cells
            courant = self.dt_last * self.courant_rate()
        if courant > 1.0:
            n_vel = self.disc.n_velocity
            raise SimulationError(f"Courant number {courant:.3g} > 1 after step {self.steps} "
                                  f"at t = {self.t:.6g} s (largest velocity dof "
                                  f"{np.abs(self.x[:n_vel]).max():.3g} m/s): the run blew up")
