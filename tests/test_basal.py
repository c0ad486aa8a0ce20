"""Bed laws: the registry behind ``basal.law`` and each law's checkpoint state
(docs/theory-bed.md).  The discretisation is built directly (no simulation)."""
import pickle
from pathlib import Path

import numpy as np
import pytest

from femchute import basal
from femchute.basal import (BedLaw, Coulomb, CoulombPaper, CoulombStick, FreeSlip, NoSlip,
                            bed_laws, coulomb_models, make_bed_law)
from femchute.cases import (BED_LAWS, COULOMB_MODELS, Basal, CaseError, load_case,
                            reference_rows)
from femchute.discretisation import TaylorHoodQ2Q1

CASES = Path(__file__).resolve().parents[1] / "cases"


@pytest.fixture(scope="module")
def disc():
    return TaylorHoodQ2Q1(0.05, 0.05, 3, 4, periodic_x=True)


def stick_basal(**kw):
    return Basal(**{"law": "coulomb", "friction_angle_deg": 25.0, "coulomb_model": "stick",
                    **kw})


@pytest.mark.parametrize("law,model,cls", [
    ("no-slip", "stick", NoSlip), ("free-slip", "stick", FreeSlip),
    ("coulomb", "stick", CoulombStick), ("coulomb", "paper", CoulombPaper)])
def test_make_bed_law_builds_the_registered_class(disc, law, model, cls):
    bed = make_bed_law(disc, stick_basal(law=law, coulomb_model=model))
    assert type(bed) is cls
    assert bed.state() == {} or cls is CoulombStick


def test_case_choices_are_the_registries():
    assert tuple(BED_LAWS) == tuple(bed_laws()) == ("no-slip", "free-slip", "coulomb",
                                                    "voellmy")
    assert tuple(COULOMB_MODELS) == tuple(coulomb_models()) == ("stick", "paper")
    rows = {(r[0], r[1]): r[6] for r in reference_rows()}
    assert rows[("basal", "law")] == tuple(bed_laws())
    assert rows[("basal", "coulomb_model")] == tuple(coulomb_models())


def test_stick_law_passes_its_settings(disc):
    bed = make_bed_law(disc, stick_basal(friction_angle_deg=30.0, active_set_iterations=7))
    assert bed.max_iterations == 7
    assert bed.tan_delta == pytest.approx(np.tan(np.radians(30.0)), rel=1e-15)


def test_a_new_law_is_one_registered_class(disc, monkeypatch):
    """A law registered outside femchute is accepted by the loader and built by
    make_bed_law, with the [basal] keys it requires."""
    class Sticky(NoSlip):
        """Test law."""
        name = law = "sticky-test"
        required_keys = ("friction_angle_deg",)

    with pytest.raises(CaseError, match="basal.law = 'sticky-test': must be one of"):
        load_case(CASES / "paper" / "coulomb-d25-coarse.toml", ["basal.law=sticky-test"])
    # registered as the decorator would, and unregistered after the test
    monkeypatch.setitem(basal.BED_LAWS._classes, Sticky.law, Sticky)
    case = load_case(CASES / "paper" / "coulomb-d25-coarse.toml", ["basal.law=sticky-test"])
    assert type(make_bed_law(disc, case.basal)) is Sticky
    assert "sticky-test" in BED_LAWS
    with pytest.raises(CaseError, match=r"missing required key basal.friction_angle_deg "
                                        r"\(basal.law = 'sticky-test'\)"):
        load_case(CASES / "verification" / "free-slip-layer.toml", ["basal.law=sticky-test"])


def _drive(bed, disc, rng, steps=3):
    """A few start_step/update rounds with random solutions, reactions and normal forces
    (some tensile), the inputs the stepper would pass."""
    n = disc.n_dofs
    active = np.arange(n)
    x = rng.standard_normal(n)
    x[bed.bed_u[::3]] = 0.0
    for _ in range(steps):
        bed.start_step(x)
        for _ in range(2):
            x = rng.standard_normal(n)
            bed.update(x, rng.standard_normal(n), rng.standard_normal(n), active)
    return x


def _friction_at(bed, xq):
    return bed.friction()(xq, np.zeros_like(xq))


