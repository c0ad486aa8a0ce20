"""Marker-and-cell free surface: overlay grid, marker particles, advection and inflow injection.

Marker particles carry the material (docs/theory-surface.md).  A cell of the overlay grid
holding at least one marker is *fluid*; the flow solver works on fluid cells only.  This module
is numpy only and element-agnostic: it sees the velocity only through a callable
``velocity_at(points) -> (m, 2)``.

Coordinates (SI): x down-slope in [0, length], z normal to the bed in [0, height].  The overlay
grid is the FE quad grid, ``nx x nz`` uniform cells, cell index ``e = i*nz + j`` (i column along
x, j row along z, z fastest: scikit-fem ``MeshQuad.init_tensor`` ordering, docs/theory-fem.md).

Each marker stands for the same material area ``area`` (m^2 per unit width); seeded ``k x k`` per
cell, ``area = dx dz / k^2``.  Material volume (per unit width) in the domain is ``n * area``.

Typical step (docs/theory-surface.md, "One chute step")::

    markers.advect(velocity_at, dt, grid=grid)
    out = markers.remove_outflow(grid); up = markers.remove_escaped(grid)
    markers.add(injector.inject(dt))          # positions at the end of the step
    fluid = markers.fluid_cells(grid)

:meth:`MarkerSet.state` and :meth:`Injector.state` are what a checkpoint needs of them: a set
or an injector built anew from the same case continues identically after ``load_state``.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .grading import LineIndex

__all__ = ["OverlayGrid", "MarkerSet", "Injector", "kappa_for_mean", "inflow_profile",
           "BED_OFFSET"]

#: Distance (m) above the bed / right of the inlet plane at which markers that crossed z = 0 or
#: x = 0 are put back.  Small against any grid spacing, large against round-off of O(1 m) values.
BED_OFFSET = 1e-12

VelocityField = Callable[[np.ndarray], np.ndarray]


class OverlayGrid:
    """``nx x nz`` cell grid on [0, length] x [0, height]: uniform, ``dx = length/nx``,
    ``dz = height/nz``, or tensor-product graded with the grid lines ``xs`` (nx + 1,) and
    ``zs`` (nz + 1,) (docs/theory-fem.md, "Graded meshes"; ``dx``, ``dz`` are then the smallest
    column width and row height, ``widths`` and ``heights`` all of them).

    Cell ``(i, j)`` is ``[x_i, x_{i+1}) x [z_j, z_{j+1})`` (uniform: ``[i dx, (i+1) dx) x
    [j dz, (j+1) dz)``); its index is ``e = i*nz + j``.
    """

    def __init__(self, length: float, height: float, nx: int, nz: int, xs=None, zs=None):
        if not (length > 0 and height > 0):
            raise ValueError(f"length and height must be > 0, got {length!r}, {height!r}")
        if int(nx) != nx or int(nz) != nz or nx < 1 or nz < 1:
            raise ValueError(f"nx and nz must be positive integers, got {nx!r}, {nz!r}")
        self.length = float(length)
        self.height = float(height)
        self.nx = int(nx)
        self.nz = int(nz)
        self.ncells = self.nx * self.nz
        self.graded = xs is not None or zs is not None
        self.x_lines = (np.linspace(0.0, self.length, self.nx + 1) if xs is None
                        else np.asarray(xs, dtype=float))
        self.z_lines = (np.linspace(0.0, self.height, self.nz + 1) if zs is None
                        else np.asarray(zs, dtype=float))
        if len(self.x_lines) != self.nx + 1 or len(self.z_lines) != self.nz + 1:
            raise ValueError("xs and zs must hold nx + 1 and nz + 1 grid lines")
        #: column widths and row heights (m)
        self.widths, self.heights = np.diff(self.x_lines), np.diff(self.z_lines)
        if self.graded:
            self.dx, self.dz = float(self.widths.min()), float(self.heights.min())
            self._x_index, self._z_index = LineIndex(self.x_lines), LineIndex(self.z_lines)
        else:
            self.dx = self.length / self.nx
            self.dz = self.height / self.nz

    def marker_spacing(self, k: int) -> tuple[float, float]:
        """(s_x, s_z) (m) of the lattice of ``k x k`` markers per cell: dx/k, dz/k; on a graded
        grid the spacing that tiles [0, L] x [0, H] with at least k per smallest width and
        height (so every cell holds k x k or more, all markers of one area)."""
        if not self.graded:
            return self.dx / k, self.dz / k
        mx = math.ceil(k * self.length / self.dx * (1 - 1e-12))
        mz = math.ceil(k * self.height / self.dz * (1 - 1e-12))
        return self.length / mx, self.height / mz

    def cell_areas(self) -> np.ndarray:
        """(nx, nz) cell areas (m^2)."""
        return np.outer(self.widths, self.heights)

    def __repr__(self):
        return (f"OverlayGrid(length={self.length!r}, height={self.height!r}, "
                f"nx={self.nx}, nz={self.nz})")

    def locate(self, points) -> tuple[np.ndarray, np.ndarray]:
        """Column and row ``(i, j)`` of each point (m, 2): ``i = floor(x/dx)``, ``j = floor(z/dz)``.

        Clipped into [0, nx-1] x [0, nz-1]: points on the far boundaries x = length, z = height
        (and points outside the domain) belong to the nearest boundary cell.  A point on an
        interior cell edge goes to whichever side the floating-point division puts it.  O(m).
        """
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.graded:             # a table lookup per axis (grading.LineIndex), clipped
            i = self._x_index.cells(p[:, 0])
            j = self._z_index.cells(p[:, 1])
            i[np.isnan(p[:, 0])] = 0
            j[np.isnan(p[:, 1])] = 0
        else:
            i = np.floor(p[:, 0] / self.dx)
            j = np.floor(p[:, 1] / self.dz)
        # clip in float first so that huge or non-finite values cannot overflow the int cast
        i = np.clip(np.nan_to_num(i, nan=0.0), 0, self.nx - 1).astype(np.intp)
        j = np.clip(np.nan_to_num(j, nan=0.0), 0, self.nz - 1).astype(np.intp)
        return i, j

    def cell_index(self, points) -> np.ndarray:
        """Cell index ``e = i*nz + j`` of each point (see :meth:`locate`)."""
        i, j = self.locate(points)
        return i * self.nz + j

    def column_centres(self) -> np.ndarray:
        """x of the column centres, ``(i + 1/2) dx`` (m), shape (nx,)."""
        if self.graded:
            return 0.5 * (self.x_lines[:-1] + self.x_lines[1:])
        return (np.arange(self.nx) + 0.5) * self.dx

    def row_centres(self) -> np.ndarray:
        """z of the row centres, ``(j + 1/2) dz`` (m), shape (nz,)."""
        if self.graded:
            return 0.5 * (self.z_lines[:-1] + self.z_lines[1:])
        return (np.arange(self.nz) + 0.5) * self.dz


class MarkerSet:
    """Marker particles: ``positions`` (n, 2) in m, each standing for ``area`` m^2 of material.

    ``spacing = (sx, sz)`` is the marker lattice spacing (m) when the markers were seeded or
    injected on a lattice (``sx sz = area``); it is used by :meth:`column_top` only.
    """

    def __init__(self, positions, area: float, spacing: tuple[float, float] | None = None):
        p = np.array(positions, dtype=float).reshape(-1, 2)
        if not area > 0:
            raise ValueError(f"marker area must be > 0, got {area!r}")
        self.positions = np.ascontiguousarray(p)
        self.area = float(area)
        self.spacing = None if spacing is None else (float(spacing[0]), float(spacing[1]))

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def seed(cls, grid: OverlayGrid, k: int, region: Callable | None = None) -> "MarkerSet":
        """``k x k`` markers per cell at the sub-cell centres, kept where ``region(x, z)`` is true.

        Marker (a, b) of cell (i, j) sits at ``x = (i + (a + 1/2)/k) dx``,
        ``z = (j + (b + 1/2)/k) dz``; ``area = dx dz / k^2``.  ``region`` is vectorised:
        arrays x, z -> bool array (None: all).
        """
        k = _positive_int(k, "k")
        if grid.graded:             # the uniform lattice of grid.marker_spacing
            sx, sz = grid.marker_spacing(k)
            xs = (np.arange(round(grid.length / sx)) + 0.5) * sx
            zs = (np.arange(round(grid.height / sz)) + 0.5) * sz
            X, Z = np.meshgrid(xs, zs, indexing="ij")
            x, z = X.ravel(), Z.ravel()
            if region is not None:
                keep = np.broadcast_to(np.asarray(region(x, z), dtype=bool), x.shape)
                x, z = x[keep], z[keep]
            return cls(np.column_stack([x, z]), sx * sz, spacing=(sx, sz))
        xs = (np.arange(grid.nx * k) + 0.5) * (grid.dx / k)
        zs = (np.arange(grid.nz * k) + 0.5) * (grid.dz / k)
        X, Z = np.meshgrid(xs, zs, indexing="ij")
        x, z = X.ravel(), Z.ravel()
        if region is not None:
            keep = np.asarray(region(x, z), dtype=bool)
            keep = np.broadcast_to(keep, x.shape)
            x, z = x[keep], z[keep]
        return cls(np.column_stack([x, z]), grid.dx * grid.dz / k**2,
                   spacing=(grid.dx / k, grid.dz / k))

    @classmethod
    def empty(cls, grid: OverlayGrid, k: int) -> "MarkerSet":
        """No markers, with the area and spacing of a ``k x k`` per cell lattice."""
        k = _positive_int(k, "k")
        if grid.graded:
            sx, sz = grid.marker_spacing(k)
            return cls(np.empty((0, 2)), sx * sz, spacing=(sx, sz))
        return cls(np.empty((0, 2)), grid.dx * grid.dz / k**2, spacing=(grid.dx / k, grid.dz / k))

    def add(self, points) -> None:
        """Append markers at ``points`` (m, 2) (e.g. from :meth:`Injector.inject`)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(p):
            self.positions = np.concatenate([self.positions, p])

    # -- size --------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.positions)

    @property
    def n(self) -> int:
        """Number of markers."""
        return len(self.positions)

    @property
    def volume(self) -> float:
        """Material volume per unit width (m^2): ``n * area``."""
        return self.n * self.area

    # -- flagging and depth ------------------------------------------------------------------
    def fluid_cells(self, grid: OverlayGrid) -> np.ndarray:
        """Bool (ncells,): True where the cell holds at least one marker.  O(n) (bincount).

        Markers outside the domain count for the nearest boundary cell (see
        :meth:`OverlayGrid.locate`); remove outflow and escaped markers first.
        """
        return self.cell_counts(grid) > 0

    def cell_counts(self, grid: OverlayGrid) -> np.ndarray:
        """Number of markers per cell, int (ncells,)."""
        return np.bincount(grid.cell_index(self.positions), minlength=grid.ncells)

    def column_depth(self, grid: OverlayGrid) -> np.ndarray:
        """Equivalent flow depth per column (m), shape (nx,): ``h_i = N_i * area / dx``.

        N_i is the number of markers in column i.  This is the material area of the column
        divided by its width: mass-consistent, so ``sum(h_i) dx = volume`` exactly, and
        ``h_i * u_mean`` is the column's flux whenever the marker density is uniform.  For a
        seeded rectangle of depth d it is exactly d when d is a multiple of dz/k.
        """
        i, _ = grid.locate(self.positions)
        if grid.graded:
            return np.bincount(i, minlength=grid.nx) * self.area / grid.widths
        return np.bincount(i, minlength=grid.nx) * (self.area / grid.dx)

    def kernel_depth(self, grid: OverlayGrid, periodic: bool = False,
                     solid=None) -> np.ndarray:
        """Flow depth at the column centres (m), smoothed: ``h(x_i) = sum_m area K(x_i - x_m)``.

        K is the hat function of half-width dx (integral 1), so each marker spreads its area
        over the two nearest column centres in proportion to its distance (cloud-in-cell).
        The part of the hat beyond x = 0 or x = L is mirrored back (a uniform layer gives its
        depth up to the ends).  Mass-consistent like :meth:`column_depth` (sum h_i dx = volume
        exactly) but without the jump of a count when a marker crosses a
        column boundary; this is femchute's flow-depth definition in profiles.csv.
        ``periodic``: the hat wraps around x = L -> x = 0 instead of being mirrored.
        ``solid`` (nx,) bool: columns of walls across the flow (femchute.walls), whose faces
        mirror the hat as the ends do: a marker's weight on a solid column goes to its other
        column.
        """
        h = np.zeros(grid.nx)
        if not self.n:
            return h
        if grid.graded:
            return self._box_depth(grid, periodic, solid)
        s = self.positions[:, 0] / grid.dx - 0.5        # position in column-centre units
        if periodic:                # x-periodic: the hat wraps from the last column to the first
            i0 = np.floor(s).astype(np.int64)
            f = s - i0
            i0, i1 = np.mod(i0, grid.nx), np.mod(i0 + 1, grid.nx)
            if solid is not None:
                f = _off_solid(f, i0, i1, solid)
            h += np.bincount(i0, weights=1.0 - f, minlength=grid.nx)
            h += np.bincount(i1, weights=f, minlength=grid.nx)
            return h * (self.area / grid.dx)
        # within dx/2 of an end the hat's outer part is mirrored back onto the end column,
        # which is the same as giving the end column the whole weight: clip
        s = np.clip(s, 0.0, grid.nx - 1)
        i0 = np.floor(s).astype(np.int64)
        f = s - i0
        i1 = np.minimum(i0 + 1, grid.nx - 1)
        if solid is not None:
            f = _off_solid(f, i0, i1, solid)
        h += np.bincount(i0, weights=1.0 - f, minlength=grid.nx)
        h += np.bincount(i1, weights=f, minlength=grid.nx)
        return h * (self.area / grid.dx)

    def _box_depth(self, grid: OverlayGrid, periodic: bool, solid=None) -> np.ndarray:
        """:meth:`kernel_depth` on a graded grid: each marker's area spread uniformly over
        its footprint, the box [x_m − s/2, x_m + s/2] of the marker lattice's spacing s
        (``spacing[0]``, ≤ dx/k on a graded grid), shared among the columns in proportion to
        their overlap with it: h_i = Σ_m area overlap_im/(s Δx_i).  Mass-consistent
        (Σ h_i Δx_i = volume) and exact for material on the lattice: the footprints of a
        seeded or injected layer tile it, so every column, whatever its width, gets the
        layer's depth (a hat through unequal column centres does not).  The price: a marker
        crossing a column edge moves its area over the distance s, not dx.  Since s ≤ every
        Δx_i the box meets at most two columns; at x = 0 and x = L it is mirrored (the whole
        area stays in the end column), or wrapped if periodic."""
        s = self.spacing[0] if self.spacing is not None else min(grid.dx, math.sqrt(self.area))
        L, xl = grid.length, grid.x_lines
        a = self.positions[:, 0] - 0.5 * s
        b = self.positions[:, 0] + 0.5 * s
        if periodic:
            a, b = np.mod(a, L), np.mod(b, L)
        ia, _ = grid.locate(np.column_stack([a, np.zeros_like(a)]))
        ib, _ = grid.locate(np.column_stack([b, np.zeros_like(b)]))
        split = ia != ib
        fa = np.where(split, np.clip((xl[ia + 1] - np.clip(a, 0.0, L)) / s, 0.0, 1.0), 1.0)
        if solid is not None:       # weight on a wall's column goes to the other column
            fa = 1.0 - _off_solid(1.0 - fa, ia, ib, solid)
        h = np.bincount(ia, weights=fa, minlength=grid.nx)
        h += np.bincount(ib, weights=1.0 - fa, minlength=grid.nx)
        return h * self.area / grid.widths

    def column_top(self, grid: OverlayGrid) -> np.ndarray:
        """Highest marker z per column plus half the vertical marker spacing (m); 0 where empty.

        An alternative, surface-following depth for plots (it ignores holes in the column).
        The vertical spacing is ``spacing[1]``, or ``sqrt(area)`` when the spacing is unknown.
        """
        sz = self.spacing[1] if self.spacing is not None else math.sqrt(self.area)
        top = np.full(grid.nx, -np.inf)
        if self.n:
            i, _ = grid.locate(self.positions)
            np.maximum.at(top, i, self.positions[:, 1])
        return np.where(np.isfinite(top), top + 0.5 * sz, 0.0)

    # -- motion ------------------------------------------------------------------------------
    def advect(self, velocity_at: VelocityField, dt: float,
               grid: OverlayGrid | None = None) -> None:
        """Move the markers one step of dt (s) by the explicit midpoint rule (RK2).

            x* = x^n + dt/2 u(x^n),    x^{n+1} = x^n + dt u(x*)

        (second order; for a linear field u = A x it equals every 2-stage RK2, amplification
        I + dt A + dt^2 A^2 / 2).  ``velocity_at(points (m, 2)) -> (m, 2)`` in m/s.  If ``grid``
        is given, the midpoint stage points are clipped into the closed domain box so that
        ``velocity_at`` is only asked inside the domain; otherwise it must accept points up to
        dt/2 |u| outside.

        After the move the impermeable bed and the inlet plane are enforced: markers with z < 0
        are put back to z = BED_OFFSET, markers with x < 0 to x = BED_OFFSET (a projection,
        not a reflection; the continuous velocity has w = 0 on the bed, so only the O(dt^3)
        integration error crosses it).  Markers leaving at x = length or z = height are left
        for :meth:`remove_outflow` / :meth:`remove_escaped`.
        """
        if self.n == 0 or dt == 0:
            return
        x = self.positions
        self.positions = _midpoint_step(velocity_at, x, _velocity(velocity_at, x), dt, grid)

    #: substeps one marker may take in one :meth:`advect_in_substeps` before it gives up
    MAX_SUBSTEPS = 10_000

    def advect_in_substeps(self, velocity_at: VelocityField, dt: float, grid: OverlayGrid,
                           courant: float) -> int:
        """Move the markers through dt (s) in RK2 substeps of each marker's own Courant
        bound; returns the largest number of substeps a marker took.

        A marker at x in cell (i, j) with k₁ = u(x) takes the substep
        h = min(τ, courant / max(|k₁ₓ|/Δx_i, |k₁_z|/Δz_j)) of its remaining time τ, by the
        midpoint rule of :meth:`advect` (x* = x + h/2 k₁, x ← x + h u(x*)), until τ = 0.  The
        velocity field is the step's, frozen: the substeps integrate the same ODE dx/dt =
        u(x) as one step of dt, more finely where the cells are small, so no marker crosses
        more than ``courant`` of its cell per substep on a graded grid, whatever dt the flow
        took (docs/theory-fem.md, "Graded meshes").  A marker whose whole step keeps to the
        bound takes one substep, the arithmetic of :meth:`advect`.  The bed and inlet
        projection of :meth:`advect` is applied after every substep."""
        if self.n == 0 or dt == 0:
            return 0
        k1 = _velocity(velocity_at, self.positions)
        x = self.positions.copy()
        left = np.full(self.n, float(dt))
        active = np.arange(self.n)
        substeps = 0
        while active.size:
            substeps += 1
            if substeps > self.MAX_SUBSTEPS:
                raise RuntimeError(f"a marker took more than {self.MAX_SUBSTEPS} substeps of "
                                   f"its Courant bound in a step of {dt:.3g} s")
            p = x[active]
            i, j = grid.locate(p)
            rate = np.maximum(np.abs(k1[:, 0]) / grid.widths[i],
                              np.abs(k1[:, 1]) / grid.heights[j])
            tau = left[active]
            last = rate * tau <= courant
            h = np.where(last, tau, courant / np.where(last, 1.0, rate))
            x[active] = _midpoint_step(velocity_at, p, k1, h[:, None], grid)
            left[active] = np.where(last, 0.0, tau - h)
            active = active[~last]
            if active.size:
                k1 = _velocity(velocity_at, x[active])
        self.positions = x
        return substeps

    def remove(self, mask) -> int:
        """Remove the markers where ``mask`` (n,) is true; return how many."""
        mask = np.asarray(mask, dtype=bool)
        count = int(np.count_nonzero(mask))
        if count:
            self.positions = self.positions[~mask]
        return count

    def remove_outflow(self, grid: OverlayGrid) -> int:
        """Remove markers with x >= length (left through the outflow); return how many.

        The outflow volume is the returned count times ``area``.
        """
        return self.remove(self.positions[:, 0] >= grid.length)

    def remove_escaped(self, grid: OverlayGrid) -> int:
        """Remove markers with z > height (left through the top of the domain); return how many."""
        return self.remove(self.positions[:, 1] > grid.height)

    # -- checkpoint --------------------------------------------------------------------------
    def state(self) -> dict:
        """The marker positions (a copy, (n, 2) in m) and the marker area (m^2), plain data."""
        return {"positions": self.positions.copy(), "area": self.area}

    def load_state(self, state: dict) -> None:
        """Take the markers of a :meth:`state`; its area must be this set's (same grid and k)."""
        if state["area"] != self.area:
            raise ValueError(f"marker state has area {state['area']!r}, this set "
                             f"{self.area!r}: not the same grid or markers per cell")
        p = np.array(state["positions"], dtype=float).reshape(-1, 2)
        self.positions = np.ascontiguousarray(p)


