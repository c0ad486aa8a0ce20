"""How a run proceeds: the time loop owns the model, and the run adds the run directory's
callbacks, starts (or resumes), steps to the end and closes (as Oceananigans' ``run.jl``).

    sim = build(load_case("cases/paper/coulomb-d25.toml"))
    summary = run_simulation(sim, "runs/coulomb-d25")

A model (the FEM :class:`~femchute.simulation.Simulation`, the FD reference) knows nothing of
the loop, the run directory or the progress line; :class:`Run` reads only its public outputs
(:mod:`femchute.writers`).  The order of the callbacks after a step: the model's guards, the
kinetic-energy stop, the timeseries row, the outputs, the checkpoint, the progress line.
"""
from __future__ import annotations

import logging
import time

from .loop import LANDING_RTOL, AtTime, SimulationError, StopRequested, TimeInterval, \
    TimeLoop, sigint_deferred
from .rundir import make_summary
from .writers import RunWriter, _os_message

__all__ = ["Run", "run_loop", "make_loop", "simulation_loop", "run_simulation", "run_case",
           "KineticEnergyStop"]

log = logging.getLogger(__name__)


def make_loop(model, guards=(), step_errors=()) -> TimeLoop:
    """A time loop to the case's end time with the guards as its first callbacks."""
    case = model.case
    loop = TimeLoop(model, case.time.end, dt_min=case.time.dt_min, step_errors=step_errors)
    for guard in guards:
        loop.add_callback(guard.__name__, guard)
    return loop


class KineticEnergyStop:
    """time.stop_kinetic_energy = f (a callback after each step, before the outputs): at an
    output time, if the kinetic energy stayed below f × its peak so far at every step since
    the previous output time, the loop's end becomes now, so the run finishes here with its
    outputs as at time.end (summary.json: details.stopped_by; the model keeps
    ``stopped_by``, so a resumed run stays stopped: :meth:`resumed`).

    A chute's silo (inflow.duration) must have closed first: while the gate is open nothing
    is checked, and the window of the first check after it closed holds only the steps since
    the closing (the surface restarts it then); a window without a step (an output time on
    the closing time itself) is not a check.  The peak is the run's, feeding included."""

    def __init__(self, loop: TimeLoop, fraction: float):
        self.loop = loop
        self.fraction = fraction

    def __call__(self, model) -> None:
        out = self.loop.callbacks.get("outputs")
        if out is not None and model.t < out.schedule.next_time * (1 - LANDING_RTOL):
            return                                  # not an output time
        s = model.surface
        if s.gate_open:
            return                                  # a silo still feeding
        steps = s.kinetic_energy_window_steps
        if s.restart_kinetic_energy_window() < self.fraction * s.kinetic_energy_peak and steps:
            model.stopped_by = "kinetic_energy"
            self.loop.end = model.t

    def resumed(self) -> None:
        """A run whose checkpoint was written after the stop stays stopped where it stopped."""
        model = self.loop.model
        if model.stopped_by is not None:
            self.loop.end = model.t


def simulation_loop(sim) -> TimeLoop:
    """The time loop of a :class:`~femchute.simulation.Simulation`: its guards, a step that
    lands on the closing time of a chute's finite silo (``inflow.duration``: the gate closes
    there, docs/theory-surface.md "A finite silo"), then the kinetic-energy stop when the case
    has ``time.stop_kinetic_energy``."""
    loop = make_loop(sim, sim.guards(), step_errors=sim.step_errors)
    inflow = sim.case.inflow
    if inflow is not None and inflow.duration is not None:
        loop.add_callback("gate", lambda _: None, AtTime(inflow.duration))
    f = sim.case.time.stop_kinetic_energy
    if f is not None:
        loop.add_callback("stop_kinetic_energy", KineticEnergyStop(loop, f))
    return loop


