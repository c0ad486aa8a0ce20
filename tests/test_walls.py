"""Walls across the flow (femchute/walls.py, docs/theory-walls.md): the force on a wall that
holds a still pool, the wall conditions, markers kept out of the wall, the case keys, and
runs without [walls] unchanged.

The hydrostatic checks are exact, not approximate: a pool at rest with a flat surface has
u = 0 and the linear pressure p = g cos ζ (h − z), which the Q2–Q1 space holds; the kernel
depth mirrored at the wall's face is h in every column, the cut-cell rule integrates the flat
surface exactly, and the reaction of the face's dofs is the weak form's own boundary flux, so
the force is ρ g h²/2 to round-off.  The only error the cut cell can add is the floor
``discretisation.min_cut_fraction`` = φ_min: a top cell with a fluid fraction φ < φ_min is
left out and the surface the momentum equation sees drops by φ Δz, so the force becomes
ρ g (h − φ Δz)²/2, a relative error −2 φ Δz/h, at most 2 φ_min Δz/h = 0.5 % for h ≥ 4 Δz —
the issue's 0.5 % is the worst case of the floor, and the test of a fraction below the floor
checks that prediction to round-off.
"""
import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from femchute.cases import CaseError, load_case, parse_case
from femchute.cutcell import fluid_region
from femchute.rundir import TIMESERIES_COLUMNS, read_csv
from femchute.run import run_case, run_simulation, simulation_loop
from femchute.simulation import SimulationError, build
from femchute.walls import WallSet, resolve_walls

ROOT = Path(__file__).resolve().parents[1]
G, RHO = 9.81, 1500.0
TABLES = ("timeseries.csv", "profiles.csv", "stations.csv")

POOL = tomllib.loads("""
[case]
name = "wall-pool"
kind = "release"
[geometry]
length = 0.2
height = 0.08
inclination_deg = 0.0
sides = "walls"
[material]
viscosity = 0.01
yield_stress = 0.0
regularisation = 100.0
[basal]
law = "no-slip"
[initial]
shape = "column"
depth = 0.0437
width = 0.12
[walls]
positions = [0.12]
heights = [0.06]
[mesh]
nx = 10
nz = 8
[time]
end = 0.1
dt_max = 0.002
[output]
every = 0.05
stations = [0.06]
fields = false
""")

#: a dam break into a wall, coarse and short: the front reaches the wall at t ≈ 0.1 s and
#: runs up its face
SURGE = tomllib.loads("""
[case]
name = "wall-surge"
kind = "release"
[geometry]
length = 0.2
height = 0.09
inclination_deg = 0.0
sides = "outflow"
[material]
viscosity = 1e-3
yield_stress = 0.0
regularisation = 100.0
[basal]
law = "free-slip"
[initial]
shape = "column"
depth = 0.05
width = 0.05
[walls]
positions = [0.12]
heights = [0.09]
[mesh]
nx = 40
nz = 18
[time]
end = 0.15
dt_max = 0.002
[output]
every = 0.05
fields = false
""")


def _case(base, **changes):
    """The case ``base`` with ``{"section.key": value}`` changes (None removes a key)."""
    data = copy.deepcopy(base)
    for k, v in changes.items():
        sec, name = k.split(".")
        if v is None:
            data.get(sec, {}).pop(name, None)
        else:
            data.setdefault(sec, {})[name] = v
    return parse_case(data)


def _hydrostatic(h, zeta_deg=0.0):
    return RHO * G * math.cos(math.radians(zeta_deg)) * h**2 / 2


def _velocity_max(sim):
    return float(np.abs(sim.x[:sim.disc.n_velocity]).max())


def _inside(sim, wall):
    p = sim.surface.markers.positions
    return int(((p[:, 0] > wall.x_up) & (p[:, 0] < wall.x_down) & (p[:, 1] < wall.z_top)).sum())


