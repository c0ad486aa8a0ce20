"""Every script in examples/ runs, and the documented ones write their figure.

Each script runs in a subprocess in a temporary directory with FEMCHUTE_EXAMPLES_OUT pointing
there (the examples' convention for where figures go) and the Agg backend.
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))

#: scripts of the documentation and the figure each must write
FIGURES = {
    "layer_bed_laws.py": "layer_bed_laws.png",
    "bingham_film.py": "bingham_film.png",
    "chute_quicklook.py": "chute_quicklook.png",
}
#: scripts too slow for the test suite (name: reason); none at present
SLOW: dict[str, str] = {}
#: a guard against a hanging example, not a timing test: rates_table.py takes about 100 s
#: alone and went past 180 s with another run on the machine's second core
TIMEOUT_S = 600


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script, tmp_path):
    if script.name in SLOW:
        pytest.skip(f"{script.name}: {SLOW[script.name]}")
    env = dict(os.environ, FEMCHUTE_EXAMPLES_OUT=str(tmp_path), MPLBACKEND="Agg",
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT_S)
    assert proc.returncode == 0, f"{script.name} failed:\n{proc.stdout}\n{proc.stderr}"
    figure = FIGURES.get(script.name)
    if figure is not None:
        path = tmp_path / figure
        assert path.is_file() and path.stat().st_size > 1000, f"{script.name}: no {figure}"
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_documented_examples_exist():
    names = {p.name for p in EXAMPLES}
    assert set(FIGURES) <= names
