"""Observed temporal order of the time steppers (``[time] scheme``) on x-periodic layers.

Every registered stepper (:func:`femchute.stepper.steppers`) is checked against the ``order``
it declares.  Problem: the Newtonian no-slip film of tests/conftest.py (h = 0.05 m, ζ = 45°,
ν = 0.01 m²/s, nx × nz = 2 × 8, Taylor–Hood Q2–Q1) started from rest, to T = 0.05 s
(ν (π/2h)² T = 0.49: the transient is still far from the steady film).  In a layer the
convection term vanishes, so the semi-discrete problem is the linear system M u' + K u = f and
the schemes are exactly backward Euler and BDF2 in time (docs/theory-fem.md, "Time
discretisation").  The error is measured at T in the maximum norm over 101 points through the
depth against a reference of the *same* spatial discretisation with a much smaller step
(BDF2, N_ref steps), so only the temporal error is seen.

Tolerances.  With e(Δt) = C Δt^p (1 + c Δt) the fitted slope over N = 5 … 40 steps differs
from p by O(c Δt); measured (when the test was written): backward Euler pair rates 0.950,
0.973, 0.986 (fit 0.976), BDF2 2.046, 2.054, 2.023 (fit 2.035), BDF2 with steps varying by
±50 % 2.10, 1.93, 2.01 (fit 2.003); backward Euler with steps varying by ±50 % (measured
when the tests became one per registered stepper) 0.944, 0.946, 0.983 (fit 0.957).  The
reference error is e(N = 40)·(40/N_ref)^p: 0.4 % of the BDF2 error at N = 40 for
N_ref = 640, which moves a slope by < 0.01.  We allow |slope − p| < 0.15: room for the
measured pre-asymptotic drift (≤ 0.05) with margin, and far (0.85) from the neighbouring
order, so a lost order fails.
"""
import pickle

import numpy as np
import pytest

from femchute.simulation import build
from femchute.stepper import (BDF, BDF2, BDF3, BackwardEuler, _bdf2_coefficients,
                              _lagrange_bdf, get_stepper, steppers)
from conftest import layer_case

H, T = 0.05, 0.05
NS = [5, 10, 20, 40]
Z = np.linspace(0.0, H, 101)
PTS = np.column_stack([np.full_like(Z, 0.0123), Z])
STEPPERS = sorted(steppers())
#: the steppers whose order is seen from rest: every BDF starts with backward Euler, whose
#: O(Δt²) local error bounds the observed order by 2 (BDF3: test_bdf3_order_from_its_history)
FROM_REST = [name for name in STEPPERS if get_stepper(name).order <= 2]


def film(scheme, n, vary=False, viscosity=None, **sections):
    """u(z) at T after n steps of ``scheme``; ``vary``: steps Δt_k ∝ 1 + ½ sin(1.7 k)."""
    sim = build(layer_case(time={"scheme": scheme, "end": T}, **sections))
    if viscosity is not None:
        sim.stepper.problem.viscosity_of = viscosity      # what the steps solve with
    w = 1 + 0.5 * np.sin(1.7 * np.arange(n)) if vary else np.ones(n)
    for dt in T * w / w.sum():
        sim.advance(dt)
    return sim, sim.disc.velocity_at(sim.x, PTS)[:, 0]


def observed(scheme, reference, **kw):
    e = np.array([np.abs(film(scheme, n, **kw)[1] - reference).max() for n in NS])
    slope = -np.polyfit(np.log(NS), np.log(e), 1)[0]
    pairs = np.log2(e[:-1] / e[1:])
    print(f"{scheme} {kw}: errors {e}, pair rates {np.round(pairs, 3)}, fitted {slope:.3f}")
    return slope, pairs, e


@pytest.fixture(scope="module")
def newtonian_reference():
    return film("bdf2", 640)[1]


@pytest.mark.parametrize("name", FROM_REST)
def test_declared_order_is_observed(name, newtonian_reference):
    slope, _, _ = observed(name, newtonian_reference)
    assert abs(slope - get_stepper(name).order) < 0.15


