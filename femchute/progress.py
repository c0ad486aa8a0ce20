"""Progress of a run on stderr: simulated time (also in units of T = sqrt(L/g)), Δt, step
count and the estimated wall time left.

T is the paper's time scale (29), :func:`femchute.scales.time_scale` (docs/theory-model.md).

The time left is the simulated time left divided by the *recent* rate (simulated seconds per
wall second over the last quarter of the elapsed wall time), not the mean rate since the start:
a chute's steps grow dearer as it fills, so the mean rate promises too early an end.  No rate
measured so far can see how much dearer they will get: on the paper's 200×40 chute the
estimate is 0.12 of the truth at a tenth of the run, 0.34 at a quarter, 0.76 at half and 0.93
at three quarters (bench/progress_eta.py).  So while the recent rate is falling (below 0.9
of the rate of the window before it) the line says ``left ≥ m:ss``: a lower bound.  On a
terminal the line is redrawn in place every ``interval`` seconds; when stderr is a file or a
pipe a full line is written each time the run passes another ``file_step`` of its simulated
time (5 %: 20 lines a run, no carriage returns) and at its end.
"""
from __future__ import annotations

import bisect
import math
import sys
import time

from .scales import case_time_scale

#: fraction of the elapsed wall time over which the recent rate is measured
RECENT = 0.25


class Progress:
    def __init__(self, case, stream=None, interval=0.5, width=24, file_step=0.05,
                 clock=time.perf_counter):
        #: the case's own time scale (s) and the name of t over it (scales.case_time_scale)
        self.T, self.t_name = case_time_scale(case)
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.interval = interval
        self.file_step = file_step
        self._next_fraction = file_step          # (files) the next fraction that gets a line
        self.width = width
        self.clock = clock
        self.start = clock()
        self._last = -math.inf
        self._shown = False
        self._samples: list = []                # (wall, simulated time), thinned
        self.slowing = False                    # the last estimate is a lower bound

    def time_left(self, now: float, t: float, t_end: float) -> float:
        """Wall seconds left at the recent rate (inf before there is a rate).  Sets
        :attr:`slowing` when the recent rate is below 0.9 of the rate over the window before
        it: the steps are growing dearer (a chute filling), so the estimate is a lower bound
        and the line says ``left ≥``."""
        samples = self._samples
        elapsed = now - self.start
        # a sample per 1/4096 of the elapsed time at most: the windows' ends are found to
        # that resolution, and a run of any length keeps a few thousand samples
        if not samples or now - samples[-1][0] >= elapsed / 4096:
            samples.append((now, t))
        w0, t0 = self._at(now - RECENT * elapsed)
        if now <= w0 or t <= t0:
            self.slowing = False
            return math.inf
        recent = (t - t0) / (now - w0)
        wp, tp = self._at(now - 2 * RECENT * elapsed)
        self.slowing = w0 > wp and t0 > tp and recent < 0.9 * (t0 - tp) / (w0 - wp)
        self._forget_before(now - 2 * RECENT * elapsed)
        return (t_end - t) / recent

    def _last_index(self, wall: float) -> int:
        """Index of the last sample at or before ``wall`` (−1 if none)."""
        return bisect.bisect_right(self._samples, (wall, math.inf)) - 1

    def _forget_before(self, wall: float) -> None:
        """Drop the samples no window will reach again (the windows' start, now − 2·RECENT
        × elapsed, only moves forward), a thousand at a time, so a long run keeps few."""
        k = self._last_index(wall)
        if k > 1000:
            del self._samples[:k]

    def _at(self, wall: float) -> tuple[float, float]:
        """The last recorded (wall, t) at or before ``wall`` (the first if none)."""
        return self._samples[max(self._last_index(wall), 0)]

    def _due(self, now, frac, done) -> bool:
        """Whether this update writes: every ``interval`` s on a terminal; in a file when
        the run has passed the next multiple of ``file_step`` (or ended)."""
        if self.tty:
            return done or now - self._last >= self.interval
        if not done and frac < self._next_fraction * (1 - 1e-12):
            return False
        while self._next_fraction <= frac * (1 + 1e-12):
            self._next_fraction += self.file_step
        return True

    def update(self, t, t_end, dt, steps):
        now = self.clock()
        frac = min(t / t_end, 1.0) if t_end > 0 else 1.0
        left = self.time_left(now, t, t_end)       # every update feeds the recent rate
        if not self._due(now, frac, t >= t_end):
            return
        self._last = now
        bar = "#" * int(frac * self.width) + "." * (self.width - int(frac * self.width))
        eta = "--:--" if not math.isfinite(left) else f"{int(left // 60)}:{int(left % 60):02d}"
        eta = f"≥ {eta}" if self.slowing and math.isfinite(left) else eta
        line = (f"[{bar}] t = {t:.4f}/{t_end:.4f} s ({self.t_name} = {t / self.T:.2f})  "
                f"dt = {dt:.2e} s  step {steps}  left {eta}")
        self.stream.write(f"\r{line} " if self.tty else f"{line}\n")
        self.stream.flush()
        self._shown = self.tty

    def close(self):
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = False
