"""Print the measured convergence rates of every registered scheme as a Markdown table
(the tables of docs/rates.md):

    python examples/rates_table.py > rates.txt

Spatial: the manufactured steady Oseen solution of tests/test_manufactured.py (variable ν,
w = 0 and the pressure-coupled Coulomb term on the bed) on meshes 4, 8, 16, 32; the fitted
slope of log error against log h over the four meshes, and the rate of the last pair
(16 → 32).  Temporal: the Newtonian no-slip film from rest of tests/test_time_order.py
(N = 5 … 40 steps to T = 0.05 s against a BDF2 reference with 640 steps).
"""
import contextlib
import io
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from femchute.discretisation import schemes          # noqa: E402
from femchute.stepper import steppers                # noqa: E402
from test_manufactured import NS, solve_manufactured  # noqa: E402
import test_time_order as tto                        # noqa: E402

KEYS = ("velocity_L2", "velocity_H1", "pressure_L2")


def spatial():
    print("| scheme | c_F | u L2 fit (last pair) | u H1 fit (last pair) | p L2 fit (last pair) "
          "| expected | u L2 error at 32² |")
    print("|---|---|---|---|---|---|---|")
    h = 1.0 / np.array(NS)
    for name in sorted(schemes()):
        exp = schemes()[name].expected_rates
        for c_f in (0.0, 0.4):
            errs = [solve_manufactured(name, n, c_f=c_f) for n in NS]
            cells = []
            for key in KEYS:
                e = np.array([er[key] for er in errs])
                fit = np.polyfit(np.log(h), np.log(e), 1)[0]
                cells.append(f"{fit:.2f} ({np.log2(e[-2] / e[-1]):.2f})")
            expected = "/".join(f"{exp.get(k, float('nan')):g}" for k in KEYS)
            print(f"| {name} | {c_f} | " + " | ".join(cells)
                  + f" | {expected} | {errs[-1]['velocity_L2']:.2e} |", flush=True)


def temporal():
    print("\n| time scheme | steps | pair rates (5→10, 10→20, 20→40) | fitted order | "
          "declared order | error at N = 40 |")
    print("|---|---|---|---|---|---|")
    ref = tto.film("bdf2", 640)[1]
    for name in sorted(steppers()):
        for vary in ((False, True) if name == "bdf2" else (False,)):
            with contextlib.redirect_stdout(io.StringIO()):   # observed() prints a log line
                slope, pairs, e = tto.observed(name, ref, vary=vary)
            kind = "±50 % varying" if vary else "constant"
            print(f"| {name} | {kind} | {', '.join(f'{p:.2f}' for p in pairs)} | {slope:.2f} "
                  f"| {steppers()[name].order} | {e[-1]:.2e} |", flush=True)


if __name__ == "__main__":
    spatial()
    temporal()
