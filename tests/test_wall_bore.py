"""The depth-averaged answers of cases/studies/dam_break_wall.py (docs/validation.md, "The
bore reflected by a wall"), each against what defines it: the jump conditions' mass and
momentum balances, the weak-bore limit, the pressure-impulse series, the shallow-water
solver's conservation and Ritter's dam-site state, and the bore trackers on profiles whose
answer is known."""
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "dam_break_wall", ROOT / "cases" / "studies" / "dam_break_wall.py")
bore = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bore)

G = 9.81


@pytest.mark.parametrize("h1,u1", [(0.02, 0.4), (0.01, 0.61), (0.05, 2.0)])
def test_reflected_bore_balances_mass_and_momentum(h1, u1):
    h2, c = bore.reflected_bore(h1, u1, G)
    assert h2 > h1 and c > 0
    assert h1 * (u1 + c) == pytest.approx(h2 * c, rel=1e-12)
    assert h1 * (u1 + c) ** 2 + G * h1**2 / 2 == pytest.approx(h2 * c**2 + G * h2**2 / 2,
                                                              rel=1e-12)


def test_a_weak_reflected_bore_is_a_long_wave():
    """u1 → 0: h2 → h1 and c → √(g h1), the speed of a long wave into water at rest; to first
    order c = √(g h1) − u1/4 and h2 = h1 + u1 √(h1/g) (the linearised balances)."""
    h1, u1 = 0.02, 1e-4
    h2, c = bore.reflected_bore(h1, u1, G)
    c1 = math.sqrt(G * h1)
    assert h2 - h1 == pytest.approx(u1 * math.sqrt(h1 / G), rel=1e-3)
    assert c - c1 == pytest.approx(-u1 / 4, rel=1e-2)


def test_the_stream_case_numbers():
    """The numbers written in cases/release/stream-wall.toml and docs/validation.md."""
    h2, c = bore.reflected_bore(0.02, 0.4, G)
    assert (round(1e3 * h2, 2), round(c, 4)) == (40.93, 0.3821)
    assert bore.impulse_of_impact(1.0, 1.0, 1.0) == pytest.approx(
        16 / math.pi**3 * 7 / 8 * 1.2020569031595942, rel=1e-8)       # (7/8) ζ(3)


def test_shallow_water_keeps_the_mass_and_gives_ritters_dam_site_depth():
    """Before the rarefaction comes back from x = 0 (t < a/√(g h0)) and the front reaches the
    wall, the depth at the dam site is 4 h0/9 (Ritter 1892); the volume is kept to round-off
    with reflecting walls; first order on 1500 cells: 1 % at the dam site."""
    h0, a = 0.05, 0.1
    t = [0.05, 0.12]
    x, H, Q = bore.shallow_water(h0, a, 0.3, t, cells=1500, g=G)
    dx = x[1] - x[0]
    np.testing.assert_allclose(H.sum(axis=1) * dx, h0 * a, rtol=1e-12)
    assert np.interp(a, x, H[1]) == pytest.approx(4 * h0 / 9, rel=1e-2)
    assert np.all(H[:, -1] == 0.0)                       # the front has not reached the wall


def test_the_trackers_find_a_known_bore():
    """A step from h1 to h2 at x = 0.2 (with a linear ramp over one column) on the columns of
    the dam-break case: the level crossing and the steepest-rise tracker put it there."""
    cols = (np.arange(80) + 0.5) * 0.005
    h1, h2, xb = 0.01, 0.03, 0.2
    h = np.where(cols < 0.3, np.clip(h1 + (h2 - h1) * (cols - xb + 0.0025) / 0.005, h1, h2),
                 0.0)
    u = np.where(cols < xb, 0.5, 0.0)
    assert bore.level_crossing(cols, h, 0.5 * (h1 + h2), 0.3) == pytest.approx(xb, abs=1e-12)
    found = bore.track_bore(cols, h, u, 0.3)
    assert found[0] == pytest.approx(xb, abs=0.0025)
    assert found[1:] == pytest.approx((h1, 0.5, h2))
    track = np.column_stack([np.linspace(0, 1, 11), 0.3 - 0.25 * np.linspace(0, 1, 11)])
    assert bore.bore_speed(track, 0.0, 1.0) == pytest.approx(0.25)


def test_the_shipped_wall_cases_resolve():
    """The two cases load, their walls stand the whole domain height (nothing overtops) and
    the stream's wall is one column thick at x = 0.3 m."""
    from femchute.cases import load_case
    from femchute.walls import resolve_walls
    for name in ("stream-wall", "dam-break-wall"):
        case = load_case(ROOT / "cases" / "release" / f"{name}.toml")
        g, m = case.geometry, case.mesh
        (w,) = resolve_walls(case.walls, np.linspace(0, g.length, m.nx + 1),
                             np.linspace(0, g.height, m.nz + 1))
        assert w.x_up == pytest.approx(0.3) and w.z_top == pytest.approx(g.height)
        assert w.i1 - w.i0 == 1 and w.condition == "free-slip"
