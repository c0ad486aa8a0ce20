"""`python -m verification compare` on a Coulomb layer: FEM and FD differ by the FD's
first-order friction term and the difference halves with the mesh.

The FD takes the bed pressure half a cell up (eq. 20), so its friction is short by the factor
(1 − dz/(2h)) and its mean velocity runs ahead by g tan δ cos ζ dz/(2h) t (docs/theory-fd.md,
"Expected differences from the FEM"); the FEM gains exactly g (sin ζ − tan δ cos ζ) per unit
time (tests/test_layers.py).  After t = 0.01 s on nz = 20 (dz/(2h) = 0.025) that is
8.1e-4 m/s on ū ≈ 1.04 m/s: relative 7.8e-4."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from femchute.rundir import SUMMARY_KEYS, SUMMARY_OPTIONAL_KEYS, RunDirectory, check_summary

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "verification" / "fd-layer-coulomb.toml"


def test_compare_layer_difference_is_the_fd_friction_term(tmp_path):
    out = tmp_path / "cmp"
    r = subprocess.run([sys.executable, "-m", "verification", "compare", str(CASE),
                        "--set", "time.end=0.01", "--set", "output.every=0.005",
                        "--refine", "1", "--out", str(out)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "difference shrinks under refinement" in r.stdout
    levels = json.loads((out / "compare.json").read_text())["levels"]
    g, zeta, delta, h, t = 9.81, math.radians(45), math.radians(25), 0.05, 0.01
    a = g * (math.sin(zeta) - math.tan(delta) * math.cos(zeta))
    for level in levels:
        dz = h / level["nz"]
        excess = g * math.tan(delta) * math.cos(zeta) * dz / (2 * h) * t
        predicted = excess / (1.0 + a * t)
        # 5 %: the relative L2 over x of a uniform difference equals the pointwise one; what is
        # left is the FD's O(dz²) profile error inside the depth mean
        assert level["rel_l2"]["u_mean"] == pytest.approx(predicted, rel=0.05)
        assert level["rel_l2"]["h"] == 0.0
    ratio = levels[0]["rel_l2"]["u_mean"] / levels[1]["rel_l2"]["u_mean"]
    assert ratio == pytest.approx(2.0, rel=0.02)
    for name in ("compare.csv", "compare.png"):
        assert (out / "level0" / name).is_file()
    # both solvers write one summary schema (docs/outputs.md)
    fem, fd = (RunDirectory(out / "level0" / s) for s in ("fem", "fd"))
    assert check_summary(fem.summary)["solver"] == "femchute-fem"
    assert check_summary(fd.summary)["solver"] == "fd-mac"
    assert set(fem.summary) - set(SUMMARY_OPTIONAL_KEYS) == set(SUMMARY_KEYS)
    assert set(fd.summary) - set(SUMMARY_OPTIONAL_KEYS) == set(SUMMARY_KEYS)
    assert fem.summary["t_end_hat"] == pytest.approx(fd.summary["t_end_hat"], rel=1e-12)
