"""The seed paper's figures from run directories: ``femchute plot RUN_DIR [RUN_DIR ...]``.

Every figure is in the paper's scalings (29): x̂ = x/L, ẑ = z/H, ĥ = h/H, t̂ = t/T, û = u/U,
p̂ = p/(g H) for the kinematic pressure (= p/(ρ g H) dimensional), γ̄ H/U, with T = sqrt(L/g),
U = sqrt(g L) and H = 0.15 m (the paper's inflow height), all from :mod:`femchute.scales`
(docs/theory-model.md).  Functions take run directories (or
:class:`Run` objects) and an output PNG path; figures that compare bed laws overlay the runs
(legend: the bed law, e.g. "Coulomb δ = 25°"), field figures get one panel per run.

    fig5   depth and ū at x̂ = 0.5 against t̂              (timeseries.csv h_mid, u_mean_mid)
    fig6   velocity vectors over the depth, depth shaded  (fields.xdmf, profiles.csv)
    fig7   u_surf and u_b along x                          (profiles.csv)
    fig8   ū along x;  fig9  h along x;  fig13  γ̄ along x (profiles.csv)
    fig11  pressure field;  fig12  dynamic pressure p − g cos ζ (h − z)   (fields.xdmf)
    fig14  u through the depth at the stations;  fig15  ∂z u (differenced)  (stations.csv)
    fig16  generalised Froude number field, eq. (30), with the Fr = 1 contour  (fields.xdmf)
    snapshots  Figs. 20–22: the flow from release at several times          (fields.xdmf)
    animate    ``femchute plot --animate``: a GIF, |u| below the surface at every field output
    fig10, parameter_study   the parameter studies from sweep.csv tables (femchute.sweep)

The free surface is the reconstructed one, z = h(x) with h the markers' kernel depth of
profiles.csv (docs/outputs.md), linear between column centres and flat to x = 0 and x = L
(:func:`surface_line`): the field figures (6, 11, 12, 16, 20–22, the animation) draw it as a
line and colour the field below it only (:func:`below_surface`: the vertex field on 4 × 4
sub-cells a cell, clipped at the line), not the cells holding markers.

Times: ``time`` is t̂ = t/T; the default is each run's last output (the paper's t̂ = 2.5 for
no-slip and 2.2 for the others when the runs end there).
"""
from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .bed_geometry import bed_curve_of
from .grading import is_graded
from .rundir import RunDirectory, RunDirectoryError, _new_file_mode, read_field_step
from .scales import H_REF, Scales, froude_number, time_scale, velocity_scale


_LAW_COLOURS = {"no-slip": "tab:red", "free-slip": "tab:blue"}
_COULOMB_COLOURS = ["tab:green", "tab:olive", "darkgreen", "tab:cyan", "tab:purple",
                    "tab:brown"]


def _mpl():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


class Run(RunDirectory):
    """One run directory (:class:`femchute.rundir.RunDirectory`: case, summary, tables, fields)
    with the paper's scales (29) of its case (:class:`femchute.scales.Scales`) and a label."""

    def __init__(self, path):
        super().__init__(path)
        geo = self.case.geometry
        scales = Scales.of(self.case)
        self.L, self.g = scales.L, scales.g
        self.zeta = math.radians(geo.inclination_deg)
        self.H, self.U, self.T, self.P = scales.H, scales.U, scales.T, scales.P
        self.name = self.case.case.name
        self.law = self.case.basal.law
        self.delta = self.case.basal.friction_angle_deg
        #: the bed of a curved-bed case (None on a straight bed): its fields are drawn in
        #: the physical plane (:meth:`physical`), its tables along the arc length s
        bed = bed_curve_of(geo)
        self.bed = None if bed.straight else bed

    def physical(self, x, z):
        """(ξ, η)/L: grid points (m; x = s, z = n on a curved bed) in the true horizontal and
        vertical, scaled by L, for the drawings of a curved-bed run (x/L, z/H on a straight
        bed, the slope-aligned view of the paper's figures)."""
        x, z = np.asarray(x, dtype=float), np.asarray(z, dtype=float)
        if self.bed is None:
            return x / self.L, z / self.H
        X, Z = self.bed.map(x, z)
        c, s = math.cos(self.zeta), math.sin(self.zeta)
        return (X * c + Z * s) / self.L, (-X * s + Z * c) / self.L

    def grid_points(self, points, cells):
        """The vertices of fields.xdmf in grid coordinates: the file's own on a straight bed;
        on a curved one (whose file holds the mapped vertices) the case's grid lines in the
        writer's order (``MeshQuad.init_tensor``: x slowest)."""
        if self.bed is None:
            return points
        from .grading import mesh_lines
        m, g = self.case.mesh, self.case.geometry
        xs, zs = mesh_lines(self.case)
        xs = np.linspace(0.0, g.length, m.nx + 1) if xs is None else xs
        zs = np.linspace(0.0, g.height, m.nz + 1) if zs is None else zs
        X, Z = np.meshgrid(xs, zs, indexing="ij")
        logical = np.column_stack([X.ravel(), Z.ravel()])
        if len(logical) != len(points):
            raise ValueError(f"{self.fields_path}: {len(points)} vertices, not the "
                             f"{len(logical)} of the case's grid")
        return logical

    @property
    def label(self) -> str:
        if self.law == "coulomb":
            return f"Coulomb δ = {self.delta:g}°"
        return self.law

    # ---------------------------------------------------------------------- tables
    def _time(self, time_hat):
        return None if time_hat is None else time_hat * self.T

    def profile(self, time_hat=None) -> dict:
        """profiles.csv rows at the output time nearest t̂ (default the last)."""
        return self.rows_at("profiles", self._time(time_hat))

    def station_rows(self, time_hat=None) -> dict:
        """stations.csv rows at the output time nearest t̂ (default the last)."""
        s = self.stations
        if len(s["t"]) == 0:
            return s
        return self.rows_at("stations", self._time(time_hat))

    # ---------------------------------------------------------------------- fields
    @functools.cached_property
    def _fields(self):
        """(the vertex grid, list of (t, point data, cell data)) of fields.xdmf, all steps
        (:meth:`femchute.rundir.RunDirectory.read_fields`)."""
        points, cells, steps = self.read_fields()
        return _Grid(self.grid_points(points, cells), cells), steps

    @property
    def field_times(self) -> np.ndarray:
        return np.array([s[0] for s in self._fields[1]])

    def field(self, time_hat=None):
        """Fields at the output time nearest t̂ on the vertex grid: ``(t, X, Z, F, fluid)`` with
        X, Z of shape (nx+1, nz+1), F a dict of such arrays (u, w, p, nu_eff; u, w from the
        point field ``velocity`` when a run has no u, w) and ``fluid`` the (nx, nz) cell mask
        (cell data ``fluid``, else ``fluid_fraction`` > 0, else the cells whose bottom lies
        below the surface h(x); docs/outputs.md)."""
        grid, steps = self._fields
        times = self.field_times
        k = len(times) - 1 if time_hat is None else int(np.argmin(np.abs(times - time_hat
                                                                          * self.T)))
        return grid.step(self, *steps[k])

    def field_steps(self):
        """Every output time of fields.xdmf in turn, ``(t, X, Z, F, fluid)`` as :meth:`field`,
        read one step at a time through meshio's XDMF TimeSeriesReader (memory holds one
        step; for the animation)."""
        with self.fields_reader() as r:
            points, cells = r.read_points_cells()
            grid = _Grid(self.grid_points(points, cells), cells)
            for k in range(r.num_steps):
                yield grid.step(self, *read_field_step(r, k))