@pytest.mark.parametrize("name", FROM_REST)
def test_declared_order_with_variable_steps(name, newtonian_reference):
    """Steps varying by ±50 % (ratios ω from 0.35 to 2.9): the variable-step coefficients of
    _bdf2_coefficients keep BDF2's order (with the constant-step ones it would drop to 1)."""
    slope, _, _ = observed(name, newtonian_reference, vary=True)
    assert abs(slope - get_stepper(name).order) < 0.15


def test_bdf2_is_more_accurate_than_backward_euler(newtonian_reference):
    bdf2 = np.abs(film("bdf2", NS[-1])[1] - newtonian_reference).max()
    be = np.abs(film("backward-euler", NS[-1])[1] - newtonian_reference).max()
    assert bdf2 < be / 10          # measured 5.3e-5 against 1.55e-3


#: accepted last pair rate with the extrapolated nonlinear viscosity, per declared order
NONLINEAR_PAIR_RATE = {1: (0.9, 1.1), 2: (1.8, 2.5)}


@pytest.fixture(scope="module")
def nonlinear_reference():
    return film("bdf2", 320, viscosity=shear_thinning)[1]


def shear_thinning(s):
    return 0.01 * (1 + 3.0 / (1 + s / 10.0))


@pytest.mark.parametrize("name", FROM_REST)
def test_declared_order_with_extrapolated_nonlinear_viscosity(name, nonlinear_reference):
    """A shear-thinning viscosity ν_eff = ν (1 + 3/(1 + |D|/10 s⁻¹)) (4× contrast, like the
    regularised Bingham law decreasing in |D|, with a kink at |D| = 0) taken as in the chute:
    one linear solve per step with ν_eff from the extrapolation 2uⁿ − uⁿ⁻¹.  Lagging ν_eff at
    uⁿ instead makes the step first order (measured with u* = uⁿ patched in: pair rates
    1.34, 1.20, 1.11).  Measured pair rates: BDF2 2.70, 2.34, 2.23
    (the constant is still settling), backward Euler 0.953, 0.977, 0.989.  Checked: the last
    pair rate within [1.8, 2.5] for BDF2 and within 0.1 of 1 for backward Euler (reference:
    BDF2 with 320 steps, whose error is ~1.5 % of the N = 40 error)."""
    low, high = NONLINEAR_PAIR_RATE[get_stepper(name).order]
    _, pairs, _ = observed(name, nonlinear_reference, viscosity=shear_thinning)
    assert low < pairs[-1] < high


def test_bdf_family_and_bdf2_coefficients():
    assert issubclass(BackwardEuler, BDF) and issubclass(BDF2, BDF)      # one family
    assert (BackwardEuler.order, BDF2.order) == (1, 2)
    assert BackwardEuler.coefficients((0.3,)) == (0.3, (1.0,), (1.0,))
    # constant step: Δt_eff = 2Δt/3, x_eff = (4uⁿ − uⁿ⁻¹)/3, u* = 2uⁿ − uⁿ⁻¹
    np.testing.assert_allclose(_bdf2_coefficients(0.3, 0.3), (0.2, 4 / 3, 1 / 3, 2.0, 1.0))
    dte, c, e = BDF2.coefficients((0.3, 0.3))
    assert (dte, *c, *e) == _bdf2_coefficients(0.3, 0.3)
    # the BDF2 derivative is exact for quadratics in t on a variable grid
    t0, t1, t2 = 0.0, 0.4, 0.5
    q, dq = (lambda t: 1 + 2 * t + 3 * t * t), (lambda t: 2 + 6 * t)
    dte, cn, cm, en, em = _bdf2_coefficients(t2 - t1, t1 - t0)
    assert abs((q(t2) - (cn * q(t1) - cm * q(t0))) / dte - dq(t2)) < 1e-12
    # the extrapolation is exact for linears in t
    assert abs(en * (2 + t1) - em * (2 + t0) - (2 + t2)) < 1e-12


