"""How honest is the progress bar's time left?  Records a run's wall clock at every step and
compares what each estimator would have said with the time that was really left.

    python bench/progress_eta.py                       # the paper's 200x40 Coulomb chute
    python bench/progress_eta.py --mesh 100x25

Estimators, each fed the (wall, simulated time) of every step as femchute.progress is:

  recent   femchute.progress.Progress.time_left: simulated time left over the rate of the
           last quarter of the elapsed wall time (the one femchute prints; while that rate
           falls the line says "left ≥", and the script counts how often that was so)
  mean     the mean rate since the start
  ema      tqdm's default: an exponential moving average (smoothing 0.3) of the rate between
           updates at least 0.1 s apart (tqdm.std.EMA, mininterval 0.1 s)

Printed: the largest |estimate − truth| / truth over the steps after the first tenth of the
simulated time (the target: within 25 %), and the ratio estimate/truth at 10, 25,
50 and 75 % of the run.
"""
from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "paper" / "coulomb-d25.toml"


class Recorder:
    """A progress sink that keeps (wall, t) of every step."""

    def __init__(self):
        self.samples = []

    def update(self, t, t_end, dt, steps):
        self.samples.append((time.perf_counter(), t))

    def close(self):
        pass


def record(nx, nz):
    from femchute.run import run_simulation
    from femchute.cases import case_to_toml, load_case, parse_case
    from femchute.simulation import build
    d = tomllib.loads(case_to_toml(load_case(CASE)))
    d["mesh"]["nx"], d["mesh"]["nz"] = nx, nz
    case = parse_case(d)
    sim = build(case)
    rec = Recorder()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_simulation(sim, Path(tmp) / "run", progress=rec, force=True)
    return case, t0, rec.samples


def estimates(case, t0, samples):
    """{name: [(t, estimate, truth)]} over the steps."""
    from femchute.progress import Progress
    t_end = case.time.end
    wall_end = samples[-1][0]
    clock = iter([w for w, _ in samples])
    p = Progress(case, stream=open(os.devnull, "w"), clock=lambda: next(clock))
    p.start = t0
    out = {"recent": [], "mean": [], "ema": []}
    flags = []
    ema_dn = ema_dt = 0.0
    calls = 0
    last_w, last_t = t0, 0.0
    for w, t in samples:
        truth = wall_end - w
        left = p.time_left(w, t, t_end)
        out["recent"].append((t, left, truth))
        flags.append((t, p.slowing, left, truth))
        out["mean"].append((t, (t_end - t) * (w - t0) / t if t > 0 else math.inf, truth))
        if w - last_w >= 0.1:
            calls += 1
            ema_dn = 0.3 * (t - last_t) + 0.7 * ema_dn
            ema_dt = 0.3 * (w - last_w) + 0.7 * ema_dt
            last_w, last_t = w, t
        rate = ema_dn / ema_dt if ema_dt > 0 else 0.0     # (bias correction cancels)
        out["ema"].append((t, (t_end - t) / rate if rate > 0 else math.inf, truth))
    return out, flags


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mesh", default="200x40")
    a = ap.parse_args(argv)
    nx, nz = (int(v) for v in a.mesh.lower().split("x"))
    print(f"case {CASE.relative_to(ROOT)} on {nx}x{nz}; load average "
          f"{os.getloadavg()[0]:.2f} at start")
    case, t0, samples = record(nx, nz)
    t_end = case.time.end
    print(f"{len(samples)} steps, {samples[-1][0] - t0:.1f} s wall; load average "
          f"{os.getloadavg()[0]:.2f} at the end")
    print(f"{'estimator':10s} {'max error after 10 %':>22s}" + "".join(
        f"{'est/true at ' + str(int(100 * f)) + '%':>18s}" for f in (0.1, 0.25, 0.5, 0.75)))
    est, flags = estimates(case, t0, samples)
    for name, rows in est.items():
        late = [abs(e - tr) / tr for t, e, tr in rows if t >= 0.1 * t_end and tr > 1.0]
        line = f"{name:10s} {max(late) if late else math.nan:22.1%}"
        for f in (0.1, 0.25, 0.5, 0.75):
            t, e, tr = next(r for r in rows if r[0] >= f * t_end)
            line += f"{e / tr:18.2f}"
        print(line)
    late = [(s, e, tr) for t, s, e, tr in flags if t >= 0.1 * t_end and tr > 1.0]
    off = [(s, e, tr) for s, e, tr in late if abs(e - tr) > 0.25 * tr]
    print(f"recent, after the first tenth: {len(late)} steps; estimate off by more than 25 % "
          f"at {len(off)}, of which printed as a lower bound ('left ≥') "
          f"{sum(1 for s, e, tr in off if s and e < tr)}; printed 'left ≥' although not below "
          f"the truth: {sum(1 for s, e, tr in late if s and e >= tr)}")


if __name__ == "__main__":
    main()
