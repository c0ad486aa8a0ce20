"""A quick look at the paper's chute: a short coarse run, depth and velocities along x.

Runs ``cases/paper/coulomb-d25-coarse.toml`` (Coulomb bed, delta = 25 deg, the paper's law,
50 x 12 cells) to t = 0.2 s with an override, exactly as

    femchute run cases/paper/coulomb-d25-coarse.toml --set time.end=0.2 --out DIR

would, then reads the run directory's ``profiles.csv`` and plots, at the last output time, the
flow depth h (from the markers) and the mean, surface and bed velocities along the channel.
At t = 0.2 s (t/T = 0.63) the front has travelled about 0.3 m; behind it the flux h ū
approaches the inflow flux h_in ū_in (grey, right axis).  The run directory
(``chute_quicklook-run``) and the figure go to $FEMCHUTE_EXAMPLES_OUT (default
<tmp>/femchute-examples).
"""
import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from femchute.cases import load_case  # noqa: E402
from femchute.rundir import read_csv  # noqa: E402
from femchute.run import run_case  # noqa: E402

OUT = Path(os.environ.get("FEMCHUTE_EXAMPLES_OUT",
                          Path(tempfile.gettempdir()) / "femchute-examples"))
CASE = Path(__file__).resolve().parent.parent / "cases" / "paper" / "coulomb-d25-coarse.toml"


def main():
    case = load_case(CASE, ["time.end=0.2", "output.fields=false"])
    run_dir = OUT / "chute_quicklook-run"
    summary = run_case(case, run_dir, quiet=True, force=True)
    print(f"{summary['status']}: t = {summary['t_end']:.3g} s in {summary['steps']} steps, "
          f"{summary['wall_time_s']:.1f} s; mass balance error "
          f"{summary['mass_balance']['relative_error']:.2%} of the inflow")

    prof = read_csv(run_dir / "profiles.csv")
    t_last = prof["t"].max()
    at = prof["t"] == t_last
    x, h = prof["x"][at], prof["h"][at]
    wet = h > 0

    fig, (ax_h, ax_u) = plt.subplots(2, 1, figsize=(6.4, 5.6), sharex=True)
    ax_h.fill_between(x, 0.0, h * 100, color="0.8", step=None)
    ax_h.plot(x, h * 100, "k-")
    ax_h.set_ylabel("flow depth h (cm)")
    ax_h.set_title(f"{case.case.name}: t = {t_last:.3g} s")
    for col, label, style in (("u_surf", "surface", "-"), ("u_mean", "depth mean", "--"),
                              ("u_base", "bed (slip)", ":")):
        ax_u.plot(x[wet], prof[col][at][wet], style, label=label)
    flux = np.where(wet, h * np.nan_to_num(prof["u_mean"][at]), np.nan)
    ax_q = ax_u.twinx()
    ax_q.plot(x, flux, color="tab:grey", lw=0.8)
    ax_q.axhline(case.inflow.height * case.inflow.mean_velocity, color="tab:grey", lw=0.5,
                 ls="-.")
    ax_q.set_ylabel("flux h ū (m²/s), inflow dash-dotted", color="tab:grey", fontsize=8)
    ax_u.set_xlabel("x (m)")
    ax_u.set_ylabel("velocity (m/s)")
    ax_u.legend(fontsize=8, loc="center right")
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "chute_quicklook.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