# ------------------------------------------------------------------- the still pool
@pytest.mark.parametrize("mesh", [(10, 8), (20, 16)])
def test_wall_holds_a_still_pool_with_the_hydrostatic_force(mesh):
    """depth 0.0437 m on Δz = 0.01 and 0.005 m (4.37 and 8.74 cells): after 50 steps the pool
    is at rest (|u| < 1e-12 m/s), and the force on the wall is ρ g h²/2 = 14.0505 N/m within
    the issue's 0.5 % and in fact to round-off (1e-12): the surface fraction 0.37 is above
    the floor, so nothing in the discrete problem differs from the exact one."""
    nx, nz = mesh
    sim = build(_case(POOL, **{"mesh.nx": nx, "mesh.nz": nz}))
    run_simulation(sim)
    assert sim.steps >= 50
    assert _velocity_max(sim) < 1e-12
    exact = _hydrostatic(0.0437)
    normal, tangential = sim.walls.force[0]
    assert abs(normal / exact - 1) < 5e-3
    assert abs(normal / exact - 1) < 1e-12
    assert abs(tangential) < 1e-12 * exact                 # no shear in a pool at rest
    assert sim.walls.force[1, 0] == 0.0                    # the dry end wall at x = L
    assert sim.mass_balance()["error"] == 0.0
    np.testing.assert_allclose(sim.column_depth()[:6], 0.0437, rtol=1e-13)


def test_a_top_cell_below_the_cut_floor_lowers_the_force_as_predicted():
    """depth 4.005 Δz: the top row's fraction 0.005 is below min_cut_fraction = 0.01 and is
    left out, so the momentum equation sees a pool of 4 Δz; the force is ρ g (4 Δz)²/2 to
    round-off, 2 × 0.005/4.005 = 0.25 % below ρ g h²/2 (the floor's worst case, 2 φ_min
    Δz/h, is the 0.5 % of the module docstring)."""
    sim = build(_case(POOL, **{"initial.depth": 0.04005}))
    run_simulation(sim)
    normal = sim.walls.force[0, 0]
    assert abs(normal / _hydrostatic(0.04) - 1) < 1e-12
    assert abs(normal / _hydrostatic(0.04005) - 1 + 2 * 0.005 / 4.005) < 1e-5
    assert abs(normal / _hydrostatic(0.04005) - 1) < 5e-3


@pytest.mark.parametrize("condition", ["no-slip", "free-slip"])
def test_both_wall_conditions_and_a_thicker_wall_hold_the_pool(condition):
    """The free-slip wall holds the pool as the no-slip one (the pressure does not see the
    tangential condition), and so does a wall three columns thick."""
    sim = build(_case(POOL, **{"walls.condition": condition, "walls.thicknesses": [0.06]}))
    run_simulation(sim)
    assert sim.walls.walls[0].x_down == pytest.approx(0.18)
    assert _velocity_max(sim) < 1e-12
    assert abs(sim.walls.force[0, 0] / _hydrostatic(0.0437) - 1) < 1e-12


def test_the_end_wall_of_a_release_reports_the_same_force():
    """[walls] with no wall: the side wall at x = L of a pool filling the box is reported
    (a second hydrostatic check, the reaction of the free-slip side wall's u dofs)."""
    sim = build(_case(POOL, **{"walls.positions": [], "walls.heights": [],
                               "initial.width": 0.2}))
    run_simulation(sim)
    assert sim.extra_series_columns[-1] == "end_wall_force_normal_N_per_m"
    assert abs(sim.walls.force[0, 0] / _hydrostatic(0.0437) - 1) < 1e-12


