"""The sparse solver wrapper femchute.linsolve: answers, pattern reuse, fallbacks (no timing)."""
import functools
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from femchute.run import run_simulation
from femchute import linsolve
from femchute.discretisation import TaylorHoodQ2Q1
from femchute.linsolve import LinearSolveError, LinearSolver, resolve_solver, solve
from femchute.rheology import effective_viscosity
from femchute.stepper import solve_constrained

needs_pardiso = pytest.mark.skipif(not linsolve._have_pardiso(), reason="pypardiso missing")
VISC = functools.partial(effective_viscosity, viscosity=0.01, yield_stress=0.04,
                         regularisation=100.0)


def step_system(nx=8, nz=4, cells=None, U=2.0, seed=0):
    """A chute-like step system (Oseen, Bingham viscosity) on ``cells``, cut to its free
    dofs as femchute.stepper.solve_constrained does (docs/theory-fem.md, "Linear solver")."""
    disc = TaylorHoodQ2Q1(1.0, 0.25, nx, nz)
    rng = np.random.default_rng(seed)
    xa = disc.interpolate(velocity=lambda X, Z: (U * (Z / 0.25) ** 2 + 0.1 * rng.random(X.shape),
                                                 0.0 * X))
    cells = np.arange(disc.ncells) if cells is None else np.asarray(cells)
    s = disc.assemble(cells, xa, xa, 0.002, (6.9, -6.9), VISC)
    fixed = disc.velocity_dofs_where(lambda X, Z: np.isclose(Z, 0.0) | np.isclose(X, 0.0))
    free = np.setdiff1d(s.active, fixed)
    K = s.matrix.tocsr()
    return K[free][:, free], s.rhs[free]


def test_superlu_solves_and_checks():
    A, b = step_system()
    x = solve(A, b, "superlu")
    assert np.linalg.norm(A @ x - b) <= 1e-10 * np.linalg.norm(b)
    assert solve(sp.csr_matrix((0, 0)), np.zeros(0), "superlu").shape == (0,)


@pytest.mark.parametrize("name", ["superlu", pytest.param("pardiso", marks=needs_pardiso)])
def test_singular_raises(name):
    A = sp.csr_matrix(np.array([[1.0, 2.0], [2.0, 4.0]]))
    with pytest.raises(LinearSolveError):
        LinearSolver(name).solve(A, np.array([1.0, 0.0]))
    E = sp.csr_matrix(np.array([[1.0, 0.0], [0.0, 0.0]]))   # empty row
    with pytest.raises(LinearSolveError):
        LinearSolver(name).solve(E, np.array([1.0, 1.0]))


@needs_pardiso
def test_pardiso_matches_superlu():
    A, b = step_system(12, 5)
    x1 = solve(A, b, "superlu")
    x2 = LinearSolver("pardiso").solve(A, b)
    assert np.abs(x1 - x2).max() <= 1e-10 * np.abs(x1).max()


@needs_pardiso
def test_pattern_reuse_equals_fresh_factorisation():
    A1, b1 = step_system(seed=1)
    A2, b2 = step_system(seed=2, U=3.0)      # same pattern, other values
    assert np.array_equal(A1.indptr, A2.indptr) and np.array_equal(A1.indices, A2.indices)
    assert abs(A1 - A2).max() > 1e-3
    ls = LinearSolver("pardiso")
    ls.solve(A1, b1)
    x = ls.solve(A2, b2)
    assert ls.stats["analyses"] == 1 and ls.stats["factorisations"] == 2
    fresh = LinearSolver("pardiso").solve(A2, b2)
    ref = solve(A2, b2, "superlu")
    assert np.abs(x - fresh).max() <= 1e-10 * np.abs(ref).max()
    assert np.abs(x - ref).max() <= 1e-10 * np.abs(ref).max()


@needs_pardiso
def test_solve_constrained_with_solver_object():
    disc = TaylorHoodQ2Q1(1.0, 0.25, 6, 3)
    xa = disc.interpolate(velocity=lambda X, Z: (Z, 0.0 * X))
    s = disc.assemble(np.arange(disc.ncells), xa, xa, 0.002, (6.9, -6.9), VISC)
    fixed = disc.bed_dofs()
    vals = np.zeros(len(fixed))
    x1 = solve_constrained(s.matrix, s.rhs, s.active, fixed, vals, None, "superlu")
    x2 = solve_constrained(s.matrix, s.rhs, s.active, fixed, vals, None,
                           LinearSolver("pardiso"))
    assert np.abs(x1 - x2).max() <= 1e-10 * np.abs(x1).max()


def test_fallback_without_pypardiso(monkeypatch):
    monkeypatch.setitem(sys.modules, "pypardiso", None)     # import raises ImportError
    assert not linsolve._have_pardiso()
    assert resolve_solver("auto") == "superlu"
    with pytest.raises(RuntimeError, match="pip install"):
        resolve_solver("pardiso")
    assert LinearSolver("auto").name == "superlu"
    A, b = step_system()
    x = solve(A, b, "superlu")
    assert np.linalg.norm(A @ x - b) <= 1e-10 * np.linalg.norm(b)


def test_unknown_solver_name():
    with pytest.raises(ValueError):
        resolve_solver("mumps")


