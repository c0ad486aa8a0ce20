"""The aspect-ratio study of the column collapse in the set-up of the contact-dynamics (DCM)
comparison (docs/validation.md, "Aspect-ratio study"): deposits, run-out and final height
against a = H0/L0, with the DCM deposits of Lagrée, Staron & Popinet (2011) at a = 0.5 and 6.26
and the laboratory exponents as context.

    python cases/studies/aspect_ratio.py run --out runs/studies/aspect-ratio [--aspect 0.5 ...]
    python cases/studies/aspect_ratio.py report runs/studies/aspect-ratio [--figures DIR]

The base case is ``cases/studies/column-collapse-dcm.toml``; per aspect ratio a the driver
sets (``overrides``) the column width L0 = H0/a, the grain diameter d = H0/n(a) with n = H0/d
of the DCM columns (30, 65, 135 at a = 0.5, 1.42, 6.26; linear in ln a between them),
the viscosity floor d √(g d) and a domain of ⌈L0 (1 + 2.4 a) · 1.15 / Δ⌉ cells of Δ = H0/25.6
(the run-out of Lagrée et al.'s continuum runs is about 2.2 a).  A run directory is reused
only when it holds a finished run of exactly that resolved case (``femchute.sweep``).

Definitions (lengths in units of H0, the rules of ``cases/validation/column_collapse_dcm.py``):
the deposit is the last output of a run stopped by ``time.stop_kinetic_energy``; its front x_f
is where h first falls below 0.01 H0 beyond the pile's highest point; the run-out is
(x_f − L0)/L0; the final height H∞ is the wall column's depth h(0); t∞ the stop time in units
of √(H0/g).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
BASE_CASE = HERE / "column-collapse-dcm.toml"
sys.path.insert(0, str(ROOT / "cases" / "validation"))
import column_collapse_dcm as dcm  # noqa: E402  (the comparison's own rules)

#: initial column height H0 (m) and cell size Δ = H0/25.6 (m) of the study
H0 = 0.1
CELL = H0 / 25.6
#: aspect ratios of the study; 0.5, 1.42 and 6.26 are the DCM columns
ASPECTS = (0.5, 1.0, 1.42, 2.0, 3.0, 4.26, 6.26)
#: H0/d of the DCM columns (the data's README: 29.7 and 134.7; 65 at a = 1.42)
DCM_H0_OVER_D = {0.5: 30.0, 1.42: 65.0, 6.26: 135.0}
GRAVITY = 9.81


def h0_over_d(a: float) -> float:
    """H0/d at aspect ratio a: the DCM values, linear in ln a between them (held at the end
    values outside 0.5 ≤ a ≤ 6.26)."""
    keys = sorted(DCM_H0_OVER_D)
    return float(np.exp(np.interp(math.log(a), np.log(keys),
                                  np.log([DCM_H0_OVER_D[k] for k in keys]))))


def overrides(a: float) -> list[str]:
    """The --set overrides of aspect ratio a (module docstring)."""
    width = H0 / a
    d = H0 / h0_over_d(a)
    nx = math.ceil(width * (1.0 + 2.4 * a) * 1.15 / CELL)
    return [f"initial.width={width:.10g}", f"material.grain_diameter={d:.10g}",
            f"material.viscosity={d * math.sqrt(GRAVITY * d):.10g}",
            f"mesh.nx={nx}", f"geometry.length={nx * CELL:.10g}"]


def run(out: Path, aspects) -> int:
    """Run (or reuse) every aspect ratio of the study into ``out``/a<a>."""
    from femchute.run import run_case
    from femchute.sweep import reuse_verdict, variant_case
    status = 0
    for a in aspects:
        name = f"a{a:g}"
        case = variant_case(str(BASE_CASE), overrides(a), name)
        target = out / name
        verdict = reuse_verdict(target, case)
        if verdict == "reuse":
            print(f"{name}: reused the finished run in {target}")
            continue
        if verdict != "run":
            print(f"{name}: {verdict}", file=sys.stderr)
            status = 2
            continue
        print(f"{name}: running into {target} ({' '.join(overrides(a))})", flush=True)
        run_case(case, target, quiet=True, force=True)
    return status


def stop_time(t, energy, every: float, f: float) -> float:
    """The first output time (multiple of ``every``) at which the kinetic energy ``energy``
    (per step, at times ``t``) has stayed below f × its running peak at every step since the
    previous output time (NaN: never): the rule of ``time.stop_kinetic_energy``, so a run
    stopped at f gives the stop time of every larger threshold too."""
    t, energy = np.asarray(t, dtype=float), np.asarray(energy, dtype=float)
    k = np.ceil(t / every * (1 - 1e-9))            # the output interval (k-1, k] of each row
    peak = np.maximum.accumulate(energy)
    for kk in np.unique(k[k >= 1]):
        sel = k == kk
        if energy[sel].max() < f * peak[sel][-1]:
            return float(t[sel][-1])
    return math.nan


def deposit(run_dir) -> dict:
    """a, run-out, H∞/H0, t∞, how the run ended and the mass that left the domain."""
    from femchute.rundir import read_run
    r = read_run(run_dir)
    a, prof = dcm.run_profiles(r)
    last = prof[max(prof)]
    details = r.summary.get("details", {})
    T = math.sqrt(r.case.initial.depth / r.case.geometry.gravity)
    t_f2 = stop_time(r.timeseries["t"], r.timeseries["kinetic_energy"], r.case.output.every,
                     1e-2) / T
    at_f2 = dcm.at_time(prof, t_f2) if math.isfinite(t_f2) else None
    runout_f2 = dcm.runout(at_f2, a) if at_f2 is not None else math.nan
    return dict(t_stop_f2=t_f2, runout_f2=runout_f2, a=a, dir=Path(run_dir),
                runout=dcm.runout(last, a),
                wall=float(last[1][0]), t_stop=max(prof), profile=last,
                stopped_by=details.get("stopped_by", "?"),
                outflow=r.summary["mass_balance"]["outflow"],
                d=r.case.material.grain_diameter, steps=r.summary["steps"],
                wall_time=r.summary["wall_time_s"])


def dcm_deposit(a: float) -> tuple[float, float]:
    """(run-out, H∞/H0) of the DCM's last block at a = 0.5 or 6.26."""
    blocks = dcm.dcm_profiles(a)
    last = blocks[max(blocks)]
    return dcm.runout(last, a), float(last[1][0])