class Injector:
    """Markers entering at x = 0 at exactly the inflow flux ``q = integral_0^h_in u_in(z) dz``.

    The inlet is split into horizontal strips of height dz/k (on a graded grid the vertical
    spacing of :meth:`OverlayGrid.marker_spacing`; the last one partial when
    ``inflow_height`` is not a multiple).  Strip s carries the flux ``q_s = integral u_in dz``
    over the strip (16-point Gauss-Legendre per strip) and has received the area ``A_s = q_s t``
    by time t.  Every marker has the area ``a = (dx/k)(dz/k)``; marker n = 0, 1, ... of a strip
    stands for the parcel of inflow area [n a, (n+1) a) and is emitted once the whole parcel has
    entered, so after time t the strip holds ``N_s = floor(A_s / a)`` markers.  It sits at the
    strip centre in z and, in x, at the centre of its parcel moved at the strip's mean velocity
    ``U_s = q_s / h_s``:

        x_n(t) = (A_s(t) - (n + 1/2) a) / h_s,

    independent of how [0, t] was split into steps.  For a uniform profile and full strips the
    markers form the seeding lattice (spacing dx/k along x, dz/k along z).

    ``duration`` (s, None: never): the gate closes then; the inflow time stops at it, so the
    inflow volume is q·duration exactly however the steps straddle it (the parcels not yet
    whole stay unemitted, less than one marker per strip).
    """

    GAUSS_POINTS = 16

    def __init__(self, grid: OverlayGrid, k: int, inflow_height: float,
                 velocity_profile: Callable[[np.ndarray], np.ndarray],
                 duration: float | None = None):
        k = _positive_int(k, "k")
        if not 0 < inflow_height <= grid.height:
            raise ValueError(f"inflow_height must be in (0, {grid.height}], got {inflow_height!r}")
        self.grid = grid
        self.k = k
        self.inflow_height = float(inflow_height)
        self.velocity_profile = velocity_profile
        if grid.graded:             # the markers' lattice (OverlayGrid.marker_spacing)
            sx, sz = grid.marker_spacing(k)
            self.area, self.spacing = sx * sz, (sx, sz)
            self.strip_edges = _strip_edges(self.inflow_height, sz)
        else:
            self.area = (grid.dx / k) * (grid.dz / k)
            self.spacing = (grid.dx / k, grid.dz / k)
            self.strip_edges = _strip_edges(self.inflow_height, grid.dz / k)
        self.strip_heights = np.diff(self.strip_edges)
        self.strip_centres = 0.5 * (self.strip_edges[:-1] + self.strip_edges[1:])
        self.strip_flux = _strip_integrals(velocity_profile, self.strip_edges, self.GAUSS_POINTS)
        if np.any(self.strip_flux < 0) or not np.all(np.isfinite(self.strip_flux)):
            raise ValueError("the inflow profile must be finite and >= 0 on [0, inflow_height]")
        self.time = 0.0
        self.duration = math.inf if duration is None else float(duration)
        self.emitted = np.zeros(len(self.strip_heights), dtype=np.int64)

    @property
    def closed(self) -> bool:
        """Whether the inflow time has reached ``duration`` (the gate is shut)."""
        return self.time >= self.duration

    @property
    def nstrips(self) -> int:
        return len(self.strip_heights)

    @property
    def flux(self) -> float:
        """Inflow flux per unit width q = sum_s q_s (m^2/s)."""
        return float(self.strip_flux.sum())

    @property
    def inflow_volume(self) -> float:
        """Exact inflow volume per unit width since the start, q t (m^2)."""
        return self.flux * self.time

    @property
    def injected_volume(self) -> float:
        """Volume per unit width carried by the emitted markers, (total emitted) * a (m^2).

        ``0 <= inflow_volume - injected_volume < nstrips * a``.
        """
        return int(self.emitted.sum()) * self.area

    def pending_area(self) -> float:
        """Area per unit width (m^2) that has entered but is not yet emitted as markers:
        Σ_s (A_s − N_s a), the partial parcels at the inlet, each in [0, a) (every strip
        holds one on average half a marker).  The parcel of strip s lies in
        0 ≤ x < (A_s − N_s a)/h_s, within the first marker spacing of the inlet, so it
        belongs to the first column (docs/theory-surface.md, "The partial parcels at the
        gate")."""
        pending = self.strip_flux * self.time - self.emitted * self.area
        return float(np.clip(pending, 0.0, None).sum())

    def inject(self, dt: float) -> np.ndarray:
        """Advance the inflow by dt (s); return the (m, 2) positions of the markers emitted.

        Positions are those at the end of the interval (they include the motion at U_s since
        the parcel entered): add them after advecting the existing markers over the same dt.
        """
        if dt < 0:
            raise ValueError(f"dt must be >= 0, got {dt!r}")
        self.time = min(self.time + float(dt), self.duration)
        if self.time >= self.duration * (1 - 1e-9):
            # a step that landed on the closing time to round-off (the time loop's landing
            # tolerance, femchute.loop.MERGE_RTOL) closes the gate there
            self.time = self.duration
        inflow_area = self.strip_flux * self.time                       # A_s (m^2)
        total = np.floor(inflow_area / self.area).astype(np.int64)      # N_s = floor(A_s / a)
        total = np.maximum(total, self.emitted)                          # never take back
        new = total - self.emitted
        m = int(new.sum())
        if m == 0:
            return np.empty((0, 2))
        strip = np.repeat(np.arange(self.nstrips), new)
        # marker numbers n = emitted_s, ..., total_s - 1 of each strip
        start = np.repeat(self.emitted, new)
        offset = np.arange(m) - np.repeat(np.cumsum(new) - new, new)
        number = start + offset
        x = (inflow_area[strip] - (number + 0.5) * self.area) / self.strip_heights[strip]
        z = self.strip_centres[strip]
        self.emitted = total
        return np.column_stack([x, z])

    # -- checkpoint --------------------------------------------------------------------------
    def state(self) -> dict:
        """Inflow time (s) and markers emitted per strip (a copy): all that changes with time."""
        return {"time": self.time, "emitted": self.emitted.copy()}

    def load_state(self, state: dict) -> None:
        """Continue from a :meth:`state` of an injector built from the same case."""
        emitted = np.array(state["emitted"], dtype=np.int64)
        if emitted.shape != (self.nstrips,):
            raise ValueError(f"injector state has {emitted.size} strips, this injector "
                             f"{self.nstrips}: not the same inlet")
        self.time = float(state["time"])
        self.emitted = emitted


