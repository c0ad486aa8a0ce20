"""examples/custom_pair.py registers a pair from outside the package and solves a layer with it."""
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_custom_pair_example_runs_and_checks():
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "custom_pair.py")],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "q2q1-gauss5" in out.stdout.splitlines()[0]          # registered next to the others
    assert "scheme q2q1-gauss5: intorder 8" in out.stdout       # the case used the new pair
    errs = [float(v) for v in re.findall(r"error u ([\d.e+-]+), p ([\d.e+-]+)", out.stdout)[0]]
    assert max(errs) < 1e-9                                      # exact film, to round-off
    assert out.stdout.rstrip().endswith("CHECK PASSED")
