"""The work of a case before it runs: cells, unknowns, steps, outputs, memory and disk, and
the limits beyond which ``femchute check`` and ``femchute run`` refuse it (docs/outputs.md).

The estimate (an order of magnitude, not a promise):

* cells = nx nz; unknowns = 2 (2 nx + 1)(2 nz + 1) + (nx + 1)(nz + 1) (Taylor–Hood Q2–Q1:
  two velocity components on the Q2 nodes, the pressure on the vertices);
* Δt = min(time.dt_max, time.cfl Δx / U), Δx = length/nx (on a graded mesh with
  ``time.marker_substeps = false`` the smallest column width), with U the inflow's mean velocity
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

import functools
import math
from dataclasses import dataclass

from .cases import CaseError

__all__ = ["Estimate", "estimate", "check_work", "output_count", "LIMITS"]

#: what check_work refuses without --yes: more unknowns, steps, outputs than these
LIMITS = {"unknowns": 1e7, "steps": 1e8, "outputs": 1e6, "solves": 1e8, "station_rows": 1e8}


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
    solves: int = 0
    station_rows: int = 0

    def __str__(self) -> str:
        return (f"{_count(self.cells)} cells, {_count(self.unknowns)} unknowns, "
                f"~{_count(self.steps)} steps of dt <= {self.dt:.3g} s, "
                f"{_count(self.outputs)} outputs, ~{_size(self.memory_bytes)} "
                f"memory, ~{_size(self.fields_bytes)} of fields")


def _count(n: int) -> str:
    """A count as an integer, or in %.3g beyond 10^9 (no 300-digit numbers)."""
    return str(n) if n < 10 ** 9 else f"{float(n):.3g}"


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
    depth = initial.depth or g.height
    return max(abs(initial.velocity or 0.0), math.sqrt(g.gravity * depth))


#: the largest count (steps, outputs) the estimate gives: anything beyond is "too many"
COUNT_CAP = 10 ** 15


def output_count(end: float, every: float) -> int:
    """Output times of a run to ``end`` every ``every`` s: t = 0, k·every, and the end (one
    with the last k·every when the two are one time, femchute.loop.same_time)."""
    from .loop import MERGE_RTOL
    ratio = end / every if every > 0 else math.inf
    if not math.isfinite(ratio) or ratio > COUNT_CAP:
        return COUNT_CAP
    n = math.floor(ratio * (1 + MERGE_RTOL))
    return n + 1 + (0 if abs(n * every - end) <= MERGE_RTOL * end else 1)


def estimate(case) -> Estimate:
    """The :class:`Estimate` of a case."""
    m, t = case.mesh, case.time
    unknowns = _unknowns(case.discretisation.scheme, m.nx, m.nz)
    u = _velocity_scale(case)
    dx = case.geometry.length / m.nx
    from .grading import mesh_lines
    xs, _ = mesh_lines(case)
    if xs is not None and not t.marker_substeps:    # the bound of the smallest column
        dx = float(min(b - a for a, b in zip(xs[:-1], xs[1:])))
    dt = min(t.dt_max, t.cfl * dx / u) if u > 0 else t.dt_max
    outputs = output_count(t.end, case.output.every)
    ratio = t.end / dt if dt > 0 else math.inf
    steps = max(math.ceil(ratio * (1 - 1e-12)) if ratio < COUNT_CAP else COUNT_CAP,
                outputs - 1)
    vertices, cells = (m.nx + 1) * (m.nz + 1), m.nx * m.nz
    fields = case.output.fields * outputs * 8.0 * (7 * vertices + 2 * cells)
    solves = min(steps * max(1, int(t.picard_iterations or 1)), COUNT_CAP)
    out = case.output
    station_rows = min(outputs * len(out.stations or (0, 0, 0)) *
                       int(out.points_per_depth), COUNT_CAP)
    return Estimate(cells=cells, unknowns=unknowns, dt=dt, steps=steps, outputs=outputs,
                    memory_bytes=100e6 + 16e3 * unknowns, fields_bytes=fields,
                    solves=solves, station_rows=station_rows)


def _unknowns(scheme: str, nx: int, nz: int) -> int:
    """Unknowns of the element pair ``scheme`` on nx × nz cells: its own count, from the
    pair's counts on four tiny meshes (bilinear in nx, nz); Taylor–Hood Q2–Q1's formula for
    a pair that cannot be built so."""
    coef = _dof_coefficients(scheme)
    if coef is None:
        return 2 * (2 * nx + 1) * (2 * nz + 1) + (nx + 1) * (nz + 1)
    a, b, c, d = coef
    return int(round(a + b * nx + c * nz + d * nx * nz))


@functools.lru_cache(maxsize=None)
def _dof_coefficients(scheme: str):
    try:
        from .discretisation import get_scheme
        cls = get_scheme(scheme)
        n = {(i, j): cls(1.0, 1.0, i, j).n_dofs for i in (2, 3) for j in (2, 3)}
    except Exception:                      # noqa: BLE001 - an unknown or unusual pair
        return None
    d = n[3, 3] - n[3, 2] - n[2, 3] + n[2, 2]
    b = n[3, 2] - n[2, 2] - 2 * d
    c = n[2, 3] - n[2, 2] - 2 * d
    a = n[2, 2] - 2 * b - 2 * c - 4 * d
    return a, b, c, d


def check_work(case, allow: bool = False) -> Estimate:
    """The estimate of ``case``; a CaseError (one line, giving the estimate) when it exceeds
    :data:`LIMITS` (unless ``allow``) or its output interval is below time.dt_min."""
    est = estimate(case)
    every, dt_min = case.output.every, case.time.dt_min
    if every < dt_min:
        raise CaseError(f"output.every = {every:.3g} s is below time.dt_min = {dt_min:.3g} s: "
                        f"outputs more frequent than the steps allow "
                        f"({_count(est.outputs)} outputs)")
    over = [f"{name} {float(getattr(est, name)):.3g} > {limit:.3g}"
            for name, limit in LIMITS.items()
            if getattr(est, name) > limit]
    if over and not allow:
        raise CaseError(f"the case is too large to run by accident ({', '.join(over)}; "
                        f"estimate: {est}); --yes runs it anyway")
    return est