def kappa_for_mean(mean_velocity: float, height: float, alpha: float, beta: float) -> float:
    """kappa (m/s) of u_in = kappa (alpha - exp(beta z)) with mean ``mean_velocity`` over [0, h].

        (1/h) integral_0^h kappa (alpha - e^{beta z}) dz = U
        =>  kappa = U h / (alpha h - (e^{beta h} - 1)/beta)

    ``beta`` in 1/m, ``alpha`` dimensionless.  Paper (U = 0.9 m/s, h = 0.15 m, alpha = 1000,
    beta = 45.9 1/m): kappa = 1.0487e-3 m/s.
    """
    denom = alpha * height - math.expm1(beta * height) / beta
    if not denom > 0:
        raise ValueError("alpha h - (exp(beta h) - 1)/beta must be > 0 for a positive profile")
    return mean_velocity * height / denom


def inflow_profile(kind: str, mean_velocity: float, height: float, alpha: float = 1000.0,
                   beta: float = 45.9) -> Callable[[np.ndarray], np.ndarray]:
    """Vectorised inflow profile u_in(z) (m/s) with mean ``mean_velocity`` over [0, height].

    ``"exponential"``: u_in = kappa (alpha - exp(beta z)), kappa from :func:`kappa_for_mean`;
    ``"uniform"``: u_in = mean_velocity.  Zero outside [0, height] (the gate wall above).
    """
    h = float(height)
    if kind == "exponential":
        kappa = kappa_for_mean(mean_velocity, h, alpha, beta)
        if alpha - math.exp(beta * h) < 0:
            raise ValueError("alpha < exp(beta h): the exponential profile is negative at the top")

        def u_in(z):
            z = np.asarray(z, dtype=float)
            inside = (z >= 0) & (z <= h)
            return np.where(inside, kappa * (alpha - np.exp(beta * np.clip(z, 0, h))), 0.0)
    elif kind == "uniform":
        U = float(mean_velocity)

        def u_in(z):
            z = np.asarray(z, dtype=float)
            return np.where((z >= 0) & (z <= h), U, 0.0)
    else:
        raise ValueError(f"unknown inflow profile {kind!r}; expected 'exponential' or 'uniform'")
    u_in.kind = kind
    u_in.mean_velocity = float(mean_velocity)
    u_in.height = h
    return u_in


