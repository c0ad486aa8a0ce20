"""Property-based tests of the case loader and the overrides: no input makes a traceback;
every error is a one-line CaseError that names the key (or section) it is about."""
import copy
import string
import tomllib
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from femchute.cases import SECTIONS, CaseError, apply_overrides, load_case, parse_case

ROOT = Path(__file__).resolve().parents[1]
BASE = tomllib.loads((ROOT / "cases" / "paper" / "coulomb-d25-coarse.toml").read_text())
BASE_CASE = parse_case(copy.deepcopy(BASE))
KEYS = [(sec, f) for sec, cls in SECTIONS.items() for f in cls.__dataclass_fields__]

values = st.one_of(
    st.none(), st.booleans(), st.integers(-10**20, 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8), st.lists(st.floats(-2, 2), max_size=3),
    st.lists(st.text(max_size=2), max_size=2), st.dictionaries(st.text(max_size=3),
                                                              st.integers(), max_size=2))
names = st.text(string.ascii_lowercase + "_", min_size=1, max_size=12)


def _check_error(exc: CaseError, *mentions):
    msg = str(exc)
    assert msg and "\n" not in msg
    assert any(m in msg for m in mentions), (msg, mentions)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(KEYS), value=values)
def test_any_value_for_any_key_is_accepted_or_named(key, value):
    sec, k = key
    data = copy.deepcopy(BASE)
    if value is None:
        data.get(sec, {}).pop(k, None)
    else:
        data.setdefault(sec, {})[k] = value
    try:
        parse_case(data)
    except CaseError as exc:
        _check_error(exc, f"{sec}.{k}", f"[{sec}]")


@settings(max_examples=200, deadline=None)
@given(sec=st.one_of(st.sampled_from(list(SECTIONS)), names), k=names, value=values)
def test_unknown_keys_and_sections_are_named(sec, k, value):
    data = copy.deepcopy(BASE)
    if value is None:
        value = 1
    if sec in data and not isinstance(data[sec], dict):
        return
    data.setdefault(sec, {})
    if isinstance(data[sec], dict):
        data[sec][k] = value
    try:
        parse_case(data)
    except CaseError as exc:
        _check_error(exc, f"{sec}.{k}", f"[{sec}]")


@settings(max_examples=300, deadline=None)
@given(text=st.text(max_size=40))
def test_any_override_string_is_accepted_or_explained(text):
    try:
        apply_overrides(BASE_CASE, [text])
    except CaseError as exc:
        lhs = text.split("=", 1)[0].strip()
        _check_error(exc, lhs or "section.key=value", "section.key=value", f"[{lhs.split('.')[0]}]")


@settings(max_examples=200, deadline=None)
@given(text=st.text(max_size=200))
def test_any_file_content_loads_or_gives_one_line(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "case.toml"
    path.write_text(text)
    try:
        load_case(path)
    except CaseError as exc:
        assert str(exc) and "\n" not in str(exc)