class _Grid:
    """The structured vertex grid of the quad mesh of fields.xdmf (docs/outputs.md): vertex
    and cell indices of the mesh's points and quads."""

    def __init__(self, pts, cells):
        self.xs = np.unique(np.round(pts[:, 0], 12))
        self.zs = np.unique(np.round(pts[:, 1], 12))
        self.ix = np.searchsorted(self.xs, np.round(pts[:, 0], 12))
        self.iz = np.searchsorted(self.zs, np.round(pts[:, 1], 12))
        quads = cells[0].data
        self.ci = self.ix[quads].min(axis=1)
        self.cj = self.iz[quads].min(axis=1)
        self.X, self.Z = np.meshgrid(self.xs, self.zs, indexing="ij")

    def vertex(self, v):
        a = np.full(self.X.shape, np.nan)
        a[self.ix, self.iz] = v
        return a

    def cell(self, v):
        a = np.zeros((len(self.xs) - 1, len(self.zs) - 1))
        a[self.ci, self.cj] = v
        return a

    def step(self, run, t, point_data, cell_data):
        """``(t, X, Z, F, fluid)`` of one step's point and cell data (:meth:`Run.field`)."""
        F = {n: self.vertex(v) for n, v in point_data.items() if np.ndim(v) == 1}
        vel = point_data.get("velocity")
        if vel is not None and np.ndim(vel) == 2:
            for j, n in enumerate(("u", "w")):
                F.setdefault(n, self.vertex(vel[:, j]))
        if "fluid" in cell_data:
            fluid = self.cell(cell_data["fluid"]) > 0.5
        elif "fluid_fraction" in cell_data:
            fluid = self.cell(cell_data["fluid_fraction"]) > 0
        else:
            xc = 0.5 * (self.xs[1:] + self.xs[:-1])
            fluid = self.zs[None, :-1] < _depth_at(run, t, xc)[:, None]
        return t, self.X, self.Z, F, fluid


def _runs(runs) -> list[Run]:
    if isinstance(runs, (str, Path, Run)):
        runs = [runs]
    return [r if isinstance(r, Run) else Run(r) for r in runs]


def _styles(runs: list[Run]):
    """A (colour, linestyle) per run: no-slip red solid, free-slip blue dashed, Coulomb green
    shades dotted (as in the paper)."""
    out, k = [], 0
    for r in runs:
        if r.law == "coulomb":
            out.append((_COULOMB_COLOURS[k % len(_COULOMB_COLOURS)], ":"))
            k += 1
        else:
            out.append((_LAW_COLOURS.get(r.law, "k"), "-" if r.law == "no-slip" else "--"))
    # distinguish repeated labels (same law, different cases) by the case name
    labels = [r.label for r in runs]
    names = [r.label if labels.count(r.label) == 1 else f"{r.label} ({r.name})" for r in runs]
    return list(zip(out, names))


def safe_name(text: str, default: str = "run") -> str:
    """``text`` as one plain file-name part: characters other than letters, digits and
    ``._+-`` become ``_``, no leading dot, at most 80 characters (a case.name such as
    ``x/../../..`` cannot take a figure out of ``--out``)."""
    name = "".join(c if (c.isascii() and c.isalnum()) or c in "._+-" else "_" for c in text)
    name = name.lstrip(".")[:80]
    return name or default


def unique_names(names) -> list[str]:
    """:func:`safe_name` of each, made unique by ``-2``, ``-3``, ... (two runs whose case
    names or directory names coincide get two files)."""
    out, seen = [], set()
    for n in names:
        base = candidate = safe_name(n)
        k = 1
        while candidate in seen:
            k += 1
            candidate = f"{base}-{k}"
        seen.add(candidate)
        out.append(candidate)
    return out


def _inside(out_dir: Path, path: Path) -> Path:
    """``path``, checked to lie in ``out_dir`` (a ValueError otherwise)."""
    if path.parent.resolve() != out_dir.resolve():
        raise ValueError(f"{path}: outside {out_dir}")
    return path


