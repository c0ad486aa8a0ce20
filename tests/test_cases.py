"""Case files: every bad-input class gives a one-line message naming the key, never a
traceback; overrides go through the same validation; the resolved case round-trips."""
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from femchute.cases import CaseError, case_to_toml, load_case, parse_case, reference_rows

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml"


def all_cases():
    return sorted(p for d in ("paper", "verification") for p in (ROOT / "cases" / d).glob("*.toml"))


@pytest.mark.parametrize("path", all_cases(), ids=lambda p: p.name)
def test_every_shipped_case_loads_and_round_trips(path):
    case = load_case(path)
    again = parse_case(tomllib.loads(case_to_toml(case)))
    assert again.to_dict() == case.to_dict()


BAD = [
    (["mesh.nx=0"], "mesh.nx = 0: must be > 0"),
    (["mesh.nz=-3"], "mesh.nz = -3: must be > 0"),
    (["mesh.nx=2.5"], "mesh.nx = 2.5: must be an integer"),
    (["material.viscosity=0"], "material.viscosity = 0.0: must be > 0"),
    (["material.viscosity=-1"], "material.viscosity = -1.0: must be > 0"),
    (["material.yield_stress=-0.1"], "material.yield_stress = -0.1: must be >= 0"),
    (["basal.friction_angle_deg=90"], "basal.friction_angle_deg = 90.0: must be in [0, 90)"),
    (["basal.friction_angle_deg=-1"], "basal.friction_angle_deg = -1.0: must be in [0, 90)"),
    (["geometry.inclination_deg=90"], "geometry.inclination_deg = 90.0: must be in (-90, 90)"),
    (["geometry.inclination_deg=-95"], "geometry.inclination_deg = -95.0: must be in (-90, 90)"),
    (["time.end=0"], "time.end = 0.0: must be > 0"),
    (["output.every=-1"], "output.every = -1.0: must be > 0"),
    (["output.stations=[0.5, 1.5]"], "output.stations contains 1.5: must lie in"),
    (["basal.law='slip'"], "basal.law = 'slip': must be one of"),
    (["basal.frction_angle_deg=3"], "unknown key basal.frction_angle_deg (did you mean "
                                    "'friction_angle_deg'?)"),
    (["mesh.nx='ten'"], "mesh.nx = 'ten': must be an integer"),
    (["material.viscosity=nan"], "material.viscosity = nan: must be a finite number"),
    (["nosection.key=1"], "unknown section [nosection]"),
    (["mesh.nx"], "must be section.key=value"),
    (["initial.velocity=1"], "section [initial] is for kind = 'layer'"),
    # the paper's law on cut cells: friction under tension accelerates a thin front
    (["basal.coulomb_model='paper'"], "basal.coulomb_model = 'paper' with "
                                      "discretisation.surface = 'cut-cell'"),
]


@pytest.mark.parametrize("overrides,message", BAD, ids=[b[0][0] for b in BAD])
def test_bad_values_name_the_key(overrides, message):
    with pytest.raises(CaseError) as err:
        load_case(CASE, overrides)
    text = str(err.value)
    assert message in text
    assert "\n" not in text


def test_missing_required_key_and_section(tmp_path):
    data = CASE.read_text()
    (tmp_path / "a.toml").write_text(data.replace("viscosity = 0.01\n", ""))
    with pytest.raises(CaseError, match=r"missing required key material.viscosity"):
        load_case(tmp_path / "a.toml")
    start = data.index("[inflow]")
    end = data.index("[mesh]")
    (tmp_path / "b.toml").write_text(data[:start] + data[end:])
    with pytest.raises(CaseError, match=r"missing required section \[inflow\]"):
        load_case(tmp_path / "b.toml")
    (tmp_path / "c.toml").write_text(data.replace('law = "coulomb"', 'law = "coulomb"\n'
                                                  'law = "no-slip"'))
    with pytest.raises(CaseError, match=r"malformed TOML.*line"):
        load_case(tmp_path / "c.toml")


def test_only_contract_keys_run_with_defaults(tmp_path):
    """A case with only the required keys (docs/case-reference.md) is valid."""
    text = """
[case]
name = "minimal"
kind = "chute"
[geometry]
length = 1.0
height = 0.25
inclination_deg = 45.0
[material]
viscosity = 0.01
yield_stress = 0.04
regularisation = 100.0
[basal]
law = "coulomb"
friction_angle_deg = 25.0
[inflow]
height = 0.15
mean_velocity = 0.9
[mesh]
nx = 10
nz = 4
[time]
end = 0.1
[output]
every = 0.05
"""
    (tmp_path / "m.toml").write_text(text)
    case = load_case(tmp_path / "m.toml")
    assert case.material.density == 1500.0 and case.inflow.profile == "exponential"
    assert case.stations == [0.25, 0.5, 0.75]


