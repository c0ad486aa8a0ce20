"""Case files: TOML -> frozen, validated dataclasses (no numerics here).

A case is one TOML file with one table per concern (docs/case-reference.md, generated from
this module by docs/_ext/casekeys.py; the equations behind the keys are docs/theory-model.md).
Every key is declared once below, as a dataclass field whose metadata carries its unit, its
meaning and the case kinds that use it; the loader, the ``--set`` overrides, the error
messages and the generated case-file reference all read that one declaration.

The keys that name a class (``discretisation.scheme``, ``time.scheme``, ``basal.law``,
``basal.coulomb_model``, ``material.rheology``) and ``discretisation.solver`` take their
allowed values from the registries of the modules that own them (:class:`Registered`), looked
up only when a value is checked: importing this module imports no numerics, and a class
registered by user code before a case is loaded is accepted.

Errors are :class:`CaseError`, a one-line message that names the offending key and value.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, get_args, get_origin

__all__ = ["Case", "CaseError", "load_case", "parse_case", "apply_overrides", "case_to_toml"]


class Registered:
    """The allowed values of a key that another module owns, as a lazy sequence of names.

    ``names`` is a function of no arguments that imports the owner and returns its names; it
    is called each time the values are iterated or tested with ``in``, so names registered
    after this module was imported count.
    """

    def __init__(self, names: Callable[[], Iterable[str]], owner: str):
        self._names = names
        self.owner = owner

    def __iter__(self):
        return iter(tuple(self._names()))

    def __contains__(self, value) -> bool:
        return value in tuple(self._names())

    def __repr__(self) -> str:
        return f"Registered({self.owner})"


def _element_pairs():
    from .discretisation import schemes
    return schemes()


def _steppers():
    from .stepper import steppers
    return steppers()


def _solvers():
    # the names resolve_solver accepts; whether pypardiso is installed is a matter of the
    # machine that runs the case, reported when the run starts
    from .linsolve import SOLVERS
    return ("auto",) + tuple(SOLVERS)


def _bed_laws():
    from .basal import bed_laws
    return bed_laws()


def _coulomb_models():
    from .basal import coulomb_models
    return coulomb_models()


def _rheologies():
    from .rheology import rheologies
    return rheologies()


KINDS = ("chute", "layer", "release")
BED_LAWS = Registered(_bed_laws, "femchute.basal.bed_laws")
COULOMB_MODELS = Registered(_coulomb_models, "femchute.basal.coulomb_models")
RHEOLOGIES = Registered(_rheologies, "femchute.rheology.rheologies")
ELEMENT_PAIRS = Registered(_element_pairs, "femchute.discretisation.schemes")
TIME_STEPPERS = Registered(_steppers, "femchute.stepper.steppers")
LINEAR_SOLVERS = Registered(_solvers, "femchute.linsolve.SOLVERS and 'auto'")
PROFILES = ("exponential", "uniform")


class CaseError(ValueError):
    """A case file or override that cannot be used; the message is one line naming the key."""


_REQUIRED = object()


def key(default=_REQUIRED, *, unit="", doc="", kinds=KINDS, choices=None, check=None,
        items=float):
    """Declare a case key: default (or required), unit, meaning, kinds and validation.

    ``choices`` is a tuple of the allowed values or a :class:`Registered` lookup.  ``check``
    is ``(predicate, text)``: the value is accepted when ``predicate(value)`` holds,
    otherwise the error says the key ``must be <text>``.  ``items``: the type of the entries
    of a list key (float: numbers, int: integers).
    """
    meta = dict(unit=unit, doc=doc, kinds=tuple(kinds), choices=choices, check=check,
                required=default is _REQUIRED, items=items)
    if default is _REQUIRED:
        return field(metadata=meta)
    if isinstance(default, list):
        return field(default_factory=lambda d=tuple(default): list(d), metadata=meta)
    return field(default=default, metadata=meta)


def _positive(v):
    return v > 0


def _nonneg(v):
    return v >= 0


POS = (_positive, "> 0")
NONNEG = (_nonneg, ">= 0")


@dataclass(frozen=True)
class CaseSection:
    """What the case is."""
    name: str = key(doc="short name of the case, used in output file headers")
    kind: str = key(doc="'chute': the paper's silo-fed chute with a free surface; "
                        "'layer': x-periodic layer of fixed depth with a flat traction-free top; "
                        "'release': material released from a layer or a column, its surface "
                        "tracked by markers, no inflow",
                    choices=KINDS)
    description: str = key("", doc="free text")


@dataclass(frozen=True)
class Geometry:
    """Slope-aligned geometry: x down-slope, z normal to the bed."""
    length: float = key(unit="m", doc="chute length L (layer: period in x)", check=POS)
    height: float = key(unit="m", doc="chute: height of the computational domain; "
                                      "layer: depth of the layer", check=POS)
    inclination_deg: float = key(unit="deg", doc="inclination zeta of the bed",
                                 check=(lambda v: abs(v) < 90, "in (-90, 90)"))
    gravity: float = key(9.81, unit="m/s^2", doc="gravitational acceleration g", check=POS)
    sides: str = key(None, doc="ends of a release: 'walls' (free-slip walls at x = 0 and "
                     "x = L, the default), 'periodic' (markers leaving at x = L re-enter at "
                     "x = 0) or 'outflow' (a wall at x = 0, traction-free outflow at x = L)",
                     kinds=("release",), choices=("walls", "periodic", "outflow"))
    bend_starts: list = key(None, unit="m", doc="arc length s along the bed at which each "
                            "bend begins, increasing: a bend is a circular arc that turns the "
                            "bed from the incline before it to the next one (unset: a "
                            "straight bed; docs/theory-curved-bed.md).  x becomes the arc "
                            "length s and z the distance n normal to the bed",
                            kinds=("chute", "release"))
    bend_radii: list = key(None, unit="m", doc="radius R of each bend's arc (required with "
                           "geometry.bend_starts); a concave bend (towards a flatter slope) "
                           "needs R > geometry.height", kinds=("chute", "release"),
                           check=(lambda v: all(r > 0 for r in v), "a list of numbers > 0"))
    bend_inclinations_deg: list = key(None, unit="deg", doc="inclination zeta of the incline "
                                      "after each bend (required with geometry.bend_starts; 0: "
                                      "a horizontal run-out, negative: rising again)",
                                      kinds=("chute", "release"),
                                      check=(lambda v: all(abs(a) < 90 for a in v),
                                             "a list of numbers in (-90, 90)"))


def _angle(v):
    return 0 <= v < 90


ANGLE = (_angle, "in [0, 90)")


@dataclass(frozen=True, kw_only=True)
class Material:
    """The material: its rheology (docs/theory-model.md, eqs. (4), (4a), (4b)) and density."""
    rheology: str = key("bingham", doc="effective viscosity: "
                        "'bingham': eq. (4), nu_eff = nu + tau0/|D| (1 - exp(-m |D|)); "
                        "'mu-i': eq. (4a), tau0 replaced by mu(I) p+ with "
                        "mu(I) = mu_s + delta_mu/(i0/I + 1), I = d |D|/sqrt(p+); "
                        "'pressure-yield': eq. (4b), tau0 replaced by p+ sin(phi); "
                        "p+ = max(p, 0), the kinematic pressure clipped at zero",
                        choices=RHEOLOGIES)
    viscosity: float = key(unit="m^2/s", doc="kinematic viscosity nu (for 'mu-i' and "
                           "'pressure-yield' a Newtonian floor: nu_eff = nu where p <= 0)",
                           check=POS)
    viscosity_floor: str = key(None, doc="how a pressure-dependent rheology uses nu: "
                               "'lower-bound' (nu_eff = max(nu, tau_y (1 - exp(-m |D|))/|D|): "
                               "nu acts only where the plastic viscosity falls below it, as "
                               "in the mu(I) solver of Lagree, Staron & Popinet 2011; the "
                               "default for 'mu-i', whose nu is a regularisation) or 'added' "
                               "(nu_eff = nu + tau_y (1 - exp(-m |D|))/|D|, the form of eq. "
                               "(4); the default for 'pressure-yield', whose nu is the "
                               "material's viscosity); 'bingham' always adds its nu (eq. (4))",
                               choices=("lower-bound", "added"))
    yield_stress: float = key(None, unit="m^2/s^2", doc="yield stress divided by density, "
                              "tau0/rho (required for rheology = 'bingham')", check=NONNEG)
    regularisation: float = key(unit="s", doc="regularisation exponent m of eqs. (4), (4a), "
                                "(4b)", check=POS)
    density: float = key(1500.0, unit="kg/m^3", doc="bulk density rho, for dimensional output "
                                                    "and the pressure scale P = rho g H", check=POS)
    mu_s: float = key(None, doc="static friction coefficient mu_s of mu(I) (required for "
                      "rheology = 'mu-i')", check=NONNEG)
    delta_mu: float = key(None, doc="mu_2 - mu_s: the rise of mu(I) from I = 0 to I = "
                          "infinity (required for rheology = 'mu-i')", check=NONNEG)
    i0: float = key(None, doc="inertial number I0 at which mu(I) = mu_s + delta_mu/2 "
                    "(required for rheology = 'mu-i')", check=POS)
    grain_diameter: float = key(None, unit="m", doc="grain diameter d in I = d |D|/sqrt(p+) "
                                "(required for rheology = 'mu-i')", check=POS)
    internal_friction_angle_deg: float = key(None, unit="deg", doc="internal friction angle "
                                             "phi of the yield stress p+ sin(phi) (required "
                                             "for rheology = 'pressure-yield')", check=ANGLE)


@dataclass(frozen=True)
class Basal:
    """Bed law at z = 0."""
    law: str = key(doc="bed law (see `femchute schemes`)", choices=BED_LAWS)
    friction_angle_deg: float = key(None, unit="deg", doc="bed friction angle delta "
                                    "(required for law = 'coulomb' and law = 'voellmy')",
                                    check=ANGLE)
    coulomb_model: str = key("stick", doc="'paper': c_F = sign(u_b) tan(delta), zero where "
                             "u_b = 0 (eq. 12), N may be tensile; 'stick': a true stick state "
                             "(u_b = 0 while |T| <= tan(delta) N+) and no friction under tension "
                             "(N+ = max(N, 0)), solved by an active set in each step",
                             choices=COULOMB_MODELS)
    active_set_iterations: int = key(20, doc="largest number of active-set sweeps per step "
                                     "(coulomb_model = 'stick', law = 'voellmy')", check=POS)
    turbulence_coefficient: float = key(None, unit="m/s^2", doc="Voellmy turbulence "
                                        "coefficient xi: bed shear stress tan(delta) N+ + "
                                        "g u_b^2/xi (required for law = 'voellmy', which has "
                                        "the stick state of coulomb_model = 'stick')",
                                        check=POS)
    contact_line: str = key("none", doc="the contact line of a front on a no-slip bed "
                            "(law = 'no-slip' only; docs/theory-surface.md, \"A declared "
                            "contact line\"): 'none' (u_b = 0 on the whole bed); 'navier-slip' "
                            "(Navier slip u_b = slip_length du/dz, the traction "
                            "-(nu_eff/slip_length) u_b, over the wet bed cells within "
                            "contact_width slip lengths of each contact line, no-slip "
                            "elsewhere); 'navier-slip-everywhere' (the Navier slip on the "
                            "whole wet bed)", choices=("none", "navier-slip",
                                                       "navier-slip-everywhere"))
    slip_length: float = key(None, unit="m", doc="Navier slip length l_s (required for "
                             "contact_line other than 'none'): a few grain diameters for a "
                             "granular bed (1-5 d), and small against the flow depth",
                             check=POS)
    contact_width: float = key(5.0, doc="width of the slipping bed next to a contact line, in "
                               "slip lengths (contact_line = 'navier-slip'): the wet bed cells "
                               "that reach within contact_width * slip_length of the contact "
                               "point slip, the last wet cell always", check=NONNEG)


@dataclass(frozen=True)
class Inflow:
    """Silo inflow at x = 0, 0 <= z <= height (chute only)."""
    height: float = key(unit="m", doc="inlet (gate opening) height h_in", kinds=("chute",),
                        check=POS)
    mean_velocity: float = key(unit="m/s", doc="mean inflow velocity", kinds=("chute",),
                               check=POS)
    profile: str = key("exponential", doc="'exponential': u_in = kappa (alpha - exp(beta z)), "
                       "kappa from the mean; 'uniform': u_in = mean_velocity",
                       kinds=("chute",), choices=PROFILES)
    alpha: float = key(1000.0, doc="alpha of the exponential profile (dimensionless)",
                       kinds=("chute",), check=POS)
    beta: float = key(45.9, unit="1/m", doc="beta of the exponential profile",
                      kinds=("chute",), check=POS)
    trace: str = key("nodal", doc="how u_in is imposed on the inlet nodes: 'nodal' (its "
                     "values there) or 'l2' (the L2 projection of u_in, zero above the gate, "
                     "onto the quadratic velocity trace on x = 0: the inflow flux is exact on "
                     "every mesh; docs/theory-surface.md)", kinds=("chute",),
                     choices=("nodal", "l2"))
    duration: float = key(None, unit="s", doc="a finite silo: the gate closes at t = "
                          "duration (a step lands on it): the inflow stops, exactly h_in "
                          "mean_velocity duration has entered, and the inlet x = 0 becomes "
                          "a no-slip wall over its whole height (u = w = 0, as the gate wall "
                          "above h_in always is); the chute can then come to rest "
                          "(time.stop_kinetic_energy; docs/theory-surface.md, \"A finite "
                          "silo\"); unset: the silo feeds to time.end",
                          kinds=("chute",), check=POS)


@dataclass(frozen=True)
class Initial:
    """Initial state of a layer or of released material (layer, release)."""
    velocity: float = key(0.0, unit="m/s", doc="uniform initial down-slope velocity",
                          kinds=("layer", "release"))
    shape: str = key(None, doc="region the material fills at t = 0: 'layer' (0 <= z < depth, "
                     "the default), 'column' (also 0 <= x < width) or 'pool' (everything "
                     "below a horizontal surface, depth above the bed's lowest point: a pool "
                     "at rest in a basin; docs/theory-curved-bed.md)", kinds=("release",),
                     choices=("layer", "column", "pool"))
    depth: float = key(None, unit="m", doc="depth of the layer, height of the column, depth "
                       "of the pool at the bed's lowest point (required for kind = "
                       "'release')", kinds=("release",), check=POS)
    width: float = key(None, unit="m", doc="width of the column (required for shape = "
                       "'column')", kinds=("release",), check=POS)


def _all_positive(v):
    return all(c > 0 for c in v)


def _ratios_ok(v):
    return all(1e-3 <= r <= 1e3 for r in v)


def _grading_doc(axis: str, extent: str) -> tuple[str, str, str]:
    n = "mesh.n" + axis
    return (f"interior breakpoints of the {axis}-grading, increasing inside (0, {extent}): "
            f"they split [0, {extent}] into len + 1 segments (unset: one segment; "
            "docs/theory-fem.md, \"Graded meshes\")",
            f"cells in each segment of mesh.{axis}_breaks, summing to {n} (required with "
            f"mesh.{axis}_breaks; unset: all {n} cells in one segment)",
            f"geometric ratio of each segment: the cell size grows by this factor from the "
            f"segment's start to its end (cell k of n is ratio^(1/n) times cell k - 1; the map "
            f"does not depend on n, so refining keeps the grading); unset: 1 (uniform) in every "
            f"segment.  With {n} and no other grading key a single ratio grades the whole axis")


_XB, _XC, _XR = _grading_doc("x", "geometry.length")
_ZB, _ZC, _ZR = _grading_doc("z", "geometry.height")


@dataclass(frozen=True)
class Mesh:
    """Structured quad mesh of [0, length] x [0, height], uniform or tensor-product graded."""
    nx: int = key(doc="cells along x (in all, on a graded mesh)", check=POS)
    nz: int = key(doc="cells along z (in all, on a graded mesh)", check=POS)
    markers_per_cell: int = key(3, doc="k: markers are seeded k x k per cell (chute, "
                                "release); on a graded mesh k x k per cell of the smallest "
                                "width and height, on the uniform lattice of that spacing "
                                "(more markers in the larger cells, all of one area)",
                                kinds=("chute", "release"), check=POS)
    x_breaks: list = key(None, unit="m", doc=_XB)
    x_cells: list = key(None, doc=_XC, items=int, check=(_all_positive, "a list of integers > 0"))
    x_ratios: list = key(None, doc=_XR, check=(_ratios_ok, "a list of numbers in [0.001, 1000]"))
    z_breaks: list = key(None, unit="m", doc=_ZB)
    z_cells: list = key(None, doc=_ZC, items=int, check=(_all_positive, "a list of integers > 0"))
    z_ratios: list = key(None, doc=_ZR, check=(_ratios_ok, "a list of numbers in [0.001, 1000]"))


@dataclass(frozen=True)
class Time:
    """Time stepping."""
    end: float = key(unit="s", doc="end time", check=POS)
    cfl: float = key(0.9, doc="Courant number of the marker motion, dt <= cfl min(dx, dz)/max|u| "
                     "(0.9: the largest that keeps the chute's outputs within their "
                     "discretisation error, bench/courant.py)",
                     check=(lambda v: 0 < v <= 1, "in (0, 1]"))
    dt_max: float = key(None, unit="s", doc="largest time step (default 0.01 s for kind = "
                        "'chute', the largest that keeps the paper chute's outputs within "
                        "their discretisation error, bench/courant.py; 0.001 s for the other "
                        "kinds)", check=POS)
    dt_min: float = key(1e-7, unit="s", doc="a step below this stops the run as failed",
                        check=POS)
    marker_substeps: bool = key(True, doc="graded meshes: the flow's time step keeps the "
                                "Courant bound cfl of the mean cell (length/nx, "
                                "height/nz), the markers move through it in substeps that "
                                "keep it in their own cells (so a graded mesh takes the "
                                "steps of the uniform mesh of its cell count); false: the "
                                "time step keeps it in the smallest cell a marker is in "
                                "(docs/theory-fem.md, \"Graded meshes\"); no effect on a "
                                "uniform mesh")
    scheme: str = key("backward-euler", doc="time stepper (see `femchute schemes`)",
                      choices=TIME_STEPPERS)
    picard_iterations: int = key(1, doc="Picard sweeps per step for nu_eff and convection "
                                 "(1: fully lagged, semi-implicit)", check=POS)
    picard_tolerance: float = key(1e-6, doc="relative change of u that ends the Picard sweeps",
                                  check=POS)
    start_from_rest: str = key(None, doc="the linearisation of a step that starts from a "
                               "strain-free state (|D| = 0 everywhere): 'newtonian' (first "
                               "solve the step with nu_eff = nu and linearise at that "
                               "predictor: a released column yields at once) or 'rigid' (the "
                               "regularised law's rigid value nu_eff(0) everywhere: a material "
                               "below its yield stress stays exactly at rest); default "
                               "'newtonian' for kind = 'release', 'rigid' for the others "
                               "(docs/theory-model.md, \"Starting from rest\")",
                               choices=("newtonian", "rigid"))
    stop_kinetic_energy: float = key(None, doc="end the run (as at time.end) at the first "
                                     "output time such that the kinetic energy of the "
                                     "material has stayed below this fraction of its peak at "
                                     "every step since the previous output time; for a chute "
                                     "(which needs inflow.duration) only output times after "
                                     "the gate closed count, over the steps since it closed; "
                                     "unset: run to time.end", kinds=("chute", "release"),
                                     check=(lambda v: 0 < v < 1, "in (0, 1)"))


@dataclass(frozen=True)
class Output:
    """What is written and when."""
    every: float = key(unit="s", doc="output interval", check=POS)
    stations: list = key([], unit="m", doc="x positions of the through-depth profiles "
                         "(stations.csv); default: x = L/4, L/2, 3L/4")
    fields: bool = key(True, doc="write fields.xdmf/.h5")
    points_per_depth: int = key(21, doc="points through the depth at each station", check=POS)
    checkpoint_every: float = key(0.0, unit="s", doc="checkpoint interval (0: a checkpoint at "
                                  "every output time)", check=NONNEG)


@dataclass(frozen=True)
class DiscretisationSection:
    """Spatial discretisation and linear solver."""
    scheme: str = key("taylor-hood-q2q1", doc="element pair (see `femchute schemes`)",
                      choices=ELEMENT_PAIRS)
    solver: str = key("auto", doc="sparse direct solver: 'auto' (scipy's SuperLU: as fast as "
                      "PARDISO on the chute, whose pattern changes every step, and exact on "
                      "resume; bench/README.md), 'superlu', 'pardiso' (needs pypardiso when "
                      "the case runs)", choices=LINEAR_SOLVERS)
    surface: str = key("cut-cell", doc="free surface seen by the momentum equation: "
                       "'cut-cell' (the default): the height function of the markers, partly "
                       "filled cells integrated over their fluid part, the scheme that "
                       "converges (docs/theory-surface.md, docs/reproduction.md); "
                       "'whole-cell': every cell holding a marker counts as full, the paper's "
                       "MAC staircase, kept to reproduce the paper's method "
                       "(cases/paper/method/)", kinds=("chute", "release"),
                       choices=("cut-cell", "whole-cell"))
    min_cut_fraction: float = key(0.01, doc="cut cells with a smaller fluid fraction are left "
                                  "out (surface = 'cut-cell'; docs/theory-surface.md)",
                                  kinds=("chute", "release"),
                                  check=(lambda v: 0 <= v < 1, "in [0, 1)"))
    overhang: str = key("height-function", doc="cut cells in a multi-valued column (markers "
                        "above an empty cell: an overturning front, a nose off the bed): "
                        "'height-function' (the column's kernel depth, from the bed up) or "
                        "'marker-fraction' (each cell integrated as a whole cell times the "
                        "markers' area fraction; docs/theory-surface.md)",
                        kinds=("chute", "release"),
                        choices=("height-function", "marker-fraction"))
    redistribute_every: int = key(10, doc="every this many steps the markers of the "
                                  "single-valued columns are stacked from the bed up and, in "
                                  "the body of the flow, spread along x at the quantiles of "
                                  "their mass-exact filtered column areas, so that they fill "
                                  "the material uniformly (docs/theory-surface.md, 'The "
                                  "markers are the material'); 0: never",
                                  kinds=("chute", "release"),
                                  check=(lambda v: 0 <= v <= 1_000_000, "in [0, 1000000]"))


def _all_positive_numbers(v):
    return all(c > 0 for c in v)


POS_LIST = (_all_positive_numbers, "a list of numbers > 0")


@dataclass(frozen=True)
class Walls:
    """Walls across the flow: bed-normal blocks of whole grid cells (docs/theory-walls.md).

    For chutes and releases; each wall is a no-slip or free-slip block of columns and rows,
    and the force of the material on it is written to timeseries.csv and summary.json."""
    positions: list = key([], unit="m", doc="down-slope coordinate x of each wall's upstream "
                          "face, increasing, each on a grid line inside (0, geometry.length) "
                          "(a wall does not cover the first column, the chute's inlet strip); "
                          "[] for none (the force on a release's wall at x = L is still "
                          "reported)", kinds=("chute", "release"))
    heights: list = key([], unit="m", doc="height of each wall above the bed, on a grid line, "
                        "<= geometry.height (material that would overtop a wall stops the "
                        "run: overtopping is not modelled)", kinds=("chute", "release"),
                        check=POS_LIST)
    thicknesses: list = key(None, unit="m", doc="down-slope thickness of each wall, its "
                            "downstream face on a grid line before x = geometry.length, the "
                            "walls at least one column apart (unset: one column each)",
                            kinds=("chute", "release"), check=POS_LIST)
    condition: str = key("no-slip", doc="velocity on the wall's faces: 'no-slip' (u = w = 0) "
                         "or 'free-slip' (the face-normal component zero, the tangential "
                         "traction zero)", kinds=("chute", "release"),
                         choices=("no-slip", "free-slip"))


SECTIONS: dict[str, type] = {
    "case": CaseSection, "geometry": Geometry, "material": Material, "basal": Basal,
    "inflow": Inflow, "initial": Initial, "mesh": Mesh, "time": Time, "output": Output,
    "discretisation": DiscretisationSection, "walls": Walls,
}
#: sections each kind must have; the others it may not have
_KIND_SECTIONS = {"chute": {"inflow"}, "layer": {"initial"}, "release": {"initial"}}
_OPTIONAL_SECTIONS = {"discretisation", "walls"}


@dataclass(frozen=True)
class Case:
    """A resolved, validated case."""
    case: CaseSection
    geometry: Geometry
    material: Material
    basal: Basal
    mesh: Mesh
    time: Time
    output: Output
    inflow: Inflow | None = None
    initial: Initial | None = None
    discretisation: DiscretisationSection = field(default_factory=DiscretisationSection)
    walls: Walls | None = None
    source: str = ""

    @property
    def kind(self) -> str:
        return self.case.kind

    @property
    def stations(self) -> list[float]:
        """Station x positions (m); the default is L/4, L/2, 3L/4."""
        if self.output.stations:
            return [float(s) for s in self.output.stations]
        L = self.geometry.length
        return [0.25 * L, 0.5 * L, 0.75 * L]

    def to_dict(self) -> dict:
        """Plain nested dict of all keys (defaults included), for writing case.toml."""
        out = {}
        for name in SECTIONS:
            sec = getattr(self, name)
            if sec is None:
                continue
            out[name] = {f.name: getattr(sec, f.name) for f in dataclasses.fields(sec)
                         if getattr(sec, f.name) is not None}
        return out

    def replace(self, **overrides: Any) -> "Case":
        """A new case with ``section.key`` overrides (validated), e.g. ``{"mesh.nx": 40}``."""
        return apply_overrides(self, [f"{k}={_toml_value(v)}" for k, v in overrides.items()])


# --------------------------------------------------------------------------------------------
def _type_name(tp) -> str:
    return {float: "a number", int: "an integer", str: "a string", bool: "true or false",
            list: "a list"}.get(tp, str(tp))


def _field_type(f) -> type:
    tp = f.type
    if isinstance(tp, str):
        tp = {"float": float, "int": int, "str": str, "bool": bool, "list": list}[tp]
    if get_origin(tp) is not None:
        tp = get_args(tp)[0]
    return tp


def _coerce(section: str, f, value):
    """Check the TOML type of one value and convert ints to floats where floats are meant."""
    tp = _field_type(f)
    where = f"{section}.{f.name}"
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CaseError(f"{where} = {value!r}: must be {_type_name(tp)}")
        value = float(value)
        if not math.isfinite(value):
            raise CaseError(f"{where} = {value!r}: must be a finite number")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise CaseError(f"{where} = {value!r}: must be {_type_name(tp)}")
    elif tp is bool:
        if not isinstance(value, bool):
            raise CaseError(f"{where} = {value!r}: must be {_type_name(tp)}")
    elif tp is str:
        if not isinstance(value, str):
            raise CaseError(f"{where} = {value!r}: must be {_type_name(tp)}")
    elif tp is list:
        if not isinstance(value, list):
            raise CaseError(f"{where} = {value!r}: must be {_type_name(tp)}")
        if f.metadata.get("items") is int:
            if any(isinstance(v, bool) or not isinstance(v, int) for v in value):
                raise CaseError(f"{where} = {value!r}: must be a list of integers")
        else:
            for v in value:
                if (isinstance(v, bool) or not isinstance(v, (int, float))
                        or not math.isfinite(v)):
                    raise CaseError(f"{where} = {value!r}: must be a list of numbers")
            value = [float(v) for v in value]
    meta = f.metadata
    if meta["choices"] is not None:
        choices = tuple(meta["choices"])
        if value not in choices:
            raise CaseError(f"{where} = {value!r}: must be one of "
                            + ", ".join(repr(c) for c in choices) + _suggest(value, choices))
    if meta["check"] is not None and value is not None:
        pred, text = meta["check"]
        if not pred(value):
            raise CaseError(f"{where} = {value!r}: must be {text}")
    return value


def _suggest(word: str, candidates) -> str:
    close = difflib.get_close_matches(word, list(candidates), n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _build_section(name: str, cls: type, table: Any):
    if not isinstance(table, dict):
        raise CaseError(f"[{name}] must be a table, got {table!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in table:
        if k not in fields:
            raise CaseError(f"unknown key {name}.{k}{_suggest(k, fields)}; valid keys: "
                            + ", ".join(fields))
    kwargs = {}
    for fname, f in fields.items():
        if fname in table:
            kwargs[fname] = _coerce(name, f, table[fname])
        elif f.metadata["required"]:
            raise CaseError(f"missing required key {name}.{fname}")
    return cls(**kwargs)


def parse_case(data: dict, source: str = "") -> Case:
    """Validate a nested dict (as read from TOML) into a :class:`Case`."""
    if not isinstance(data, dict):
        raise CaseError("a case must be a table of tables")
    for sec in data:
        if sec not in SECTIONS:
            raise CaseError(f"unknown section [{sec}]{_suggest(sec, SECTIONS)}; valid sections: "
                            + ", ".join(SECTIONS))
    if "case" not in data:
        raise CaseError("missing required section [case]")
    head = _build_section("case", CaseSection, data["case"])
    kind = head.kind
    needed = {"geometry", "material", "basal", "mesh", "time", "output"} | _KIND_SECTIONS[kind]
    for sec in sorted(needed):
        if sec not in data:
            raise CaseError(f"missing required section [{sec}] (kind = '{kind}')")
    for other_kind, secs in _KIND_SECTIONS.items():
        if other_kind != kind:
            for sec in secs - _KIND_SECTIONS[kind]:
                if sec in data:
                    raise CaseError(f"section [{sec}] is for kind = '{other_kind}', "
                                    f"not kind = '{kind}'")
    built = {"case": head}
    for sec, cls in SECTIONS.items():
        if sec != "case" and sec in data:
            built[sec] = _build_section(sec, cls, data[sec])
    case = _resolve_defaults(Case(source=source, **built))
    _check_consistency(case)
    return case


DT_MAX_DEFAULT = {"chute": 0.01}
"""``time.dt_max`` (s) of a case that leaves it out, by kind; 0.001 s for kinds not listed."""


def _resolve_defaults(case: Case) -> Case:
    """Fill the keys whose default depends on the kind (``time.dt_max``), so that the
    resolved case a run writes names them."""
    if case.time.dt_max is not None:
        return case
    dt_max = DT_MAX_DEFAULT.get(case.kind, 1e-3)
    return dataclasses.replace(case, time=dataclasses.replace(case.time, dt_max=dt_max))


def _check_required_by_choice(case: Case) -> None:
    """The [basal] keys the bed law needs and the [material] keys the rheology needs (the
    ``required_keys`` of the registered classes)."""
    from .basal import get_bed_law
    from .rheology import get_rheology
    b, mat = case.basal, case.material
    for name in get_bed_law(b.law).required_keys:
        if getattr(b, name) is None:
            raise CaseError(f"missing required key basal.{name} (basal.law = {b.law!r})")
    for name in get_rheology(mat.rheology).required_keys:
        if getattr(mat, name) is None:
            raise CaseError(f"missing required key material.{name} "
                            f"(material.rheology = {mat.rheology!r})")


def _check_consistency(case: Case) -> None:
    """Checks that involve more than one key."""
    _check_required_by_choice(case)
    _check_contact_line(case)
    g = case.geometry
    for s in case.output.stations:
        if not 0.0 <= s <= g.length:
            raise CaseError(f"output.stations contains {s!r}: must lie in "
                            f"[0, geometry.length = {g.length}]")
    if case.kind == "release":
        _check_release(case)
    if case.kind == "chute":
        inf = case.inflow
        if inf.height > g.height:
            raise CaseError(f"inflow.height = {inf.height!r}: must be <= geometry.height = "
                            f"{g.height}")
        if inf.profile == "exponential" and inf.beta * inf.height >= math.log(inf.alpha):
            raise CaseError(f"inflow.alpha = {inf.alpha!r}: must exceed exp(inflow.beta "
                            f"inflow.height) = exp({inf.beta!r} * {inf.height!r}) so that "
                            "u_in >= 0")
    m = case.mesh
    if m.nx > 100_000 or m.nz > 100_000 or m.nx * m.nz > 20_000_000:
        raise CaseError(f"mesh.nx = {m.nx}, mesh.nz = {m.nz}: at most 100000 each and 2e7 "
                        "cells in all")
    if m.markers_per_cell > 20:
        raise CaseError(f"mesh.markers_per_cell = {m.markers_per_cell}: at most 20")
    _check_grading(case)
    _check_bends(case)
    if case.time.stop_kinetic_energy is not None and case.kind not in ("chute", "release"):
        raise CaseError(f"time.stop_kinetic_energy is for kind = 'release' and 'chute', not "
                        f"kind = '{case.kind}'")
    if (case.time.stop_kinetic_energy is not None and case.kind == "chute"
            and case.inflow.duration is None):
        raise CaseError("time.stop_kinetic_energy needs inflow.duration for kind = 'chute' "
                        "(a silo that feeds until time.end never comes to rest)")
    if case.time.dt_min >= case.time.dt_max:
        raise CaseError(f"time.dt_min = {case.time.dt_min!r}: must be < time.dt_max = "
                        f"{case.time.dt_max!r}")
    _check_paper_law_surface(case)
    if case.walls is not None:
        _check_walls(case)
    if (case.kind in ("chute", "release") and case.discretisation.overhang != "height-function"
            and surface_of(case) != "cut-cell"):
        raise CaseError(f"discretisation.overhang = {case.discretisation.overhang!r} is for "
                        "discretisation.surface = 'cut-cell' (whole cells already count every "
                        "cell holding a marker as full)")


def _check_contact_line(case: Case) -> None:
    """``basal.contact_line``: a no-slip bed, a slip length, a straight bed, no walls."""
    b = case.basal
    if b.contact_line == "none":
        return
    where = f"basal.contact_line = {b.contact_line!r}"
    if b.law != "no-slip":
        raise CaseError(f"{where} is for basal.law = 'no-slip', not basal.law = {b.law!r} "
                        "(a slipping bed law has no contact-line singularity to regularise)")
    if b.slip_length is None:
        raise CaseError(f"missing required key basal.slip_length ({where})")
    if case.geometry.bend_starts:
        raise CaseError(f"{where}: a curved bed (geometry.bend_starts) is not supported; "
                        "use basal.contact_line = 'none'")
    if case.walls is not None and case.walls.positions:
        raise CaseError(f"{where}: walls across the flow (walls.positions) are not "
                        "supported (a wet cell next to a wall column would count as a contact "
                        "line); use basal.contact_line = 'none'")


def _check_walls(case: Case) -> None:
    """[walls]: for chutes and releases; the faces on grid lines, inside the domain, apart
    (:func:`femchute.walls.resolve_walls`), on a straight segment of a curved bed; a
    release's initial material not above a wall it reaches (it would overtop at t = 0)."""
    if case.kind == "layer":
        raise CaseError("[walls] is for kind = 'chute' and kind = 'release', not kind = "
                        "'layer' (an x-periodic layer of fixed depth has no free surface to "
                        "pile against a wall)")
    import numpy as np

    from .grading import mesh_lines
    from .walls import resolve_walls
    g, m = case.geometry, case.mesh
    xs, zs = mesh_lines(case)
    xs = np.linspace(0.0, g.length, m.nx + 1) if xs is None else xs
    zs = np.linspace(0.0, g.height, m.nz + 1) if zs is None else zs
    walls = resolve_walls(case.walls, xs, zs)
    if g.bend_starts:   # on a curved bed: on a straight segment (one local frame, the force's)
        from .bed_geometry import bed_curve_of
        try:
            arcs = bed_curve_of(g).arcs()
        except ValueError:
            arcs = []                       # the bend keys' own check names the error
        for w in walls:
            for s0, s1, _ in arcs:
                if w.x_up < s1 and w.x_down > s0:
                    raise CaseError(f"walls.positions = {_toml_value(case.walls.positions)}: "
                                    f"wall {w.number} (s = {w.x_up:.6g}..{w.x_down:.6g} m) "
                                    f"stands on the bend s = {s0:.6g}..{s1:.6g} m; on a curved "
                                    "bed a wall must stand on a straight segment")
    if case.kind == "release" and case.initial.depth is not None:
        ini = case.initial
        reach = ini.width if ini.shape == "column" else g.length
        for w in walls:
            if reach >= w.x_up * (1 - 1e-12) and ini.depth > w.z_top:
                raise CaseError(f"initial.depth = {ini.depth!r}: the released material reaches "
                                f"wall {w.number} (x = {w.x_up:.6g} m) and stands above its "
                                f"height walls.heights = {_toml_value(case.walls.heights)}: "
                                "it would overtop at t = 0")