def test_an_inclined_pool_against_a_wall():
    """ζ = 5°: a pool at rest has a horizontal surface, depth h(x) = h_w − (x_w − x) tan ζ
    against the wall at x_w, and p = g cos ζ (h(x) − z), linear, so F = ρ g cos ζ h_w²/2.
    The height function is flat over the half column next to each face (as at x = 0 and
    x = L, which keeps it mass-consistent), so the discrete surface lies below the exact one
    there by up to tan ζ Δx/2: the pool is not exactly in equilibrium in this code (the first
    step from rest moves it at 1e-4 m/s) and the force falls short.  Bound: the pressure of
    a surface lowered by tan ζ Δx/2 at the face, a relative error tan ζ Δx/h_w; the missing
    wedge's area is tan ζ Δx²/8, so the error falls as Δx² (measured: 2.2e-3, 6.0e-4, 1.3e-4
    on Δx = 0.02, 0.01, 0.005 m).  The first step is solved on the exact column depths
    (fluid_region), so the markers' seeding of a wedge does not enter."""
    zeta, hw, xw = 5.0, 0.0437, 0.12
    errors = []
    for nx, nz in ((10, 8), (20, 16), (40, 32)):
        sim = build(_case(POOL, **{"geometry.inclination_deg": zeta, "mesh.nx": nx,
                                   "mesh.nz": nz}))
        g = sim.grid
        xc = g.column_centres()
        depth = np.where(xc < xw, hw - (xw - xc) * math.tan(math.radians(zeta)), 0.0)
        region = fluid_region(depth, g.nx, g.nz, g.dx, g.dz, 0.01,
                              solid_columns=sim.walls.solid_columns)
        x, info = sim.stepper.step(np.zeros(sim.disc.n_dofs), 1e-3, region)
        sim.walls.measure(info.system, x, 1e-3)
        err = sim.walls.force[0, 0] / _hydrostatic(hw, zeta) - 1
        assert -math.tan(math.radians(zeta)) * g.dx / hw < err < 0
        errors.append(err)
    assert errors[0] / errors[1] > 3 and errors[1] / errors[2] > 3


# ------------------------------------------------------------ a surge on the wall
def _surge(condition):
    sim = build(_case(SURGE, **{"walls.condition": condition}))
    wall = sim.walls.walls[0]
    rows = []

    def record(s):
        face = s.disc.velocity_at(s.x, np.array([[wall.x_up, 0.01]]))[0]
        rows.append((s.t, *s.walls.force[0], face[0], face[1], _inside(s, wall)))
    loop = simulation_loop(sim)
    loop.add_callback("record", record)
    loop.run()
    return sim, np.array(rows)


@pytest.fixture(scope="module")
def surges():
    return {c: _surge(c) for c in ("no-slip", "free-slip")}


def test_no_marker_is_ever_inside_a_wall(surges):
    """The front hits the wall at t ≈ 0.11 s and runs up it: no marker is inside the wall
    after any step, and the volume is kept.  (None even had to be put back here: u vanishes
    on the face and grows linearly away from it, so a marker approaches the face like
    e^{−a t} and the midpoint rule crosses it only when Δt ∂u/∂x is of order one;
    test_push_out_returns_markers_through_the_face_they_crossed checks the put-back.)"""
    for sim, rows in surges.values():
        assert (rows[:, 5] == 0).all()
        assert sim.walls.put_back[0] == sim.walls.summary()[0]["markers_put_back"]
        assert abs(sim.mass_balance()["error"]) < 1e-15


def test_the_wall_conditions_differ_on_the_face(surges):
    """On the face: u = 0 under both conditions, w = 0 on the no-slip wall while the material
    runs up the free-slip one (w of order 0.1-1 m/s).  The tangential force: the free-slip
    wall takes none (its tangential dofs are free, the top corner stays dry: round-off), the
    no-slip wall is dragged upwards (F_z > 0) while the material runs up it.  Both walls are
    pushed down-slope."""
    (_, ns), (_, fs) = surges["no-slip"], surges["free-slip"]
    hit = ns[:, 1] > 1.0
    assert hit.sum() > 5 and (fs[:, 1] > 1.0).sum() > 5
    assert np.abs(ns[:, 3]).max() < 1e-12 and np.abs(fs[:, 3]).max() < 1e-12
    assert np.abs(ns[:, 4]).max() < 1e-12
    assert np.abs(fs[:, 4]).max() > 0.1
    assert np.abs(fs[:, 2]).max() < 1e-9 * np.abs(fs[:, 1]).max()
    assert (ns[hit, 2] > 0).mean() > 0.9 and ns[hit, 2].max() > 0.1 * ns[hit, 1].max()


