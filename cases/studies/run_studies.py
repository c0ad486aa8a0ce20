"""Run the paper's parameter studies (Figs. 10, 17, 18, 19) and plot them.

    python cases/studies/run_studies.py [--workers 2] [--coarse] [--out runs/studies]
                                        [--figures docs/figures] [--scheduler ADDRESS]
                                        [--only fig10 ...] [--plots-only]

Each ``cases/studies/*.toml`` names a figure, the parameter and one or more sweeps (base case
relative to the study file, ``--vary`` list, optional ``set`` overrides).  Every sweep is a
``femchute sweep`` (femchute.sweep.run_sweep) into ``OUT/<study>/<sweep name>/``; a rerun skips
finished variants.  ``--coarse`` uses the ``-coarse`` version of each base case (50 x 12 cells).
The figures go to ``FIGURES/<figure>_<study>.png``; Fig. 10 also gets its fit
(H/H = a tan(delta)^n + b) printed and written to ``FIGURES/fig10_fit.json``.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
import time
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent


def load_studies(only=None):
    studies = []
    for path in sorted(HERE.glob("*.toml")):
        spec = tomllib.loads(path.read_text())
        if "sweep" not in spec:         # a case file of another study (column-collapse-dcm.toml)
            continue
        spec["name"] = path.stem
        spec["path"] = path
        if only and spec["figure"] not in only and spec["name"] not in only:
            continue
        studies.append(spec)
    return studies


def slug(text):
    s = text.lower().replace("δ", "d").replace("°", "")
    return re.sub(r"[^a-z0-9]+", "-", s).strip("-")


def base_case(study, sweep, coarse):
    base = (study["path"].parent / sweep["base"]).resolve()
    if coarse:
        base = base.with_name(base.stem + "-coarse.toml")
    return base


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", help="Dask scheduler address (default: local process pool)")
    ap.add_argument("--coarse", action="store_true", help="use the -coarse base cases")
    ap.add_argument("--out", default="runs/studies", help="sweep directories")
    ap.add_argument("--figures", default=str(HERE.parent.parent / "docs" / "figures"))
    ap.add_argument("--only", nargs="*", help="figures or study names to run (default all)")
    ap.add_argument("--plots-only", action="store_true", help="plot finished sweeps only")
    ap.add_argument("--set", action="append", default=[], help="override for every run")
    args = ap.parse_args(argv)

    from femchute import plots
    from femchute.sweep import read_sweep, run_sweep

    out = Path(args.out)
    figs = Path(args.figures)
    figs.mkdir(parents=True, exist_ok=True)
    failed = 0
    for study in load_studies(args.only):
        tables = {}
        for sw in study["sweep"]:
            d = out / study["name"] / sw.get("name", slug(sw["label"]))
            if not args.plots_only:
                t0 = time.perf_counter()
                print(f"== {study['name']}: {sw['label']} ({base_case(study, sw, args.coarse)})",
                      flush=True)
                rows = run_sweep(base_case(study, sw, args.coarse), sw["vary"], d,
                                 workers=args.workers, scheduler=args.scheduler,
                                 overrides=list(sw.get("set", [])) + args.set)
                failed += sum(r.get("status") != "finished" for r in rows)
                print(f"   {len(rows)} variants in {time.perf_counter() - t0:.0f} s", flush=True)
            if (d / "sweep.csv").exists():
                tables[sw["label"]] = read_sweep(d / "sweep.csv")
        if not tables:
            continue
        png = figs / f"{study['figure']}_{study['name'].split('-', 1)[1]}.png"
        if study["figure"] == "fig10":
            fit = plots.fig10(tables, png)
            (figs / "fig10_fit.json").write_text(json.dumps(fit, indent=2) + "\n")
            print(f"   Fig. 10 fit: a = {fit['a']:.4g}, b = {fit['b']:.4g}, n = {fit['n']:.4g} "
                  f"(paper 0.19, 0.38, 1.3); {png}", flush=True)
        else:
            plots.parameter_study(tables, study["parameter"], png, title=study.get("title"))
            print(f"   {png}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