@contextlib.contextmanager
def _atomic_output(out: Path):
    """Yields a temporary path beside ``out`` that is renamed to ``out`` when the block ends
    normally and removed otherwise (Ctrl-C during a figure or an animation leaves no file
    that looks complete)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=out.suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, _new_file_mode())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def scheme_note(runs) -> str:
    """What made the runs of a figure: the free surface, the Coulomb model, the element
    pair and the mesh, e.g. "cut cells, stick bed, taylor-hood-q2q1, 100 × 25" (one line per
    distinct scheme; "paper's method" for the MAC staircase with the paper's law)."""
    notes = []
    for r in runs:
        c = r.case
        surface = c.discretisation.surface
        parts = []
        if c.kind in ("chute", "release"):
            parts.append({"cut-cell": "cut cells",
                          "whole-cell": "whole cells (MAC staircase)"}.get(surface, surface))
        if c.basal.law == "coulomb":
            parts.append("stick bed" if c.basal.coulomb_model == "stick"
                         else "paper's law (12)")
        parts += [c.discretisation.scheme, f"{c.mesh.nx} × {c.mesh.nz}"
                  + (" graded" if is_graded(c) else "")]
        note = ", ".join(parts)
        if surface == "whole-cell" and c.basal.coulomb_model == "paper":
            note = "paper's method: " + note
        if note not in notes:
            notes.append(note)
    return "; ".join(notes)


def _save(fig, out, runs=()) -> Path:
    """Write ``fig`` to ``out`` atomically; with ``runs``, a footnote names what made them
    (:func:`scheme_note`)."""
    out = Path(out)
    note = scheme_note(runs) if runs else ""
    if note:
        fig.text(0.995, -0.005, "femchute: " + note, ha="right", va="top", fontsize=6,
                 color="0.45", transform=fig.transFigure)
    try:
        with _atomic_output(out) as tmp:
            fig.savefig(tmp, dpi=130, bbox_inches="tight", format=out.suffix.lstrip(".") or
                        "png")
    finally:
        _mpl().close(fig)
    return out


def _time_note(runs, time_hat):
    ts = sorted({round(float(r.profile(time_hat)["t"][0]) / r.T, 2) for r in runs})
    return "t̂ = " + ", ".join(f"{t:g}" for t in ts)


# ------------------------------------------------------------------- along-channel lines
def fig5(runs, out) -> Path:
    """Fig. 5: depth h/H (a) and mean velocity ū/U (b) at x̂ = 0.5 against t̂."""
    plt = _mpl()
    runs = _runs(runs)
    fig, (a, b) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True)
    for r, ((c, ls), lab) in zip(runs, _styles(runs)):
        ts = r.timeseries
        a.plot(ts["t"] / r.T, ts["h_mid"] / r.H, color=c, ls=ls, lw=1.0, label=lab)
        b.plot(ts["t"] / r.T, ts["u_mean_mid"] / r.U, color=c, ls=ls, lw=1.0, label=lab)
    a.set_ylabel("depth h/H at x/L = 0.5")
    b.set_ylabel("mean velocity ū/U at x/L = 0.5")
    b.set_xlabel("time t̂ = t/T,  T = √(L/g)")
    a.set_title("(a) depth at x̂ = 0.5", fontsize=10, loc="left")
    b.set_title("(b) mean velocity at x̂ = 0.5", fontsize=10, loc="left")
    a.legend(fontsize=8)
    for ax in (a, b):
        ax.grid(alpha=0.3)
    return _save(fig, out, runs)


def _along(runs, out, columns, ylabel, title, time_hat=None, scale=None, ref=None):
    plt = _mpl()
    runs = _runs(runs)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for r, ((c, ls), lab) in zip(runs, _styles(runs)):
        p = r.profile(time_hat)
        s = scale(r)
        for j, (col, sub) in enumerate(columns):
            lsj = ls if j == 0 else {"-": "-.", ":": "--", "--": "-."}.get(ls, "-.")
            ax.plot(p["x"] / r.L, p[col] * s, color=c, ls=lsj, lw=1.3 if j == 0 else 1.0,
                    label=f"{lab}{sub}")
    if ref is not None:
        ax.axhline(ref, color="0.6", lw=0.6)
    ax.set_xlabel("channel position x̂ = x/L")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title} ({_time_note(runs, time_hat)})", fontsize=10)
    ax.set_xlim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, out, runs)


def fig7(runs, out, time_hat=None) -> Path:
    """Fig. 7: surface and bed velocities u_surf/U, u_b/U along the channel."""
    return _along(runs, out, [("u_base", ": u_b"), ("u_surf", ": u_surf")],
                  "velocity u_surf/U, u_b/U,  U = √(gL)", "Surface and bed velocities",
                  time_hat, scale=lambda r: 1 / r.U)


def fig8(runs, out, time_hat=None) -> Path:
    """Fig. 8: depth-mean velocity ū/U along the channel."""
    return _along(runs, out, [("u_mean", "")], "mean velocity ū/U,  U = √(gL)",
                  "Mean velocity", time_hat, scale=lambda r: 1 / r.U)


def fig9(runs, out, time_hat=None) -> Path:
    """Fig. 9: flow depth h/H along the channel."""
    return _along(runs, out, [("h", "")], "flow depth h/H,  H = 0.15 m", "Flow depth",
                  time_hat, scale=lambda r: 1 / r.H)


def fig13(runs, out, time_hat=None) -> Path:
    """Fig. 13: mean shear rate γ̄ H/U = (u_surf − u_b)/h · H/U along the channel."""
    return _along(runs, out, [("gamma_mean", "")],
                  "mean shear rate γ̄ H/U,  γ̄ = (u_surf − u_b)/h", "Mean shear rate",
                  time_hat, scale=lambda r: r.H / r.U, ref=0.0)


# ---------------------------------------------------------------------- field figures
#: sub-cells per cell edge on which the field figures draw a vertex field (bilinear), so
#: that the masked region follows the surface line instead of the cells (even: h(x) is then
#: linear on every sub-cell)
SUBCELLS = 4


def _panels(n, plt, height=2.2):
    fig, axes = plt.subplots(n, 1, figsize=(7.5, height * n + 0.4), squeeze=False,
                             sharex=True)
    return fig, axes[:, 0]


def surface_line(r, t):
    """The reconstructed free surface z = h(x) at the output time nearest t (s): the depth h
    of profiles.csv (the markers' mass-consistent kernel depth, docs/outputs.md) at the
    column centres, extended flat to x = 0 and x = L; ``(x, h)`` in m, linear in between."""
    p = r.rows_at("profiles", t)
    h = np.nan_to_num(p["h"])
    return (np.concatenate([[0.0], p["x"], [r.L]]), np.concatenate([h[:1], h, h[-1:]]))


def _depth_at(r, t, x):
    """h(x) at t (s): :func:`surface_line` interpolated linearly."""
    return np.interp(x, *surface_line(r, t))


def _subdivide(v, s):
    """The vertices of s equal sub-intervals of every interval of the sorted vertices v."""
    inner = v[:-1, None] + np.diff(v)[:, None] * (np.arange(s) / s)[None, :]
    return np.concatenate([inner.ravel(), v[-1:]])