def slope(a, y) -> float:
    """Least-squares exponent of y ∝ a^s."""
    return float(np.polyfit(np.log(a), np.log(y), 1)[0])


def report(out: Path, figures: Path | None) -> int:
    from femchute.sweep import finished
    dirs = sorted(d for d in out.glob("a*") if d.is_dir())
    for d in dirs:
        if not finished(d):
            print(f"{d.name}: no finished run, left out", file=sys.stderr)
    rows = sorted((deposit(d) for d in dirs if finished(d)), key=lambda r: r["a"])
    print("| a | H0/d | run-out (x_f − L0)/L0 | DCM | H∞/H0 | DCM | t∞/√(H0/g) | ended by "
          "| f = 10⁻²: t∞, run-out | outflow (m²) | steps | wall time (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ref = dcm_deposit(r["a"]) if any(abs(r["a"] - k) < 0.01 for k in (0.5, 6.26)) else None
        ro = f"{ref[0]:.2f} ({(r['runout'] / ref[0] - 1) * 100:+.0f} %)" if ref else "–"
        wa = f"{ref[1]:.3f} ({(r['wall'] / ref[1] - 1) * 100:+.0f} %)" if ref else "–"
        print(f"| {r['a']:.3g} | {H0 / r['d']:.0f} | {r['runout']:.2f} | {ro} | {r['wall']:.3f} "
              f"| {wa} | {r['t_stop']:.2f} | {r['stopped_by']} "
              f"| {r['t_stop_f2']:.2f}, {r['runout_f2']:.2f} | {r['outflow']:.1e} "
              f"| {r['steps']} | {r['wall_time']:.0f} |")
    a = np.array([r["a"] for r in rows])
    ro = np.array([r["runout"] for r in rows])
    hh = np.array([r["wall"] for r in rows])
    if len(rows) >= 2:
        print(f"\nrun-out ∝ a^{slope(a, ro):.2f} over {a.min():g} ≤ a ≤ {a.max():g}; "
              f"H0/H∞ ∝ a^{slope(a, 1 / hh) if hh.min() > 0 else math.nan:.2f}")
        for lo, hi in zip(rows[:-1], rows[1:]):
            print(f"  local run-out slope {lo['a']:g} → {hi['a']:g}: "
                  f"{slope([lo['a'], hi['a']], [lo['runout'], hi['runout']]):.2f}")
    print("\n| a | run-out | 1.2a (a ≲ 2.3) / 1.9a^(2/3) | Sarlin et al. 1.85a (a ≤ 3) / "
          "2.67a^(2/3) | H∞/L0 | Sarlin et al. a (a ≤ 0.8) / 0.93a^(1/3) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        a_ = r["a"]
        lube = 1.2 * a_ if a_ <= 2.3 else 1.9 * a_ ** (2 / 3)
        sarlin = 1.85 * a_ if a_ <= 3 else 2.67 * a_ ** (2 / 3)
        hl = r["wall"] * a_
        sh = a_ if a_ <= 0.8 else 0.93 * a_ ** (1 / 3)
        print(f"| {a_:g} | {r['runout']:.2f} | {lube:.2f}: {r['runout'] / lube:.2f} | "
              f"{sarlin:.2f}: {r['runout'] / sarlin:.2f} | {hl:.2f} | {sh:.2f}: {hl / sh:.2f} |")
    if figures is not None and rows:
        figure(rows, figures)
    return 0


def figure(rows, figures: Path) -> None:
    """Run-out and final height against a (log-log) with the DCM deposits and the slopes of
    Balmforth & Kerswell (2005), and the deposits h(x)/H0 of every a."""
    from femchute.plots import _mpl
    plt = _mpl()
    figures.mkdir(parents=True, exist_ok=True)
    a = np.array([r["a"] for r in rows])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.loglog(a, [r["runout"] for r in rows], "o-", label="femchute")
    ax2.loglog(a, [r["wall"] * r["a"] for r in rows], "o-", label="femchute")
    for k in (0.5, 6.26):
        r, h = dcm_deposit(k)
        ax1.loglog([k], [r], "ks", label="DCM" if k == 0.5 else None)
        ax2.loglog([k], [h * k], "ks", label="DCM" if k == 0.5 else None)
    ref = rows[len(rows) // 2]
    for s, style, lab in ((0.9, "--", "a^0.9 (B&K wide)"), (0.65, ":", "a^0.65 (B&K narrow)")):
        ax1.loglog(a, ref["runout"] * (a / ref["a"]) ** s, "k" + style, lw=0.8, label=lab)
    ax1.set(xlabel="a = H0/L0", ylabel="(L∞ − L0)/L0", title="run-out")
    ax2.set(xlabel="a = H0/L0", ylabel="H∞/L0", title="final height at the wall")
    for ax in (ax1, ax2):
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(figures / "column_collapse_runout.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for r in rows:
        x, h = r["profile"]
        ax.plot(x, h, label=f"a = {r['a']:g}")
    ax.set(xlabel="x/H0", ylabel="h/H0", title="deposits (femchute, DCM set-up)")
    ax.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(figures / "column_collapse_profiles.png", dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run (or reuse) the study's cases")
    r.add_argument("--out", type=Path, default=Path("runs/studies/aspect-ratio"))
    r.add_argument("--aspect", type=float, nargs="+", default=list(ASPECTS))
    p = sub.add_parser("report", help="tables and figures of finished runs")
    p.add_argument("out", type=Path)
    p.add_argument("--figures", type=Path)
    args = ap.parse_args(argv)
    if args.command == "run":
        return run(args.out, args.aspect)
    return report(args.out, args.figures)


if __name__ == "__main__":
    raise SystemExit(main())