class Run:
    """One run of ``model`` to its case's end time in ``loop`` (made by :func:`make_loop`
    with ``guards`` and ``step_errors`` when not given), writing ``out_dir`` (None: no
    files).  ``series_every_step``: a timeseries row per step (else per output time);
    ``checkpoints``: write checkpoint.npz at t = 0 and on schedule (not at an end that is not
    on schedule: the step that lands on it is shortened, and a run extended from there would
    differ from an uninterrupted one).  Every named callback's schedule is checkpointed and
    restored on resume (:meth:`femchute.loop.Schedule.state`)."""

    def __init__(self, model, out_dir=None, loop=None, guards=(), progress=None, force=False,
                 resume=False, series_every_step=True, step_errors=(), checkpoints=True):
        self.model = model
        self.out_dir = out_dir
        self.loop = loop if loop is not None else make_loop(model, guards, step_errors)
        self.progress = progress
        self.force, self.resume = force, resume
        self.series_every_step = series_every_step
        self.checkpoints = checkpoints
        self.writer: RunWriter | None = None

    # --------------------------------------------------------------- callbacks
    def _add_callbacks(self) -> None:
        """The run directory's callbacks after those the loop has (the guards): the
        timeseries row, the outputs, the checkpoint and the progress bar."""
        loop, case, writing = self.loop, self.model.case, self.out_dir is not None
        if writing and self.series_every_step:
            loop.add_callback("timeseries", lambda _: self.writer.record_step())
        loop.add_callback("outputs", (lambda _: self.writer.output()) if writing
                          else (lambda _: None), TimeInterval(case.output.every), at_end=True)
        if writing and self.checkpoints:
            loop.add_callback("checkpoint", lambda _: self._checkpoint(),
                              TimeInterval(case.output.checkpoint_every or case.output.every,
                                           aligned=False))
        if self.progress is not None:
            progress = self.progress
            loop.add_callback("progress", lambda m: progress.update(m.t, loop.end, m.dt_last,
                                                                    m.steps))

    def _checkpoint(self) -> None:
        self.writer.checkpoint(self.loop.schedule_states())

    def _start(self) -> None:
        """The first outputs of a run and its checkpoint at t = 0, or the resumed state's."""
        writer = self.writer
        if writer is None:
            return
        if writer.counters is not None:
            self.loop.load_schedule_states(writer.counters, self.model.t)
            for cb in self.loop.callbacks.values():
                if isinstance(cb.func, KineticEnergyStop):
                    cb.func.resumed()
            writer.resume()
            return
        if self.series_every_step:
            writer.record_step()
        writer.output()
        if self.checkpoints:
            self._checkpoint()

    # --------------------------------------------------------------------- run
    def run(self) -> dict:
        """Run to the end; return the summary.  Ctrl-C once: outputs and a checkpoint after
        the step, then StopRequested; twice: KeyboardInterrupt at once, no checkpoint; a
        failure (an OSError too): the outputs so far, then SimulationError; summary.json says
        "interrupted" or "failed" where it can be written (Ctrl-C during these last writes is
        held back)."""
        model = self.model
        self._add_callbacks()
        if self.out_dir is not None:
            self.writer = RunWriter(model, self.out_dir, self.force, self.resume,
                                    self.series_every_step, loop=self.loop)
        wall0 = time.perf_counter()
        if self.writer is not None:
            self.writer.wall0 = wall0
        try:
            self._start()
            self.loop.run()
        except BaseException as exc:
            status, message, consistent = self._outcome(exc)
            with sigint_deferred():
                if isinstance(exc, StopRequested) and self.writer is not None and \
                        self.checkpoints:
                    try:
                        self._checkpoint()
                    except OSError as err:
                        message += (" (the checkpoint could not be written: "
                                    f"{_os_message(err)})")
                self._close(status, message, wall0, consistent)
            if isinstance(exc, OSError):
                raise SimulationError(message) from exc
            raise
        with sigint_deferred():
            summary, error = self._close("finished", "", wall0, True)
        if error is not None:
            raise SimulationError(error)
        return summary

    def _outcome(self, exc: BaseException) -> tuple[str, str, bool]:
        """(status, message, tables consistent) of a run stopped by ``exc``."""
        model, writer = self.model, self.writer
        resume = f"resume with femchute run --resume {self.out_dir}"
        if isinstance(exc, StopRequested):
            return "interrupted", (f"interrupted at t = {model.t:.6g} s, step {model.steps}; "
                                   f"{resume}"), True
        if isinstance(exc, KeyboardInterrupt):
            last = writer.checkpoint_t if writer is not None else None
            where = (f"; {resume} (from its checkpoint at t = {last:.6g} s)" if last is not None
                     else "")
            return "interrupted", f"interrupted in the middle of a step{where}", False
        if isinstance(exc, SimulationError):
            return "failed", str(exc), True
        if isinstance(exc, OSError):
            return "failed", _os_message(exc), True
        return "failed", f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}", True

    def _close(self, status, message, wall0, consistent):
        """Close the progress bar and the run directory; (summary, first write error)."""
        if self.progress is not None:
            self.progress.close()
        try:
            summary = make_summary(**self.model.summary(status, message,
                                                        time.perf_counter() - wall0))
        except Exception as exc:            # a state left half-done by an interrupt
            log.debug("no summary: %s", exc)
            summary = None
        writer = self.writer
        error = writer.close(summary, write_tables=consistent) if writer is not None else None
        return summary, error


def run_loop(model, out_dir=None, loop=None, guards=(), progress=None, force=False,
             resume=False, series_every_step=True, step_errors=(), checkpoints=True) -> dict:
    """Run ``model`` to its case's end time with the run directory's writers; return the
    summary (:class:`Run`)."""
    return Run(model, out_dir, loop=loop, guards=guards, progress=progress, force=force,
               resume=resume, series_every_step=series_every_step, step_errors=step_errors,
               checkpoints=checkpoints).run()


def run_simulation(sim, out_dir=None, progress=None, force: bool = False,
                   resume: bool = False, loop: TimeLoop | None = None) -> dict:
    """Run a :class:`~femchute.simulation.Simulation` to case.time.end; write outputs to
    ``out_dir`` (if given); return the summary.

    Outputs at t = k·output.every (steps are shortened to hit them) and at the end;
    checkpoints at every output time or every output.checkpoint_every seconds.
    ``resume=True`` continues from the checkpoint in ``out_dir`` and gives the same outputs
    as an uninterrupted run.  ``loop``: the simulation's loop with callbacks of one's own
    (:func:`simulation_loop`; made here when not given).  Ctrl-C stops at the end of the
    current step, writes outputs and a checkpoint and raises KeyboardInterrupt; a failure
    raises SimulationError after writing the outputs so far.  Either way summary.json says
    "interrupted" or "failed"."""
    loop = loop if loop is not None else simulation_loop(sim)
    return run_loop(sim, out_dir, loop=loop, progress=progress, force=force, resume=resume)


def run_case(case, out_dir, quiet: bool = True, force: bool = False,
             resume: bool = False) -> dict:
    """Build and run a case, writing the run directory; returns the summary."""
    from .progress import Progress
    from .simulation import build
    sim = build(case)
    return run_simulation(sim, out_dir, progress=None if quiet else Progress(case),
                          force=force, resume=resume)
