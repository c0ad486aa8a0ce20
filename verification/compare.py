"""FEM vs FD-MAC on the same case: compare.csv, compare.png, relative L2 differences.

Both solvers write the same run directory (docs/outputs.md; read here with
:class:`femchute.rundir.RunDirectory`) with the same definitions of profiles.csv
(docs/theory-fd.md); the FD profile is interpolated linearly onto the FEM's x positions at the
last output time the two runs share.  With
``refine = N`` the comparison is repeated on N successively doubled (nx, nz) mesh pairs and the
differences per level are reported (they should shrink if both converge to one solution).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from femchute.rundir import RunDirectory, Table, write_json

from .runner import run_fd

__all__ = ["compare", "compare_profiles", "QUANTITIES"]

QUANTITIES = ("h", "u_mean", "u_surf", "u_base", "p_base")


def _last_common_time(a, b):
    ta, tb = np.unique(a["t"]), np.unique(b["t"])
    common = [t for t in ta if np.any(np.abs(tb - t) <= 1e-9 * max(1.0, abs(t)))]
    if not common:
        raise ValueError("the two runs share no output time")
    t = max(common)
    return t, tb[np.argmin(np.abs(tb - t))]


def compare_profiles(fem_dir, fd_dir, out_dir) -> dict:
    """Write compare.csv/.png for two run directories; returns {quantity: relative L2}."""
    fem, fd = RunDirectory(fem_dir).profiles, RunDirectory(fd_dir).profiles
    t_fem, t_fd = _last_common_time(fem, fd)
    a = {k: v[np.abs(fem["t"] - t_fem) <= 1e-12 * max(1, t_fem)] for k, v in fem.items()}
    b = {k: v[np.abs(fd["t"] - t_fd) <= 1e-12 * max(1, t_fd)] for k, v in fd.items()}
    x = a["x"]
    cols = {"t": np.full(len(x), t_fem), "x": x}
    rel = {}
    for q in QUANTITIES:
        fb = np.interp(x, b["x"], b[q], left=np.nan, right=np.nan)
        cols[f"{q}_fem"], cols[f"{q}_fd"], cols[f"{q}_diff"] = a[q], fb, a[q] - fb
        ok = np.isfinite(a[q]) & np.isfinite(fb)
        norm = np.sqrt(np.sum(a[q][ok] ** 2))
        rel[q] = float(np.sqrt(np.sum((a[q][ok] - fb[ok]) ** 2)) / norm) if norm > 0 \
            else float(np.sqrt(np.sum((a[q][ok] - fb[ok]) ** 2)))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tab = Table(tuple(cols))
    tab.add(**cols)
    tab.write(out / "compare.csv")
    _plot(cols, t_fem, out / "compare.png")
    return rel


def _plot(cols, t, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(QUANTITIES), 1, figsize=(7, 2.2 * len(QUANTITIES)),
                             sharex=True)
    for ax, q in zip(axes, QUANTITIES):
        ax.plot(cols["x"], cols[f"{q}_fem"], "-", label="FEM")
        ax.plot(cols["x"], cols[f"{q}_fd"], "--", label="FD-MAC")
        ax.set_ylabel(q)
        ax.grid(alpha=0.3)
    axes[0].legend()
    axes[0].set_title(f"t = {t:.4g} s")
    axes[-1].set_xlabel("x (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def compare(case, out_dir=None, refine=0, quiet=False) -> int:
    """Run FEM and FD on ``case`` (and ``refine`` doubled meshes); print relative L2 diffs."""
    try:
        from femchute.run import run_case
    except ImportError as exc:
        print(f"error: the FEM entry point femchute.run.run_case is not available "
              f"({exc})")
        return 3
    base = Path(out_dir or f"runs/{case.case.name}-compare")
    levels = []
    for k in range(refine + 1):
        c = case if k == 0 else case.replace(**{"mesh.nx": case.mesh.nx * 2**k,
                                                "mesh.nz": case.mesh.nz * 2**k})
        d = base / f"level{k}" if refine else base
        s_fem = run_case(c, d / "fem", quiet=True, force=True)
        s_fd = run_fd(c, d / "fd", quiet=True, force=True)
        rel = compare_profiles(d / "fem", d / "fd", d)
        levels.append(dict(nx=c.mesh.nx, nz=c.mesh.nz, rel_l2=rel,
                           fem_status=s_fem.get("status"), fd_status=s_fd.get("status"),
                           fem_wall_s=s_fem.get("wall_time_s"), fd_wall_s=s_fd.get("wall_time_s")))
        print(f"nx = {c.mesh.nx:4d} nz = {c.mesh.nz:3d}  relative L2 (FEM - FD): "
              + "  ".join(f"{q} {v:.3e}" for q, v in rel.items()), flush=True)
    result = dict(levels=levels)
    if refine:
        shrink = {}
        for q in QUANTITIES:
            r = [lv["rel_l2"][q] for lv in levels]
            if max(r) <= 1e-10:
                shrink[q] = "round-off"       # the two agree to round-off on every level
            else:
                shrink[q] = "yes" if all(r[i + 1] < r[i] for i in range(refine)) else "NO"
        result["shrinks"] = shrink
        print("difference shrinks under refinement: "
              + "  ".join(f"{q} {v}" for q, v in shrink.items()))
    write_json(base / "compare.json", result)
    return 0
