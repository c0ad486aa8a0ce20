"""The time loop with scheduled callbacks, shared by the FEM simulation and the FD reference.

As in Oceananigans' ``Simulation``: a model advances by ``time_step(dt)``; writers, checkpoints,
guards and the progress bar are callbacks, each run on its own schedule after a step:

    loop = TimeLoop(model, end=0.7)
    loop.add_callback("outputs", write, TimeInterval(0.01), at_end=True)
    loop.add_callback("nan", check_finite)                  # every step
    loop.run()

``aligned_dt`` shortens a step so that it lands on the next time of an aligned schedule (the
output times) or on the end time.  A model has ``t`` (s), ``steps``, ``stable_dt()`` and
``advance(dt)``.  The loop stops at ``end``, when a callback raises, or after a step when
Ctrl-C was pressed (:class:`InterruptFlag`).
"""
from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
from dataclasses import dataclass, field
from typing import Callable

__all__ = ["SimulationError", "Schedule", "TimeInterval", "AtTime", "EveryStep", "Callback",
           "TimeLoop",
           "InterruptFlag", "StopRequested", "sigint_deferred", "last_signal"]

log = logging.getLogger(__name__)

class SimulationError(RuntimeError):
    """The run cannot go on (blow-up, Δt below the floor, failed solve); names time and step."""


class StopRequested(KeyboardInterrupt):
    """Ctrl-C was pressed once: raised by :meth:`TimeLoop.run` after a complete step (its
    callbacks included), so the state is that of a step boundary and may be checkpointed.
    A plain KeyboardInterrupt (a second Ctrl-C, or one outside the loop) may come in the
    middle of a step (docs/outputs.md)."""


#: relative tolerance with which a step is taken to land on its target time
LANDING_RTOL = 1e-12
#: relative tolerance within which two times are one (an end time typed to ten digits and an
#: output time k·every computed to sixteen): the loop lands on the first of them and takes
#: it as both, instead of a sliver step between them (a step of 3e-11 s after one of 1e-3 s
#: gives a bed pressure 10^4 times too large)
MERGE_RTOL = 1e-9


def same_time(a: float, b: float) -> bool:
    """Whether two times (s) are one within :data:`MERGE_RTOL` (relative)."""
    return abs(a - b) <= MERGE_RTOL * max(abs(a), abs(b))


class Schedule:
    """When a callback is due.  A schedule declares ``aligned`` (steps are shortened to land
    on its :attr:`next_time`) and ``interval`` (s, None: no period), answers :meth:`due`
    after a step and moves on in :meth:`advance`; :meth:`state` / :meth:`load_state` give
    its position to checkpoints (plain data), so every named callback's schedule continues
    on resume where it was."""
    aligned: bool = False
    interval: float | None = None

    @property
    def next_time(self) -> float:
        """The next time it is due at (s); only an aligned schedule needs one."""
        return float("inf")

    def due(self, t: float, landed_on: float | None) -> bool:
        """Whether the callback runs after the step that ended at ``t`` (``landed_on``: the
        aligned time the step landed on, or None)."""
        raise NotImplementedError

    def advance(self, t: float) -> None:
        """Move on past a time it was due at (nothing by default)."""

    def state(self) -> dict:
        """Its position (plain data; {} when it has none)."""
        return {}

    def load_state(self, state: dict, t: float) -> None:
        """Continue from a :meth:`state` of a run at time ``t`` (s)."""

    def check_state(self, state: dict, t: float) -> None:
        """A ValueError when ``state`` is not a position of this kind of schedule at ``t``."""


class EveryStep(Schedule):
    """Due after every step."""

    def due(self, t: float, landed_on: float | None) -> bool:
        return True


@dataclass
class TimeInterval(Schedule):
    """Due at t = k·interval, k = index, index + 1, ... (s).

    ``aligned``: steps are shortened to land on these times, and the schedule is due when a
    step landed on its next time.  Not aligned: due once t has passed the next time (then the
    index moves past t)."""
    interval: float
    aligned: bool = True
    index: int = 1

    @property
    def next_time(self) -> float:
        return self.index * self.interval

    def due(self, t: float, landed_on: float | None) -> bool:
        if self.aligned:
            return landed_on is not None and same_time(landed_on, self.next_time)
        return t >= self.next_time * (1 - LANDING_RTOL)

    def advance(self, t: float) -> None:
        """Move the index past a time it was due at."""
        if self.aligned:
            self.index += 1
            return
        while self.index * self.interval <= t * (1 + LANDING_RTOL):
            self.index += 1

    def state(self) -> dict:
        """{"index": k, "interval": s}."""
        return {"index": self.index, "interval": self.interval}

    def load_state(self, state: dict, t: float) -> None:
        """The checkpoint's index; a schedule whose interval changed (``--resume --set
        output.every=...``) continues at its first time after ``t``."""
        if state.get("interval") == self.interval and "index" in state:
            self.index = int(state["index"])
            return
        self.index = max(1, int(t / self.interval))
        while self.index * self.interval <= t * (1 + 1e-12):
            self.index += 1

    def check_state(self, state: dict, t: float) -> None:
        """A ValueError unless ``index`` is a count whose interval [(k−1)·interval,
        k·interval) holds ``t`` (to 1e-9) and ``interval`` a positive finite time."""
        k, interval = state.get("index"), state.get("interval")
        if set(state) - {"index", "interval"} or type(k) is not int or \
                not _finite_number(interval) or interval <= 0 or not 1 <= k <= 2 ** 53:
            raise ValueError(f"index {k!r}, interval {interval!r}")
        tol = 1e-9 * max(abs(t), interval)
        if not (k - 1) * interval <= t + tol or not k * interval > t - tol:
            raise ValueError(f"index {k} (next time {k * interval:.6g} s) does not follow "
                             f"t = {t:.6g} s")


