"""The discretisation package's structure: every registered pair implements the abstract base
:class:`femchute.discretisation.Discretisation` completely, the pairs inherit only members they
can use, the package has no import cycle (module- or function-level), the cut-cell assembly
uses only the pair's public members, and "where the fluid is" is one type.

What the pairs compute is tests/test_discretisations.py, tests/test_assembly.py and
tests/test_manufactured.py.
"""
import ast
import inspect
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import femchute.discretisation as fd
from femchute.discretisation import (Discretisation, StructuredLattice, TaylorHoodQ2Q1,
                                     schemes)

SCHEMES = sorted(schemes())
PACKAGE = Path(fd.__file__).resolve().parent
SUBMODULES = sorted(p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__")


def declared_members():
    """Every member the base declares: annotated attributes, methods and properties."""
    names = set(Discretisation.__annotations__)
    names |= {k for k, v in vars(Discretisation).items()
              if not k.startswith("_") and (callable(v) or isinstance(v, property))}
    return sorted(names)


def test_the_base_declares_the_members_the_code_uses():
    must = {"name", "expected_rates", "n_velocity", "n_pressure", "n_dofs", "ncells", "nx", "nz",
            "dx", "dz", "length", "height", "vertices", "quads", "representative", "assemble",
            "velocity_at", "gradient_at", "pressure_at", "extend_velocity", "vertex_fields",
            "interpolate", "velocity_dofs_where", "velocity_dof_locations", "bed_dofs",
            "velocity_dofs_of_cells", "cells_containing", "cache_state", "load_cache_state",
            "errors", "mesh", "velocity_element", "pressure_element", "bed_facets", "intorder"}
    assert must <= set(declared_members()), must - set(declared_members())
    for k in declared_members():
        v = vars(Discretisation).get(k)
        if v is not None:
            assert (v.__doc__ or "").strip(), f"Discretisation.{k} has no docstring"


@pytest.mark.parametrize("name", SCHEMES)
@pytest.mark.parametrize("periodic", [False, True])
def test_every_registered_pair_implements_the_base(name, periodic):
    cls = schemes()[name]
    assert issubclass(cls, Discretisation) and not inspect.isabstract(cls)
    assert cls.name == name
    disc = cls(1.0, 0.5, 2, 2, periodic_x=periodic)
    missing = [k for k in declared_members() if not hasattr(disc, k)]
    assert not missing, f"{name} lacks {missing}"
    ints = ("nx", "nz", "ncells", "n_velocity", "n_pressure", "n_dofs", "intorder")
    assert all(isinstance(getattr(disc, k), (int, np.integer)) for k in ints)
    assert all(isinstance(getattr(disc, k), float) for k in ("length", "height", "dx", "dz"))
    assert isinstance(disc.expected_rates, dict) and disc.periodic is periodic
    assert disc.ncells == 4 and disc.n_dofs == disc.n_velocity + disc.n_pressure
    assert (disc.representative is not None) is periodic
    assert isinstance(disc.cache_state(), dict)
    disc.load_cache_state(disc.cache_state())


def test_the_pairs_inherit_only_what_they_can_use():
    """The structured fast assembly (shared element matrices, cached scatter map) belongs to
    Q2–Q1 only; the other pairs derive from the lattice base, not from Q2–Q1."""
    for name in SCHEMES:
        cls = schemes()[name]
        assert issubclass(cls, StructuredLattice)
        if cls is TaylorHoodQ2Q1:
            continue
        assert not issubclass(cls, TaylorHoodQ2Q1), name
        for member in ("_reference", "_gather", "_gather_cache"):
            assert not hasattr(cls, member), (name, member)


def test_the_base_cannot_be_instantiated():
    for cls in (Discretisation, StructuredLattice, fd.Q2Lattice):
        with pytest.raises(TypeError):
            cls(1.0, 1.0, 2, 2)


@pytest.mark.parametrize("module", SUBMODULES)
def test_each_submodule_imports_first_in_a_fresh_interpreter(module):
    code = f"import femchute.discretisation.{module}"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr


def _intra_package_imports(path):
    """Submodules of the package that the module at ``path`` imports anywhere (module level,
    or inside a function or class: a deferred import closes a cycle as well); '' for the
    package itself (its __init__, which imports every submodule)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            if node.module:
                out.add(node.module.split(".")[0])
            else:
                out.update(a.name for a in node.names)
                out.add("")
        elif isinstance(node, ast.ImportFrom) and node.module and (
                node.module == "femchute.discretisation"
                or node.module.startswith("femchute.discretisation.")):
            out.add(node.module[len("femchute.discretisation."):].split(".")[0])
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("femchute.discretisation."):
                    out.add(alias.name[len("femchute.discretisation."):].split(".")[0])
    return out


def test_no_import_cycle():
    """The submodules import each other along an acyclic graph, never the package __init__
    (which imports them); imports inside functions count."""
    graph = {m: _intra_package_imports(PACKAGE / f"{m}.py") for m in SUBMODULES}
    for m, deps in graph.items():
        assert "" not in deps, (m, deps)
        assert deps <= set(SUBMODULES), (m, deps)
    done, visiting = set(), []

    def visit(m):
        assert m not in visiting, f"import cycle: {' -> '.join(visiting + [m])}"
        if m in done:
            return
        visiting.append(m)
        for d in graph[m]:
            visit(d)
        visiting.pop()
        done.add(m)

    for m in SUBMODULES:
        visit(m)


def test_the_import_reader_sees_function_level_imports(tmp_path):
    """A deferred import (inside a function) is an edge of the graph too: the cycle that
    lattice -> cut_generic -> lattice once was, with the first import inside a method."""
    module = tmp_path / "m.py"
    module.write_text("from .base import X\n\n\ndef f():\n    from .cut_generic import g\n"
                      "    import femchute.discretisation.system\n    return g\n")
    assert _intra_package_imports(module) == {"base", "cut_generic", "system"}


def test_the_pairs_register_in_order_and_the_shim_is_gone():
    assert list(schemes())[:3] == ["taylor-hood-q2q1", "taylor-hood-p2p1", "q2-p1disc"]
    assert not (PACKAGE.parent / "pairs.py").exists()       # the re-export shim is gone


def test_the_cut_assembly_uses_only_public_members_of_the_pair():
    """cut_generic reads a pair only through its declared public members (no ``disc._x``),
    and no module of the package imports a private name of another."""
    source = (PACKAGE / "cut_generic.py").read_text()
    private = {node.attr for node in ast.walk(ast.parse(source))
               if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
               and node.value.id == "disc" and node.attr.startswith("_")}
    assert not private, private
    for m in SUBMODULES:
        for node in ast.walk(ast.parse((PACKAGE / f"{m}.py").read_text())):
            if isinstance(node, ast.ImportFrom) and node.level >= 1:
                names = [a.name for a in node.names if a.name.startswith("_")]
                assert not names, (m, node.module, names)


def test_the_custom_pair_example_uses_no_private_name():
    source = (PACKAGE.parent.parent / "examples" / "custom_pair.py").read_text()
    tree = ast.parse(source)
    private = sorted({node.attr for node in ast.walk(tree)
                      if isinstance(node, ast.Attribute) and node.attr.startswith("_")
                      and not node.attr.startswith("__")}
                     | {node.name for node in ast.walk(tree)
                        if isinstance(node, ast.FunctionDef) and node.name.startswith("_")
                        and not node.name.startswith("__")})
    assert not private, private


@pytest.mark.parametrize("name", SCHEMES)
def test_where_the_fluid_is_is_one_type(name):
    """Every pair assembles a FluidRegion; the public ``assemble`` also takes an integer
    array of whole cells (the same system), the internal members take only the region and
    name it in a TypeError."""
    from femchute.cutcell import FluidRegion
    disc = schemes()[name](1.0, 0.5, 3, 2)
    cells = np.array([0, 1, 2, 4])
    region = FluidRegion.whole(cells[::-1])
    assert region.cut is None and region.cells.tolist() == cells.tolist()
    assert np.asarray(region).tolist() == cells.tolist() and len(region) == 4
    assert FluidRegion.of(region) is region
    x = disc.interpolate(velocity=lambda X, Z: (X * Z, -Z), pressure=lambda X, Z: 1 - Z)
    args = (x, x, 1e-3, (1.0, -2.0), lambda d: 0.01 + 0 * d)
    a, b = disc.assemble(region, *args), disc.assemble(cells, *args)
    assert abs(a.matrix - b.matrix).max() == 0.0 and np.array_equal(a.rhs, b.rhs)
    with pytest.raises(TypeError, match="FluidRegion"):
        disc.assemble({"cells": cells}, *args)
    with pytest.raises(TypeError, match="assemble_generic takes a femchute.cutcell.FluidRegion"):
        disc.assemble_generic(cells, *args)
    with pytest.raises(TypeError, match="integers"):
        FluidRegion.whole(np.array([0.5]))
