"""The paper's parameter studies (Figs. 10, 17-19) end to end, on the coarse meshes.

    python -m pytest -m slow tests/test_studies_slow.py      (~15 min on 2 cores)

The full default-mesh studies: python cases/studies/run_studies.py --workers 2
"""
import importlib.util
import json
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run_studies():
    spec = importlib.util.spec_from_file_location("run_studies",
                                                  ROOT / "cases" / "studies" / "run_studies.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_paper_studies_on_coarse_meshes(tmp_path):
    from femchute.sweep import read_sweep
    rs = _run_studies()
    figs = tmp_path / "figures"
    assert rs.main(["--coarse", "--workers", "2", "--out", str(tmp_path / "runs"),
                    "--figures", str(figs)]) == 0
    for name in ("fig10_friction-angle", "fig17_inclination", "fig18_viscosity",
                 "fig19_inflow-velocity"):
        assert (figs / f"{name}.png").exists()
    fit = json.loads((figs / "fig10_fit.json").read_text())
    # the paper: a = 0.19, b = 0.38, n = 1.3
    assert abs(fit["a"] - 0.19) < 0.1 and abs(fit["b"] - 0.38) < 0.06
    depth = [r["h_channel_mean_hat"] for r in
             read_sweep(tmp_path / "runs" / "fig10-friction-angle" / "coulomb" / "sweep.csv")]
    assert all(b > a for a, b in zip(depth, depth[1:]))     # deeper with more friction
    # Fig. 17: gamma_c falls with the inclination for Coulomb, rises for no-slip
    g = {law: [r["gamma_mean_hat"] for r in read_sweep(
        tmp_path / "runs" / "fig17-inclination" / law / "sweep.csv")]
        for law in ("coulomb-d25", "no-slip")}
    assert g["coulomb-d25"][0] > g["coulomb-d25"][-1]
    assert g["no-slip"][0] < g["no-slip"][-1]
    assert all(math.isfinite(v) for vs in g.values() for v in vs)


def test_the_study_list_holds_the_sweep_studies_only():
    """cases/studies/ also holds case files of other studies (column-collapse-dcm.toml, run by
    aspect_ratio.py); run_studies reads only the files with a [[sweep]] table (it failed with
    KeyError: 'sweep' on column-collapse.toml before)."""
    names = {s["name"] for s in _run_studies().load_studies()}
    assert names == {"fig10-friction-angle", "fig17-inclination", "fig18-viscosity",
                     "fig19-inflow-velocity"}