def _check_grading(case: Case) -> None:
    """The grading keys of each axis: breakpoints increasing inside the domain, one cell
    count (summing to nx or nz) and one ratio per segment; a graded mesh only with an element
    pair that supports one (``supports_graded``)."""
    m, g = case.mesh, case.geometry
    graded = False
    for axis, extent, ename, n in (("x", g.length, "geometry.length", m.nx),
                                   ("z", g.height, "geometry.height", m.nz)):
        breaks = getattr(m, f"{axis}_breaks")
        cells = getattr(m, f"{axis}_cells")
        ratios = getattr(m, f"{axis}_ratios")
        nseg = len(breaks or []) + 1
        if breaks:
            if not all(0.0 < b < extent for b in breaks) or any(
                    b1 <= b0 for b0, b1 in zip(breaks, breaks[1:])):
                raise CaseError(f"mesh.{axis}_breaks = {_toml_value(breaks)}: must be increasing "
                                f"and inside (0, {ename} = {extent})")
            if cells is None:
                raise CaseError(f"missing required key mesh.{axis}_cells (mesh.{axis}_breaks "
                                f"makes {nseg} segments)")
        if cells is not None:
            if len(cells) != nseg:
                raise CaseError(f"mesh.{axis}_cells = {_toml_value(cells)}: must have {nseg} "
                                f"entries, one per segment of mesh.{axis}_breaks")
            if sum(cells) != n:
                raise CaseError(f"mesh.{axis}_cells = {_toml_value(cells)}: must sum to "
                                f"mesh.n{axis} = {n}")
        if ratios is not None and len(ratios) != nseg:
            raise CaseError(f"mesh.{axis}_ratios = {_toml_value(ratios)}: must have {nseg} "
                            f"entries, one per segment" + (f" of mesh.{axis}_breaks" if breaks
                                                           else ""))
        graded = graded or bool(breaks) or any(r != 1.0 for r in ratios or [])
    if not graded:
        return
    from .discretisation import get_scheme, schemes
    scheme = case.discretisation.scheme
    if not get_scheme(scheme).supports_graded:
        able = [n for n, c in schemes().items() if c.supports_graded]
        raise CaseError(f"discretisation.scheme = {scheme!r} does not support a graded mesh "
                        "(mesh.x_breaks, x_ratios, z_breaks, z_ratios): use a uniform mesh"
                        + (" or " + ", ".join(repr(n) for n in able) if able else ""))


