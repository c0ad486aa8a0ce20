"""The comparison of cases/validation/column_collapse_dcm.py: its definitions reproduce the
numbers the peer's own run reported (fronts where h falls below 0.01 H0 and the profile errors
against the contact-dynamics profiles), so a femchute run is measured exactly as the peer was."""
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location(
    "column_collapse_dcm", ROOT / "cases" / "validation" / "column_collapse_dcm.py")
dcm = importlib.util.module_from_spec(spec)
spec.loader.exec_module(dcm)

#: the peer's fronts (H0) at t* = 1…4 as reported with its run (Basilisk, H0/25.6, "the last
#: x with h > 0.01 H0" on its cell centres): the script interpolates the crossing between
#: the centres, so the two agree to half a cell, 1/51.2 H0
PEER_FRONTS = {0.5: (2.39, 3.17, 3.64, 3.86), 6.26: (0.52, 1.18, 1.61, 1.80)}
#: and its profile errors ∫|h − h_DCM|/∫h_DCM (its README: computed on the sides' own bins;
#: the script averages the two halves first, which changes them by up to 0.02)
PEER_ERRORS = {0.5: (0.042, 0.044, 0.045, 0.026), 6.26: (0.111, 0.122, 0.131, 0.124)}


@pytest.mark.parametrize("a", [0.5, 6.26])
def test_the_peer_measured_as_it_reported(a):
    ref, peer = dcm.dcm_profiles(a), dcm.peer_profiles(a)
    for k, (front, error) in enumerate(zip(PEER_FRONTS[a], PEER_ERRORS[a]), start=1):
        mine = dcm.at_time(peer, k)
        assert dcm.front(*mine) == pytest.approx(front, abs=1 / 51.2)
        assert dcm.profile_error(*mine, ref[k]) == pytest.approx(error, abs=0.02)


def test_front_interpolates_the_threshold_crossing():
    x = np.array([0.0, 1.0, 2.0, 3.0])
    h = np.array([0.5, 0.21, 0.01 - 0.2, 0.0])
    assert dcm.front(x, h) == pytest.approx(1.5)      # (0.21 - 0.01)/(0.21 + 0.19)
    assert dcm.front(x, np.full(4, 0.5)) == 3.0


@pytest.mark.parametrize("variant", sorted(dcm.PEER_VARIANTS))
def test_every_shipped_peer_variant_has_the_compared_times(variant):
    """The peer's variants (docs/validation.md, "Is the peer converged?") are read as its own
    run is: profiles at t* = 1…4 on its cell centres, mass as the column (area a⁻¹ H0²)."""
    files = sorted((ROOT / "cases" / "validation").glob(f"peer-basilisk-a*-{variant}.csv"))
    assert files, variant
    for path in files:
        a = 0.5 if "a0.5" in path.name else 6.26
        prof = dcm.peer_profiles(a, variant)
        x0, h0 = dcm.at_time(prof, 0.25)
        area = np.sum(h0) * (x0[1] - x0[0])        # cell-centred column sums, units of H0²
        # the column's area H0²/a as the peer's grid holds it (1.3 % short on H0/12.8)
        assert area == pytest.approx(1 / a, rel=0.02)
        for k in (1, 2, 3, 4):
            x, h = dcm.at_time(prof, k)
            # and kept by its VOF advection (its own run: within 1e-4)
            assert np.sum(h) * (x[1] - x[0]) == pytest.approx(area, rel=1e-3)


spec_ar = importlib.util.spec_from_file_location(
    "aspect_ratio", ROOT / "cases" / "studies" / "aspect_ratio.py")
aspect = importlib.util.module_from_spec(spec_ar)
spec_ar.loader.exec_module(aspect)


def test_the_aspect_ratio_study_takes_the_dcm_grains_and_whole_cells():
    """H0/d is the DCM's at its three columns and log-linear between; each variant's domain is
    a whole number of cells of H0/25.6 and its floor is d sqrt(g d)."""
    for a, n in aspect.DCM_H0_OVER_D.items():
        assert aspect.h0_over_d(a) == pytest.approx(n, rel=1e-12)
    mid = math.sqrt(0.5 * 1.42)                         # the geometric mean of 0.5 and 1.42
    assert aspect.h0_over_d(mid) == pytest.approx(math.sqrt(30.0 * 65.0), rel=1e-12)
    for a in aspect.ASPECTS:
        sets = dict(o.split("=") for o in aspect.overrides(a))
        d, nx = float(sets["material.grain_diameter"]), int(sets["mesh.nx"])
        assert float(sets["geometry.length"]) == pytest.approx(nx * aspect.CELL, rel=1e-9)
        assert float(sets["material.viscosity"]) == pytest.approx(d * math.sqrt(9.81 * d),
                                                                  rel=1e-9)
        # the domain holds the deposit of the authors' continuum runs, run-out about 2.2 a
        assert nx * aspect.CELL > (1.0 + 2.2 * a) * aspect.H0 / a


def test_the_stop_time_is_that_of_the_criterion_for_every_larger_threshold():
    """The rule of time.stop_kinetic_energy on a per-step series: the first output time whose
    interval stayed below f × the running peak at every step."""
    t = np.arange(1, 41) * 0.025                        # 4 steps per output interval of 0.1
    energy = np.where(t <= 0.3, 1.0, 10.0 ** (-(t - 0.3) / 0.1))   # peak 1, a decade per 0.1
    assert aspect.stop_time(t, energy, 0.1, 1e-2) == pytest.approx(0.6)   # (0.5, 0.6] < 1e-2
    assert aspect.stop_time(t, energy, 0.1, 1e-3) == pytest.approx(0.7)
    assert math.isnan(aspect.stop_time(t, energy, 0.1, 1e-12))