def test_both_orderings_solve_a_cut_cell_system_and_the_loop_uses_minimum_degree(monkeypatch):
    """The same answer with either SuperLU ordering (both pass the 1e-8 residual check, so
    they agree to the system's condition times that); the fast options (minimum degree,
    diagonal pivots) solve the cut-cell system without the partial-pivoting fallback (its
    pressure ghost penalty gives the cut cells' pressure rows a diagonal); a bad ordering
    name is refused; and the step loop asks for minimum degree on both surfaces."""
    from femchute.linsolve import SUPERLU_FAST, _check, _splu_solve
    from femchute.cutcell import fluid_region
    disc = TaylorHoodQ2Q1(1.0, 0.25, 8, 4)
    region = fluid_region(np.full(8, 0.137), 8, 4, disc.dx, disc.dz, 0.01)
    assert region.cut is not None
    x = np.zeros(disc.n_dofs)
    s = disc.assemble(region, x, x, 0.002, (6.9, -6.9), VISC)
    fixed = disc.velocity_dofs_where(lambda X, Z: np.isclose(Z, 0.0) | np.isclose(X, 0.0))
    free = np.setdiff1d(s.active, fixed)
    A, b = s.matrix.tocsr()[free][:, free], s.rhs[free]
    xa = solve(A, b, "superlu", "colamd")
    xb = solve(A, b, "superlu", "minimum-degree")
    assert np.linalg.norm(A @ xa - b) <= 1e-8 * np.linalg.norm(b)
    _check(A, _splu_solve(A, b, SUPERLU_FAST), b, "superlu")      # no fallback needed
    np.testing.assert_allclose(xa, xb, rtol=1e-6, atol=1e-9 * np.abs(xb).max())
    with pytest.raises(ValueError, match="ordering 'amd'"):
        solve(A, b, "superlu", "amd")

    import femchute.stepper as stepper
    from femchute.cases import load_case
    from femchute.simulation import build
    seen = []
    real = stepper.solve_constrained

    def spy(*args, **kwargs):
        seen.append(args[7] if len(args) > 7 else kwargs.get("ordering"))
        return real(*args, **kwargs)
    monkeypatch.setattr(stepper, "solve_constrained", spy)
    root = Path(__file__).resolve().parents[1]
    for surface, expect in (("cut-cell", "minimum-degree"), ("whole-cell", "minimum-degree")):
        seen.clear()
        sim = build(load_case(root / "cases" / "release" / "still-pool.toml",
                              [f"discretisation.surface='{surface}'", "time.end=0.003"]))
        run_simulation(sim)
        assert seen and set(seen) == {expect}


def test_row_updated_solver_solves_a_few_changed_rows_on_the_old_factors():
    """A2 = A with k rows changed: the Woodbury answer on A's factors solves A2 x = b to the
    residual check's 1e-8 (measured ~1e-15) without a factorisation; with more than max_rows
    changed rows it factorises afresh; an unchanged matrix is a plain solve of the factors."""
    import scipy.sparse as sp
    from femchute.linsolve import RowUpdatedSolver
    rng = np.random.default_rng(3)
    n = 300
    A = (sp.random(n, n, density=0.02, random_state=rng) + 10 * sp.eye(n)).tocsr()
    b = rng.normal(size=n)
    solver = RowUpdatedSolver(max_rows=8)
    x = solver.solve(A, b)
    assert solver.factorised == 1 and solver.updated == 0
    np.testing.assert_allclose(A @ x, b, atol=1e-10)
    x_same = solver.solve(A.copy(), b)
    assert solver.factorised == 1 and solver.updated == 1
    np.testing.assert_allclose(x_same, x, rtol=1e-13, atol=1e-13)
    A2 = A.tolil()
    for i in (5, 77, 200):
        A2[i, :] = 0.0
        A2[i, i] = 1.0                          # a stuck dof: an identity row
    A2[120, 3] += 2.5                           # a friction coefficient changed
    A2 = A2.tocsr()
    x2 = solver.solve(A2, b)
    assert solver.factorised == 1 and solver.updated == 2
    np.testing.assert_allclose(A2 @ x2, b, atol=1e-10)
    np.testing.assert_allclose(x2, sp.linalg.spsolve(A2.tocsc(), b), rtol=1e-10, atol=1e-12)
    A3 = A.tolil()
    A3[:20, :] = A3[:20, :] * 2.0                # 20 > max_rows rows
    x3 = solver.solve(A3.tocsr(), b)
    assert solver.factorised == 2
    np.testing.assert_allclose(A3.tocsr() @ x3, b, atol=1e-10)


def test_row_updated_solver_falls_back_to_partial_pivoting(monkeypatch):
    """A factorisation the fast options cannot complete (SuperLU: "Factor is exactly
    singular" without threshold pivoting, as on the stuck x-periodic layer) is redone with
    partial pivoting, counted as a fallback, and the next solve factorises afresh."""
    import scipy.sparse as sp
    from femchute import linsolve
    rng = np.random.default_rng(4)
    A = (sp.random(50, 50, density=0.1, random_state=rng) + 5 * sp.eye(50)).tocsr()
    b = rng.normal(size=50)
    stats = {"calls": 0, "unknowns": 0, "factorisation": 0.0, "fallbacks": 0}
    solver = linsolve.RowUpdatedSolver(stats=stats)

    def singular(self, A):
        raise linsolve.LinearSolveError("sparse solve failed (superlu): Factor is exactly "
                                        "singular")
    monkeypatch.setattr(linsolve.RowUpdatedSolver, "factorise", singular)
    x = solver.solve(A, b)
    np.testing.assert_allclose(A @ x, b, atol=1e-10)
    assert stats["fallbacks"] == 1 and solver.A is None