def _check_bends(case: Case) -> None:
    """The bend keys: the same number of entries, arcs that do not overlap and end inside the
    bed, concave radii larger than the domain height, an element pair that supports a curved
    bed."""
    g = case.geometry
    given = [k for k in ("bend_starts", "bend_radii", "bend_inclinations_deg")
             if getattr(g, k) is not None]
    if not given:
        return
    if len(given) < 3:
        missing = sorted({"bend_starts", "bend_radii", "bend_inclinations_deg"} - set(given))
        raise CaseError(f"missing required key geometry.{missing[0]} (geometry.{given[0]} "
                        "describes bends)")
    n = len(g.bend_starts)
    for k in ("bend_radii", "bend_inclinations_deg"):
        if len(getattr(g, k)) != n:
            raise CaseError(f"geometry.{k} = {_toml_value(getattr(g, k))}: must have {n} "
                            "entries, one per entry of geometry.bend_starts")
    from .bed_geometry import bed_curve_of
    try:
        bed = bed_curve_of(g)
    except ValueError as exc:
        raise CaseError(f"geometry.bend_starts = {_toml_value(g.bend_starts)}: {exc}") from None
    for k, (s0, s1, kappa) in enumerate(bed.arcs()):
        if s0 < 0.0 or s1 > g.length * (1 + 1e-9):
            raise CaseError(f"geometry.bend_starts = {_toml_value(g.bend_starts)}: bend {k} "
                            f"runs over s = {s0:.6g} to {s1:.6g} m, which must lie inside [0, "
                            f"geometry.length = {g.length}]")
        if kappa > 0 and g.bend_radii[k] <= g.height:
            raise CaseError(f"geometry.bend_radii = {_toml_value(g.bend_radii)}: the concave "
                            f"bend {k} needs a radius > geometry.height = {g.height} (the "
                            "bed-normal lines meet at its centre)")
    if case.kind not in ("chute", "release"):
        raise CaseError(f"geometry.bend_starts is for kind = 'chute' or 'release', not kind "
                        f"= '{case.kind}'")
    from .discretisation import get_scheme, schemes
    scheme = case.discretisation.scheme
    if not get_scheme(scheme).supports_curved_bed:
        able = [n for n, c in schemes().items() if c.supports_curved_bed]
        raise CaseError(f"discretisation.scheme = {scheme!r} does not support a curved bed "
                        "(geometry.bend_starts)" + (": use " + ", ".join(repr(a) for a in able)
                                                    if able else ""))