# -- helpers -------------------------------------------------------------------------------------
def _off_solid(f, i0, i1, solid):
    """The weight f of column i1 (1 − f of i0) with nothing on a solid column: 0 where i1 is
    solid, 1 where i0 is (and i1 is not)."""
    solid = np.asarray(solid, dtype=bool)
    return np.where(solid[i1], 0.0, np.where(solid[i0], 1.0, f))


def _positive_int(k, name):
    if int(k) != k or k < 1:
        raise ValueError(f"{name} must be a positive integer, got {k!r}")
    return int(k)


def _midpoint_step(velocity_at, x, k1, h, grid):
    """x + h u(x + h/2 k1) with k1 = u(x): one explicit midpoint (RK2) step of length h (s;
    a number, or (m, 1) per point), the midpoints clipped into the domain box of ``grid``
    (none if None), then the bed and inlet projection (BED_OFFSET; :meth:`MarkerSet.advect`)."""
    xm = x + (0.5 * h) * k1
    if grid is not None:
        np.clip(xm[:, 0], 0.0, grid.length, out=xm[:, 0])
        np.clip(xm[:, 1], 0.0, grid.height, out=xm[:, 1])
    new = x + h * _velocity(velocity_at, xm)
    new[new[:, 1] < 0.0, 1] = BED_OFFSET
    new[new[:, 0] < 0.0, 0] = BED_OFFSET
    return new


