"""The two-dimensional column collapse against discrete contact-dynamics (DCM) simulations and a
peer μ(I) solver (docs/validation.md, "Column collapse against contact dynamics").

Reference data in this folder:

* ``dcm-profiles-a0.5.csv``, ``dcm-profiles-a6.26.csv``: the contact-dynamics surface profiles
  of Lagrée, Staron & Popinet (J. Fluid Mech. 686, 378–408, 2011), as shipped with the authors'
  Basilisk example ``granular_column.c`` (columns block, side, x_over_H0, h_over_H0; block k is
  taken to be at t* = t √(g/H0) = k, the two sides are the two halves of the pile);
* ``peer-basilisk-a0.5.csv``, ``peer-basilisk-a6.26.csv``: that Basilisk example built from its
  public source and run on this machine at its own resolution H0/25.6 (columns t_star,
  x_over_H0, h_over_H0: the column integral of the volume fraction at the cell centres).

Run the cases, then compare (each RUN_DIR a ``femchute run`` of collapse-a0.5.toml or
collapse-a6.26.toml, any mesh)::

    femchute run cases/validation/collapse-a6.26.toml --out runs/validation/a6.26
    python cases/validation/column_collapse_dcm.py runs/validation/a6.26 [RUN_DIR ...] \\
        [--figure docs/figures/column_collapse_dcm_a6.26.png]

Definitions (all three sources treated alike, lengths in units of H0):

* h(x) at t*: femchute's profiles.csv ``h`` at the output time nearest t* √(H0/g), the DCM
  block t* (mean of its two halves, each linearly interpolated), the peer's column integral;
* front x_f: where h(x) first falls below 0.01 H0 beyond the pile's highest point, linearly
  interpolated between the samples (the threshold of the peer's README numbers);
* the profile error ∫₀⁵ |h − h_DCM| dx / ∫₀⁵ h_DCM dx, every profile interpolated linearly
  onto 4001 points (h = 0 beyond the last sample);
* the wall height h(0): the first sample of each profile.
"""
from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
#: the front threshold (units of H0)
FRONT_THRESHOLD = 0.01
#: the comparison window 0 <= x <= X_MAX (units of H0)
X_MAX = 5.0
_GRID = np.linspace(0.0, X_MAX, 4001)


def _aspect_key(a: float) -> str:
    return "0.5" if abs(a - 0.5) < 0.05 else "6.26"


def dcm_profiles(a: float) -> dict:
    """{k: (x, h)} of the DCM blocks (t* = k), h the mean of the two halves on one grid."""
    blocks: dict = {}
    with open(HERE / f"dcm-profiles-a{_aspect_key(a)}.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            blocks.setdefault((int(row["block"]), row["side"]), []).append(
                (float(row["x_over_H0"]), float(row["h_over_H0"])))
    out = {}
    for k in sorted({b for b, _ in blocks}):
        sides = [np.array(sorted(v)) for (b, _), v in blocks.items() if b == k]
        h = np.mean([np.interp(_GRID, s[:, 0], s[:, 1], right=0.0) for s in sides], axis=0)
        out[k] = (_GRID, h)
    return out


#: the peer's variants shipped beside its own run (``peer-basilisk-a<a>-<variant>.csv``, each
#: made from the example with one change; docs/validation.md, "Is the peer converged?"): its
#: own scheme at other levels; "sharp", the face viscosity of ``granular.h`` not weighted by
#: the smoothed volume fraction (μ(I) on faces between two cells holding material, the light
#: fluid's viscosity elsewhere); "d135", the DCM's grain size d = H0/135 at a = 6.26
PEER_VARIANTS = {
    "level6": "Basilisk, H0/12.8", "level8": "Basilisk, H0/51.2",
    "level9": "Basilisk, H0/102.4", "sharp": "Basilisk sharp, H0/25.6",
    "sharp-level8": "Basilisk sharp, H0/51.2", "d135": "Basilisk d = H0/135, H0/25.6",
    "d135-level8": "Basilisk d = H0/135, H0/51.2",
    "sharp-d135": "Basilisk sharp, d = H0/135, H0/25.6",
    "sharp-d135-level8": "Basilisk sharp, d = H0/135, H0/51.2",
}


def peer_file(a: float, variant: str | None = None) -> Path:
    """The peer's profile table at aspect ratio ``a``: its own run, or one of
    :data:`PEER_VARIANTS`."""
    return HERE / f"peer-basilisk-a{_aspect_key(a)}{'-' + variant if variant else ''}.csv"


def peer_profiles(a: float, variant: str | None = None) -> dict:
    """{t*: (x, h)} of the peer's surface at its output times (:func:`peer_file`)."""
    rows: dict = {}
    with open(peer_file(a, variant), newline="") as fh:
        for row in csv.DictReader(fh):
            rows.setdefault(float(row["t_star"]), []).append(
                (float(row["x_over_H0"]), float(row["h_over_H0"])))
    return {t: tuple(np.array(sorted(v)).T) for t, v in rows.items()}


