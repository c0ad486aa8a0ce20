"""The examples of docs/extending.md: a bed law, a rheology and a time stepper defined outside
femchute, each registered under a new name and checked against an exact answer.

Each script runs in a subprocess (its registration must not leak into this test process,
where tests/test_time_order.py checks every registered stepper) and prints its numbers and
``CHECK PASSED``.  The tolerances are the scripts' own, derived in their docstrings; here
they are checked again from the printed numbers:

* custom_bed_law.py: a linear-drag bed, k u_b = g sin ζ h; the steady film is quadratic, in
  the Q2–Q1 space, so the error is round-off (< 1e-9 relative, as for custom_pair.py);
* custom_rheology.py: a power-law fluid ν + K|D|; its film is not a polynomial, so the Q2
  error falls as Δz³: pair rates over nz = 8, 16, 32 within 3 ± 0.5 (orders 2 and 4 fail);
* custom_stepper.py: extrapolated backward Euler; the free-slip layer's uniform acceleration
  to round-off (< 1e-10), and the Nusselt film's surface deficit after N steps equal to
  (32/π³) R(z₁)^N within 1 % (mode 2 and the Q2 eigenvalue error are below 1e-4 of it;
  the exact e^{−z} would give 0.81, backward Euler 5.1).
"""
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(script):
    out = subprocess.run([sys.executable, str(ROOT / "examples" / script)],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.rstrip().endswith("CHECK PASSED"), out.stdout
    return out.stdout


def numbers(pattern, text):
    found = re.findall(pattern, text)
    assert found, (pattern, text)
    return [float(v) for v in (found[0] if isinstance(found[0], tuple) else found)]


def test_custom_bed_law_is_registered_and_exact():
    out = run("custom_bed_law.py")
    assert "linear-drag" in out.splitlines()[0]                 # next to the shipped laws
    assert "bed law linear-drag:" in out                        # the case used the new law
    errs = numbers(r"error u ([\d.e+-]+), w ([\d.e+-]+), p ([\d.e+-]+)", out)
    assert max(errs) < 1e-9


def test_custom_rheology_converges_at_third_order():
    out = run("custom_rheology.py")
    assert "power-law" in out.splitlines()[0]
    rates = numbers(r"pair rates \[([\d.]+) ([\d.]+)\]", out)
    assert all(abs(r - 3.0) < 0.5 for r in rates), rates
    errors = [float(e) for e in re.findall(r"relative max error ([\d.e+-]+)", out)]
    assert len(errors) == 3 and errors[-1] < errors[0]


@pytest.mark.parametrize("check", ["free-slip", "film"])
def test_custom_stepper_is_exact_where_it_must_be(check, stepper_output):
    if check == "free-slip":
        (err,) = numbers(r"free-slip layer .* relative max error ([\d.e+-]+)", stepper_output)
        assert err < 1e-10
    else:
        (ratio,) = numbers(r"ratio ([\d.]+);", stepper_output)
        assert abs(ratio - 1.0) < 0.01


@pytest.fixture(scope="module")
def stepper_output():
    out = run("custom_stepper.py")
    assert "extrapolated-euler" in out.splitlines()[0]
    return out