def test_bdf2_restarts():
    # first step and steps after the state was replaced are backward-Euler steps
    sim, _ = film("bdf2", 3)
    assert isinstance(sim.stepper, BDF2) and sim.stepper.restarts == 1
    be, _ = film("backward-euler", 1)
    one, _ = film("bdf2", 1)
    np.testing.assert_array_equal(one.x, be.x)
    sim.x = sim.x.copy()
    sim.x[0] += 1e-3                      # not the stepper's last result: restart
    sim.advance(1e-3)
    assert sim.stepper.restarts == 2
    sim.steady_state()                    # Δt = ∞: backward-Euler (steady) solve
    assert sim.stepper.restarts == 3
    # the bound step, called directly: another fluid cell set restarts, the same one not
    x, _ = sim.stepper.step(sim.x, 1e-3, sim.active_cells[:-2])
    assert sim.stepper.restarts == 4
    x, _ = sim.stepper.step(x, 1e-3, sim.active_cells[:-2])
    assert sim.stepper.restarts == 4
    x, _ = sim.stepper.step(x, 1e-3, sim.active_cells)
    assert sim.stepper.restarts == 5
    sim.stepper.reset()                   # forget the history: the next step restarts
    sim.stepper.step(x, 1e-3, sim.active_cells)
    assert sim.stepper.restarts == 6


def _plain(v):
    """Only numpy arrays, numbers, strings, None and lists/tuples/dicts of those."""
    if isinstance(v, dict):
        return all(isinstance(k, str) and _plain(x) for k, x in v.items())
    if isinstance(v, (list, tuple)):
        return all(_plain(x) for x in v)
    return v is None or isinstance(v, (np.ndarray, int, float, str, np.number))


@pytest.mark.parametrize("name", STEPPERS)
def test_state_gives_an_identical_continuation(name):
    """A stepper loaded with another's state() continues exactly as the other does (given
    the same state x and the same assembly cache, which a checkpoint also carries: cached
    and uncached sums differ in round-off)."""
    dts = (2e-3, 1e-3, 1.5e-3, 1.2e-3)
    sim = build(layer_case(time={"scheme": name, "end": T}))
    for dt in dts[:2]:
        sim.advance(dt)
    st = sim.stepper.state()
    assert _plain(st)
    x_saved, st, cache = pickle.loads(pickle.dumps(          # as in a checkpoint
        (sim.x.copy(), st, sim.disc.cache_state())))
    for dt in dts[2:]:
        sim.advance(dt)
    other = build(layer_case(time={"scheme": name, "end": T}))
    other.stepper.load_state(st)
    other.disc.load_cache_state(cache)
    other.x = x_saved
    for dt in dts[2:]:
        other.advance(dt)
    np.testing.assert_array_equal(other.x, sim.x)
    assert getattr(other.stepper, "restarts", 0) == getattr(sim.stepper, "restarts", 0)