def test_overtopping_stops_the_run():
    """A wall lower than the run-up: the first marker above it stops the run with a message
    naming the wall (flow over a wall is not modelled)."""
    sim = build(_case(SURGE, **{"walls.heights": [0.01]}))
    with pytest.raises(SimulationError, match="overtopped wall 1"):
        run_simulation(sim)
    assert 0.09 < sim.t < 0.15


def test_wall_outputs_and_resume(tmp_path):
    """timeseries.csv has the wall's columns (nan at t = 0, before any step), summary.json
    its geometry, last and peak force, run.log its geometry; a resumed run writes the same
    tables as an uninterrupted one."""
    case = _case(SURGE, **{"time.end": 0.12})
    run_case(case, tmp_path / "full")
    run_case(_case(SURGE, **{"time.end": 0.1}), tmp_path / "part")
    from femchute.rundir import RunDirectory
    part = RunDirectory(tmp_path / "part")
    run_simulation(build(part.load_case(["time.end=0.12"])), tmp_path / "part", resume=True)
    for name in TABLES:
        assert (tmp_path / "full" / name).read_bytes() == (tmp_path / "part" / name).read_bytes()
    ts = read_csv(tmp_path / "full" / "timeseries.csv")
    cols = ("wall1_force_normal_N_per_m", "wall1_force_tangential_N_per_m")
    assert all(c in ts for c in cols) and np.isnan(ts[cols[0]][0])
    import json
    summary = json.loads((tmp_path / "full" / "summary.json").read_text())
    (wall,) = summary["walls"]
    assert wall["position_m"] == pytest.approx(0.12) and wall["height_m"] == pytest.approx(0.09)
    assert wall["force_normal_N_per_m"] == ts[cols[0]][-1]
    assert wall["peak_force_normal_N_per_m"] == np.nanmax(ts[cols[0]])
    assert wall["peak_time_s"] == ts["t"][np.nanargmax(ts[cols[0]])]
    assert "wall 1 (no-slip): faces x = 0.12 and 0.125 m" in (
        tmp_path / "full" / "run.log").read_text()


# -------------------------------------------------------------------- case keys
@pytest.mark.parametrize("changes,names", [
    ({"walls.heights": [0.06, 0.06]}, ("walls.positions", "walls.heights")),
    ({"walls.positions": [0.125]}, ("walls.positions", "0.12 and 0.14")),
    ({"walls.positions": [0.2]}, ("walls.positions", "inside (0")),
    ({"walls.positions": [-0.1]}, ("walls.positions",)),
    ({"walls.positions": [0.19]}, ("walls.positions", "not on a grid line")),
    ({"walls.positions": [0.18]}, ("walls.positions", "at least one column after")),
    ({"walls.positions": [1e-13]}, ("walls.positions", "first column")),
    ({"walls.thicknesses": [0.03]}, ("walls.thicknesses", "0.14 and 0.16")),
    ({"walls.thicknesses": [0.06, 0.02]}, ("walls.thicknesses",)),
    ({"walls.thicknesses": [0.08]}, ("walls.thicknesses", "at least one column after")),
    ({"walls.heights": [0.09]}, ("walls.heights", "geometry.height")),
    ({"walls.heights": [0.055]}, ("walls.heights", "0.05 and 0.06")),
    ({"walls.heights": [-0.01]}, ("walls.heights",)),
    ({"walls.positions": [0.12, 0.14], "walls.heights": [0.06, 0.06]},
     ("walls.positions", "at least one column between")),
    ({"walls.positions": [0.14, 0.12], "walls.heights": [0.06, 0.06]},
     ("walls.positions", "increasing")),
    ({"walls.condition": "slip"}, ("walls.condition",)),
    ({"walls.height": [0.06]}, ("walls.height",)),
    ({"walls.heights": [0.04]}, ("initial.depth", "walls.heights")),
    ({"initial.width": 0.2, "walls.heights": [0.04]}, ("initial.depth", "wall 1")),
])
def test_bad_walls_are_one_line_errors_naming_the_key(changes, names):
    with pytest.raises(CaseError) as exc:
        _case(POOL, **changes)
    msg = str(exc.value)
    assert "\n" not in msg
    for name in names:
        assert name in msg, (name, msg)


