"""The sliding block of cases/studies/curved_runout.py: without the centripetal term its
energy balance gives the classical travel angle tan α = tan δ exactly (the ODE is integrated
with rtol 1e-10, so 1e-8 is the tolerance of the integration, not of the model); with it
the block stops sooner on a concave bend."""
import math
import sys
from pathlib import Path

import pytest

from femchute.bed_geometry import BedCurve, Bend

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "cases" / "studies"))
from curved_runout import centre_of_mass, sliding_block, true_plane  # noqa: E402


@pytest.mark.parametrize("delta", [20.0, 25.0, 30.0])
def test_the_block_without_the_centripetal_term_has_the_travel_angle_of_its_friction(delta):
    bed = BedCurve(40.0, [Bend(1.0, 0.6, 0.0)])
    mu = math.tan(math.radians(delta))
    s0 = 0.15
    s1 = sliding_block(bed, s0, mu, centripetal=False)
    (x0, z0), (x1, z1) = true_plane(bed, s0), true_plane(bed, s1)
    assert (z0 - z1) / (x1 - x0) == pytest.approx(mu, rel=1e-8)
    assert sliding_block(bed, s0, mu, centripetal=True) < s1


def test_the_centre_of_mass_of_a_uniform_layer_on_a_straight_bed():
    """Depth h on 0 ≤ s ≤ 1 of a straight 30° bed: the centroid is (s, n) = (0.5, h/2)."""
    import numpy as np
    bed = BedCurve(30.0)
    s = np.linspace(0.0, 1.0, 101)
    x, z = centre_of_mass(bed, s, np.full_like(s, 0.1))
    xe, ze = true_plane(bed, 0.5, 0.05)
    assert (x, z) == pytest.approx((float(xe), float(ze)), abs=1e-12)


def test_the_bore_tracker_finds_a_known_bore_in_a_jagged_profile():
    """A stream h1 = 0.04 m at u1 = 1 m/s meeting a pile h2 = 0.15 m at rest at s = 1.5 m
    before a wall at 1.9 m, on 2 cm columns, the pile's surface jagged by ±1 cm column to
    column (the deposit of cases/curved/chute-runout.toml): the velocity falls from 1 to 0
    between the columns at 1.49 and 1.51 m, so u1/2 is crossed half-way, at 1.50 m exactly;
    h1, u1 are exact (the stream is flat) and h2, the mean of 18 columns of the sawtooth from
    1.54 m to the wall, is its level exactly."""
    import numpy as np
    from curved_runout import bore_in_profile
    s = (np.arange(150) + 0.5) * 0.02
    h = np.where(s < 1.5, 0.04, 0.15 + 0.01 * (-1.0) ** np.arange(150))
    u = np.where(s < 1.5, 1.0, 0.0)
    s_b, h1, u1, h2 = bore_in_profile(s, h, u, 1.9)
    assert s_b == pytest.approx(1.5, abs=1e-12)
    assert (h1, u1) == pytest.approx((0.04, 1.0), abs=1e-12)
    assert h2 == pytest.approx(0.15, abs=1e-12)
