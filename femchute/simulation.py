"""A simulation: a case built into a discretisation, bed law, stepper and (for chutes) a
marker free surface; the time loop with scheduled outputs and diagnostics.

    sim = build(load_case("cases/paper/coulomb-d25.toml"))
    summary = sim.run("runs/coulomb-d25")

Each chute step (DESIGN.md §4): (1) flag fluid cells from the markers, (2) extend the
velocity into newly filled cells, (3) solve the step system on the fluid cells, (4) advect
the markers (RK2 midpoint with the FE velocity), (5) delete markers that left at x = L and
inject markers at the inflow flux.  Layers (x-periodic, fixed depth) skip (1), (2), (4), (5).
"""
from __future__ import annotations

import functools
import math
import time
from pathlib import Path

import numpy as np

from . import __version__
from .basal import make_bed_law
from .cases import Case, CaseError, case_to_toml
from .diagnostics import Diagnostics
from .discretisation import get_scheme
from .io import (PROFILE_COLUMNS, STATION_COLUMNS, TIMESERIES_COLUMNS, FieldWriter, Table,
                 atomic_write, prepare_run_directory, write_json)
from .linsolve import LinearSolveError, LinearSolver, resolve_solver
from .markers import Injector, MarkerSet, OverlayGrid, inflow_profile
from .rheology import effective_viscosity
from .stepper import get_stepper


class SimulationError(RuntimeError):
    """The run cannot go on (blow-up, Δt below the floor, failed solve); names time and step."""


def build(case: Case) -> "Simulation":
    """Turn a validated case into a ready simulation."""
    return Simulation(case)