def test_a_new_bdf_order_is_one_class():
    """BDF3 (registered as "bdf3") from the class alone: its formula reduces to BDF2's through
    three levels, its derivative is exact for cubics and its extrapolation for quadratics on a
    variable grid; its steps go backward Euler -> BDF2 -> BDF3 as the history fills (two
    restarts), keep two past levels in state(), and do better than BDF2 on the film (only
    just: measured 4.90e-5 against 5.27e-5 at 40 steps, the O(Δt²) local error of the
    backward-Euler start dominates both; its order 3 is seen from a third-order history:
    test_bdf3_order_from_its_history)."""
    np.testing.assert_allclose(np.concatenate([[x] if np.isscalar(x) else x
                                               for x in _lagrange_bdf((0.3, 0.2))]),
                               np.concatenate([[x] if np.isscalar(x) else x
                                               for x in BDF2.formula((0.3, 0.2))]), rtol=1e-13)
    assert BDF3.coefficients((0.3,)) == BackwardEuler.formula((0.3,))
    assert BDF3.coefficients((0.3, 0.2)) == BDF2.formula((0.3, 0.2))
    dts = (0.1, 0.25, 0.15)
    dte, c, e = BDF3.coefficients(dts)
    t = np.concatenate([[0.5], 0.5 - np.cumsum(dts)])            # t_{n+1}, t_n, t_{n-1}, ...
    q, dq = (lambda s: 1 - s + 2 * s**2 + 3 * s**3), (lambda s: -1 + 4 * s + 9 * s**2)
    x_eff = c[0] * q(t[1]) - c[1] * q(t[2]) - c[2] * q(t[3])
    assert abs((q(t[0]) - x_eff) / dte - dq(t[0])) < 1e-11
    r = np.polynomial.Polynomial([2.0, -1.0, 5.0])
    assert abs(e[0] * r(t[1]) - e[1] * r(t[2]) - e[2] * r(t[3]) - r(t[0])) < 1e-12

    def run(stepper, n):
        sim = build(layer_case(time={"end": T}), stepper=stepper)
        for _ in range(n):
            sim.advance(T / n)
        return sim, sim.disc.velocity_at(sim.x, PTS)[:, 0]
    sim, _ = run(BDF3, 4)
    assert sim.stepper.restarts == 2 and len(sim.stepper.state()["history"]["levels"]) == 2
    reference = film("bdf2", 640)[1]
    e3 = np.abs(run(BDF3, 40)[1] - reference).max()
    e2 = np.abs(run(BDF2, 40)[1] - reference).max()
    print(f"film, 40 steps: BDF3 error {e3:.3e}, BDF2 {e2:.3e}")
    assert e3 < e2


def _bdf2_levels(n_steps):
    """x after each of ``n_steps`` constant BDF2 steps over [0, 2T] (and at t = 0)."""
    sim = build(layer_case(time={"scheme": "bdf2", "end": 2 * T}))
    levels = [sim.x.copy()]
    for _ in range(n_steps):
        sim.advance(2 * T / n_steps)
        levels.append(sim.x.copy())
    return sim, levels


def test_bdf3_order_from_its_history():
    """BDF3 started from its history taken from an accurate reference (u at t₀, t₀ − Δt,
    t₀ − 2Δt), so with no backward-Euler start: on the film from t₀ = T to 2T its observed
    order is 3.  Reference: the Richardson extrapolation (4 u_h − u_2h)/3 of BDF2 with 2560
    and 1280 steps over [0, 2T], O(h³) (measured: BDF3 pair rates 3.06, 2.98, 2.98, fit
    3.00; with the plain 2560-step BDF2 as reference the last pair rate fell to 2.85)."""
    n_ref = 2560
    ref, fine = _bdf2_levels(n_ref)
    _, coarse = _bdf2_levels(n_ref // 2)
    levels = {k: (4 * fine[k] - coarse[k // 2]) / 3 for k in range(0, n_ref + 1, 2)}
    cells = ref.active_cells.copy()
    exact = ref.disc.velocity_at(levels[n_ref], PTS)[:, 0]
    errors = []
    for n in NS:
        stride = n_ref // (2 * n)                     # fine steps per Δt = T/n
        now = n_ref // 2
        sim = build(layer_case(time={"scheme": "bdf3", "end": 2 * T}))
        dt = T / n
        sim.stepper.load_state({"history": {
            "levels": [(levels[now - stride], dt), (levels[now - 2 * stride], dt)],
            "x_new": levels[now].copy(), "cells": cells,
            "dofs": sim.disc.velocity_dofs_of_cells(cells)}, "restarts": 0})
        sim.x = levels[now].copy()
        for _ in range(n):
            sim.advance(dt)
        assert sim.stepper.restarts == 0              # every step of order 3
        errors.append(np.abs(sim.disc.velocity_at(sim.x, PTS)[:, 0] - exact).max())
    e = np.array(errors)
    slope = -np.polyfit(np.log(NS), np.log(e), 1)[0]
    pairs = np.round(np.log2(e[:-1] / e[1:]), 3)
    print(f"bdf3 from its history: errors {e}, pair rates {pairs}, fitted {slope:.3f}")
    assert abs(slope - BDF3.order) < 0.15
