"""The post-processing of cases/studies/fig10_ablation.py (region and time means of 𝓗/H) on a
tiny synthetic profiles table, against hand computations; no simulation."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def abl():
    spec = importlib.util.spec_from_file_location(
        "fig10_ablation", ROOT / "cases" / "studies" / "fig10_ablation.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _table():
    """Four columns of width 0.25 (centres 0.125 ... 0.875) at three output times."""
    x = np.array([0.125, 0.375, 0.625, 0.875])
    hs = {0.0: [0.0, 0.0, 0.0, 0.0], 1.0: [4.0, 2.0, 1.0, np.nan],
          2.0: [8.0, 4.0, 2.0, 2.0]}
    t = np.concatenate([np.full(4, ti) for ti in hs])
    return {"t": t, "x": np.tile(x, 3), "h": np.concatenate([hs[k] for k in hs])}


def test_region_mean_by_hand(abl):
    x = np.array([0.125, 0.375, 0.625, 0.875])
    h = np.array([8.0, 4.0, 2.0, 2.0])
    assert abl.region_mean(x, h, 0.0, 1.0) == pytest.approx(4.0)          # 16 / 4
    # [0.05, 1]: 8·0.2 + 4·0.25 + 2·0.25 + 2·0.25 = 3.6 over 0.95
    assert abl.region_mean(x, h, 0.05, 1.0) == pytest.approx(3.6 / 0.95)
    # [0.1, 0.9]: 8·0.15 + 4·0.25 + 2·0.25 + 2·0.15 = 3.0 over 0.8
    assert abl.region_mean(x, h, 0.1, 0.9) == pytest.approx(3.0 / 0.8)
    # a dry (NaN) column counts as zero depth
    assert abl.region_mean(x, [4.0, 2.0, 1.0, np.nan], 0.0, 1.0) == pytest.approx(7 / 4)


def test_graded_columns(abl):
    # edges 0, 0.1, 0.4, 1.0 -> centres 0.05, 0.25, 0.7
    x = np.array([0.05, 0.25, 0.7])
    assert np.allclose(abl.column_edges(x), [0.0, 0.1, 0.4, 1.0])
    h = np.array([1.0, 2.0, 3.0])
    assert abl.region_mean(x, h, 0.0, 1.0) == pytest.approx(0.1 + 0.6 + 1.8)
    assert abl.region_mean(x, h, 0.05, 0.5) == pytest.approx(
        (0.05 * 1 + 0.3 * 2 + 0.1 * 3) / 0.45)


def test_time_choice_and_time_mean(abl):
    p = _table()
    at1 = abl.profile_at(p, 1.0)
    assert np.array_equal(at1["x"], p["x"][:4])
    assert abl.depth_hat(at1, 1.0, 0.5) == pytest.approx((7 / 4) / 0.5)
    with pytest.raises(ValueError):
        abl.profile_at(p, 1.5)          # not an output time
    m = abl.time_mean_profile(p, 1.0, 2.0)
    assert m["n_times"] == 2
    assert np.allclose(m["h"], [6.0, 3.0, 1.5, 1.0])        # the NaN counts as 0
    assert abl.depth_hat(m, 1.0, 0.5, 0.0, 1.0) == pytest.approx(11.5 / 4 / 0.5)
    with pytest.raises(ValueError):
        abl.time_mean_profile(p, 1.5, 1.9)


def test_row_value_matches_run_scalars_mean(abl):
    """Over the whole channel the region mean is femchute.sweep's channel mean."""
    from femchute.sweep import _profile_scalars
    x = (np.arange(100) + 0.5) / 100
    h = 0.1 + 0.05 * np.sin(3 * x)
    prof = {k: x * 0 + 1.0 for k in ("u_mean", "u_surf", "u_base", "gamma_mean")}
    prof.update(x=x, h=h)
    assert abl.region_mean(x, h, 0.0, 1.0) == pytest.approx(
        _profile_scalars(prof, 1.0)["h_channel_mean"], rel=1e-12)


def test_paper_curve_and_fit(abl):
    d = abl.DELTAS
    tan = np.tan(np.radians(d))
    vals = dict(zip(d, abl.paper_curve(tan)))
    assert abl.rms_paper(vals) == pytest.approx(0.0, abs=1e-15)
    f = abl.fit(vals)
    assert (f["a"], f["b"], f["n"]) == pytest.approx((0.19, 0.38, 1.3), rel=1e-6)


def test_graded_mesh_is_the_convergence_study_level(abl):
    """--mesh-case CASE --level 2 lays on every FEM set exactly the mesh of level 2 of
    ``femchute converge CASE --ratio 1.5`` (112 × 27); the fine set is level 3, the FD set
    stays uniform."""
    from femchute.cases import load_case
    from femchute.convergence import level_overrides
    from femchute.grading import mesh_lines
    mesh_case = ROOT / "cases" / "paper" / "coulomb-d25-graded-coarse.toml"
    g = abl.GradedMesh(mesh_case, 2)
    assert g.cells(2) == (112, 27) and g.cells(3) == (169, 40) and g.tag() == "112x27"
    base = load_case(mesh_case)
    ref = load_case(mesh_case, level_overrides(base, 112, 27))
    ref_fine = load_case(mesh_case, level_overrides(base, 169, 40))
    spec = abl.sets(graded=g)
    for name, (case_path, ov, deltas, runner) in spec.items():
        case = abl.resolved_case(name, case_path, ov, deltas[0])
        if runner == "fd":
            assert mesh_lines(case) == (None, None) and (case.mesh.nx, case.mesh.nz) == (32, 8)
            continue
        g.check(case)
        want = ref_fine if name == "fine" else ref
        for mine, theirs in zip(mesh_lines(case), mesh_lines(want)):
            assert np.array_equal(mine, theirs)
        assert case.mesh.markers_per_cell == want.mesh.markers_per_cell
    # the gate tip z = h_in and the bed segment's end are grid lines
    zs = mesh_lines(ref)[1]
    assert np.isclose(zs, ref.inflow.height).any() and np.isclose(zs, 0.1).any()


def test_graded_mesh_refuses_another_domain(abl):
    from femchute.sweep import variant_case
    g = abl.GradedMesh(ROOT / "cases" / "paper" / "coulomb-d25-graded-coarse.toml", 2)
    case = variant_case(ROOT / "cases" / "paper" / "coulomb-d25.toml",
                        [*g.overrides(), "inflow.height=0.12"], "x")
    with pytest.raises(ValueError, match="inflow.height"):
        g.check(case)