@pytest.mark.parametrize("args,message", [
    (["run", str(CASE), "--set", "mesh.nx=0"], "mesh.nx = 0: must be > 0"),
    (["run", "does-not-exist.toml"], "cannot read case file"),
    (["run", str(CASE), "--set", "discretisation.scheme='nope'"],
     "discretisation.scheme = 'nope': must be one of"),
])
def test_cli_errors_are_one_line_without_traceback(args, message, tmp_path):
    r = subprocess.run([sys.executable, "-m", "femchute.cli", *args, "--out",
                        str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2
    assert message in r.stderr
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


# ------------------------------------------------- names looked up in the registries
UNKNOWN_NAMES = [
    ("discretisation.scheme", "no-such-pair", ""),
    ("time.scheme", "nope", ""),
    ("time.scheme", "bdf-2", " (did you mean 'bdf2'?)"),
    ("discretisation.solver", "mumps", ""),
    ("basal.law", "manning", ""),
    ("basal.law", "colomb", " (did you mean 'coulomb'?)"),
    ("basal.coulomb_model", "stik", " (did you mean 'stick'?)"),
]


@pytest.mark.parametrize("key,value,hint", UNKNOWN_NAMES, ids=[f"{k}={v}" for k, v, _ in
                                                               UNKNOWN_NAMES])
def test_check_rejects_an_unknown_name(key, value, hint, capsys):
    """`femchute check` rejects a name no registry knows (exit 2, one line naming the key
    and the registered names), before anything is built."""
    from femchute.cli import main
    assert main(["check", str(CASE), "--set", f"{key}={value}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"femchute: error: {key} = {value!r}: must be one of '"), err
    assert err.endswith(hint + ("" if hint else "'")), err
    assert len(err.splitlines()) == 1


def _registered():
    from femchute.basal import bed_laws, coulomb_models
    from femchute.discretisation import schemes
    from femchute.rheology import rheologies
    from femchute.stepper import steppers
    return {"discretisation.scheme": schemes(), "time.scheme": steppers(),
            "basal.law": bed_laws(), "basal.coulomb_model": coulomb_models(),
            "discretisation.solver": ("auto", "superlu", "pardiso"),
            "material.rheology": rheologies()}


#: the keys a registered name requires that the base case does not set
REQUIRES = {"voellmy": ["basal.turbulence_coefficient=500"],
            "mu-i": ["material.mu_s=0.38", "material.delta_mu=0.26", "material.i0=0.3",
                     "material.grain_diameter=0.001"],
            "pressure-yield": ["material.internal_friction_angle_deg=30"],
            # the paper's law runs on the paper's staircase only (the refusal is in BAD)
            "paper": ["discretisation.surface='whole-cell'"]}


def test_every_registered_name_is_accepted():
    for key, names in _registered().items():
        for name in names:
            case = load_case(CASE, [f"{key}={name}"] + REQUIRES.get(name, []))
            sec, k = key.split(".")
            assert getattr(getattr(case, sec), k) == name


def test_pardiso_is_a_valid_name_without_pypardiso(capsys):
    """Whether pypardiso is installed is the running machine's matter: `check` accepts the
    name; `run` reports a missing pypardiso when it starts (femchute.linsolve)."""
    from femchute.cli import main
    assert main(["check", str(CASE), "--set", "discretisation.solver=pardiso"]) == 0
    assert 'solver = "pardiso"' in capsys.readouterr().out


def test_a_pair_registered_by_user_code_is_accepted(monkeypatch, capsys):
    """The registries are read when a value is checked, not when femchute.cases is imported
    (examples/custom_pair.py registers its pair at import, then loads a case)."""
    from femchute import discretisation
    from femchute.cli import main
    with pytest.raises(CaseError, match="must be one of"):
        load_case(CASE, ["discretisation.scheme=user-pair"])
    pair = type("UserPair", (discretisation.TaylorHoodQ2Q1,), {"name": "user-pair"})
    # what the @register decorator does, undone after the test
    monkeypatch.setitem(discretisation.SCHEMES._classes, pair.name, pair)
    assert main(["check", str(CASE), "--set", "discretisation.scheme=user-pair"]) == 0
    assert 'scheme = "user-pair"' in capsys.readouterr().out


def test_the_reference_lists_the_registered_names():
    rows = {f"{sec}.{k}": choices for sec, k, _, _, _, _, choices, _ in reference_rows()}
    for key, names in _registered().items():
        assert rows[key] == tuple(names), key


def test_loading_a_case_module_imports_no_numerics():
    code = ("import sys, femchute.cases; "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('numpy', 'scipy', 'skfem')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_missing_friction_angle_for_the_coulomb_law():
    layer = ROOT / "cases" / "verification" / "free-slip-layer.toml"
    with pytest.raises(CaseError, match=r"^missing required key basal.friction_angle_deg "
                                        r"\(basal.law = 'coulomb'\)$"):
        load_case(layer, ["basal.law=coulomb"])
