"""The paper's coarse Coulomb chute (δ = 25°) with each rheology and with the Voellmy bed, at
the last output (t/T = 2.2): depth, surface and bed velocity along the channel
(docs/theory-model.md, "Pressure-dependent rheologies"; docs/theory-bed.md, "Voellmy drag").

    for c in coulomb-d25 coulomb-d25-mu-i coulomb-d25-pressure-yield voellmy-d25; do
        femchute run cases/paper/$c-coarse.toml --out runs/variants/$c --quiet; done
    python cases/studies/rheology_variants.py [--runs runs/variants] [--figures docs/figures]
"""
from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

VARIANTS = {"coulomb-d25": "Bingham, Coulomb δ = 25° (the paper's material)",
            "coulomb-d25-mu-i": "μ(I), Coulomb δ = 25°",
            "coulomb-d25-pressure-yield": "p sin 30°, Coulomb δ = 25°",
            "voellmy-d25": "Bingham, Voellmy δ = 25°, ξ = 500 m/s²"}


def last_profile(run: Path) -> dict[str, np.ndarray]:
    """The profiles.csv columns x, h, u_surf, u_base (m, m/s) at the last output time."""
    with open(run / "profiles.csv") as fh:
        rows = list(csv.DictReader(fh))
    last = [r for r in rows if r["t"] == rows[-1]["t"]]
    return {k: np.array([float(r[k]) if r[k] not in ("", "nan") else np.nan for r in last])
            for k in ("x", "h", "u_surf", "u_base")}


def figure(runs: Path, out: Path) -> Path:
    """Three panels (h, u_surf, u_b against x) of the variants found under ``runs``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(6.5, 7.5), sharex=True)
    for name, label in VARIANTS.items():
        if not (runs / name / "profiles.csv").is_file():
            continue
        p = last_profile(runs / name)
        for ax, key in zip(axes, ("h", "u_surf", "u_base")):
            ax.plot(p["x"], p[key], label=label)
    for ax, text in zip(axes, ("depth h (m)", "surface velocity (m/s)", "bed velocity (m/s)")):
        ax.set_ylabel(text)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("x (m)")
    axes[0].legend(fontsize=8)
    fig.suptitle("coarse chute at t/T = 2.2: rheologies and bed laws")
    fig.tight_layout()
    from femchute.rundir import RunDirectory
    from femchute.plots import scheme_note
    made = [RunDirectory(runs / n) for n in VARIANTS if (runs / n / "case.toml").is_file()]
    if made:                    # which scheme and mesh made the runs (Voellmy: no Coulomb)
        fig.text(0.995, 0.003, "femchute: " + scheme_note(made), ha="right", va="bottom",
                 fontsize=6, color="0.45")
    out.mkdir(parents=True, exist_ok=True)
    path = out / "chute_rheologies.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=Path, default=Path("runs/variants"))
    ap.add_argument("--figures", type=Path, default=Path("docs/figures"))
    args = ap.parse_args(argv)
    print(figure(args.runs, args.figures))


if __name__ == "__main__":
    main()