def test_stick_state_round_trip_reproduces_the_law(disc):
    rng = np.random.default_rng(3)
    bed = make_bed_law(disc, stick_basal(active_set_iterations=1))
    _drive(bed, disc, rng)
    assert bed.unconverged_steps > 0 and bed.tensile.any() and (bed.state()["state"] != 0).any()
    st = bed.state()
    assert set(st) == {"state", "tensile", "unconverged_steps"}
    st = pickle.loads(pickle.dumps(st))                      # plain data
    fresh = make_bed_law(disc, stick_basal(active_set_iterations=1))
    fresh.load_state(st)
    st["state"][:] = 7.0                                     # load_state copied it
    xq = np.linspace(0.0, 0.05, 17).reshape(1, -1)
    np.testing.assert_array_equal(fresh.stick_dofs(), bed.stick_dofs())
    np.testing.assert_array_equal(_friction_at(fresh, xq), _friction_at(bed, xq))
    # the next step goes the same way: same update answers, same states
    seed = rng.integers(1 << 30)
    _drive(bed, disc, np.random.default_rng(seed), steps=2)
    _drive(fresh, disc, np.random.default_rng(seed), steps=2)
    for k in ("state", "tensile"):
        np.testing.assert_array_equal(fresh.state()[k], bed.state()[k])
    assert fresh.unconverged_steps == bed.unconverged_steps


def test_state_is_a_copy(disc):
    bed = make_bed_law(disc, stick_basal())
    st = bed.state()
    st["state"][:] = 1.0
    st["tensile"][:] = True
    assert not bed.state()["state"].any() and not bed.state()["tensile"].any()


@pytest.mark.parametrize("law,model", [("no-slip", "stick"), ("free-slip", "stick"),
                                       ("coulomb", "paper")])
def test_stateless_laws_round_trip_and_refuse_foreign_state(disc, law, model):
    bed = make_bed_law(disc, stick_basal(law=law, coulomb_model=model))
    fresh = make_bed_law(disc, stick_basal(law=law, coulomb_model=model))
    fresh.load_state(bed.state())
    with pytest.raises(ValueError):
        fresh.load_state({"state": np.zeros(3)})


def test_stick_state_of_another_mesh_is_rejected(disc):
    other = TaylorHoodQ2Q1(0.05, 0.05, 5, 4, periodic_x=True)
    st = make_bed_law(other, stick_basal()).state()
    with pytest.raises(ValueError, match="bed nodes"):
        make_bed_law(disc, stick_basal()).load_state(st)


def test_class_hierarchy_and_names():
    assert issubclass(CoulombStick, Coulomb) and issubclass(CoulombPaper, Coulomb)
    assert issubclass(Coulomb, FreeSlip) and issubclass(NoSlip, BedLaw)
    assert (CoulombStick.name, CoulombPaper.name) == ("coulomb (stick)", "coulomb (paper)")


#: the capabilities every bed law declares (on BedLaw, with the values of a law without an
#: active set), read by the steppers and the simulation without probing
CAPABILITIES = {"max_iterations": int, "cycled": bool, "limited": bool,
                "unconverged_steps": int, "uses_gravity": bool, "needs_reactions": bool}


@pytest.mark.parametrize("law,model", [("no-slip", "stick"), ("free-slip", "stick"),
                                       ("coulomb", "paper"), ("coulomb", "stick"),
                                       ("voellmy", "stick")])
def test_every_law_declares_its_capabilities_and_builds_by_one_signature(disc, law, model):
    import inspect
    for name in CAPABILITIES:
        assert name in vars(BedLaw), f"BedLaw does not declare {name}"
    assert (BedLaw.max_iterations, BedLaw.cycled, BedLaw.limited, BedLaw.unconverged_steps,
            BedLaw.uses_gravity) == (0, False, False, 0, False)
    classes = list(bed_laws().values()) + list(coulomb_models().values())
    signatures = {tuple(inspect.signature(c.from_case).parameters) for c in classes}
    assert signatures == {("disc", "basal", "gravity")}, signatures
    bed = make_bed_law(disc, stick_basal(law=law, coulomb_model=model,
                                         turbulence_coefficient=400.0), gravity=9.81)
    for name, kind in CAPABILITIES.items():
        assert isinstance(getattr(bed, name), kind), (law, name)
    assert (bed.max_iterations > 0) is isinstance(bed, CoulombStick)
    assert bed.uses_gravity is (law == "voellmy")
