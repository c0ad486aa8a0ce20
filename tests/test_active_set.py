"""The stick model's active set and the cost of its sweeps (docs/theory-bed.md).

* the sweeps of one step keep the base matrix (``StepSystem.with_friction``): the system it
  gives is the one a fresh assembly with the same linearisation point and friction gives;
* a state solved before in the same step (the sweeps cycle) ends them deterministically, on
  the safe side of the bound, and the step is counted (``details.active_set_cycles``);
* the tensile flags a step starts from are carried with the bed velocity;
* the vectorised ghost penalty and the cut-cell matrices on the 9 scalar functions equal the
  former implementations (kept here as references) to round-off.

Round-off bounds are derived, not tuned: a floating-point sum of n terms x_k, in any order, is
within (n − 1) u Σ|x_k| of the exact sum and a product of p rounded factors within p u of its
exact value (u = ε/2, Higham, "Accuracy and Stability of Numerical Algorithms", §3.1), so two
evaluations of one entry differ by at most 2 (n + p) u Σ|x_k|, Σ|x_k| computed with the
absolute values of every factor.
"""
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from femchute.run import run_simulation, simulation_loop
from femchute.basal import CoulombStick
from femchute.cases import load_case
from femchute.cutcell import fluid_region
from femchute.discretisation import TaylorHoodQ2Q1
from femchute.discretisation.lattice import lagrange2, lagrange2_d
from femchute.rheology import effective_viscosity, strain_rate_norm, viscosity_at
from femchute.simulation import build
from femchute.stepper import solve_constrained

CASES = Path(__file__).resolve().parents[1] / "cases"
U = np.finfo(float).eps / 2


def nu_eff(D):
    return effective_viscosity(D, 0.01, 0.04, 100.0)


def _rough_region(disc, rng):
    """Full, cut (flat, sloped, peaked) and thin cells over the grid, bed cells among them."""
    h = rng.uniform(0.3, 0.9, disc.nx) * disc.height
    h[-1] = 0.3 * disc.dz
    return fluid_region(h, disc.nx, disc.nz, disc.dx, disc.dz, 0.01)


# ------------------------------------------------------------------ the reused base matrix
@pytest.mark.parametrize("cut", [False, True])
@pytest.mark.parametrize("periodic", [False, True])
def test_with_friction_gives_the_system_of_a_fresh_assembly(cut, periodic):
    """The sweeps of a step re-solve with new friction on the same base: with_friction(f2)
    of a system assembled with f1 is, entry for entry, the assembly with f2 (the same
    operations on the same data, so equal to the last bit), for whole and cut regions."""
    rng = np.random.default_rng(4)
    d = TaylorHoodQ2Q1(0.6, 0.2, 6, 4, periodic_x=periodic)
    region = _rough_region(d, rng) if cut else np.arange(d.ncells)
    if cut:
        assert len(region.cut.bed_cells) and len(region.cut.cells) < len(region.cells)
    x_adv, x_old = rng.normal(size=d.n_dofs), rng.normal(size=d.n_dofs)
    args = (x_adv, x_old, 0.01, (3.0, -9.0), nu_eff)

    def f1(xq, ub):
        return 0.4 * np.sign(ub)

    def f2(xq, ub):
        return 0.2 * np.tanh(ub) + xq
    first = d.assemble(region, *args, f1)
    renewed = first.with_friction(f2)
    # a discretisation of its own: a second call on ``d`` would sum the cell matrices by
    # its cached scatter map, equal to round-off only (TaylorHoodQ2Q1._gather)
    fresh = TaylorHoodQ2Q1(0.6, 0.2, 6, 4, periodic_x=periodic).assemble(region, *args, f2)
    assert renewed.base is first.base
    for name in ("base", "friction", "normal_force"):
        a, b = getattr(renewed, name), getattr(fresh, name)
        assert abs(a - b).max() == 0.0, name
    assert abs(renewed.matrix - fresh.matrix).max() == 0.0
    np.testing.assert_array_equal(renewed.rhs, fresh.rhs)
    assert renewed.with_friction(None).friction.nnz == 0


