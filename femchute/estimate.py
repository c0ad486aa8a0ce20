"""The work of a case before it runs: cells, unknowns, steps, outputs, memory and disk, and
the limits beyond which ``femchute check`` and ``femchute run`` refuse it (docs/outputs.md).

The estimate (an order of magnitude, not a promise):

* cells = nx nz; unknowns = 2 (2 nx + 1)(2 nz + 1) + (nx + 1)(nz + 1) (Taylor–Hood Q2–Q1:
  two velocity components on the Q2 nodes, the pressure on the vertices);
* Δt = min(time.dt_max, time.cfl Δx / U), Δx = length/nx (on a graded mesh the smallest
  column width), with U the inflow's mean velocity
  (chutes) or max(|initial.velocity|, √(g h)) (layers and releases, h = initial.depth, else
  geometry.height: the speed the material reaches in about its own time scale);
  steps = max(end/Δt, outputs − 1);
* outputs = ⌊end/output.every⌋ + 1, and one more when end is not a multiple of it;
* memory ≈ 100 MB + 16 kB per unknown (the sparse LU factors dominate; measured with SuperLU
  on a full layer of 2·10⁴–9·10⁴ unknowns); disk ≈ outputs × 8 bytes × (7 values per vertex
  and 2 per cell) for fields.h5.

:func:`check_work` refuses (a CaseError giving the estimate) more than :data:`LIMITS` of any
of them unless ``allow`` (``--yes``), and always an output interval below time.dt_min (the
loop would refuse it: outputs more frequent than the steps allow).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .cases import CaseError

__all__ = ["Estimate", "estimate", "check_work", "output_count", "LIMITS"]

#: what check_work refuses without --yes: more unknowns, steps, outputs than these
LIMITS = {"unknowns": 1e7, "steps": 1e8, "outputs": 1e6}


@dataclass(frozen=True)
class Estimate:
    """The estimated work of a case (see the module docstring for the formulas)."""
    cells: int
    unknowns: int
    dt: float
    steps: int
    outputs: int
    memory_bytes: float
    fields_bytes: float

    def __str__(self) -> str:
        return (f"{self.cells} cells, {self.unknowns} unknowns, ~{self.steps} steps of "
                f"dt <= {self.dt:.3g} s, {self.outputs} outputs, ~{_size(self.memory_bytes)} "
                f"memory, ~{_size(self.fields_bytes)} of fields")


def _size(b: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if b < 1000 or unit == "TB":
            return f"{b:.3g} {unit}"
        b /= 1000
    return f"{b:.3g} TB"


def _velocity_scale(case) -> float:
    if case.kind == "chute":
        return abs(case.inflow.mean_velocity)
    g, initial = case.geometry, case.initial
    depth = getattr(initial, "depth", None) or g.height
    return max(abs(initial.velocity or 0.0), math.sqrt(g.gravity * depth))


def output_count(end: float, every: float) -> int:
    """Output times of a run to ``end`` every ``every`` s: t = 0, k·every, and the end."""
    ratio = end / every
    if not math.isfinite(ratio) or ratio > 1e15:
        return 10 ** 15
    n = math.floor(ratio * (1 + 1e-12))
    return n + 1 + (0 if abs(n * every - end) <= 1e-12 * end else 1)


def estimate(case) -> Estimate:
    """The :class:`Estimate` of a case."""
    m, t = case.mesh, case.time
    unknowns = 2 * (2 * m.nx + 1) * (2 * m.nz + 1) + (m.nx + 1) * (m.nz + 1)
    u = _velocity_scale(case)
    dx = case.geometry.length / m.nx
    from .grading import mesh_lines
    xs, _ = mesh_lines(case)
    if xs is not None:                      # graded: the Courant bound of the smallest column
        dx = float(min(b - a for a, b in zip(xs[:-1], xs[1:])))
    dt = min(t.dt_max, t.cfl * dx / u) if u > 0 else t.dt_max
    outputs = output_count(t.end, case.output.every)
    steps = max(math.ceil(t.end / dt * (1 - 1e-12)), outputs - 1)
    vertices, cells = (m.nx + 1) * (m.nz + 1), m.nx * m.nz
    fields = case.output.fields * outputs * 8.0 * (7 * vertices + 2 * cells)
    return Estimate(cells=cells, unknowns=unknowns, dt=dt, steps=steps, outputs=outputs,
                    memory_bytes=100e6 + 16e3 * unknowns, fields_bytes=fields)


def check_work(case, allow: bool = False) -> Estimate:
    """The estimate of ``case``; a CaseError (one line, giving the estimate) when it exceeds
    :data:`LIMITS` (unless ``allow``) or its output interval is below time.dt_min."""
    est = estimate(case)
    every, dt_min = case.output.every, case.time.dt_min
    if every < dt_min:
        raise CaseError(f"output.every = {every!r} s is below time.dt_min = {dt_min!r} s: "
                        f"outputs more frequent than the steps allow ({est.outputs} outputs)")
    over = [f"{name} {getattr(est, name):.3g} > {limit:.3g}" for name, limit in LIMITS.items()
            if getattr(est, name) > limit]
    if over and not allow:
        raise CaseError(f"the case is too large to run by accident ({', '.join(over)}; "
                        f"estimate: {est}); --yes runs it anyway")
    return est
