"""The paper's method and femchute's default side by side on the five paper cases.

    for c in no-slip free-slip coulomb-d15 coulomb-d25 coulomb-d35; do
        femchute run cases/paper/$c.toml --out runs/paper/$c --quiet
        femchute run cases/paper/method/$c.toml --out runs/method/$c --quiet; done
    python cases/studies/method_vs_default.py --default runs/paper --method runs/method

The default scheme is cut cells with the stick Coulomb model (cases/paper/); the paper's
method is the MAC staircase (every cell holding a marker is full) with the paper's Coulomb
law (12) (cases/paper/method/).  Printed as a Markdown table, in the paper's scales (29):
the channel-mean depth 𝓗/H, ū/U over x̂ ≥ 0.95, the channel-mean shear rate γ̄ᶜ H/U, the bed
velocity u_b/U at x̂ = 0.5 (interpolated between column centres), all at the case's end, and
the run's wall time from its summary.json (which depends on what else ran on the machine).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

CASES = ("no-slip", "free-slip", "coulomb-d15", "coulomb-d25", "coulomb-d35")


def scalars(run_dir: Path) -> dict:
    """The compared quantities of one finished run directory."""
    from femchute.rundir import RunDirectory
    from femchute.scales import Scales
    from femchute.sweep import run_scalars
    s = run_scalars(run_dir)
    run = RunDirectory(run_dir)
    sc = Scales.of(run.case)
    p = run.rows_at("profiles")
    s["u_base_mid_hat"] = float(np.interp(0.5 * sc.L, p["x"], p["u_base"])) / sc.U
    s["steps"] = run.summary.get("steps")
    return s


def table(default_dir: Path, method_dir: Path) -> str:
    rows = ["| case | scheme | 𝓗/H | ū_out/U | γ̄ᶜ H/U | u_b/U at x̂ = 0.5 | steps | wall (s) |",
            "|---|---|---|---|---|---|---|---|"]
    for c in CASES:
        for label, d in (("default (cut cells, stick)", default_dir),
                         ("paper's method (staircase, eq. 12)", method_dir)):
            if not (d / c / "summary.json").exists():
                rows.append(f"| {c} | {label} | (no run in {d / c}) | | | | | |")
                continue
            s = scalars(d / c)
            rows.append(f"| {c} | {label} | {s['h_channel_mean_hat']:.4f} | "
                        f"{s['u_mean_out_hat']:.4f} | {s['gamma_mean_hat']:.4f} | "
                        f"{s['u_base_mid_hat']:.4f} | {s['steps']} | "
                        f"{s['wall_time_s']:.1f} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--default", type=Path, default=Path("runs/paper"),
                    help="directory of the default-scheme runs (one subdirectory per case)")
    ap.add_argument("--method", type=Path, default=Path("runs/method"),
                    help="directory of the paper's-method runs")
    a = ap.parse_args(argv)
    print(table(a.default, a.method))
    return 0


if __name__ == "__main__":
    sys.exit(main())