def start_from_rest_of(case: Case) -> str:
    """``time.start_from_rest``, else 'newtonian' for kind = 'release', 'rigid' otherwise."""
    return case.time.start_from_rest or ("newtonian" if case.kind == "release" else "rigid")


def surface_of(case: Case) -> str:
    """The free surface a case's momentum equation sees (``discretisation.surface``)."""
    return case.discretisation.surface


def _check_paper_law_surface(case: Case) -> None:
    """The paper's Coulomb law (12) on a cut-cell surface is refused: it keeps friction
    under tension, and in a front wedge a fraction of a cell thick the bed normal stress
    turns tensile, so friction accelerates the front (the chute blew up within 40-80 steps
    on 20×6, 75×18 and 112×27; docs/theory-surface.md, "Cut cells")."""
    b = case.basal
    if case.kind not in ("chute", "release") or b.law != "coulomb" or b.coulomb_model != "paper":
        return
    if surface_of(case) == "cut-cell":
        raise CaseError("basal.coulomb_model = 'paper' with discretisation.surface = "
                        "'cut-cell': the paper's law keeps friction under tension, which "
                        "accelerates a cut-cell front (docs/theory-surface.md, \"Cut cells\"); "
                        "use basal.coulomb_model = 'stick' or surface = 'whole-cell'")