def below_surface(r, t, X, Z, V, subcells=SUBCELLS):
    """A vertex field V on ``subcells`` × ``subcells`` sub-cells per cell (bilinear values at
    the sub-cell centres), masked where a sub-cell lies wholly above the surface z = h(x) of
    :func:`surface_line` at t, or V is not finite: ``(Xs, Zs, C)``, Xs, Zs the sub-cell
    vertices (for pcolormesh), C the masked array of sub-cell values."""
    s = subcells
    xr, zr = _subdivide(X[:, 0], s), _subdivide(Z[0], s)
    a = (np.arange(s) + 0.5) / s
    wx, wz = a[None, :, None, None], a[None, None, None, :]

    def corner(c):
        return c[:, None, :, None]
    C = ((1 - wx) * (1 - wz) * corner(V[:-1, :-1]) + wx * (1 - wz) * corner(V[1:, :-1])
         + (1 - wx) * wz * corner(V[:-1, 1:]) + wx * wz * corner(V[1:, 1:]))
    C = C.reshape((X.shape[0] - 1) * s, (X.shape[1] - 1) * s)
    xs, hs = surface_line(r, t)
    top = np.maximum(np.interp(xr[:-1], xs, hs), np.interp(xr[1:], xs, hs))
    dry = zr[None, :-1] >= top[:, None]
    Xs, Zs = np.meshgrid(xr, zr, indexing="ij")
    return Xs, Zs, np.ma.masked_where(dry | ~np.isfinite(C), C)


def _draw_surface(ax, r, t, shade=None):
    """The surface line z = h(x) (gid "surface") and the clip path of the material below it;
    ``shade``: a colour to fill the material with."""
    from matplotlib.patches import Polygon
    xs, hs = surface_line(r, t)
    if r.bed is not None:               # the line along the curved surface, and the bed
        xs = _subdivide(xs, 8)
        hs = np.interp(xs, *surface_line(r, t))
        ax.plot(*r.physical(xs, 0.0 * xs), color="0.3", lw=1.2, gid="bed")
    px, pz = r.physical(xs, hs)
    bx, bz = r.physical(xs, 0.0 * xs)
    if shade is not None:
        ax.fill(np.r_[px, bx[::-1]], np.r_[pz, bz[::-1]], color=shade, lw=0)
    ax.plot(px, pz, color="k", lw=0.8, gid="surface")
    outline = np.column_stack([np.r_[px, bx[::-1]], np.r_[pz, bz[::-1]]])
    return Polygon(outline, closed=True, transform=ax.transData)


def _field_below_surface(ax, r, t, X, Z, V, cmap, vlim, contour=None):
    """V drawn below the surface of t only (masked sub-cells, clipped at the line), the
    surface line, optionally a contour; ``vlim`` a (vmin, vmax) or a function of the shown
    values giving it.  Returns the QuadMesh."""
    Xs, Zs, C = below_surface(r, t, X, Z, V)
    vmin, vmax = vlim(C.compressed()) if callable(vlim) else vlim
    clip = _draw_surface(ax, r, t)
    m = ax.pcolormesh(*r.physical(Xs, Zs), C, cmap=cmap, vmin=vmin, vmax=vmax, shading="flat")
    m.set_clip_path(clip)
    if contour is not None and C.count() and C.min() < contour < C.max():
        Xc, Zc = 0.5 * (Xs[1:, 1:] + Xs[:-1, :-1]), 0.5 * (Zs[1:, 1:] + Zs[:-1, :-1])
        cs = ax.contour(*r.physical(Xc, Zc), C, levels=[contour], colors="w", linewidths=1.2)
        cs.set_clip_path(clip)
        ax.clabel(cs, fmt=f"Fr = {contour:g}", fontsize=7)
    return m


def _field_panel(ax, r, X, Z, V, t, cmap, label, fig, vlim, contour=None):
    """One field figure's panel: the vertex field V below the surface, colour bar, title."""
    m = _field_below_surface(ax, r, t, X, Z, V, cmap, vlim, contour)
    fig.colorbar(m, ax=ax, label=label, pad=0.01)
    ax.set_ylabel("ẑ = z/H")
    ax.set_title(f"{r.label}, t̂ = {t / r.T:.2f}", fontsize=9, loc="left")
    top = float(np.max(surface_line(r, t)[1])) / r.H
    ax.set_ylim(0, max(1.05, 1.1 * top))


def _robust_range(v, q=1.0):
    """The q-th and (100 − q)-th percentiles of the values shown (so that the inlet-corner
    pressure singularity does not set the colour scale)."""
    v = np.asarray(v)[np.isfinite(v)]
    if v.size == 0:
        return -1.0, 1.0
    lo, hi = np.percentile(v, [q, 100 - q])
    return (float(lo), float(hi)) if hi > lo else (float(lo) - 1e-9, float(hi) + 1e-9)


def _symmetric_range(v):
    lim = max(np.abs(_robust_range(v)))
    return -lim, lim


def _need_fields(runs, what):
    ok = [r for r in runs if r.has_fields]
    if not ok:
        raise FileNotFoundError(f"{what} needs fields.xdmf/.h5 (output.fields = true)")
    return ok