def test_walls_are_not_for_layers_nor_for_the_fd_reference():
    layer = tomllib.loads((ROOT / "cases" / "verification" / "free-slip-layer.toml").read_text())
    layer["walls"] = {"positions": [0.5], "heights": [0.01]}
    with pytest.raises(CaseError, match=r"\[walls\] is for kind = 'chute'"):
        parse_case(layer)
    from verification.solver import check_supported
    chute = load_case(ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml",
                      ["walls.positions=[0.6]", "walls.heights=[0.25]"])
    with pytest.raises(CaseError, match=r"\[walls\]: the FD reference"):
        check_supported(chute)
    with pytest.raises(CaseError, match=r"stands on the bend .* straight segment"):
        load_case(ROOT / "cases" / "curved" / "release-runout.toml",
                  ["walls.positions=[1.2]", "walls.heights=[0.075]"])


def test_a_layer_release_is_split_by_the_wall():
    """initial.shape = 'layer' under a wall taller than it: the markers seeded in the wall's
    column are removed (the released volume is what is outside it) and the two pools stay
    at rest, each with its own hydrostatic force on the wall: the net force vanishes."""
    sim = build(_case(POOL, **{"initial.shape": "layer", "initial.width": None}))
    assert sim.mass_balance()["initial"] == pytest.approx(0.0437 * (0.2 - 0.02), rel=1e-12)
    run_simulation(sim)
    assert _velocity_max(sim) < 1e-12
    assert abs(sim.walls.force[0, 0]) < 1e-12 * _hydrostatic(0.0437)
    assert abs(sim.walls.force[1, 0] / _hydrostatic(0.0437) - 1) < 1e-12      # end wall


def test_resolve_walls_keeps_the_faces_on_the_lines_of_a_graded_grid():
    """On graded lines a face given on a line is that line; the default thickness is the
    width of the column at the face."""
    case = _case(POOL)
    xs = np.array([0.0, 0.05, 0.09, 0.12, 0.14, 0.17, 0.2])
    zs = np.linspace(0.0, 0.08, 9)
    (w,) = resolve_walls(case.walls, xs, zs)
    assert (w.i0, w.i1, w.j_top, w.x_down) == (3, 4, 6, 0.14)


def test_push_out_returns_markers_through_the_face_they_crossed():
    case = _case(POOL)
    sim = build(case)
    ws: WallSet = sim.walls
    w = ws.walls[0]                                      # x 0.12 .. 0.14, top 0.06
    before = np.array([[0.119, 0.01], [0.141, 0.02], [0.13, 0.061], [0.10, 0.01]])
    after = np.array([[0.121, 0.01], [0.139, 0.02], [0.13, 0.059], [0.101, 0.01]])
    assert ws.push_out(before, after) == 3
    assert after[0, 0] < w.x_up and after[1, 0] > w.x_down and after[2, 1] > w.z_top
    np.testing.assert_array_equal(after[3], [0.101, 0.01])
    assert ws.overtopped(after, 0.0) is not None and ws.overtopped(after[:2], 0.0) is None


# ---------------------------------------------------- runs without [walls] unchanged
REFERENCE = ROOT / "tests" / "data" / "no-walls"


