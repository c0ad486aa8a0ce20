"""The structured fast assembly equals scikit-fem's generic assembly of the same forms.

Both compute the same sums of products in a different order, so they agree to a few ulps of
the largest entry: the tolerance is 1e-12 relative to max |K| (≈ 1e3 ulps, far below any
discretisation effect, far above what a wrong term would leave)."""
import math

import numpy as np
import pytest

from femchute.cutcell import FluidRegion
from femchute.discretisation import TaylorHoodQ2Q1
from femchute.rheology import effective_viscosity


def nu_eff(s):
    return effective_viscosity(s, 0.01, 0.04, 100.0)


@pytest.mark.parametrize("periodic", [False, True])
def test_fast_assembly_matches_generic(periodic):
    disc = TaylorHoodQ2Q1(1.0, 0.25, 7, 5, periodic_x=periodic)
    rng = np.random.default_rng(1)
    x_adv = rng.normal(size=disc.n_dofs)
    x_old = rng.normal(size=disc.n_dofs)
    active = np.sort(rng.choice(disc.ncells, size=20, replace=False))
    active = np.union1d(active, [0, 5, 10])           # some bed cells
    g = (9.81 * math.sin(0.7), -9.81 * math.cos(0.7))
    def fr(xq, ub):
        return 0.4 * np.sign(ub) * (1 + xq)
    a = disc.assemble(active, x_adv, x_old, 1e-3, g, nu_eff, fr)
    b = disc.assemble_generic(FluidRegion.whole(active), x_adv, x_old, 1e-3, g, nu_eff, fr)
    for name in ("base", "friction", "normal_force"):
        A, B = getattr(a, name), getattr(b, name)
        scale = abs(B).max()
        assert abs(A - B).max() <= 1e-12 * scale, name
    assert np.max(np.abs(a.rhs - b.rhs)) <= 1e-12 * np.max(np.abs(b.rhs))
    np.testing.assert_array_equal(a.active, b.active)


def test_column_selection_equals_scipy_fancy_indexing():
    """stepper._columns (used to cut the free block) gives scipy's A[:, keep] exactly,
    empty rows (first, middle, last) included."""
    import scipy.sparse as sp
    from femchute.stepper import _columns
    rng = np.random.default_rng(3)
    A = sp.random(300, 300, density=0.05, format="lil", random_state=4)
    for r in (0, 150, 299):
        A[r] = 0
    A = A.tocsr()
    A.eliminate_zeros()
    keep = np.sort(rng.choice(300, 200, replace=False))
    B, C = _columns(A, keep, 300), A[:, keep]
    assert np.array_equal(B.indptr, C.indptr) and np.array_equal(B.indices, C.indices)
    assert np.array_equal(B.data, C.data)