def fig6(runs, out, time_hat=None, columns=20) -> Path:
    """Fig. 6: velocity vectors (u/U, w/U) over the depth at channel positions, the material
    below the surface z = h(x) of profiles.csv shaded grey; one panel per run."""
    plt = _mpl()
    runs = _need_fields(_runs(runs), "fig6")
    fig, axes = _panels(len(runs), plt)
    for ax, r in zip(axes, runs):
        t, X, Z, F, _ = r.field(time_hat)
        _draw_surface(ax, r, t, shade="0.8")
        h = _depth_at(r, t, X[:, 0])
        step = max(1, (X.shape[0] - 1) // columns)
        sel = (Z <= h[:, None] + 1e-12) & (h[:, None] > 0)
        sel[~glyph_lines(X[:, 0], step), :] = False
        sel[:, ~glyph_lines(Z[0, :], 1, offset=0)] = False
        ax.quiver(X[sel] / r.L, Z[sel] / r.H, F["u"][sel] / r.U, F["w"][sel] / r.U,
                  angles="uv", scale_units="inches", scale=2.5, width=0.002, color="k")
        ax.set_ylabel("ẑ = z/H")
        ax.set_ylim(0, 1.2)
        ax.set_title(f"{r.label}, t̂ = {t / r.T:.2f}: velocity (u, w)/U, depth h/H grey",
                     fontsize=9, loc="left")
    axes[-1].set_xlabel("channel position x̂ = x/L")
    axes[-1].set_xlim(0, 1)
    return _save(fig, out, runs)


def fig11(runs, out, time_hat=None) -> Path:
    """Fig. 11: pressure field p/(g H) (= p/P with P = ρ g H) below the surface h(x)."""
    plt = _mpl()
    runs = _need_fields(_runs(runs), "fig11")
    fig, axes = _panels(len(runs), plt)
    for ax, r in zip(axes, runs):
        t, X, Z, F, _ = r.field(time_hat)
        _field_panel(ax, r, X, Z, F["p"] / r.P, t, "viridis", "pressure p/P,  P = ρgH", fig,
                     _robust_range)
    axes[-1].set_xlabel("channel position x̂ = x/L")
    axes[-1].set_xlim(0, 1)
    return _save(fig, out, runs)


def dynamic_pressure(r: Run, t, X, Z, F):
    """p_D = p − g cos ζ (h − z) on the vertex grid (kinematic), h from profiles.csv."""
    h = _depth_at(r, t, X[:, 0])
    return F["p"] - r.g * math.cos(r.zeta) * (h[:, None] - Z)


def fig12(runs, out, time_hat=None) -> Path:
    """Fig. 12: dynamic pressure p_D/P = (p − g cos ζ (h − z))/(g H) below the surface."""
    plt = _mpl()
    runs = _need_fields(_runs(runs), "fig12")
    fig, axes = _panels(len(runs), plt)
    for ax, r in zip(axes, runs):
        t, X, Z, F, _ = r.field(time_hat)
        _field_panel(ax, r, X, Z, dynamic_pressure(r, t, X, Z, F) / r.P, t, "RdBu_r",
                     "dynamic pressure p_D/P,  p_D = p − ρg cos ζ (h − z)", fig,
                     _symmetric_range)
    axes[-1].set_xlabel("channel position x̂ = x/L")
    axes[-1].set_xlim(0, 1)
    return _save(fig, out, runs)


def froude_field(r: Run, X, Z, F):
    """Generalised Froude number, eq. (30), on the vertex grid."""
    return froude_number(F["u"], F["w"], F["p"], X, Z, r.L, r.g, r.zeta)


def froude_unity(run, time_hat=None) -> dict:
    """Where the generalised Froude number first reaches 1 along the channel (x̂), at the bed,
    at the free surface and for the depth average of the fluid vertices of a column."""
    r = run if isinstance(run, Run) else Run(run)
    t, X, Z, F, fluid = r.field(time_hat)
    fr = froude_field(r, X, Z, F)
    h = _depth_at(r, t, X[:, 0])
    xs = X[:, 0] / r.L
    bed = fr[:, 0]
    # surface: the vertex nearest below h in each column
    j = np.clip(np.searchsorted(Z[0], h) - 1, 0, Z.shape[1] - 1)
    surf = fr[np.arange(len(xs)), j]
    inside = (Z <= h[:, None] + 1e-12) & (h[:, None] > 0)
    mean = np.where(inside.any(axis=1),
                    np.nansum(np.where(inside, fr, 0), axis=1) / np.maximum(inside.sum(1), 1),
                    np.nan)

    def first(f):
        ok = np.nonzero((f >= 1) & (h > 0))[0]
        ok = ok[xs[ok] > 0]
        return float(xs[ok[0]]) if len(ok) else math.nan
    return {"t_hat": t / r.T, "bed": first(bed), "surface": first(surf),
            "depth_mean": first(mean)}


def fig16(runs, out, time_hat=None) -> Path:
    """Fig. 16: generalised Froude number (eq. 30) below the surface h(x), with the Fr = 1
    contour: Fr = |u| / sqrt(g[(L − x) sin ζ + z cos ζ] + p/ρ) (colour scale clipped at 2.5)."""
    plt = _mpl()
    runs = _need_fields(_runs(runs), "fig16")
    fig, axes = _panels(len(runs), plt)
    for ax, r in zip(axes, runs):
        t, X, Z, F, _ = r.field(time_hat)
        _field_panel(ax, r, X, Z, froude_field(r, X, Z, F), t, "plasma",
                     "generalised Froude number Fr", fig, (0.0, 2.5), contour=1.0)
    axes[-1].set_xlabel("channel position x̂ = x/L")
    axes[-1].set_xlim(0, 1)
    return _save(fig, out, runs)


# ------------------------------------------------------------------- through the depth
def _station_panels(runs, out, quantity, xlabel, time_hat):
    plt = _mpl()
    runs = _runs(runs)
    fig, axes = plt.subplots(1, len(runs), figsize=(4.2 * len(runs), 4.2), squeeze=False,
                             sharey=True)
    for ax, r in zip(axes[0], runs):
        s = r.station_rows(time_hat)
        if len(s["t"]) == 0:
            ax.text(0.5, 0.5, "no station data", transform=ax.transAxes, ha="center")
            continue
        xs = np.unique(s["x"])
        cmap = plt.get_cmap("viridis")
        for k, x0 in enumerate(xs):
            sel = s["x"] == x0
            z, u = s["z"][sel], s["u"][sel]
            o = np.argsort(z)
            z, u = z[o], u[o]
            if quantity == "u":
                v = u / r.U
            else:
                v = np.gradient(u, z) * r.H / r.U if len(z) > 1 else np.full_like(z, np.nan)
            ax.plot(v, z / r.H, color=cmap(k / max(1, len(xs) - 1)), lw=1.3,
                    label=f"x̂ = {x0 / r.L:g}")
        ax.set_xlabel(xlabel)
        ax.set_title(f"{r.label}, t̂ = {s['t'][0] / r.T:.2f}", fontsize=9, loc="left")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("ẑ = z/H")
    return _save(fig, out, runs)


def fig14(runs, out, time_hat=None) -> Path:
    """Fig. 14: u/U through the depth at the stations (one panel per run)."""
    return _station_panels(runs, out, "u", "velocity u/U,  U = √(gL)", time_hat)


def fig15(runs, out, time_hat=None) -> Path:
    """Fig. 15: shear rate ∂z u · H/U through the depth at the stations, by central
    differences of the station data (one-sided at the bed and the surface)."""
    return _station_panels(runs, out, "dudz", "shear rate (∂u/∂z) H/U", time_hat)


# -------------------------------------------------------------------------- Figs. 20–22
SNAPSHOT_TIMES = (0.3, 0.6, 0.9, 1.2, 1.5, 1.8)


def snapshot_figure_number(run) -> int:
    """The paper's figure for a bed law: 20 no-slip, 21 free-slip, 22 Coulomb."""
    return {"no-slip": 20, "free-slip": 21}.get(run.law, 22)


def _cell_mean(a):
    return 0.25 * (a[:-1, :-1] + a[1:, :-1] + a[:-1, 1:] + a[1:, 1:])


def glyph_lines(coords, step: int, offset: int | None = None) -> np.ndarray:
    """Bool mask of the grid lines (sorted coordinates, m) that carry vector glyphs, about
    one in ``step``: on equally spaced lines every step-th from ``offset`` (default
    step // 2); on graded lines the line nearest to each of len/step points spaced evenly
    over their extent (from the same fraction offset/step of a spacing), so the arrows of a
    graded mesh are spread as evenly as a uniform mesh's, not crowded where the cells are
    small."""
    coords = np.asarray(coords, dtype=float)
    n = len(coords)
    keep = np.zeros(n, dtype=bool)
    d = np.diff(coords)
    offset = step // 2 if offset is None else offset
    if n < 2 or np.allclose(d, d[0], rtol=1e-9, atol=0.0):
        keep[np.arange(n) % step == offset] = True
        return keep
    count = max(1, n // step)
    spacing = (coords[-1] - coords[0]) / count
    targets = coords[0] + (np.arange(count) + offset / step) * spacing
    keep[np.abs(coords[:, None] - targets[None, :]).argmin(axis=0)] = True
    return keep


def _speed(r, F):
    return np.hypot(F["u"], F["w"]) / r.U


def run_ranges(r: Run) -> tuple[float, float]:
    """(the largest speed |u|/U drawn below the surface, the largest depth h/H) over every
    output time of the run's fields, read one step at a time: the fixed colour scale and
    height of the snapshots and the animation."""
    vmax, hmax = 0.0, 0.0
    for t, X, Z, F, _ in r.field_steps():
        C = below_surface(r, t, X, Z, _speed(r, F))[2]
        if C.count():
            vmax = max(vmax, float(C.max()))
        hmax = max(hmax, float(np.max(surface_line(r, t)[1])) / r.H)
    return (vmax if vmax > 0 else 1.0), hmax


def _speed_vectors(ax, r, t, X, Z, F, columns):
    """White velocity vectors at the cell centres below the surface (about ``columns``
    columns, every other row)."""
    Xc, Zc = _cell_mean(X), _cell_mean(Z)
    sel = Zc <= _depth_at(r, t, Xc[:, 0])[:, None]
    step = max(1, Xc.shape[0] // columns)
    sel[~glyph_lines(Xc[:, 0], step), :] = False
    sel[:, ~glyph_lines(Zc[0, :], 2, offset=0)] = False
    u, w = _cell_mean(F["u"])[sel] / r.U, _cell_mean(F["w"])[sel] / r.U
    if r.bed is not None:               # (u_s, u_n) -> the true horizontal and vertical
        angle = r.bed.angle(Xc[sel]) - r.zeta
        u, w = u * np.cos(angle) - w * np.sin(angle), u * np.sin(angle) + w * np.cos(angle)
    ax.quiver(*r.physical(Xc[sel], Zc[sel]), u, w, angles="uv", scale_units="inches",
              scale=3.0, width=0.002, color="w")


def _frame_axes(ax, r, top):
    """Axis limits: the channel 0 ≤ x̂ ≤ 1, 0 ≤ ẑ ≤ top on a straight bed; the domain's
    physical extent at equal scales on a curved one."""
    if r.bed is None:
        ax.set_ylim(0, top)
        ax.set_xlim(0, 1)
        return
    g = r.case.geometry
    s = np.linspace(0.0, g.length, 400)
    bx, bz = r.physical(s, 0.0 * s)
    tx, tz = r.physical(s, np.full_like(s, g.height))
    ax.set_xlim(min(bx.min(), tx.min()), max(bx.max(), tx.max()))
    ax.set_ylim(min(bz.min(), tz.min()), max(bz.max(), tz.max()))
    ax.set_aspect("equal")


def snapshots(run, out, times=SNAPSHOT_TIMES, columns=25) -> Path:
    """Figs. 20–22: the flow from release at several t̂ (one run): the speed |u|/U below the
    reconstructed surface z = h(x) of profiles.csv (drawn as a line; docs/outputs.md) on one
    colour scale over the run, and velocity vectors."""
    plt = _mpl()
    r = _runs(run)[0]
    _need_fields([r], "snapshots")
    n = len(times)
    ncol = 2 if n > 1 else 1
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.0 * ncol, 2.1 * nrow + 0.6),
                             squeeze=False, sharex=True, sharey=True)
    vmax, _ = run_ranges(r)
    m = None
    for k, ax in enumerate(axes.ravel()):
        if k >= n:
            ax.set_visible(False)
            continue
        t, X, Z, F, _ = r.field(times[k])
        m = _field_below_surface(ax, r, t, X, Z, _speed(r, F), "viridis", (0.0, vmax))
        _speed_vectors(ax, r, t, X, Z, F, columns)
        ax.set_title(f"({'abcdefghij'[k]}) t̂ = {t / r.T:.2f}", fontsize=9, loc="left")
        _frame_axes(ax, r, 1.4)
    for ax in axes[-1]:
        ax.set_xlabel("x̂ = x/L" if r.bed is None else "horizontal ξ/L")
    for ax in axes[:, 0]:
        ax.set_ylabel("ẑ = z/H" if r.bed is None else "vertical η/L")
    fig.suptitle(f"Fig. {snapshot_figure_number(r)}: flow from release, {r.label}", fontsize=10)
    if m is not None:
        fig.colorbar(m, ax=axes.ravel().tolist(), label="speed |u|/U,  U = √(gL)", pad=0.01)
    return _save(fig, out, [r])


# ---------------------------------------------------------------------------- animation
def _gif_writer(fps, cmap="viridis"):
    """matplotlib's PillowWriter, keeping each frame as the 8-bit palette image the GIF
    stores (PillowWriter holds every frame until it writes the file: w·h bytes a frame).
    One palette for every frame, 224 colours of ``cmap`` and 32 greys (white exact), so that
    colours do not flicker between frames and the colour bar has no bands."""
    from matplotlib import colormaps
    from matplotlib.animation import PillowWriter
    from PIL import Image
    rgb = np.vstack([colormaps[cmap](np.linspace(0, 1, 224))[:, :3],
                     np.repeat(np.linspace(0, 1, 32)[:, None], 3, axis=1)])
    palette = Image.new("P", (1, 1))
    palette.putpalette((255 * rgb).round().astype(np.uint8).ravel().tolist())

    class _PaletteWriter(PillowWriter):
        def grab_frame(self, **savefig_kwargs):
            super().grab_frame(**savefig_kwargs)
            self._frames[-1] = self._frames[-1].convert("RGB").quantize(
                palette=palette, dither=Image.Dither.NONE)
    return _PaletteWriter(fps=fps)


def animate(run, out, fps=8, dpi=100) -> Path:
    """An animated GIF of a run (docs/tutorial.md, ``femchute plot --animate``): one frame per
    output time of fields.xdmf, the speed |u|/U below the reconstructed surface z = h(x) of
    profiles.csv at that time and the surface line (docs/outputs.md), on one colour scale
    over the whole run, titled with t and t/T (T = √(L/g), :func:`femchute.scales.time_scale`).
    Rendered frame by frame (one step of the fields in memory); written with matplotlib's
    PillowWriter."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    plt = _mpl()
    r = run if isinstance(run, Run) else Run(run)
    _need_fields([r], "the animation")
    if r.field_count == 0:
        raise FileNotFoundError(f"{r.fields_path}: no output times to animate")
    vmax, hmax = run_ranges(r)
    T = time_scale(r.L, r.g)
    fig, ax = plt.subplots(figsize=(8.0, 3.0), layout="constrained")
    fig.colorbar(ScalarMappable(Normalize(0.0, vmax), "viridis"), ax=ax, pad=0.01,
                 label="speed |u|/U,  U = √(gL)")
    if r.bed is None:
        ax.set(xlim=(0, 1), ylim=(0, max(1.05, 1.1 * hmax)),
               xlabel="channel position x̂ = x/L", ylabel="ẑ = z/H")
    else:
        _frame_axes(ax, r, None)
        ax.set(xlabel="horizontal ξ/L", ylabel="vertical η/L")
    out = Path(out)
    writer = _gif_writer(fps)
    try:
        with _atomic_output(out) as tmp, writer.saving(fig, str(tmp), dpi):
            for t, X, Z, F, _ in r.field_steps():
                for artist in [*ax.collections, *ax.lines, *ax.patches]:
                    artist.remove()
                _field_below_surface(ax, r, t, X, Z, _speed(r, F), "viridis", (0.0, vmax))
                ax.set_title(f"{r.label} ({r.name}):  t = {t:.3f} s,  t/T = {t / T:.2f}",
                             fontsize=10, loc="left")
                writer.grab_frame()
    finally:
        plt.close(fig)
    return out


# ------------------------------------------------------------------- parameter studies
def _param_axis(parameter: str, row: dict, U: float, H: float):
    v = float(row[parameter])
    key = parameter.split(".")[-1]
    if key == "friction_angle_deg":
        return math.tan(math.radians(v)), "friction coefficient tan δ"
    if key == "viscosity":
        return v / (U * H), "viscosity ν/(UH)"
    if key == "mean_velocity":
        return v / U, "mean inflow velocity ū_in/U"
    if key == "inclination_deg":
        return v, "inclination ζ (°)"
    if key == "height" and parameter.startswith("inflow"):
        return v / H, "inflow height h_in/H"
    return v, parameter


def _study_points(rows, parameter, column, U, H):
    pts = []
    label = parameter
    for row in rows:
        if row.get("status") != "finished":
            continue
        x, label = _param_axis(parameter, row, U, H)
        y = float(row[column])
        if math.isfinite(y):
            pts.append((x, y))
    pts.sort()
    return np.array(pts).reshape(-1, 2), label


def parameter_study(tables: dict, parameter: str, out, title=None, L=1.0, g=9.81) -> Path:
    """Figs. 17–19: γ̄ᶜ H/U (γ̄ at x̂ = 0.5) against a varied parameter, one line per sweep
    (``tables``: label -> rows of sweep.csv); panel (b) the channel-mean depth ℋ/H."""
    plt = _mpl()
    U = velocity_scale(L, g)
    fig, (a, b) = plt.subplots(1, 2, figsize=(10.5, 4.0))
    for lab, rows in tables.items():
        c, ls = (("tab:red", "-") if "no-slip" in lab else
                 ("tab:blue", "--") if "free" in lab else ("tab:green", ":"))
        for ax, col in ((a, "gamma_mean_hat"), (b, "h_channel_mean_hat")):
            pts, xl = _study_points(rows, parameter, col, U, H_REF)
            if len(pts):
                ax.plot(pts[:, 0], pts[:, 1], color=c, ls=ls, marker="o", ms=4, label=lab)
            ax.set_xlabel(xl)
    a.set_ylabel("shearing parameter γ̄ᶜ H/U  (γ̄ at x̂ = 0.5)")
    b.set_ylabel("channel-mean depth ℋ/H = (1/L)∫h dx / H")
    a.set_title("(a) mean shear rate at mid-channel", fontsize=10, loc="left")
    b.set_title("(b) channel-mean depth", fontsize=10, loc="left")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, out)


def power_law(x, a, b, n):
    return a * np.power(x, n) + b


def fit_power_law(tan_delta, depth_hat) -> dict:
    """Fit ℋ/H = a tanⁿδ + b by scipy.optimize.curve_fit (start: the paper's values)."""
    from scipy.optimize import curve_fit
    x, y = np.asarray(tan_delta, float), np.asarray(depth_hat, float)
    popt, pcov = curve_fit(power_law, x, y, p0=(0.19, 0.38, 1.3), maxfev=20000)
    err = np.sqrt(np.diag(pcov))
    res = y - power_law(x, *popt)
    paper = power_law(x, 0.19, 0.38, 1.3)
    return {"a": float(popt[0]), "b": float(popt[1]), "n": float(popt[2]),
            "a_err": float(err[0]), "b_err": float(err[1]), "n_err": float(err[2]),
            "rms_residual": float(np.sqrt(np.mean(res ** 2))),
            "rms_vs_paper_curve": float(np.sqrt(np.mean((y - paper) ** 2))),
            "tan_delta": x.tolist(), "depth_hat": y.tolist()}


def fig10(tables: dict, out, L=1.0, g=9.81) -> dict:
    """Fig. 10: channel-mean depth ℋ/H against tan δ (plus marks), the fitted power law
    a tanⁿδ + b (grey) and the paper's (a, b, n) = (0.19, 0.38, 1.3) (dashed); returns the fit."""
    plt = _mpl()
    U = velocity_scale(L, g)
    rows = [r for rs in tables.values() for r in rs]
    pts, _ = _study_points(rows, "basal.friction_angle_deg", "h_channel_mean_hat", U, H_REF)
    fit = fit_power_law(pts[:, 0], pts[:, 1])
    fig, ax = plt.subplots(figsize=(6.0, 4.2))
    xx = np.linspace(0, max(1.0, pts[:, 0].max()), 200)
    ax.plot(xx, power_law(xx, fit["a"], fit["b"], fit["n"]), color="0.5", lw=2,
            label=f"fit: {fit['a']:.3f} tan^{fit['n']:.2f}δ + {fit['b']:.3f}")
    ax.plot(xx, power_law(xx, 0.19, 0.38, 1.3), color="k", ls="--", lw=0.8,
            label="paper: 0.19 tan^1.3δ + 0.38")
    ax.plot(pts[:, 0], pts[:, 1], "k+", ms=10, mew=1.5, label="femchute (Coulomb)")
    ax.set_xlabel("friction coefficient tan δ")
    ax.set_ylabel("channel-mean depth ℋ/H = (1/L)∫h dx / H")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, out)
    return fit


# --------------------------------------------------------------------------- all + CLI
FIGURES = {
    "fig05_depth_velocity_mid": (fig5, False),
    "fig06_velocity_vectors": (fig6, True),
    "fig07_surface_bed_velocity": (fig7, True),
    "fig08_mean_velocity": (fig8, True),
    "fig09_depth": (fig9, True),
    "fig11_pressure": (fig11, True),
    "fig12_dynamic_pressure": (fig12, True),
    "fig13_mean_shear_rate": (fig13, True),
    "fig14_velocity_profiles": (fig14, True),
    "fig15_shear_rate_profiles": (fig15, True),
    "fig16_froude": (fig16, True),
}


def plot_all(runs, out_dir, time_hat=None, snapshot_times=SNAPSHOT_TIMES,
             stream=None) -> list[Path]:
    """Every figure for the runs into ``out_dir``; figures that cannot be made (e.g. no
    fields written) are reported and skipped.  Returns the files written."""
    runs = _runs(runs)
    out_dir = Path(out_dir)
    stream = sys.stdout if stream is None else stream
    written = []
    for name, (fn, timed) in FIGURES.items():
        try:
            args = (runs, out_dir / f"{name}.png") + ((time_hat,) if timed else ())
            written.append(fn(*args))
        except (FileNotFoundError, ValueError, KeyError) as exc:
            print(f"plot: skipped {name}: {exc}", file=stream)
    for r, name in zip(runs, unique_names(r.name for r in runs)):
        if not r.has_fields:
            print(f"plot: skipped snapshots of {r.name}: no fields", file=stream)
            continue
        n = snapshot_figure_number(r)
        path = _inside(out_dir, out_dir / f"fig{n}_snapshots_{name}.png")
        written.append(snapshots(r, path, times=snapshot_times))
    for p in written:
        print(f"plot: wrote {p}", file=stream)
    return written


def add_command(subparsers) -> None:
    p = subparsers.add_parser(
        "plot", help="the paper's figures (5-9, 11-16, 20-22) from run directories, or "
                     "--animate: an animated GIF of a run",
        description="Write the seed paper's figures, in its scalings, for one or more run "
                    "directories (figures comparing bed laws overlay the runs); with "
                    "--animate, an animated GIF of each run instead (the speed below the "
                    "free surface, one frame per field output).")
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run directories")
    p.add_argument("--out", default=None,
                   help="directory for the PNGs (default figures); with --animate the GIF "
                        "(FILE.gif, one RUN_DIR) or a directory for animation_<RUN_DIR>.gif "
                        "(default figures)")
    p.add_argument("--time", type=float, default=None, metavar="T",
                   help="output time in t/T, T = sqrt(L/g) (default: each run's last output)")
    p.add_argument("--snapshot-times", default=",".join(f"{t:g}" for t in SNAPSHOT_TIMES),
                   help="comma-separated t/T of the Figs. 20-22 snapshots")
    p.add_argument("--animate", action="store_true",
                   help="write an animated GIF of each run (speed |u| below the surface h(x), "
                        "one frame per output time of its fields) instead of the figures")
    p.add_argument("--fps", type=float, default=8.0, metavar="N",
                   help="frames per second of --animate (default 8)")
    p.set_defaults(func=_main)


def _error(msg: str) -> int:
    print(f"femchute plot: error: {msg}", file=sys.stderr)
    return 2


def _main(args) -> int:
    try:
        runs = [Run(d) for d in args.runs]
        if args.animate:
            return _animate_main(runs, args.out, args.fps)
        times = tuple(float(t) for t in args.snapshot_times.split(",") if t.strip())
        plot_all(runs, args.out or "figures", args.time, times)
    except RunDirectoryError as exc:        # (a damaged run file: one line naming it)
        return _error(" ".join(str(exc).split()))
    return 0


def _animate_main(runs, out, fps) -> int:
    """``femchute plot --animate``: one GIF per run (:func:`animate`); exit 2 for a run
    without fields, several runs into one FILE.gif, or fps ≤ 0."""
    for r in runs:
        if r.field_count == 0:
            return _error(f"{r.path}: no fields to animate (fields.xdmf/fields.h5 missing or "
                          "empty; run with output.fields = true)")
    out = Path(out or "figures")
    if out.suffix.lower() == ".gif":
        if len(runs) > 1:
            return _error(f"--out {out}: one GIF for {len(runs)} runs; give a directory")
        paths = [out]
    else:
        paths = [_inside(out, out / f"animation_{name}.gif")
                 for name in unique_names(r.path.resolve().name for r in runs)]
    if not fps > 0:
        return _error(f"--fps {fps:g}: must be positive")
    for r, path in zip(runs, paths):
        animate(r, path, fps=fps)
        print(f"plot: wrote {path} ({r.field_count} frames)")
    return 0