@pytest.mark.parametrize("path", [ROOT / "cases" / "verification" / "dam-break.toml",
                                  ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml"],
                         ids=lambda p: p.stem)
def test_a_case_without_walls_writes_the_tables_of_before(tmp_path, path):
    """The tables of two short runs (a release whose markers move through cut cells, the
    paper's chute) are those femchute wrote before walls existed (tests/data/no-walls: main
    at 4f3221a, time.end = 0.02, output.every = 0.01; regenerated by the same command,
    OMP_NUM_THREADS=1, at 0.2.0, whose markers change them by design — the gate's pending
    parcels and the redistribution, femchute/redistribution.py — while no wall code
    changed): the same columns and rows, every
    value equal to 1e-12 of its column's largest.  Not byte for byte: the last digit of a
    sum over the markers (the kinetic energy) or of a velocity zero up to round-off depends on
    the BLAS threads of the machine (byte-identical with OMP_NUM_THREADS=1, apart in the last
    digits with two threads), which is not a change of the
    code; the byte-identity check of a change runs on one machine."""
    case = load_case(path, ["time.end=0.02", "output.every=0.01", "output.fields=false"])
    assert case.walls is None
    run_case(case, tmp_path / "run")
    for name in TABLES:
        new = (tmp_path / "run" / name).read_text().splitlines()
        old = (REFERENCE / path.stem / name).read_text().splitlines()
        assert new[0] == old[0] and len(new) == len(old), name
        if len(new) == 1:                                         # a header only
            continue
        a = np.genfromtxt(new[1:], delimiter=",")
        b = np.genfromtxt(old[1:], delimiter=",")
        scale = np.max(np.nan_to_num(np.abs(b)), axis=0)          # per column
        assert np.array_equal(np.isnan(a), np.isnan(b)), name
        assert np.all(np.nan_to_num(np.abs(a - b)) <= 1e-12 * scale), name


def test_an_empty_walls_section_changes_nothing_but_the_summary(tmp_path):
    """[walls] without walls on a release with an outflow (no end wall to report): the same
    tables as without the section."""
    base = tomllib.loads((ROOT / "cases" / "verification" / "dam-break.toml").read_text())
    base["time"]["end"], base["output"]["every"], base["output"]["fields"] = 0.01, 0.005, False
    run_case(parse_case(copy.deepcopy(base)), tmp_path / "none")
    base["walls"] = {}
    run_case(parse_case(base), tmp_path / "empty")
    for name in TABLES:
        assert (tmp_path / "none" / name).read_bytes() == \
            (tmp_path / "empty" / name).read_bytes(), name
    assert read_csv(tmp_path / "none" / "timeseries.csv").keys() == set(
        TIMESERIES_COLUMNS + ("x_front", "h_max", "kinetic_energy"))


def test_a_graded_mesh_holds_the_pool_with_the_same_force():
    """x graded beyond the wall (x_ratios 1.5 after x = 0.12 m, the wall's face on the break):
    the box kernel depth and the height function are mirrored at the faces as on the uniform
    grid, and the force is ρ g h²/2 to round-off."""
    sim = build(_case(POOL, **{"mesh.nx": 12, "mesh.x_breaks": [0.12], "mesh.x_cells": [6, 6],
                               "mesh.x_ratios": [1.0, 1.5]}))
    run_simulation(sim)
    assert sim.walls.walls[0].i0 == 6 and sim.disc.graded
    assert _velocity_max(sim) < 1e-12
    assert abs(sim.walls.force[0, 0] / _hydrostatic(0.0437) - 1) < 1e-12


def test_a_chute_runs_into_a_wall():
    """The paper's coarse chute with a wall of the domain's height at x = 0.1 m (column 5):
    the silo's stream reaches it within 0.25 s, pushes it down-slope, and no marker is ever
    inside it."""
    case = load_case(ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml",
                     ["walls.positions=[0.1]", "walls.heights=[0.25]", "time.end=0.25"])
    sim = build(case)
    wall = sim.walls.walls[0]
    inside = []
    loop = simulation_loop(sim)
    loop.add_callback("inside", lambda s: inside.append(_inside(s, wall)))
    loop.run()
    assert max(inside) == 0
    assert sim.walls.force[0, 0] > 0 and sim.walls.peak[0] > 0
    assert not sim.walls.end_wall                       # a chute has an outflow at x = L
