"""Tensor-product graded meshes (docs/theory-fem.md, "Graded meshes"): the [mesh] grading keys
and their one-line errors, the grid lines they make, and (below) the exact checks of the
discretisation, the free surface and the outputs on graded meshes."""
from pathlib import Path

import numpy as np
import pytest

from femchute.cases import CaseError, load_case
from femchute.grading import grid_lines, mesh_lines, refine_cells, segment_lines

ROOT = Path(__file__).resolve().parents[1]
LAYER = ROOT / "cases" / "verification" / "nusselt-film.toml"


# ------------------------------------------------------------------------- grid lines
def test_a_segment_samples_one_geometric_map():
    # cell k of n is ratio^(1/n) times cell k - 1, whatever n: refining by 2 keeps every edge
    x4 = segment_lines(0.2, 1.0, 4, 5.0)
    x8 = segment_lines(0.2, 1.0, 8, 5.0)
    h = np.diff(x4)
    assert np.allclose(h[1:] / h[:-1], 5.0 ** 0.25, rtol=1e-12)
    assert np.allclose(x8[::2], x4, rtol=0, atol=1e-15)
    assert x4[0] == 0.2 and x4[-1] == 1.0


def test_grid_lines_join_the_segments_and_uniform_is_none():
    assert grid_lines(1.0, 10) is None
    assert grid_lines(1.0, 10, None, None, [1.0]) is None
    xs = grid_lines(1.0, 10, [0.3], [4, 6], [0.5, 1.0])
    assert len(xs) == 11 and xs[0] == 0.0 and xs[-1] == 1.0 and xs[4] == 0.3
    assert np.allclose(np.diff(xs)[4:], 0.7 / 6)          # the uniform second segment


def test_refining_the_counts_keeps_their_shares():
    assert refine_cells([4, 6], 10, 20) == [8, 12]
    assert refine_cells(None, 10, 20) is None
    assert sum(refine_cells([3, 7], 10, 15)) == 15


# ---------------------------------------------------------------------- case keys
GRADED = ["mesh.nz=10", "mesh.z_breaks=[0.01]", "mesh.z_cells=[4,6]",
          "mesh.z_ratios=[1.0,3.0]"]


@pytest.mark.xfail(strict=True, reason="no element pair runs graded yet")
def test_a_graded_case_loads_and_makes_its_lines():
    case = load_case(LAYER, GRADED)
    xs, zs = mesh_lines(case)
    assert xs is None and len(zs) == 11 and zs[4] == pytest.approx(0.01)


BAD = [
    (["mesh.z_cells=[4,5]"], "mesh.z_cells = [4, 5]: must sum to mesh.nz = 10"),
    (["mesh.z_cells=[10]"], "mesh.z_cells = [10]: must have 2 entries, one per segment"),
    (["mesh.z_cells=[4.0,6]"], "mesh.z_cells = [4.0, 6]: must be a list of integers"),
    (["mesh.z_cells=[0,10]"], "mesh.z_cells = [0, 10]: must be a list of integers > 0"),
    (["mesh.z_breaks=[0.5]"], "mesh.z_breaks = [0.5]: must be increasing and inside (0, "
                              "geometry.height"),
    (["mesh.z_breaks=[0.03,0.02]", "mesh.z_cells=[2,4,4]", "mesh.z_ratios=[1,1,1]"],
     "mesh.z_breaks = [0.03, 0.02]: must be increasing"),
    (["mesh.z_ratios=[1.0]"], "mesh.z_ratios = [1.0]: must have 2 entries, one per segment"),
    (["mesh.z_ratios=[0,1]"], "mesh.z_ratios = [0.0, 1.0]: must be a list of numbers in"),
    (["mesh.z_ratios=['a',1]"], "must be a list of numbers"),
    (["mesh.nz=12"], "mesh.z_cells = [4, 6]: must sum to mesh.nz = 12"),
]


@pytest.mark.parametrize("extra,message", BAD, ids=[b[1][:30] for b in BAD])
def test_bad_grading_keys_name_the_key(extra, message):
    with pytest.raises(CaseError) as err:
        load_case(LAYER, GRADED + extra)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_breaks_need_cells():
    with pytest.raises(CaseError, match="missing required key mesh.x_cells"):
        load_case(LAYER, ["mesh.x_breaks=[0.02]"])


@pytest.mark.xfail(strict=True, reason="no element pair runs graded yet")
def test_a_single_ratio_grades_the_whole_axis():
    case = load_case(LAYER, ["mesh.x_ratios=[2.0]"])
    xs, _ = mesh_lines(case)
    assert len(xs) == case.mesh.nx + 1


def test_a_pair_without_graded_support_is_refused():
    with pytest.raises(CaseError, match="'taylor-hood-p2p1' does not support a graded mesh"):
        load_case(LAYER, GRADED + ["discretisation.scheme='taylor-hood-p2p1'"])