def _check_release(case: Case) -> None:
    """The initial region of a release lies in the domain; walls hold no initial velocity."""
    g, ini = case.geometry, case.initial
    if ini.depth is None:
        raise CaseError("missing required key initial.depth (kind = 'release')")
    if ini.depth > g.height:
        raise CaseError(f"initial.depth = {ini.depth!r}: must be <= geometry.height = "
                        f"{g.height}")
    if ini.shape == "column":
        if ini.width is None:
            raise CaseError("missing required key initial.width (initial.shape = 'column')")
        if ini.width > g.length:
            raise CaseError(f"initial.width = {ini.width!r}: must be <= geometry.length = "
                            f"{g.length}")
    elif ini.width is not None:
        raise CaseError("initial.width is for initial.shape = 'column'")


def load_case(path: str | Path, overrides: list[str] | None = None) -> Case:
    """Read a case file, apply ``section.key=value`` overrides, validate."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise CaseError(f"cannot read case file {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise CaseError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at "
                        f"offset {exc.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{path}: malformed TOML: {exc}") from None
    except RecursionError:
        raise CaseError(f"{path}: malformed TOML: values nested too deeply") from None
    _apply_to_dict(data, overrides or [])
    return parse_case(data, source=str(path))


def _parse_value(text: str):
    """An override value: a TOML value if it parses as one, else a bare string."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise CaseError(f"override value {text.encode('utf-8', 'backslashreplace')!r}: not "
                        "UTF-8 text") from None
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text
    except RecursionError:
        raise CaseError(f"override value {text[:40]!r}...: nested too deeply") from None


