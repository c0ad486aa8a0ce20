"""Velocity extension into newly filled cells (docs/theory-surface.md, "One chute step").

Rule (TaylorHoodQ2Q1.extend_velocity): on the Q2 node lattice, a node without a value takes
the mean of its valued 4-neighbours, sweep by sweep outward; valued nodes never change."""
import numpy as np

from femchute.discretisation import TaylorHoodQ2Q1


def setup(field):
    disc = TaylorHoodQ2Q1(1.0, 0.5, 10, 5)
    x = disc.interpolate(velocity=field)
    cells = np.array([i * disc.nz + j for i in range(4) for j in range(2)])  # 4 x 2 block
    known = disc.velocity_dofs_of_cells(cells)
    x_unknown = x.copy()
    mask = np.ones(disc.n_velocity, dtype=bool)
    mask[known] = False
    x_unknown[:disc.n_velocity][mask] = np.nan           # no value outside the block
    return disc, x, x_unknown, known


def test_constant_field_is_extended_exactly_and_valued_nodes_are_kept():
    disc, x, xu, known = setup(lambda X, Z: (np.full_like(X, 1.5), np.full_like(X, -0.25)))
    xe, valued = disc.extend_velocity(np.nan_to_num(xu), known)
    assert np.array_equal(xe[known], x[known])
    new = valued[:disc.n_velocity] & ~np.isin(np.arange(disc.n_velocity), known)
    assert new.sum() > 0
    np.testing.assert_allclose(xe[:disc.n_velocity][new], x[:disc.n_velocity][new], rtol=1e-15)


def test_extended_values_lie_within_the_range_of_the_source():
    disc, x, xu, known = setup(lambda X, Z: (np.sin(7 * X) + Z, np.cos(5 * Z) * X))
    xe, valued = disc.extend_velocity(np.nan_to_num(xu), known)
    for comp in (0, 1):
        src = x[known[known % 2 == comp]]
        idx = np.nonzero(valued)[0]
        ext = xe[idx[idx % 2 == comp]]
        assert src.min() - 1e-14 <= ext.min() and ext.max() <= src.max() + 1e-14


def test_extension_reaches_the_new_cells_a_front_can_enter_in_one_step():
    """With Courant <= 1 a marker enters at most the next cell, diagonal ones included: those
    cells' nodes lie within 4 lattice steps (Manhattan) of the block; 6 sweeps reach 6 steps
    (3 cells straight out), so one ring of cells around the block is always valued."""
    disc, x, xu, known = setup(lambda X, Z: (1 + X, Z))
    xe, valued = disc.extend_velocity(np.nan_to_num(xu), known, sweeps=6)
    ring = np.array([i * disc.nz + j for i in range(5) for j in range(3)])  # block + 1 ring
    assert valued[disc.velocity_dofs_of_cells(ring)].all()
    straight = np.array([i * disc.nz + j for i in range(7) for j in range(2)])  # 3 cells in x
    assert valued[disc.velocity_dofs_of_cells(straight)].all()
    far = disc.velocity_dofs_of_cells([9 * disc.nz + 4])
    assert not valued[far].any()