class Simulation:
    """State and time loop of one run.  ``x`` is the global unknown vector
    [velocity dofs | pressure dofs] of the discretisation ``disc``."""

    def __init__(self, case: Case):
        self.case = case
        g, m, mesh = case.geometry, case.material, case.mesh
        self.kind = case.kind
        self.zeta = math.radians(g.inclination_deg)
        self.gravity = (g.gravity * math.sin(self.zeta), -g.gravity * math.cos(self.zeta))
        self.viscosity_of = functools.partial(effective_viscosity, viscosity=m.viscosity,
                                              yield_stress=m.yield_stress,
                                              regularisation=m.regularisation)
        try:
            scheme = get_scheme(case.discretisation.scheme)
            stepper = get_stepper(case.time.scheme)
            self.solver = resolve_solver(case.discretisation.solver)
            self.linear_solver = LinearSolver(self.solver)
        except (KeyError, RuntimeError) as exc:
            raise CaseError(str(exc).strip("'\"")) from None
        self.disc = scheme(g.length, g.height, mesh.nx, mesh.nz,
                           periodic_x=(self.kind == "layer"))
        self.bed = make_bed_law(self.disc, case.basal)
        self.stepper = stepper()
        self.diagnostics = Diagnostics(self.disc, case, self.viscosity_of)
        self.grid = OverlayGrid(g.length, g.height, mesh.nx, mesh.nz)
        self.t = 0.0
        self.steps = 0
        self.solves = 0
        self.dt_last = 0.0
        self.dt_range = [math.inf, 0.0]
        self.timings = {"assembly": 0.0, "solve": 0.0, "markers": 0.0, "diagnostics": 0.0,
                        "output": 0.0}
        bed_fixed = self.bed.dirichlet_dofs()
        fixed, values = [bed_fixed], [np.zeros(len(bed_fixed))]
        if self.kind == "layer":
            u0 = case.initial.velocity
            self.x = self.disc.interpolate(velocity=lambda X, Z: (np.full_like(X, u0),
                                                                  np.zeros_like(X)))
            self.active_cells = np.arange(self.disc.ncells)
            self.markers = None
            self.volume0 = g.length * g.height
        else:
            inf = case.inflow
            self.inflow_velocity = inflow_profile(inf.profile, inf.mean_velocity, inf.height,
                                                  inf.alpha, inf.beta)
            k = mesh.markers_per_cell
            self.markers = MarkerSet.empty(self.grid, k)
            self.injector = Injector(self.grid, k, inf.height, self.inflow_velocity)
            self.outflow_volume = 0.0
            self.escaped_volume = 0.0
            self.volume0 = 0.0
            # inflow x = 0: u = (u_in(z), 0) for z <= h_in, gate wall u = 0 above
            inlet = self.disc.velocity_dofs_where(lambda X, Z: np.isclose(X, 0.0))
            loc = self.disc.velocity_dof_locations()[:, inlet]
            u_in = np.where(inlet % 2 == 0, self.inflow_velocity(loc[1]), 0.0)
            fixed.append(inlet)
            values.append(u_in)
            self.x = np.zeros(self.disc.n_dofs)
            self.x[inlet] = u_in
            self.active_cells = np.zeros(0, dtype=np.int64)
        fixed = np.concatenate(fixed)
        values = np.concatenate(values)
        # a dof fixed twice (bed corner at the inlet) keeps its last value (the inflow's)
        order = np.unique(fixed[::-1], return_index=True)[1]
        self.fixed = fixed[::-1][order]
        self.fixed_values = values[::-1][order]
        self._last_flux_out = 0.0

    # ------------------------------------------------------------------- one step
    def stable_dt(self) -> float:
        """Δt = min(dt_max, cfl min(dx/max|u|, dz/max|w|)) over the velocity dofs in use."""
        tcfg = self.case.time
        u_in = (float(np.max(self.inflow_velocity(self.injector.strip_centres)))
                if self.kind == "chute" else 0.0)
        rate = self._courant_rate(u_in)
        return min(tcfg.dt_max, tcfg.cfl / rate) if rate > 0 else tcfg.dt_max

    def _courant_rate(self, u_floor: float = 0.0) -> float:
        """max(max|u|/dx, max|w|/dz) (1/s) over the velocity dofs, with max|u| at least
        u_floor: Courant number per unit time step."""
        nu = self.disc.n_velocity
        u = max(np.abs(self.x[0:nu:2]).max(initial=0.0), u_floor)
        w = np.abs(self.x[1:nu:2]).max(initial=0.0)
        return max(u / self.disc.dx, w / self.disc.dz)

    def advance(self, dt: float) -> None:
        """One time step of length dt (s)."""
        tcfg = self.case.time
        if self.kind == "chute":
            t0 = time.perf_counter()
            self.active_cells = np.nonzero(self.markers.fluid_cells(self.grid))[0]
            self.timings["markers"] += time.perf_counter() - t0
        if len(self.active_cells):
            x_new, info = self.stepper.step(
                self.disc, self.x, dt, self.active_cells, self.fixed, self.fixed_values,
                self.bed, self.gravity, self.viscosity_of, tcfg.picard_iterations,
                tcfg.picard_tolerance, self.linear_solver)
            for k in ("assembly", "solve"):
                self.timings[k] += info.timings[k]
            self.solves += info.solves
            if not np.all(np.isfinite(x_new)):
                raise SimulationError(f"non-finite solution at t = {self.t + dt:.6g} s, "
                                      f"step {self.steps + 1}")
            self.active_dofs = info.active_dofs
            if self.kind == "chute":
                nu = self.disc.n_velocity
                known = np.zeros(nu, dtype=bool)
                known[info.active[info.active < nu]] = True
                known[self.fixed[self.fixed < nu]] = True
                known = np.flatnonzero(known)
                x_new, _ = self.disc.extend_velocity(x_new, known)
            self.x = x_new
        if self.kind == "chute":
            t0 = time.perf_counter()
            self.markers.advect(lambda pts: self.disc.velocity_at(self.x, pts), dt,
                                grid=self.grid)
            out = self.markers.remove_outflow(self.grid)
            esc = self.markers.remove_escaped(self.grid)
            self.outflow_volume += out * self.markers.area
            self.escaped_volume += esc * self.markers.area
            self._last_flux_out = out * self.markers.area / dt
            self.markers.add(self.injector.inject(dt))
            self.timings["markers"] += time.perf_counter() - t0
        self.t += dt
        self.steps += 1
        self.dt_last = dt
        self.dt_range = [min(self.dt_range[0], dt), max(self.dt_range[1], dt)]

    def steady_state(self, max_iterations: int = 200, tolerance: float = 1e-11) -> int:
        """Solve the steady problem (Δt = ∞) by Picard iteration on ν_eff and the advecting
        velocity, from the current state; returns the number of iterations used."""
        if len(self.active_cells) == 0:
            raise SimulationError("steady_state needs fluid cells")
        x_new, info = self.stepper.step(
            self.disc, self.x, math.inf, self.active_cells, self.fixed, self.fixed_values,
            self.bed, self.gravity, self.viscosity_of, max_iterations, tolerance,
            self.linear_solver)
        self.x = x_new
        return info.solves

    # ---------------------------------------------------------------- diagnostics
    def column_depth(self) -> np.ndarray:
        """Flow depth at the grid-column centres (m): for chutes the markers' area spread by
        a hat kernel of half-width dx (MarkerSet.kernel_depth: mass-consistent, smooth as
        markers cross columns); for layers the layer depth."""
        if self.kind == "layer":
            return np.full(self.grid.nx, self.case.geometry.height)
        return self.markers.kernel_depth(self.grid)

    def depth_at(self, xs: float, depths: np.ndarray | None = None) -> float:
        """Flow depth (m) of the grid column holding x = xs, from ``depths`` (the result of
        :meth:`column_depth`, if already computed) or computed here."""
        i = min(int(xs / self.grid.dx), self.grid.nx - 1)
        return float((self.column_depth() if depths is None else depths)[i])

    def mass_balance(self) -> dict:
        """Material volumes per unit width (m²): in = exact ∫ inflow flux dt."""
        if self.kind == "layer":
            v = self.case.geometry.length * self.case.geometry.height
            return {"inflow": 0.0, "outflow": 0.0, "escaped": 0.0, "in_domain": v,
                    "initial": v, "error": 0.0, "relative_error": 0.0}
        inflow = self.injector.inflow_volume
        vol = self.markers.volume
        err = inflow - self.outflow_volume - self.escaped_volume - vol
        return {"inflow": inflow, "injected": self.injector.injected_volume,
                "outflow": self.outflow_volume, "escaped": self.escaped_volume,
                "in_domain": vol, "initial": 0.0, "error": err,
                "relative_error": err / inflow if inflow > 0 else 0.0,
                "bound_injection": self.injector.nstrips * self.markers.area}

    # ------------------------------------------------------------- checkpoint state
    def state(self) -> dict:
        """Everything the time loop needs to continue exactly (a checkpoint)."""
        st = {"t": self.t, "steps": self.steps, "solves": self.solves, "dt_last": self.dt_last,
              "dt_range": list(self.dt_range), "x": self.x.copy(),
              "active_cells": np.asarray(self.active_cells).copy(),
              "active_dofs": int(getattr(self, "active_dofs", 0)),
              "last_flux_out": self._last_flux_out, "timings": dict(self.timings),
              "bed": {k: v.copy() if isinstance(v, np.ndarray) else v
                      for k, v in vars(self.bed).items() if k in _BED_STATE},
              "stepper": _plain_state(self.stepper),
              "assembly_cache": self.disc.cache_state()}
        if self.kind == "chute":
            st.update(markers=self.markers.positions.copy(),
                      injector_time=self.injector.time,
                      injector_emitted=self.injector.emitted.copy(),
                      outflow_volume=self.outflow_volume, escaped_volume=self.escaped_volume)
        return st

    def load_state(self, st: dict) -> None:
        """Restore a :meth:`state` (same case, same discretisation)."""
        if len(st["x"]) != self.disc.n_dofs:
            raise SimulationError(f"checkpoint has {len(st['x'])} unknowns, the case "
                                  f"{self.disc.n_dofs}: not the same mesh")
        self.t, self.steps, self.solves = st["t"], st["steps"], st["solves"]
        self.dt_last, self.dt_range = st["dt_last"], list(st["dt_range"])
        self.x = st["x"].copy()
        self.active_cells = st["active_cells"].copy()
        self.active_dofs = st["active_dofs"]
        self._last_flux_out = st["last_flux_out"]
        self.timings = dict(st["timings"])
        for k, v in st["bed"].items():
            setattr(self.bed, k, v)
        for k, v in st["stepper"].items():
            setattr(self.stepper, k, v)
        self.disc.load_cache_state(st["assembly_cache"])
        if self.kind == "chute":
            self.markers.positions = st["markers"].copy()
            self.injector.time = st["injector_time"]
            self.injector.emitted = st["injector_emitted"].copy()
            self.outflow_volume = st["outflow_volume"]
            self.escaped_volume = st["escaped_volume"]

    # ---------------------------------------------------------------------- loop
    def run(self, out_dir: str | Path | None = None, progress=None, force: bool = False,
            resume: bool = False) -> dict:
        """Run to case.time.end; write outputs to ``out_dir`` (if given); return the summary.

        Outputs at t = k·output.every (steps are shortened to hit them) and at the end;
        checkpoints (checkpoint.pkl, atomic) at every output time or every
        output.checkpoint_every seconds.  ``resume=True`` continues from the checkpoint in
        ``out_dir`` and gives the same outputs as an uninterrupted run.  Ctrl-C (SIGINT)
        stops at the end of the current step, writes outputs and a checkpoint and raises
        KeyboardInterrupt; a failure raises SimulationError after writing the outputs so far.
        Either way summary.json says "interrupted" or "failed".
        """
        writer = RunWriter(self, out_dir, force, resume) if out_dir is not None else None
        wall0 = time.perf_counter()
        tcfg, every = self.case.time, self.case.output.every
        t_end = tcfg.end
        ck_every = self.case.output.checkpoint_every or every
        status, message = "running", ""
        stop = _InterruptFlag()
        loop = {"k_out": 0, "k_ck": 1}
        try:
            if resume and writer:
                loop = writer.restore()
            else:
                if writer:
                    writer.record_step()
                    writer.output()
                loop["k_out"] = 1               # the output at t = 0 is done
            with stop:
                while self.t < t_end * (1 - 1e-12):
                    next_out = loop["k_out"] * every
                    target = min(next_out, t_end)
                    dt = min(self.stable_dt(), target - self.t)
                    if dt < tcfg.dt_min and target - self.t > tcfg.dt_min:
                        raise SimulationError(f"time step {dt:.3g} s below time.dt_min = "
                                              f"{tcfg.dt_min:.3g} s at t = {self.t:.6g} s, "
                                              f"step {self.steps + 1}")
                    try:
                        self.advance(dt)
                    except LinearSolveError as exc:
                        raise SimulationError(f"{exc} at t = {self.t + dt:.6g} s, step "
                                              f"{self.steps + 1}") from None
                    self._check_courant(dt)
                    if writer:
                        writer.record_step()
                    at_target = self.t >= target * (1 - 1e-12) - 1e-15
                    if at_target and target == next_out:
                        loop["k_out"] += 1
                    if writer and at_target:
                        writer.output()
                    if writer and (self.t >= loop["k_ck"] * ck_every * (1 - 1e-12)
                                   or stop.requested):
                        while loop["k_ck"] * ck_every <= self.t * (1 + 1e-12):
                            loop["k_ck"] += 1
                        writer.checkpoint(loop)
                    if progress:
                        progress.update(self.t, t_end, dt, self.steps)
                    if stop.requested:
                        raise KeyboardInterrupt
            status = "finished"
        except KeyboardInterrupt:
            status, message = "interrupted", (f"interrupted at t = {self.t:.6g} s, step "
                                              f"{self.steps}; resume with femchute run "
                                              f"--resume {out_dir}")
            if writer and stop.requested:       # a clean stop after a step: state consistent
                writer.checkpoint(loop)
            raise
        except SimulationError as exc:
            status, message = "failed", str(exc)
            raise
        finally:
            if progress:
                progress.close()
            summary = self.summary(status, message, time.perf_counter() - wall0)
            if writer:
                writer.close(summary)
        return summary

    def _check_courant(self, dt: float) -> None:
        """Stop when the new velocity would move markers more than one cell in a step of dt
        (the CFL bound the step was chosen by has been broken: a blow-up)."""
        if self.kind != "chute":
            return
        nu = self.disc.n_velocity
        courant = dt * self._courant_rate()
        if courant > 1.0:
            raise SimulationError(f"Courant number {courant:.3g} > 1 after step {self.steps} "
                                  f"at t = {self.t:.6g} s (velocity "
                                  f"{np.abs(self.x[:nu]).max():.3g} m/s): the run blew up")

    def summary(self, status: str, message: str, wall: float) -> dict:
        case = self.case
        T = math.sqrt(case.geometry.length / case.geometry.gravity)
        out = {
            "status": status, "message": message, "solver": "femchute-fem",
            "scheme": self.disc.name, "time_scheme": self.stepper.name,
            "linear_solver": self.solver, "version": __version__, "case": case.case.name,
            "kind": self.kind, "bed_law": self.bed.name, "t_end": self.t,
            "t_end_hat": self.t / T, "steps": self.steps, "solves": self.solves,
            "dofs": self.disc.n_dofs, "active_dofs": int(getattr(self, "active_dofs", 0)),
            "cells": self.disc.ncells, "dt_min": self.dt_range[0] if self.steps else None,
            "dt_max": self.dt_range[1] if self.steps else None, "wall_time_s": wall,
            "timings_s": dict(self.timings), "mass_balance": self.mass_balance(),
        }
        if hasattr(self.bed, "unconverged_steps"):
            out["active_set_unconverged_steps"] = self.bed.unconverged_steps
        if self.markers is not None:
            out["markers"] = len(self.markers)
        return out