#: TOML basic-string escapes; other control characters are written as \\uXXXX
_TOML_ESCAPES = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n",
                 "\f": "\\f", "\r": "\\r"}


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + "".join(_TOML_ESCAPES.get(c) or (f"\\u{ord(c):04x}" if ord(c) < 0x20
                                                      or ord(c) == 0x7f else c)
                             for c in v) + '"'
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else
                                                  ("inf" if v > 0 else "-inf"))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def split_assignment(item: str, what: str = "override", form: str = "section.key=value"):
    """``"section.key=rest"`` -> ``("section", "key", "rest")``; a CaseError
    ``"<what> '<item>': must be <form>"`` when it has no ``=`` or no ``section.key``."""
    lhs, eq, rhs = item.partition("=")
    lhs = lhs.strip()
    if not eq or lhs.count(".") != 1 or not all(lhs.split(".")):
        raise CaseError(f"{what} {item!r}: must be {form}")
    sec, k = lhs.split(".")
    return sec, k, rhs


def _apply_to_dict(data: dict, overrides: list[str]) -> None:
    for item in overrides:
        sec, k, rhs = split_assignment(item)
        if sec not in SECTIONS:
            raise CaseError(f"override {item!r}: unknown section [{sec}]"
                            f"{_suggest(sec, SECTIONS)}")
        table = data.setdefault(sec, {})
        if not isinstance(table, dict):
            raise CaseError(f"[{sec}] must be a table")
        table[k] = _parse_value(rhs.strip())


def apply_overrides(case: Case, overrides: list[str]) -> Case:
    """Apply ``section.key=value`` strings to a case, with the same validation as the loader."""
    data = case.to_dict()
    _apply_to_dict(data, overrides)
    return parse_case(data, source=case.source)


def case_to_toml(case: Case) -> str:
    """The resolved case (defaults and overrides included) as TOML text."""
    source = "".join(c if c.isprintable() else repr(c)[1:-1] for c in case.source)
    lines = [f"# resolved case{' from ' + source if source else ''}"]
    for sec, table in case.to_dict().items():
        lines.append(f"\n[{sec}]")
        for k, v in table.items():
            lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


def reference_rows():
    """(section, key, type, unit, default, kinds, choices, doc) for every key: the docs' table
    (``choices`` is a tuple, registries looked up now, or None)."""
    rows = []
    for sec, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            m = f.metadata
            if m["required"]:
                default = "required"
            elif f.default_factory is not dataclasses.MISSING:
                default = repr(f.default_factory())
            else:
                default = repr(f.default)
            choices = None if m["choices"] is None else tuple(m["choices"])
            rows.append((sec, f.name, _type_name(_field_type(f)), m["unit"], default,
                         ", ".join(m["kinds"]), choices, m["doc"]))
    return rows
