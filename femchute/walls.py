"""Walls across the flow: blocks of grid cells standing on the bed, and the force on them.

A wall (case section ``[walls]``, docs/theory-walls.md) occupies whole grid columns
i0 ≤ i < i1 (its upstream face x = x_up on the grid line x_{i0}, its downstream face
x = x_down on x_{i1}) and the rows 0 ≤ j < j_top below its top z_top = z_{j_top}; it is
bed-normal in the slope-aligned frame.  Its cells are *blocked*: never in the fluid region,
never holding a marker (a marker that a step carries inside is put back out through the face
it came in by), and every velocity dof of a blocked cell is Dirichlet zero, except, on a
free-slip wall, the component tangential to the face of a node on a face between a blocked
cell and another cell.  Material above a wall (in its columns) is not modelled: a marker
there stops the run (:meth:`WallSet.overtopped`).

The force per metre width on a wall is the reaction of the Dirichlet dofs of its two vertical
faces: with K x = f the step's assembled system and x its solution, the residual
r_i = (K x − f)_i of a Dirichlet velocity dof i is ∫_Γ (σ n)·φ_i ds, the traction the wall
exerts on the material weighted by the test function φ_i (n the material's outward normal;
docs/theory-walls.md, "The force on a wall").  The shape functions of a face's nodes sum to
one on the face, so the force of the material on the wall is

    F_x = −ρ Σ_{u-dofs of the faces} r_i,     F_z = −ρ Σ_{w-dofs of the faces, z > 0} r_i

in N/m (r kinematic, m³/s² per metre width, ρ = ``material.density``): F_x > 0 pushes the
wall down-slope, F_z > 0 pushes it away from the bed.  For a hydrostatic pressure it is exact
(the Q1 pressure holds it, and the reaction is the weak form's own boundary flux).

This module is numpy only; it sees the discretisation through ``velocity_dof_locations``,
the step system through ``matrix`` and ``rhs``, and the markers through their positions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Wall", "WallSet", "resolve_walls", "make_walls", "FACE_OFFSET"]

#: Relative distance outside a face at which a marker carried into a wall is put back
#: (x = x_up (1 − ε), x_down (1 + ε), z = z_top (1 + ε)); small against any cell, large
#: against the round-off of O(1 m) values, as the side walls' (femchute.surface).
FACE_OFFSET = 1e-12

#: A face lies on a grid line when it is within this fraction of a cell of it.
LINE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Wall:
    """One wall's resolved geometry: ``number`` (1, 2, ... in down-slope order), the faces
    ``x_up`` < ``x_down`` (m) on the grid lines of columns ``i0`` and ``i1`` (the wall's
    columns are i0 ≤ i < i1), the top ``z_top`` (m) on the grid line of row ``j_top`` (its
    rows are 0 ≤ j < j_top), and ``condition`` ('no-slip' or 'free-slip')."""
    number: int
    x_up: float
    x_down: float
    z_top: float
    i0: int
    i1: int
    j_top: int
    condition: str

    @property
    def thickness(self) -> float:
        """x_down − x_up (m)."""
        return self.x_down - self.x_up

    @property
    def name(self) -> str:
        """``wall1``, ``wall2``, ...: the prefix of its timeseries.csv columns."""
        return f"wall{self.number}"

    def geometry(self) -> dict:
        """The resolved geometry as plain data (summary.json, run.log)."""
        return {"position_m": self.x_up, "downstream_face_m": self.x_down,
                "thickness_m": self.thickness, "height_m": self.z_top,
                "columns": [self.i0, self.i1], "rows": self.j_top,
                "condition": self.condition}


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _on_line(value: float, lines: np.ndarray) -> tuple[int, bool]:
    """(k, on): the grid line x_k nearest to ``value`` and whether ``value`` is on it (within
    :data:`LINE_TOLERANCE` of the smaller adjacent cell)."""
    k = int(np.argmin(np.abs(lines - value)))
    widths = np.diff(lines)
    cell = min(widths[max(k - 1, 0)], widths[min(k, len(widths) - 1)])
    return k, abs(lines[k] - value) <= LINE_TOLERANCE * cell


def _nearest_pair(value: float, lines: np.ndarray) -> str:
    """'a and b': the grid lines on either side of ``value``."""
    k = int(np.clip(np.searchsorted(lines, value), 1, len(lines) - 1))
    return f"{_fmt(lines[k - 1])} and {_fmt(lines[k])}"


def resolve_walls(section, x_lines, z_lines) -> list[Wall]:
    """The walls of a case's ``[walls]`` section on the grid lines ``x_lines`` (nx + 1,) and
    ``z_lines`` (nz + 1,) (m); a one-line :class:`femchute.cases.CaseError` naming the key when
    a face is not on a grid line (the nearest lines are named: faces are not moved, so the
    wall is where the case file says on every mesh that has the line), a wall lies outside
    (0, L), covers the first column (the chute's inlet strip; x = 0), leaves no column after
    it, stands higher than the domain, or two walls overlap or touch."""
    from .cases import CaseError, _toml_value
    xs, zs = np.asarray(x_lines, dtype=float), np.asarray(z_lines, dtype=float)
    L, H = float(xs[-1]), float(zs[-1])
    pos, hts, thk = list(section.positions), list(section.heights), section.thicknesses
    if len(pos) != len(hts):
        raise CaseError(f"walls.positions = {_toml_value(pos)} and walls.heights = "
                        f"{_toml_value(hts)}: must have the same length (one height per wall)")
    if thk is not None and len(thk) != len(pos):
        raise CaseError(f"walls.thicknesses = {_toml_value(list(thk))}: must have one entry per "
                        f"wall (walls.positions has {len(pos)})")
    walls = []
    for n, (x_up, h) in enumerate(zip(pos, hts)):
        where = f"walls.positions = {_toml_value(pos)}"
        if not 0.0 < x_up < L:
            raise CaseError(f"{where}: {_fmt(x_up)} must lie inside (0, geometry.length = "
                            f"{_fmt(L)})")
        i0, on = _on_line(x_up, xs)
        if not on:
            raise CaseError(f"{where}: {_fmt(x_up)} is not on a grid line of x (nearest "
                            f"{_nearest_pair(x_up, xs)}); a wall's faces lie on grid lines")
        if i0 < 1:
            raise CaseError(f"{where}: {_fmt(x_up)} would cover the first column of cells "
                            f"(x < {_fmt(xs[1])}: the inlet strip, the end wall)")
        if thk is None:
            i1, what = i0 + 1, where
        else:
            what = f"walls.thicknesses = {_toml_value(list(thk))}"
            x_down = x_up + thk[n]
            i1, on = _on_line(x_down, xs)
            if not on or i1 <= i0:
                raise CaseError(f"{what}: wall {n + 1}'s downstream face x = {_fmt(x_down)} is "
                                f"not on a grid line of x (nearest {_nearest_pair(x_down, xs)})")
        if i1 > len(xs) - 2:
            raise CaseError(f"{what}: wall {n + 1} ends at x = {_fmt(xs[min(i1, len(xs) - 1)])}"
                            f"; it must end before geometry.length = {_fmt(L)} with at least "
                            "one column after it")
        hw = f"walls.heights = {_toml_value(hts)}"
        if h > H * (1 + LINE_TOLERANCE):
            raise CaseError(f"{hw}: {_fmt(h)} must be <= geometry.height = {_fmt(H)}")
        j_top, on = _on_line(h, zs)
        if not on:
            raise CaseError(f"{hw}: {_fmt(h)} is not on a grid line of z (nearest "
                            f"{_nearest_pair(h, zs)}); a wall's top lies on a grid line")
        if j_top < 1:
            raise CaseError(f"{hw}: {_fmt(h)} is below the first grid line z = {_fmt(zs[1])}")
        walls.append(Wall(n + 1, float(xs[i0]), float(xs[i1]), float(zs[j_top]), i0, i1,
                          j_top, section.condition))
    for a, b in zip(walls, walls[1:]):
        if b.i0 <= a.i1:
            raise CaseError(f"walls.positions = {_toml_value(pos)}: the walls must be in "
                            f"increasing order of x with at least one column between them "
                            f"(wall {b.number} starts at x = {_fmt(b.x_up)}, wall {a.number} "
                            f"ends at x = {_fmt(a.x_down)})")
    return walls


class WallSet:
    """The walls of a case on the overlay grid ``grid``: blocked cells, their Dirichlet
    dofs, the markers kept out of them, and the force on each wall (N/m, ``density`` ρ in
    kg/m³).  ``end_wall``: also report the normal force on the wall at x = L (a release with
    ``geometry.sides = 'walls'``, whose u-dofs there are Dirichlet)."""

    def __init__(self, walls: list[Wall], grid, density: float, end_wall: bool = False):
        self.walls = list(walls)
        self.grid = grid
        self.density = float(density)
        self.end_wall = bool(end_wall)
        nx, nz = grid.nx, grid.nz
        #: (nx,) columns that hold a wall (material above a wall is not modelled)
        self.solid_columns = np.zeros(nx, dtype=bool)
        #: (nx, nz) the blocked cells
        self.blocked = np.zeros((nx, nz), dtype=bool)
        for w in self.walls:
            self.solid_columns[w.i0:w.i1] = True
            self.blocked[w.i0:w.i1, :w.j_top] = True
        self._rows = None                  # (rows, labels): the force dofs (:meth:`bind`)
        n = len(self.walls) + self.end_wall
        #: (n, 2) the last step's force (normal, tangential) on each wall (N/m); nan before
        self.force = np.full((n, 2), np.nan)
        #: (n,) the largest |normal force| so far, signed (N/m), and its time (s)
        self.peak = np.full(n, np.nan)
        self.peak_time = np.full(n, np.nan)
        #: (len(walls),) markers put back out of each wall so far (:meth:`push_out`)
        self.put_back = np.zeros(len(self.walls), dtype=np.int64)

    def __len__(self) -> int:
        return len(self.walls)

    # -------------------------------------------------------------- dofs
    def _node_sets(self, disc):
        """Per wall the node coordinates' masks: in the closed wall box, on the upstream or
        downstream face, on the top face."""
        loc = disc.velocity_dof_locations()
        X, Z = loc[0], loc[1]
        tx = LINE_TOLERANCE * self.grid.dx
        tz = LINE_TOLERANCE * self.grid.dz
        H = self.grid.height
        for w in self.walls:
            box = (X >= w.x_up - tx) & (X <= w.x_down + tx) & (Z <= w.z_top + tz)
            vertical = box & ((np.abs(X - w.x_up) <= tx) | (np.abs(X - w.x_down) <= tx))
            top = box & (np.abs(Z - w.z_top) <= tz) & (w.z_top < H - tz)
            yield w, box, vertical, top, Z <= tz

    def dirichlet_dofs(self, disc) -> np.ndarray:
        """The velocity dofs held at zero (sorted): every dof of a node in a wall's closed
        box; on a free-slip wall not the w of a node on a vertical face (below the top
        corner, above the bed, whose w the bed law holds) nor the u of a node inside the
        top face."""
        dofs = []
        comp = np.arange(disc.n_velocity) % 2
        for w, box, vertical, top, bed in self._node_sets(disc):
            fixed = box.copy()
            if w.condition == "free-slip":
                corner = vertical & top
                fixed &= ~((vertical & ~corner & ~bed & (comp == 1))
                           | (top & ~vertical & (comp == 0)))
            dofs.append(np.flatnonzero(fixed))
        return np.unique(np.concatenate(dofs)) if dofs else np.zeros(0, dtype=np.int64)

    def bind(self, disc) -> None:
        """Choose the rows whose reactions make each wall's force: the u-dofs of its vertical
        faces (bed node and top corner included) and their w-dofs above the bed; and, with
        ``end_wall``, the u-dofs at x = L."""
        rows, labels = [], []
        comp = np.arange(disc.n_velocity) % 2
        for k, (w, box, vertical, top, bed) in enumerate(self._node_sets(disc)):
            u = np.flatnonzero(vertical & (comp == 0))
            ww = np.flatnonzero(vertical & ~bed & (comp == 1))
            rows += [u, ww]
            labels += [np.full(len(u), 2 * k), np.full(len(ww), 2 * k + 1)]
        if self.end_wall:
            X = disc.velocity_dof_locations()[0]
            u = np.flatnonzero((np.abs(X - self.grid.length) <= LINE_TOLERANCE * self.grid.dx)
                               & (comp == 0))
            rows.append(u)
            labels.append(np.full(len(u), 2 * len(self.walls)))
        self._rows = (np.concatenate([np.zeros(0, dtype=np.int64)] + rows).astype(np.int64),
                      np.concatenate([np.zeros(0, dtype=np.int64)] + labels).astype(np.int64))

    # ------------------------------------------------------------ markers
    def remove_seeded(self, markers) -> int:
        """Remove the markers in the walls' columns (material seeded there at t = 0; the case
        checks refuse material above a wall's top); returns how many."""
        if not len(self.walls) or not markers.n:
            return 0
        i, _ = self.grid.locate(markers.positions)
        return markers.remove(self.solid_columns[i])

    def push_out(self, before: np.ndarray, after: np.ndarray) -> int:
        """Put the markers that the step carried from ``before`` into a wall (``after``,
        changed in place) back just outside the face they crossed: the upstream face when
        they were upstream of it, the downstream face when downstream, else the top (then
        :meth:`overtopped` stops the run).  A projection, as at the bed and the side walls:
        the velocity's normal component vanishes on the faces, so only the O(Δt³) error of
        the integration crosses one.  Returns how many were moved."""
        moved = 0
        for k, w in enumerate(self.walls):
            inside = ((after[:, 0] > w.x_up) & (after[:, 0] < w.x_down)
                      & (after[:, 1] < w.z_top))
            if not inside.any():
                continue
            up = inside & (before[:, 0] <= w.x_up)
            down = inside & ~up & (before[:, 0] >= w.x_down)
            over = inside & ~up & ~down
            after[up, 0] = w.x_up * (1 - FACE_OFFSET)
            after[down, 0] = w.x_down * (1 + FACE_OFFSET)
            after[over, 1] = w.z_top * (1 + FACE_OFFSET)
            moved += int(inside.sum())
            self.put_back[k] += int(inside.sum())
        return moved

    def overtopped(self, positions: np.ndarray, t: float) -> str | None:
        """The message that stops a run whose material stands in a wall's columns (above
        its top, since none is inside), or None."""
        if not len(self.walls) or not len(positions):
            return None
        i, _ = self.grid.locate(positions)
        hit = self.solid_columns[i]
        if not hit.any():
            return None
        col = int(i[hit][0])
        w = next(w for w in self.walls if w.i0 <= col < w.i1)
        return (f"material overtopped wall {w.number} (x = {_fmt(w.x_up)}..{_fmt(w.x_down)} m, "
                f"height {_fmt(w.z_top)} m) at t = {t:.6g} s: flow over a wall is not "
                "modelled; raise walls.heights")

    # -------------------------------------------------------------- force
    def measure(self, system, x: np.ndarray, t: float) -> None:
        """The force on each wall (N/m) from the reactions r = K x − f of the step system
        ``system`` (``matrix``, ``rhs``) at its solution ``x``, at time ``t`` (s)."""
        if self._rows is None:
            raise RuntimeError("WallSet.measure before bind(disc)")
        rows, labels = self._rows
        r = system.matrix[rows] @ x - system.rhs[rows]
        sums = np.bincount(labels, weights=r, minlength=2 * len(self.force))
        force = -self.density * sums.reshape(-1, 2)
        self.force = force
        for k, fn in enumerate(force[:, 0]):
            if math.isfinite(fn) and not abs(fn) <= abs(self.peak[k]):
                self.peak[k], self.peak_time[k] = fn, t

    # ------------------------------------------------------------ outputs
    def _names(self) -> list[str]:
        return [w.name for w in self.walls] + (["end_wall"] if self.end_wall else [])

    @property
    def series_columns(self) -> tuple[str, ...]:
        """``wallK_force_normal_N_per_m``, ``wallK_force_tangential_N_per_m`` per wall, and
        ``end_wall_force_normal_N_per_m`` with ``end_wall``."""
        cols = []
        for w in self.walls:
            cols += [f"{w.name}_force_normal_N_per_m", f"{w.name}_force_tangential_N_per_m"]
        if self.end_wall:
            cols.append("end_wall_force_normal_N_per_m")
        return tuple(cols)

    def series_values(self) -> dict:
        """The last step's forces (N/m; nan before the first step)."""
        out = {}
        for k, w in enumerate(self.walls):
            out[f"{w.name}_force_normal_N_per_m"] = float(self.force[k, 0])
            out[f"{w.name}_force_tangential_N_per_m"] = float(self.force[k, 1])
        if self.end_wall:
            out["end_wall_force_normal_N_per_m"] = float(self.force[-1, 0])
        return out

    def summary(self) -> list[dict]:
        """summary.json's ``walls``: per wall its geometry, the last force and the peak
        normal force with its time (N/m, s; null before the first step)."""
        def num(v):
            return float(v) if math.isfinite(v) else None
        out = []
        entries = [(w.name, w.geometry()) for w in self.walls]
        if self.end_wall:
            entries.append(("end_wall", {"position_m": self.grid.length}))
        for k, (name, geom) in enumerate(entries):
            item = dict(name=name, **geom)
            item["force_normal_N_per_m"] = num(self.force[k, 0])
            if name != "end_wall":
                item["force_tangential_N_per_m"] = num(self.force[k, 1])
            item["peak_force_normal_N_per_m"] = num(self.peak[k])
            item["peak_time_s"] = num(self.peak_time[k])
            if name != "end_wall":
                item["markers_put_back"] = int(self.put_back[k])
            out.append(item)
        return out

    def describe(self) -> list[str]:
        """run.log lines: each wall's resolved geometry."""
        lines = [f"wall {w.number} ({w.condition}): faces x = {_fmt(w.x_up)} and "
                 f"{_fmt(w.x_down)} m (columns {w.i0}..{w.i1 - 1}), height {_fmt(w.z_top)} m "
                 f"(rows 0..{w.j_top - 1})" for w in self.walls]
        if self.end_wall:
            lines.append(f"end wall at x = {_fmt(self.grid.length)} m: normal force reported")
        return lines

    def state(self) -> dict:
        """The forces and peaks (for a checkpoint)."""
        return {"force": self.force.copy(), "peak": self.peak.copy(),
                "peak_time": self.peak_time.copy(), "put_back": self.put_back.copy()}

    def load_state(self, state: dict) -> None:
        self.force = np.array(state["force"], dtype=float).reshape(self.force.shape)
        self.peak = np.array(state["peak"], dtype=float).reshape(self.peak.shape)
        self.peak_time = np.array(state["peak_time"], dtype=float).reshape(self.peak.shape)
        self.put_back = np.array(state["put_back"], dtype=np.int64).reshape(self.put_back.shape)


def make_walls(case, grid) -> WallSet | None:
    """The :class:`WallSet` of a case with a ``[walls]`` section on ``grid`` (None without
    one)."""
    if case.walls is None:
        return None
    walls = resolve_walls(case.walls, grid.x_lines, grid.z_lines)
    end = case.kind == "release" and (case.geometry.sides or "walls") == "walls"
    return WallSet(walls, grid, case.material.density, end_wall=end)