def test_a_stick_step_ends_with_the_solution_of_its_final_states():
    """A step of the cut-cell chute with the stick model that needed several solves: its
    result is the solve of a fresh assembly at the step's linearisation point (uⁿ) with the
    final stick/slip states (the sweeps changed friction and stuck dofs only).  The re-solves
    use the step's first factorisation with a row update (linsolve.RowUpdatedSolver), so the
    two answers are solutions of one system by two factorisations: they agree to the
    conditioning times the unit round-off (measured 2e-14 of max|x|), not bit for bit; the
    bound 1e-10 max|x| is far below any physical difference and far above round-off."""
    case = load_case(CASES / "paper" / "coulomb-d25-coarse.toml",
                     ["discretisation.surface='cut-cell'", "basal.coulomb_model='stick'"])
    sim = build(case)
    loop = simulation_loop(sim)
    for _ in range(200):
        x_old, region = sim.x.copy(), sim.surface.fluid_cells()
        cache = sim.disc.cache_state()          # the scatter map the step's assembly used
        solves = sim.solves
        loop.time_step(sim.stable_dt())
        if sim.solves - solves > 1 and sim.courant_retries == 0:
            break
    else:
        pytest.fail("no step with more than one solve")
    bed, p = sim.bed, sim.stepper.problem
    disc = TaylorHoodQ2Q1(case.geometry.length, case.geometry.height, case.mesh.nx,
                          case.mesh.nz)
    disc.load_cache_state(cache)
    system = disc.assemble(region, x_old, x_old, sim.dt_last, p.gravity, p.viscosity_of,
                           bed.friction())
    stick = bed.stick_dofs()
    x = solve_constrained(system.matrix, system.rhs, system.active,
                          np.concatenate([p.fixed, stick]),
                          np.concatenate([p.fixed_values, np.zeros(len(stick))]),
                          sim.disc.representative, p.solver, "colamd")   # cut cells
    solved = system.active[system.active < sim.disc.n_velocity]
    scale = np.abs(x[solved]).max()
    np.testing.assert_allclose(sim.x[solved], x[solved], rtol=0, atol=1e-10 * scale)


