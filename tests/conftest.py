"""Shared builders for the tests: small layer and chute cases as dicts."""
import copy
import signal

import pytest

from femchute.cases import parse_case

# Tests send SIGINT to the processes they start, as a terminal's Ctrl-C would.  A shell that
# starts the test run in the background (`cmd &`) leaves SIGINT ignored, and exec keeps an
# ignored signal ignored in every child, so those children never saw the signal (exit 0, run
# finished).  Restore Python's default here; the children then start with SIGINT's default.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

LAYER = {
    "case": {"name": "test-layer", "kind": "layer"},
    "geometry": {"length": 0.05, "height": 0.05, "inclination_deg": 45.0},
    "material": {"viscosity": 0.01, "yield_stress": 0.0, "regularisation": 100.0},
    "basal": {"law": "no-slip"},
    "initial": {"velocity": 0.0},
    "mesh": {"nx": 2, "nz": 8},
    "time": {"end": 0.01, "dt_max": 1e-3, "dt_min": 1e-9},
    "output": {"every": 0.01},
}


def layer_case(**sections):
    """A layer case; keyword ``section={key: value}`` updates that table."""
    d = copy.deepcopy(LAYER)
    for sec, table in sections.items():
        d.setdefault(sec, {}).update(table)
    return parse_case(d)


@pytest.fixture
def make_layer():
    return layer_case