#: bed-law attributes that carry state from step to step
_BED_STATE = ("state", "tensile", "unconverged_steps")


def _plain_state(obj) -> dict:
    """Data attributes of a stepper (e.g. a multistep history) for checkpoints."""
    import copy
    return {k: copy.deepcopy(v) for k, v in vars(obj).items()
            if isinstance(v, (np.ndarray, int, float, bool, type(None), list, tuple, dict))}


class _InterruptFlag:
    """While active, the first SIGINT only sets ``requested`` (the loop stops after the step);
    a second one interrupts at once.  Outside the main thread it does nothing."""

    def __init__(self):
        self.requested = False
        self._old = None

    def _handler(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self):
        import signal
        import threading
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        import signal
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


class RunWriter:
    """The run directory: case.toml, summary.json, the CSV tables, fields.xdmf/.h5,
    checkpoint.pkl and run.log."""

    def __init__(self, sim: Simulation, out_dir, force=False, resume=False):
        self.sim = sim
        if resume:
            self.dir = Path(out_dir)
            if not (self.dir / "checkpoint.pkl").is_file():
                raise SimulationError(f"{self.dir} has no checkpoint.pkl to resume from")
        else:
            self.dir = prepare_run_directory(out_dir, force=force)
            for stale in ("checkpoint.pkl", "run.log"):
                (self.dir / stale).unlink(missing_ok=True)
        atomic_write(self.dir / "case.toml", case_to_toml(sim.case))
        self.profiles = Table(PROFILE_COLUMNS)
        self.stations = Table(STATION_COLUMNS)
        self.series = Table(TIMESERIES_COLUMNS)
        self.fields = None
        self._previous_fields = self._read_fields() if resume else []
        if sim.case.output.fields:
            self.fields = FieldWriter(self.dir, sim.disc.vertices, sim.disc.quads)
        i_mid = min(int(0.5 * sim.grid.nx), sim.grid.nx - 1)
        self._mid = (i_mid, sim.grid.column_centres()[i_mid])
        if not resume:
            self.log("start", header=True)

    # ------------------------------------------------------------------ run.log
    def log(self, event: str, header: bool = False, **info) -> None:
        import datetime
        import platform
        lines = []
        stamp = datetime.datetime.now().isoformat(timespec="seconds")
        if header:
            import meshio
            import scipy
            import skfem
            lines += [f"femchute {__version__} run log", f"python {platform.python_version()}"
                      f" numpy {np.__version__} scipy {scipy.__version__} scikit-fem "
                      f"{getattr(skfem, '__version__', '?')} meshio {meshio.__version__}",
                      f"scheme {self.sim.disc.name}, time scheme {self.sim.stepper.name}, "
                      f"linear solver {self.sim.solver}, bed law {self.sim.bed.name}",
                      f"unknowns {self.sim.disc.n_dofs} ({self.sim.disc.ncells} cells)",
                      "resolved case:", case_to_toml(self.sim.case).rstrip(), ""]
        detail = " ".join(f"{k}={v}" for k, v in info.items())
        lines.append(f"[{stamp}] {event} t={self.sim.t:.6g} s step={self.sim.steps} {detail}")
        with open(self.dir / "run.log", "a") as fh:
            fh.write("\n".join(lines) + "\n")

    # -------------------------------------------------------------- diagnostics
    def record_step(self):
        sim = self.sim
        t0 = time.perf_counter()
        mb = sim.mass_balance()
        i_mid, x_mid = self._mid
        h_mid = sim.column_depth()[i_mid]
        prof = sim.diagnostics.profiles(sim.x, np.array([x_mid]), np.array([h_mid]))
        flux_in = sim.injector.flux if sim.kind == "chute" else 0.0
        self.series.add(t=sim.t, dt=sim.dt_last, volume=mb["in_domain"], flux_in=flux_in,
                        flux_out=sim._last_flux_out, inflow_volume=mb["inflow"],
                        outflow_volume=mb["outflow"], mass_error=mb["error"], h_mid=h_mid,
                        u_mean_mid=prof["u_mean"][0], u_base_mid=prof["u_base"][0],
                        steps=sim.steps)
        sim.timings["diagnostics"] += time.perf_counter() - t0

    def output(self):
        sim = self.sim
        t0 = time.perf_counter()
        depths = sim.column_depth()
        prof = sim.diagnostics.profiles(sim.x, sim.grid.column_centres(), depths)
        self.profiles.add(t=sim.t, **prof)
        st = sim.diagnostics.station_profiles(sim.x, lambda xs: sim.depth_at(xs, depths))
        if len(st["x"]):
            self.stations.add(t=sim.t, **st)
        t1 = time.perf_counter()
        self._write_tables()
        if self.fields is not None:
            fluid = np.zeros(sim.disc.ncells)
            fluid[sim.active_cells] = 1.0
            self.fields.write(sim.t, sim.disc.vertex_fields(sim.x, sim.viscosity_of),
                              {"fluid": fluid})
        write_json(self.dir / "summary.json", sim.summary("running", "", 0.0))
        sim.timings["diagnostics"] += t1 - t0
        sim.timings["output"] += time.perf_counter() - t1

    def _write_tables(self):
        self.profiles.write(self.dir / "profiles.csv")
        self.stations.write(self.dir / "stations.csv")
        self.series.write(self.dir / "timeseries.csv")

    # ------------------------------------------------------------- checkpoints
    def checkpoint(self, loop: dict) -> None:
        """checkpoint.pkl (atomic): simulation state, loop counters and the tables so far."""
        import pickle
        blob = {"format": 1, "version": __version__, "loop": dict(loop),
                "sim": self.sim.state(),
                "tables": {"profiles": self.profiles.data, "stations": self.stations.data,
                           "series": self.series.data},
                "fields_written": self.fields.count if self.fields is not None else 0}
        atomic_write(self.dir / "checkpoint.pkl", pickle.dumps(blob, protocol=4))
        # a resumed run starts with a fresh solver; forgetting PARDISO's cached analysis here
        # too makes both runs factorise alike after a checkpoint at an output time (SuperLU
        # keeps no state: with it a resumed run is identical after any checkpoint)
        self.sim.linear_solver.release()

    def restore(self) -> dict:
        """Load checkpoint.pkl into the simulation and the tables; returns the loop counters."""
        import pickle
        try:
            blob = pickle.loads((self.dir / "checkpoint.pkl").read_bytes())
        except Exception as exc:
            raise SimulationError(f"cannot read {self.dir / 'checkpoint.pkl'}: {exc}") from None
        self.sim.load_state(blob["sim"])
        for name, table in (("profiles", self.profiles), ("stations", self.stations),
                            ("series", self.series)):
            data = blob["tables"][name]
            if len(data):
                table._blocks = [np.array(data)]
        if self.fields is not None:
            for t, point_data, cell_data in self._previous_fields[:blob["fields_written"]]:
                self.fields.write(t, point_data, cell_data)
        self._write_tables()
        self.log("resume from checkpoint")
        return dict(blob["loop"])

    def _read_fields(self):
        path = self.dir / "fields.xdmf"
        if not path.is_file():
            return []
        import meshio
        out = []
        with meshio.xdmf.TimeSeriesReader(str(path)) as reader:
            reader.read_points_cells()
            for k in range(reader.num_steps):
                t, pd, cd = reader.read_data(k)
                out.append((t, {a: np.array(b) for a, b in pd.items()},
                            {a: np.array(b[0]) for a, b in cd.items()}))
        return out

    def close(self, summary):
        self._write_tables()
        if self.fields is not None:
            self.fields.close()
        write_json(self.dir / "summary.json", summary)
        self.log(summary["status"], wall_s=f"{summary['wall_time_s']:.2f}",
                 timings=" ".join(f"{k}:{v:.2f}" for k, v in summary["timings_s"].items()),
                 message=repr(summary["message"]) if summary["message"] else "")


def run_case(case: Case, out_dir, quiet: bool = True, force: bool = False,
             resume: bool = False) -> dict:
    """Build and run a case, writing the run directory; returns the summary."""
    from .progress import Progress
    sim = build(case)
    return sim.run(out_dir, progress=None if quiet else Progress(case), force=force,
                   resume=resume)
