"""The documentation: the Sphinx build (warnings are errors) and the generated case reference.

The build is the documented command ``python -m sphinx -W --keep-going -b html docs
docs/_build/html``, here into a temporary directory.  It needs ``pip install '.[docs]'`` and is
skipped otherwise; the case-reference checks need only femchute.
"""
import importlib.util
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from femchute.cases import (SECTIONS, CaseError, apply_overrides, load_case, parse_case,
                            reference_rows)

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
CASE_FILES = sorted((ROOT / "cases" / "paper").glob("*.toml")) + \
    sorted((ROOT / "cases" / "verification").glob("*.toml"))


def _casekeys():
    spec = importlib.util.spec_from_file_location("casekeys", DOCS / "_ext" / "casekeys.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _missing_docs_tools():
    return [m for m in ("sphinx", "myst_parser") if importlib.util.find_spec(m) is None]


@pytest.fixture(scope="module")
def built_html(tmp_path_factory):
    missing = _missing_docs_tools()
    if missing:
        pytest.skip(f"{' and '.join(missing)} not installed: pip install '.[docs]' to build "
                    "the documentation")
    out = tmp_path_factory.mktemp("docs")
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(out / "doctrees"), str(DOCS), str(out / "html")],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"sphinx build failed:\n{proc.stdout}\n{proc.stderr}"
    return out / "html"


def test_docs_build_without_warnings(built_html):
    for page in ("index", "tutorial", "outputs", "case-reference", "theory", "theory-model",
                 "theory-fem", "theory-bed", "theory-surface", "theory-fd", "verification",
                 "api"):
        assert (built_html / f"{page}.html").is_file(), page


def test_built_reference_lists_every_key(built_html):
    html = (built_html / "case-reference.html").read_text()
    for sec, key, *_ in reference_rows():
        assert f"{sec}.{key}" in html, f"{sec}.{key} missing from case-reference.html"


def test_api_reference_documents_the_modules(built_html):
    html = (built_html / "api.html").read_text()
    for name in ("femchute.cases.load_case", "femchute.simulation.Simulation",
                 "femchute.discretisation.TaylorHoodQ2Q1", "femchute.basal.CoulombStick",
                 "femchute.stepper.BackwardEuler", "femchute.markers.MarkerSet",
                 "femchute.diagnostics.Diagnostics", "femchute.rundir.read_csv"):
        assert f'id="{name}"' in html, name


# ------------------------------------------------------------- generated case reference
def test_reference_has_every_schema_key_with_its_default():
    text = _casekeys().render()
    for sec, key, typ, unit, default, kinds, choices, doc in reference_rows():
        line = next((ln for ln in text.splitlines() if ln.startswith(f"| `{sec}.{key}` |")),
                    None)
        assert line is not None, f"{sec}.{key}"
        assert ("**required**" in line) == (default == "required"), line
        for c in choices or ():
            assert repr(c) in line, (c, line)


@pytest.mark.parametrize("path", CASE_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_key_of_a_shipped_case_file_is_in_the_reference(path):
    text = _casekeys().render()
    data = tomllib.loads(path.read_text())
    keys = [f"{sec}.{key}" for sec, table in data.items() for key in table]
    assert keys
    missing = [k for k in keys if f"| `{k}` |" not in text]
    assert not missing, f"{path.name}: keys not in the generated reference: {missing}"


def test_shipped_case_files_were_found():
    assert any(p.parent.name == "paper" for p in CASE_FILES)
    assert any(p.parent.name == "verification" for p in CASE_FILES)


# ------------------------------------------------------------------ the pages' snippets
def _pages():
    return sorted(DOCS.glob("*.md"))


def test_toml_blocks_in_the_pages_are_valid_cases():
    found = 0
    for page in _pages():
        for block in re.findall(r"```toml\n(.*?)```", page.read_text(), flags=re.S):
            parse_case(tomllib.loads(block), source=page.name)
            found += 1
    assert found >= 1


def test_overrides_in_the_pages_are_valid():
    """Every ``--set section.key=value`` written in the docs is accepted by the loader."""
    chute = load_case(ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml")
    layer = load_case(ROOT / "cases" / "verification" / "coulomb-layer.toml")
    # the column-collapse study's overrides (a longer domain) are for released material
    release = load_case(ROOT / "cases" / "studies" / "column-collapse-dcm.toml")
    seen = 0
    for page in _pages():
        for item in re.findall(r"--set ([a-z_]+\.[a-z_]+=[^\s`]+)", page.read_text()):
            sec = item.split(".", 1)[0]
            if sec not in SECTIONS:
                continue                       # a placeholder such as section.key=value
            base = layer if sec == "initial" else chute
            try:
                apply_overrides(base, [item])
            except CaseError:
                apply_overrides(release, [item])
            seen += 1
    assert seen >= 5