# ------------------------------------------------------------------------- cycling
def _law(n_nodes=5, iterations=20):
    d = TaylorHoodQ2Q1(1.0, 0.2, n_nodes // 2, 2)
    return CoulombStick(d, 25.0, iterations), d


def _update(law, d, N_bed, T_bed=None, x_bed=None):
    """One update with bed normal forces N_bed (and reactions, velocities) on every node."""
    n = d.n_dofs
    N, T, x = np.zeros(n), np.zeros(n), np.zeros(n)
    N[law.bed_u] = N_bed
    T[law.bed_u] = 0.0 if T_bed is None else T_bed
    x[law.bed_u] = law.node_state if x_bed is None else x_bed
    return law.update(x, T, N, np.arange(n))


def test_a_two_state_cycle_ends_at_the_state_without_friction():
    """Node 1 is tensile with friction and compressive without (the front's flip-flop):
    the sweeps would alternate for ever.  The second update sees the first state again,
    stops (no further solve: the last one had that node without friction, the safe side of
    the bound) and says so; the iteration limit is not reached."""
    law, d = _law()
    nb = len(law.bed_u)
    law.start_step(np.ones(d.n_dofs))
    law.tensile[:] = False

    def normal():                       # N of the "solve" with the current flags
        N = np.ones(nb)
        N[1] = 1.0 if law.tensile[1] else -1.0
        return N
    assert _update(law, d, normal()) is True          # friction at node 1 -> tensile
    assert law.tensile[1] and not law.cycled
    assert _update(law, d, normal()) is False         # back to the first state: a cycle
    assert law.cycled and law.tensile[1] and law.iterations == 2
    assert law.unconverged_steps == 0
    law.start_step(np.ones(d.n_dofs))
    assert not law.cycled


def test_a_cycle_whose_safe_state_is_new_takes_one_more_solve_and_then_stops():
    """Nodes 1 and 2 flip at every solve, out of phase ((c, T) -> (T, c) -> (c, T)): the
    cycle's safe state, both without friction, was never solved, so the update asks for one
    more solve, and the next update ends the sweeps with that state whatever it sees."""
    law, d = _law()
    nb = len(law.bed_u)
    law.start_step(np.ones(d.n_dofs))
    law.tensile[:] = False
    law.tensile[2] = True

    def normal():                       # each of nodes 1, 2 flips: N > 0 where tensile now
        N = np.ones(nb)
        N[[1, 2]] = np.where(law.tensile[[1, 2]], 1.0, -1.0)
        return N
    answers = [_update(law, d, normal()) for _ in range(3)]
    assert answers == [True, True, False]
    assert law.cycled and law.tensile[1] and law.tensile[2]
    assert law.unconverged_steps == 0 and law.iterations == 3


def test_stick_slip_cycle_ends_stuck_and_a_long_sequence_still_hits_the_limit():
    """A node released (|T| above the bound) and reversed at the next solve cycles between
    stuck and sliding: it ends stuck.  States that never repeat still stop at
    active_set_iterations and are counted as unconverged; they end with a defined state, the
    safe side of every state solved in the step (no friction where a node was tensile in any,
    here nodes 1–3), solved once more, after which the sweeps end whatever they see."""
    law, d = _law()
    nb = len(law.bed_u)
    law.start_step(np.zeros(d.n_dofs))                       # all stuck
    N, T = np.ones(nb), np.zeros(nb)
    T[3] = 5.0                                               # above tan δ N: released
    assert _update(law, d, N, T, np.zeros(nb)) is True
    assert law.node_state[3] == -1.0
    x = np.zeros(nb)
    x[3] = 0.5                                               # slides against s: sticks
    assert _update(law, d, N, T, x) is True                  # back at the first state:
    assert law.cycled and law.node_state[3] == 0.0           # stuck, solved once more
    assert _update(law, d, N, T, np.zeros(nb)) is False      # and then the sweeps end
    assert law.node_state[3] == 0.0 and law.unconverged_steps == 0

    law, d = _law(iterations=3)
    law.start_step(np.ones(d.n_dofs))
    seen = []
    for k in range(4):                                       # a new tensile set each time
        N = np.ones(nb)
        N[k + 1] = -1.0
        seen.append(_update(law, d, N))
    assert seen == [True, True, True, False]
    assert law.unconverged_steps == 1 and law.limited and not law.cycled
    expected = np.zeros(nb, dtype=bool)
    expected[[1, 2, 3]] = True
    np.testing.assert_array_equal(law.tensile, expected)
    law.start_step(np.ones(d.n_dofs))
    assert not law.limited


def test_a_new_linearisation_starts_a_new_cycle_record():
    """States repeated across two Picard sweeps of one step are no cycle (each sweep solves
    another linear system): a settled update forgets the states solved so far."""
    law, d = _law()
    nb = len(law.bed_u)
    law.start_step(np.ones(d.n_dofs))
    N = np.ones(nb)
    N[1] = -1.0
    assert _update(law, d, N) is True                       # A -> B
    assert _update(law, d, N) is False                      # B settled: the sweep ends
    N[1] = 1.0                                              # the next Picard sweep: B -> A,
    assert _update(law, d, N) is True and not law.cycled    # A solved before it: no cycle


def test_a_cycling_chute_counts_its_cycles_and_keeps_them_in_checkpoints(tmp_path):
    """The cut-cell chute with the stick model cycles at its front: the steps are counted in
    summary.json (details.active_set_cycles), no step reaches the iteration limit, and the
    count is part of the state a checkpoint holds."""
    case = load_case(CASES / "paper" / "coulomb-d25-coarse.toml",
                     ["discretisation.surface='cut-cell'", "basal.coulomb_model='stick'",
                      "time.end=0.25"])
    sim = build(case)
    summary = run_simulation(sim, tmp_path / "run")
    cycles = summary.get("details", {}).get("active_set_cycles", 0)
    assert cycles == sim.active_set_cycles > 0
    assert summary["active_set_unconverged_steps"] == 0
    assert sim.state()["active_set_cycles"] == cycles
    fresh = build(case)
    fresh.load_state(sim.state())
    assert fresh.active_set_cycles == cycles


def test_a_step_at_the_iteration_limit_is_named_in_run_log(tmp_path):
    """With basal.active_set_iterations = 1 every step whose first sweep changes a state
    reaches the limit: each is counted (active_set_unconverged_steps) and named in run.log
    with the rule that decided its state, one warning line per step."""
    case = load_case(CASES / "paper" / "coulomb-d25-coarse.toml",
                     ["discretisation.surface='cut-cell'", "basal.coulomb_model='stick'",
                      "basal.active_set_iterations=1", "time.end=0.05"])
    sim = build(case)
    summary = run_simulation(sim, tmp_path / "run")
    limited = summary["active_set_unconverged_steps"]
    assert summary["status"] == "finished" and limited > 0
    log = (tmp_path / "run" / "run.log").read_text()
    assert log.count("found no fixed point in basal.active_set_iterations = 1 sweeps") == limited
    assert "ended with the safe state of its sweeps" in log


# --------------------------------------------------------------- the tensile flags' start
def test_tensile_flags_move_with_the_bed_velocity():
    """start_step carries the flags by u_b Δt to the nearest node: a shift by exactly two
    node spacings moves the pattern by two nodes (the inflow end keeps the first flag),
    no Δt (or Δt = ∞) leaves them, and on an x-periodic bed they wrap around."""
    law, d = _law(n_nodes=13)
    xs = d.velocity_dof_locations()[0, law.bed_u]
    order = np.argsort(xs)
    h = xs[order][1] - xs[order][0]
    flags = np.zeros(len(xs), dtype=bool)
    flags[order[[3, 4]]] = True
    x = np.zeros(d.n_dofs)
    x[law.bed_u] = 1.5
    dt = 2 * h / 1.5
    law.tensile = flags.copy()
    law.start_step(x, dt)
    np.testing.assert_array_equal(np.flatnonzero(law.tensile[order]), [5, 6])
    for no_dt in (None, math.inf):
        law.tensile = flags.copy()
        law.start_step(x, no_dt)
        np.testing.assert_array_equal(law.tensile, flags)
    flags = np.zeros(len(xs), dtype=bool)
    flags[order[0]] = True
    law.tensile = flags.copy()
    law.start_step(x, dt)
    np.testing.assert_array_equal(np.flatnonzero(law.tensile[order]), [0, 1, 2])
    pd = TaylorHoodQ2Q1(1.0, 0.2, 6, 2, periodic_x=True)
    plaw = CoulombStick(pd, 25.0)
    pxs = pd.velocity_dof_locations()[0, plaw.bed_u]
    porder = np.argsort(pxs)
    ph = pxs[porder][1] - pxs[porder][0]
    pflags = np.zeros(len(pxs), dtype=bool)
    pflags[porder[-2]] = True                               # one node before x = L
    px = np.zeros(pd.n_dofs)
    px[plaw.bed_u] = 1.0
    plaw.tensile = pflags.copy()
    plaw.start_step(px, 2 * ph)
    np.testing.assert_array_equal(pxs[plaw.tensile], [pxs[porder][1]])


# ------------------------------------------------------------- the cut-cell assembly
def _reference_velocity_ghost_penalty_matrix(disc, r, cells, cut_cells, nu_cut, inv_dt, n):
    """The ghost penalty as it was before the cut-cell rework (a per-face Python loop over a
    dict of the cut cells' ν_eff, every entry of the 36 × 36 face matrices scattered)."""
    nz = disc.nz
    active = np.zeros(disc.ncells, dtype=bool)
    active[cells] = True
    nu_of = dict(zip(cut_cells.tolist(), nu_cut.tolist()))
    rows, cols, vals = [], [], []
    for normal, step, h in ((0, nz, disc.dx), (1, 1, disc.dz)):
        G1, G2 = disc._face_jumps(normal)
        A = np.concatenate([cut_cells, cut_cells - step])
        ok = (A >= 0) & (A + step < disc.ncells)
        if normal == 1:
            ok &= (A % nz) != nz - 1
        A = np.unique(A[ok])
        A = A[active[A] & active[A + step]]
        if len(A) == 0:
            continue
        nu_f = np.array([0.5 * (nu_of.get(e, nu_of.get(e + step, 0.0))
                                + nu_of.get(e + step, nu_of.get(e, 0.0))) for e in A])
        c1 = disc.ghost_penalty_coefficient * (nu_f * h + h**3 * inv_dt)
        c2 = disc.ghost_penalty_coefficient * (nu_f * h**3 + h**5 * inv_dt)
        dofs = np.concatenate([r["udofs"][:, A], r["udofs"][:, A + step]])
        vals.append((c1[:, None, None] * G1 + c2[:, None, None] * G2))
        rows.append(np.broadcast_to(dofs.T[:, :, None], (len(A), 36, 36)))
        cols.append(np.broadcast_to(dofs.T[:, None, :], (len(A), 36, 36)))
    V = np.concatenate([v.ravel() for v in vals])
    R = np.concatenate([v.ravel() for v in rows])
    C = np.concatenate([v.ravel() for v in cols])
    return (sp.csr_matrix((V, (R, C)), shape=(n, n)),
            sp.csr_matrix((np.abs(V), (R, C)), shape=(n, n)),        # Σ |terms|
            sp.csr_matrix((np.ones_like(V), (R, C)), shape=(n, n)))  # number of terms


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vectorised_ghost_penalty_equals_the_reference(seed):
    """Same faces, same ν_F (one or both cells cut), same coefficients: every entry within
    the round-off of summing its n face contributions in another order, 2 (n + 2) u Σ|x|
    (two rounded factors: coefficient × face-matrix entry); zeros only where the component
    mask zeroes the reference."""
    rng = np.random.default_rng(seed)
    d = TaylorHoodQ2Q1(0.8, 0.3, 8, 6)
    region = _rough_region(d, rng)
    cut = region.cut
    nu_cut = rng.uniform(0.01, 4.0, len(cut.cells))
    r = d._reference()
    n = d.n_dofs
    ref, mag, count = _reference_velocity_ghost_penalty_matrix(d, r, region.cells, cut.cells,
                                                               nu_cut, 50.0, n)
    new = d._velocity_ghost_penalty_matrix(r, region.cells, cut.cells, nu_cut, 50.0, n)
    diff = abs(new - ref).tocsr()
    bound = (2 * U * (count + 2 * count.sign()).multiply(mag)).tocsr()
    excess = (diff - bound).tocsr()
    assert excess.nnz == 0 or excess.data.max() <= 0.0
    ref.eliminate_zeros()
    assert new.nnz == ref.nnz > 0


def _reference_cut_matrices(disc, cut, xe, inv_dt, viscosity_of, pe):
    """_cut_matrices before the cut-cell rework: einsums over the 18 vector functions."""
    Phi, dPhi, Psi = disc._cut_bases(cut)
    w = cut.w
    grad = np.einsum("ek,ekcdq->ecdq", xe, dPhi)
    adv = np.einsum("ek,ekcq->ecq", xe, Phi)
    nu_q = viscosity_at(viscosity_of, strain_rate_norm(grad[:, 0, 0], grad[:, 0, 1],
                                                       grad[:, 1, 0], grad[:, 1, 1]),
                        lambda: np.einsum("ek,ekq->eq", pe, Psi))
    sym = 0.5 * (dPhi + dPhi.transpose(0, 1, 3, 2, 4))
    mass = np.einsum("eicq,ejcq,eq->eij", Phi, Phi, w, optimize=True)
    visc = 2.0 * np.einsum("eq,eicdq,ejcdq->eij", nu_q * w, sym, sym, optimize=True)
    conv = np.einsum("edq,eicq,ejcdq->eij", adv * w[:, None, :], Phi, dPhi, optimize=True)
    De = -np.einsum("ekq,ejccq,eq->ekj", Psi, dPhi, w, optimize=True)
    load = np.einsum("eicq,eq->eci", Phi, w, optimize=True)
    # Σ|terms| of each entry, every factor by its absolute value
    aP, adP, asym, aw = np.abs(Phi), np.abs(dPhi), np.abs(sym), np.abs(w)
    mag = (2.0 * np.einsum("eq,eicdq,ejcdq->eij", np.abs(nu_q) * aw, asym, asym)
           + np.einsum("edq,eicq,ejcdq->eij", np.abs(adv) * aw[:, None, :], aP, adP)
           + abs(inv_dt) * np.einsum("eicq,ejcq,eq->eij", aP, aP, aw))
    mag_D = np.einsum("ekq,ejccq,eq->ekj", np.abs(Psi), adP, aw)
    return visc + conv + inv_dt * mass, De, mass, load, nu_q, mag, mag_D


@pytest.mark.parametrize("pressure", [False, True])
def test_cut_matrices_on_scalar_functions_equal_the_reference(pressure):
    """The cut cells' momentum, divergence, mass and load contracted on the 9 scalar Q2
    functions equal the contraction on the 18 vector functions: per entry within
    2 (n + p) u Σ|x_k| with n = 4 nq + 2 terms (components × directions × points, plus the
    mass) and p = 5 factors, the ν_eff at the points equal to the last bits of its own
    round-off (the same gradients summed in another order)."""
    rng = np.random.default_rng(5)
    d = TaylorHoodQ2Q1(0.8, 0.3, 8, 6)
    cut = _rough_region(d, rng).cut
    nc, nq = cut.s.shape
    xe, pe = rng.normal(size=(nc, 18)), rng.uniform(0.0, 2.0, size=(nc, 4))
    def with_pressure(D, p):
        return 0.01 + 0.1 * p / (D + 0.1)
    with_pressure.needs_pressure = True
    visc = with_pressure if pressure else nu_eff
    Ae, De, M, L, nu_mean = d._cut_matrices(cut, xe, 40.0, visc, pe)
    Ar, Dr, Mr, Lr, nu_q, mag, mag_D = _reference_cut_matrices(d, cut, xe, 40.0, visc, pe)
    bound = 2 * (4 * nq + 2 + 5) * U
    assert np.all(np.abs(Ae - Ar) <= bound * mag + 1e-300)
    assert np.all(np.abs(De - Dr) <= bound * mag_D + 1e-300)
    aP = np.abs(d._cut_bases(cut)[0])
    mag_M = np.einsum("eicq,ejcq,eq->eij", aP, aP, np.abs(cut.w))
    assert np.all(np.abs(M - Mr) <= bound * mag_M + 1e-300)
    mag_L = np.einsum("eicq,eq->eci", aP, np.abs(cut.w))
    assert np.all(np.abs(L - Lr) <= bound * mag_L + 1e-300)
    nu_ref = np.sum(nu_q * cut.w, axis=1) / np.sum(cut.w, axis=1)
    np.testing.assert_allclose(nu_mean, nu_ref, rtol=1e-12)


def test_scalar_bases_are_the_vector_bases_components():
    """φ_{m_k} e_{c_k} and its gradient rebuild the 18 vector functions of _cut_bases."""
    d = TaylorHoodQ2Q1(0.8, 0.3, 8, 6)
    cut = _rough_region(d, np.random.default_rng(6)).cut
    phi, dphi, Psi = d._cut_scalar_bases(cut)
    Phi, dPhi, Psi_ref = d._cut_bases(cut)
    m, comp = d._scalar_index()
    k = np.arange(18)
    np.testing.assert_array_equal(Phi[:, k, comp], phi[:, m])
    np.testing.assert_array_equal(Phi[:, k, 1 - comp], 0.0 * phi[:, m])
    np.testing.assert_array_equal(dPhi[:, k, comp], dphi[:, m])
    np.testing.assert_array_equal(Psi, Psi_ref)
    assert np.allclose(lagrange2(np.array([0.0, 0.5, 1.0])), np.eye(3))
    assert np.allclose(lagrange2_d(np.array([0.5])).ravel(), [-1.0, 0.0, 1.0])