def femchute_profiles(run_dir) -> tuple[float, dict]:
    """(a, {t*: (x, h)}) of a femchute run of the collapse, lengths in units of H0."""
    from femchute.rundir import read_run
    return run_profiles(read_run(run_dir))


def run_profiles(run) -> tuple[float, dict]:
    """:func:`femchute_profiles` of a run already read (``femchute.rundir.read_run``)."""
    case, p = run.case, run.profiles
    H0 = case.initial.depth
    T = math.sqrt(H0 / case.geometry.gravity)
    out = {}
    for t in np.unique(p["t"]):
        sel = p["t"] == t
        out[round(float(t / T), 6)] = (p["x"][sel] / H0, p["h"][sel] / H0)
    return H0 / case.initial.width, out


def at_time(profiles: dict, t_star: float, tol: float = 0.02):
    """The profile of ``profiles`` at t* (nearest output within ``tol``), or None."""
    times = np.array(sorted(profiles))
    k = int(np.argmin(np.abs(times - t_star)))
    return profiles[times[k]] if abs(times[k] - t_star) <= tol else None


def front(x, h, threshold: float = FRONT_THRESHOLD) -> float:
    """The first x beyond the profile's highest point where h falls below ``threshold``,
    linearly interpolated (the last sample if it never does)."""
    x, h = np.asarray(x, float), np.asarray(h, float)
    start = int(np.argmax(h))
    below = np.flatnonzero(h[start:] < threshold)
    if len(below) == 0:
        return float(x[-1])
    j = start + int(below[0])
    if j == 0:
        return float(x[0])
    x0, x1, h0, h1 = x[j - 1], x[j], h[j - 1], h[j]
    return float(x0 + (h0 - threshold) / (h0 - h1) * (x1 - x0))


def profile_error(x, h, reference) -> float:
    """∫₀⁵ |h − h_ref| dx / ∫₀⁵ h_ref dx on the common grid."""
    xr, hr = reference
    hi = np.interp(_GRID, x, h, right=0.0)
    hr = np.interp(_GRID, xr, hr, right=0.0)
    return float(np.trapezoid(np.abs(hi - hr), _GRID) / np.trapezoid(hr, _GRID))


def compare(run_dirs, times=(1, 2, 3, 4)) -> list[dict]:
    """One row per run and t*: fronts and wall heights of DCM, peer and femchute, the
    relative front differences and the profile errors of femchute and of the peer."""
    rows = []
    for run_dir in run_dirs:
        a, fem = femchute_profiles(run_dir)
        dcm, peer = dcm_profiles(a), peer_profiles(a)
        for t in times:
            mine, theirs, ref = at_time(fem, t), at_time(peer, t), dcm.get(t)
            if mine is None or ref is None:
                continue
            row = dict(run=str(run_dir), a=a, t_star=t, front_dcm=front(*ref),
                       front_fem=front(*mine), wall_dcm=float(ref[1][0]),
                       wall_fem=float(mine[1][0]), error_fem=profile_error(*mine, ref))
            if theirs is not None:
                row.update(front_peer=front(*theirs), wall_peer=float(theirs[1][0]),
                           error_peer=profile_error(*theirs, ref))
            rows.append(row)
    return rows


def runout(profile, a: float) -> float:
    """(x_f − L0)/L0 of a profile (x, h) in units of H0 at aspect ratio a (L0 = H0/a)."""
    return front(*profile) * a - 1.0


def deposits(run_dirs) -> list[dict]:
    """The deposit of each run (its last output; a run stopped by
    ``time.stop_kinetic_energy``) against the DCM's last block (the sequence ends on the
    deposit): run-out (x_f − L0)/L0 and wall height h(0)/H0, and the peer's last output."""
    rows = []
    for run_dir in run_dirs:
        a, fem = femchute_profiles(run_dir)
        dcm, peer = dcm_profiles(a), peer_profiles(a)
        last = dcm[max(dcm)]
        mine = fem[max(fem)]
        theirs = peer[max(peer)]
        rows.append(dict(run=str(run_dir), a=a, t_star=max(fem), runout_dcm=runout(last, a),
                         runout_fem=runout(mine, a), runout_peer=runout(theirs, a),
                         t_star_peer=max(peer), wall_dcm=float(last[1][0]),
                         wall_fem=float(mine[1][0]), wall_peer=float(theirs[1][0])))
    return rows