@dataclass
class AtTime(Schedule):
    """Due once, at ``time`` (s): aligned, so a step lands on it (a chute's gate closing,
    inflow.duration); ``done`` once it was due."""
    time: float
    done: bool = False
    aligned = True

    @property
    def next_time(self) -> float:
        return float("inf") if self.done else self.time

    def due(self, t: float, landed_on: float | None) -> bool:
        return not self.done and (t >= self.time * (1 - LANDING_RTOL) or
                                  (landed_on is not None and same_time(landed_on, self.time)))

    def advance(self, t: float) -> None:
        self.done = True

    def state(self) -> dict:
        """{"time": s, "done": bool}."""
        return {"time": self.time, "done": self.done}

    def load_state(self, state: dict, t: float) -> None:
        """The checkpoint's position, or (another time) done once ``t`` has passed it."""
        if state.get("time") == self.time and isinstance(state.get("done"), bool):
            self.done = state["done"]
        else:
            self.done = t >= self.time * (1 - LANDING_RTOL)


def _finite_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


@dataclass
class Callback:
    """``func(model)`` run after a step when ``schedule`` is due, and also after the step
    that reaches the end time if ``at_end``."""
    func: Callable
    schedule: Schedule = field(default_factory=EveryStep)
    at_end: bool = False


class TimeLoop:
    """Runs ``model`` to ``end`` (s) with named callbacks in the order they were added.

    ``dt_min`` (s): a step shorter than this (unless the end or an output time is that close)
    stops the run; ``step_errors``: exceptions of ``model.advance`` that mean the step failed
    (e.g. a linear solve), reported as a :class:`SimulationError` naming the time and step."""

    def __init__(self, model, end: float, dt_min: float = 0.0, step_errors: tuple = ()):
        self.model = model
        self.end = end
        self.dt_min = dt_min
        self.step_errors = tuple(step_errors)
        self.callbacks: dict[str, Callback] = {}
        self.stop = InterruptFlag()

    def add_callback(self, name: str, func: Callable, schedule=None, at_end: bool = False):
        self.callbacks[name] = Callback(func, schedule or EveryStep(), at_end)

    def target(self) -> float:
        """The time the next step aims at: the end or an aligned schedule's next time."""
        times = [cb.schedule.next_time for cb in self.callbacks.values()
                 if cb.schedule.aligned]
        return min(times + [self.end])

    def aligned_dt(self, dt: float) -> float:
        """dt shortened to land on :meth:`target`, or lengthened onto it when it would stop
        short of it by less than round-off (:func:`same_time`; the next step would be a
        sliver)."""
        t = self.model.t
        target = self.target()
        gap = target - t
        if dt >= gap:
            return gap
        if same_time(t + dt, target) and not _landed(t + dt, target):
            return gap
        return dt

    @property
    def finished(self) -> bool:
        """The time is the end (within round-off: an end a sliver past the output time the
        loop landed on is that output time)."""
        t = self.model.t
        return t >= self.end * (1 - LANDING_RTOL) or same_time(t, self.end)

    def time_step(self, dt: float) -> None:
        """One step of the model, then the callbacks that are due."""
        target = self.target()
        m = self.model
        try:
            m.advance(dt)
        except self.step_errors as exc:
            raise SimulationError(f"{exc} at t = {m.t + dt:.6g} s, step {m.steps + 1}") from None
        t = m.t
        landed = target if _landed(t, target) or same_time(t, target) else None
        at_end = landed is not None and same_time(landed, self.end)
        for cb in self.callbacks.values():
            on_schedule = cb.schedule.due(t, landed)
            if on_schedule:
                cb.schedule.advance(t)
            if on_schedule or (cb.at_end and at_end):
                cb.func(self.model)

    def next_dt(self) -> float:
        """The model's stable step, aligned; a SimulationError if it is below ``dt_min``."""
        m = self.model
        target = self.target()
        dt = self.aligned_dt(m.stable_dt())
        if dt < self.dt_min and target - m.t > self.dt_min:
            raise SimulationError(f"time step {dt:.3g} s below time.dt_min = "
                                  f"{self.dt_min:.3g} s at t = {m.t:.6g} s, step {m.steps + 1}")
        return dt

    def run(self) -> None:
        """Step with :meth:`next_dt` until the end; Ctrl-C stops after a step by raising
        :class:`StopRequested` (callbacks see ``self.stop.requested`` first), a second
        Ctrl-C at once by a plain KeyboardInterrupt."""
        self.check_schedules()
        with self.stop:
            while not self.finished:
                self.time_step(self.next_dt())
                if self.stop.requested and not self.finished:
                    raise StopRequested

    def schedule_states(self) -> dict:
        """{name: the schedule's :meth:`Schedule.state`} of every callback whose schedule has a
        position (a checkpoint's ``loop``)."""
        return {name: cb.schedule.state() for name, cb in self.callbacks.items()
                if cb.schedule.state()}

    def check_schedule_states(self, states: dict, t: float) -> None:
        """A ValueError naming the callback whose state in ``states`` (of a checkpoint at
        ``t``) does not fit its schedule (:meth:`Schedule.check_state`); the state of a
        callback this loop does not have is not used."""
        if not isinstance(states, dict):
            raise ValueError("loop: not a dict of schedule states")
        for name, st in states.items():
            if not isinstance(st, dict):
                raise ValueError(f"loop: the {name} schedule's state is not a dict")
            if name in self.callbacks:
                try:
                    self.callbacks[name].schedule.check_state(st, t)
                except ValueError as exc:
                    raise ValueError(f"loop: the {name} schedule's {exc}") from None

    def load_schedule_states(self, states: dict, t: float) -> None:
        """Put every named callback's schedule where a checkpoint at ``t`` had it (a callback
        not in ``states`` keeps its own position)."""
        for name, cb in self.callbacks.items():
            if name in states:
                cb.schedule.load_state(states[name], t)

    def check_schedules(self) -> None:
        """Refuse (SimulationError) an aligned schedule more frequent than the steps allow:
        an interval below ``dt_min``, or too short to move the time at t = ``end``."""
        for name, cb in self.callbacks.items():
            interval = cb.schedule.interval
            if not cb.schedule.aligned or interval is None:
                continue
            if interval < self.dt_min or interval <= abs(self.end) * MERGE_RTOL:
                raise SimulationError(
                    f"the {name} interval {interval:.3g} s is below the smallest time step "
                    f"(time.dt_min = {self.dt_min:.3g} s) or too short for t = {self.end:.6g} "
                    "s: outputs more frequent than the steps allow")


