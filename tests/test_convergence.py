"""femchute converge: observed order, GCI and L2 profile orders from synthetic input, and a
tiny two-level run of the command."""
import csv
import math
from pathlib import Path

import numpy as np
import pytest

from femchute.cli import main
from femchute.convergence import (analyse_values, gci, l2_difference, level_meshes,
                                  observed_order, profile_orders)
from femchute.sweep import time_averaged_profile

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("p_true", [1.0, 2.0, 3.0])
def test_observed_order_of_a_power_law(p_true):
    f = lambda h: 1.5 + 0.7 * h ** p_true            # noqa: E731
    h = [0.04, 0.02, 0.01]
    p, R = observed_order(f(h[0]), f(h[1]), f(h[2]), 2.0)
    assert p == pytest.approx(p_true, rel=1e-10)
    assert 0 < R < 1
    a = analyse_values([f(x) for x in h], h)
    assert a["convergence"] == "monotone"
    assert a["extrapolated"] == pytest.approx(1.5, rel=1e-10)
    # GCI: 1.25 |f1 - f2| / (r^p - 1), and it bounds the true error of f1
    g, g_rel = gci(f(h[1]), f(h[2]), 2.0, p_true)
    assert g == pytest.approx(1.25 * abs(f(h[2]) - f(h[1])) / (2 ** p_true - 1))
    assert g > abs(f(h[2]) - 1.5) and g_rel == pytest.approx(g / f(h[2]))


def test_unequal_ratios_and_oscillation():
    f = lambda h: 2.0 - 0.3 * h ** 2                 # noqa: E731
    h = [0.03, 0.02, 0.0125]                          # r32 = 1.5, r21 = 1.6
    p, _ = observed_order(f(h[0]), f(h[1]), f(h[2]), h[0] / h[1], h[1] / h[2])
    assert p == pytest.approx(2.0, rel=1e-8)
    # oscillatory: signed error (-1)^k C h^p
    g = [2.0 + 0.5 * (-1) ** k * x ** 1.5 for k, x in enumerate([0.04, 0.02, 0.01])]
    p, R = observed_order(*g, 2.0)
    assert R < 0 and math.isfinite(p)
    # divergent: growing differences give a negative order and no GCI
    a = analyse_values([1.0, 1.1, 1.3], [0.04, 0.02, 0.01])
    assert a["convergence"] == "divergent" and a["p"] < 0 and math.isnan(a["gci"])


def test_two_grids_use_the_assumed_order_and_fs3():
    a = analyse_values([1.1, 1.025], [0.02, 0.01], formal_order=1.0)
    assert a["p"] == 1.0 and a["convergence"] == "assumed order"
    assert a["gci"] == pytest.approx(3.0 * 0.075 / 1.0)


def test_l2_difference_order_of_profiles():
    L = 1.0
    exact = lambda x: np.cos(2 * np.pi * x)          # noqa: E731  (flat at the ends)
    hs = [1 / 20, 1 / 40, 1 / 80, 1 / 160]
    profs = []
    for h in hs:
        x = (np.arange(round(1 / h)) + 0.5) * h
        profs.append((x, exact(x) + 3 * h ** 2 * (1 + x ** 2 * (1 - x) ** 2)))
    diffs = [l2_difference(*profs[k], *profs[k + 1], L, n=2000) for k in range(3)]
    p, ps = profile_orders(diffs, hs)
    assert p == pytest.approx(2.0, abs=0.05)
    assert all(q == pytest.approx(2.0, abs=0.1) for q in ps)
    # dry columns (NaN) are left out
    x, f = profs[0]
    g = f.copy()
    g[:5] = np.nan
    assert math.isfinite(l2_difference(x, g, *profs[1], L))


def test_level_meshes():
    assert level_meshes(50, 12, 3, 2.0) == [(50, 12), (100, 24), (200, 48)]
    assert level_meshes(50, 12, 3, 1.5) == [(50, 12), (75, 18), (112, 27)]


def test_converge_command_on_a_tiny_chute(tmp_path, capsys):
    out = tmp_path / "conv"
    args = ["converge", str(ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml"),
            "--levels", "2", "--ratio", "1.5", "--out", str(out), "--set", "mesh.nx=8",
            "--set", "mesh.nz=4", "--set", "time.end=0.1", "--set", "output.fields=false"]
    assert main(args) == 0
    for name in ("convergence.csv", "levels.csv", "convergence.png"):
        assert (out / name).exists()
    text = (out / "convergence.csv").read_text()
    assert text.startswith("quantity,kind,level0,level1,p,")
    assert "h_channel_mean,scalar" in text and "L2(h),l2" in text
    assert "u_base_x25,station" in text and "gamma_mean_x75,station" in text
    from femchute.rundir import RunDirectory
    last = RunDirectory(out / "level-1").rows_at("profiles")
    with open(out / "levels.csv") as f:
        row = list(csv.DictReader(f))[1]
    L = RunDirectory(out / "level-1").case.geometry.length
    assert float(row["h_x75"]) == pytest.approx(float(np.interp(0.75 * L, last["x"], last["h"])),
                                                rel=1e-12)
    assert (out / "level-1" / "case.toml").read_text().count("nx = 12") == 1
    capsys.readouterr()
    assert main(args) == 0                            # resumes: both levels skipped
    assert capsys.readouterr().out.count("finished before, skipped") == 2
    assert main(args[:2] + ["--levels", "1"] + args[4:]) == 2

    # the same levels analysed as time means over t >= 0.05 s (output times 0.064, 0.096,
    # 0.1 s): the channel-mean depth is the mean of those of the three profiles
    capsys.readouterr()
    assert main(args + ["--average-from", "0.05"]) == 0
    from femchute.sweep import _profile_scalars
    run = RunDirectory(out / "level-1")
    times = [t for t in np.unique(run.profiles["t"]) if t >= 0.05]
    assert len(times) == 3
    expect = np.mean([_profile_scalars(run.rows_at("profiles", t), run.case.geometry.length)
                      ["h_channel_mean"] for t in times])
    with open(out / "levels.csv") as f:
        rows = list(csv.DictReader(f))
    assert float(rows[1]["average_from"]) == 0.05
    assert float(rows[1]["h_channel_mean"]) == pytest.approx(expect, rel=1e-12)
    assert main(args + ["--average-from", "0.1"]) == 2      # no window: must be < time.end


def test_time_averaged_profile_means_columns_over_the_window():
    """Columns averaged over the output times t >= t0 (a dry column's velocity over its wet
    times only); fewer than two output times in the window is refused."""
    x = np.array([0.5, 1.5])
    p = {"t": np.repeat([0.0, 1.0, 2.0, 3.0], 2), "x": np.tile(x, 4),
         "h": np.array([9, 9, 1, 2, 3, 4, 5, 6], float),
         "u_mean": np.array([9, 9, np.nan, 2, 3, 4, 5, 6], float)}
    m = time_averaged_profile(p, 0.5)
    np.testing.assert_array_equal(m["x"], x)
    np.testing.assert_allclose(m["h"], [3.0, 4.0])
    np.testing.assert_allclose(m["u_mean"], [4.0, 4.0])
    with pytest.raises(ValueError, match="two are needed"):
        time_averaged_profile(p, 2.5)