def peer_variant_table(a: float, times=(1, 2, 3, 4)) -> str:
    """Fronts (Δ vs DCM) and profile errors of the peer's own run and of each shipped variant
    at aspect ratio ``a``, as a Markdown table."""
    dcm = dcm_profiles(a)
    lines = ["| peer | " + " | ".join(f"t* = {t}: front (Δ), error" for t in times) + " |",
             "|---|" + "---|" * len(times)]
    for variant in (None, *PEER_VARIANTS):
        if not peer_file(a, variant).exists():
            continue
        prof = peer_profiles(a, variant)
        cells = []
        for t in times:
            mine = at_time(prof, t)
            f, fd = front(*mine), front(*dcm[t])
            cells.append(f"{f:.2f} ({(f / fd - 1) * 100:+.1f} %), "
                         f"{profile_error(*mine, dcm[t]):.3f}")
        name = PEER_VARIANTS[variant] if variant else "Basilisk, H0/25.6 (its example)"
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table(rows) -> str:
    """The comparison as a Markdown table."""
    head = ("| run | a | t* | front DCM | peer | femchute (Δ vs DCM) | wall DCM / peer / femchute "
            "| profile error peer / femchute |\n|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        rel = (r["front_fem"] / r["front_dcm"] - 1) * 100
        lines.append(
            f"| {Path(r['run']).name} | {r['a']:.3g} | {r['t_star']} | {r['front_dcm']:.2f} "
            f"| {r.get('front_peer', math.nan):.2f} | {r['front_fem']:.2f} ({rel:+.1f} %) "
            f"| {r['wall_dcm']:.3f} / {r.get('wall_peer', math.nan):.3f} / {r['wall_fem']:.3f} "
            f"| {r.get('error_peer', math.nan):.3f} / {r['error_fem']:.3f} |")
    return "\n".join(lines)


def figure(run_dirs, path, times=(1, 2, 3, 4)) -> None:
    """h(x) at t* = 1…4: DCM (both halves' mean), the peer and each femchute run."""
    from femchute.plots import _mpl
    plt = _mpl()
    a, _ = femchute_profiles(run_dirs[0])
    dcm, peer = dcm_profiles(a), peer_profiles(a)
    fig, axes = plt.subplots(len(times), 1, figsize=(7.5, 2.0 * len(times)), sharex=True)
    xmax = 1.3 * max(front(*dcm[t]) for t in times if t in dcm)
    for ax, t in zip(np.atleast_1d(axes), times):
        ax.fill_between(*dcm[t], color="0.85", label="contact dynamics (DCM)")
        theirs = at_time(peer, t)
        if theirs is not None:
            ax.plot(*theirs, "k--", lw=1, label="Basilisk μ(I) (H0/25.6)")
        for i, run_dir in enumerate(run_dirs):        # one colour per run on every panel
            mine = at_time(femchute_profiles(run_dir)[1], t)
            if mine is not None:
                ax.plot(*mine, lw=1.2, color=f"C{i}", label=f"femchute {Path(run_dir).name}")
        ax.set_ylabel("h / H0")
        ax.text(0.98, 0.8, f"t* = {t}", transform=ax.transAxes, ha="right")
        ax.set_xlim(0, xmax)
    np.atleast_1d(axes)[0].legend(fontsize=7, loc="upper right", bbox_to_anchor=(0.9, 1.0))
    np.atleast_1d(axes)[-1].set_xlabel("x / H0")
    fig.suptitle(f"Column collapse a = {a:.3g}: surface profiles", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="femchute run directories of the collapse")
    ap.add_argument("--figure", help="write the overlay of h(x) at t* = 1…4 here (PNG)")
    ap.add_argument("--csv", help="write the comparison rows here")
    ap.add_argument("--deposit", action="store_true",
                    help="compare the runs' last outputs with the DCM's deposit instead")
    ap.add_argument("--peer-variants", action="store_true",
                    help="also print the fronts and errors of the peer's shipped variants")
    args = ap.parse_args(argv)
    if args.peer_variants:
        a, _ = femchute_profiles(args.runs[0])
        print(peer_variant_table(a), end="\n\n")
    if args.deposit:
        print("| run | a | t* (end) | run-out DCM / peer (t*) / femchute | wall height DCM / peer "
              "/ femchute |\n|---|---|---|---|---|")
        for r in deposits(args.runs):
            print(f"| {Path(r['run']).name} | {r['a']:.3g} | {r['t_star']:.2f} | "
                  f"{r['runout_dcm']:.2f} / {r['runout_peer']:.2f} ({r['t_star_peer']:g}) / "
                  f"{r['runout_fem']:.2f} | {r['wall_dcm']:.3f} / {r['wall_peer']:.3f} / "
                  f"{r['wall_fem']:.3f} |")
        return 0
    rows = compare(args.runs)
    print(table(rows))
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=sorted({k for r in rows for k in r}))
            w.writeheader()
            w.writerows(rows)
    if args.figure:
        figure(args.runs, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