def _landed(t: float, target: float) -> bool:
    """A step that ended at ``t`` landed on ``target`` (to :data:`LANDING_RTOL`)."""
    return t >= target * (1 - LANDING_RTOL) - 1e-15


class _LastSignal:
    """The signal (SIGINT or SIGTERM) that last stopped a time loop of this process, for the
    exit code of the command line (130 or 143)."""

    def __init__(self):
        self.signum: int | None = None

    def set(self, signum: int) -> None:
        self.signum = signum

    def get(self) -> int | None:
        return self.signum

    def clear(self) -> None:
        self.signum = None


last_signal = _LastSignal()

#: the signals a time loop stops on: Ctrl-C, and SIGTERM (what schedulers and ``kill`` send)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class InterruptFlag:
    """While active, the first SIGINT or SIGTERM only sets ``requested`` (the loop stops
    after the step with :class:`StopRequested`); a second one raises a plain
    KeyboardInterrupt at once, maybe in the middle of a step (nothing may checkpoint that
    state).  Outside the main thread it does nothing.  A SIGTERM whose handler is not the
    default (someone else handles it) is left alone."""

    def __init__(self):
        self.requested = False
        self._old: dict = {}

    def _handler(self, signum, frame):
        last_signal.set(signum)
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        log.info("%s: stopping after this step",
                 "Ctrl-C" if signum == signal.SIGINT else "SIGTERM")

    def __enter__(self):
        self.requested = False
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                if sig == signal.SIGINT or _ours(signal.getsignal(sig)):
                    self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}
        return False


def _ours(handler) -> bool:
    """A SIGTERM handler a time loop may replace: the default, or femchute's own (the
    command line's, which raises KeyboardInterrupt, or a sweep worker's), which carry the
    mark ``femchute_handler = True``.  The handler installed may be any callable of anyone's,
    so the mark is looked up with a default."""
    return handler in (signal.SIG_DFL, None) or getattr(handler, "femchute_handler", False) is True


@contextlib.contextmanager
def sigint_deferred():
    """Hold Ctrl-C (and SIGTERM) back while the block runs (the last writes of a run that is
    ending: its checkpoint, tables and summary.json are not cut short); yields a list that
    gets one item per signal held back.  Outside the main thread it does nothing."""
    pending: list = []
    if threading.current_thread() is not threading.main_thread():
        yield pending
        return
    old = {}
    for sig in STOP_SIGNALS:
        if sig == signal.SIGINT or _ours(signal.getsignal(sig)):
            old[sig] = signal.signal(sig, lambda signum, frame: pending.append(signum))
    try:
        yield pending
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