def _velocity(velocity_at, points):
    u = np.asarray(velocity_at(points), dtype=float)
    if u.shape != points.shape:
        raise ValueError(f"velocity_at returned shape {u.shape}, expected {points.shape}")
    return u


def _strip_edges(height, strip):
    """Edges 0 = z_0 < z_1 < ... = height, spaced ``strip``; the last strip partial if needed.

    A remainder below 1e-9 strips is round-off (e.g. height = 0.15, strip = 0.015/4), not a strip.
    """
    ratio = height / strip
    n = round(ratio)
    if abs(ratio - n) > 1e-9 * max(1.0, ratio):
        n = math.ceil(ratio)
    n = max(int(n), 1)
    edges = np.minimum(np.arange(n + 1) * strip, height)
    edges[-1] = height
    return edges


def _strip_integrals(f, edges, npts):
    """integral of f over each [edges[s], edges[s+1]] by npts-point Gauss-Legendre."""
    xi, w = np.polynomial.legendre.leggauss(npts)
    a, b = edges[:-1, None], edges[1:, None]
    half = 0.5 * (b - a)
    z = 0.5 * (a + b) + half * xi[None, :]
    vals = np.asarray(f(z.ravel()), dtype=float).reshape(z.shape)
    return (vals * w[None, :]).sum(axis=1) * half[:, 0]
