"""Sparse direct solvers for the step system, chosen by name.

'superlu' is scipy's SuperLU (always available, the fallback); 'pardiso' is Intel MKL
PARDISO through the optional package pypardiso (``pip install 'femchute[fast]'``),
unsymmetric mode (mtype 11: the step system is not symmetric, because of convection and the
Coulomb pressure term).  'auto' is superlu, installed or not pypardiso: with the options of
:data:`SUPERLU_FAST` SuperLU factorises the chute's step systems as fast as PARDISO does with
a fresh analysis (the 200×40 chute: 64.6 s against 62.4 s; the full 400×80 grid: 4.1 s
against 4.2 s a cold solve, bench/README.md), the fluid cell set changes at nearly every step
so that PARDISO must analyse afresh at nearly every solve (368 of 368), and SuperLU's answers
do not depend on what was solved before, so a resumed run repeats an uninterrupted one byte
for byte.  'pardiso' stays available for systems whose pattern holds (its kept analysis
halves a step on a fixed grid).

PARDISO's work has three phases: 11 (ordering and symbolic analysis: depends only on the
sparsity pattern), 22 (numerical factorisation) and 33 (solve and iterative refinement).
On the chute's step systems (bench/README.md) the analysis costs 1.5-4x the factorisation,
so :class:`LinearSolver` keeps it while the pattern holds: ``solve(A, b)`` reuses the
analysis when A has exactly the pattern of the previous call (docs/theory-fem.md, "Linear
solver").

Every answer is checked: finite, and relative residual below 1e-8; a PARDISO answer that
fails the check is recomputed with a fresh analysis of A itself, then with SuperLU, before
:class:`LinearSolveError` is raised.  ``LinearSolver.stats`` accumulates the time spent in
analysis, factorisation, solve and the rest (pattern checks, residual checks), read by
bench/chute_breakdown.py.
"""
from __future__ import annotations

import os
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

SOLVERS = ("superlu", "pardiso")

# below this many unknowns PARDISO orders by minimum degree (iparm(2) = 0), which on the
# chute's systems analyses 2-4x faster than nested dissection (METIS) and fills about as
# little; above it METIS (iparm(2) = 2) factorises faster (bench/README.md).
METIS_FROM = 40_000
# below this many unknowns PARDISO runs on one thread unless told otherwise
SERIAL_BELOW = 40_000


def _have_pardiso() -> bool:
    try:
        import pypardiso  # noqa: F401
    except Exception:
        return False
    return True


def resolve_solver(name: str) -> str:
    """The solver actually used for ``name`` ('auto' is 'superlu': see the module docstring)."""
    if isinstance(name, LinearSolver):
        return name.name
    if name == "auto":
        return "superlu"
    if name == "pardiso" and not _have_pardiso():
        raise RuntimeError("discretisation.solver = 'pardiso' but pypardiso is not installed "
                           "(pip install 'femchute[fast]'); use 'superlu' or 'auto'")
    if name not in SOLVERS:
        raise ValueError(f"discretisation.solver = {name!r}: unknown")
    return name


class LinearSolveError(RuntimeError):
    """The sparse solve failed or returned a non-finite or inaccurate answer."""


def _check(A, x, b, label):
    """Raise LinearSolveError unless x is finite and |A x - b| <= 1e-8 |b|."""
    if not np.all(np.isfinite(x)):
        raise LinearSolveError(f"sparse solve ({label}) returned non-finite values")
    # sums of squares without BLAS: a threaded BLAS dot on a loaded 2-core machine took
    # milliseconds per call here (thread contention), more than the check itself
    res = A @ x - b
    r = float(np.sqrt(np.add.reduce(res * res)))
    scale = float(np.sqrt(np.add.reduce(b * b))) + 1e-300
    if r > 1e-8 * scale and r > 1e-12:
        raise LinearSolveError(f"sparse solve ({label}) inaccurate: relative residual "
                               f"{r / scale:.2e}")


#: SuperLU's options for the step system (docs/theory-fem.md, "Linear solver"): the step
#: matrix is structurally symmetric (the divergence block is the transpose pattern of the
#: gradient block), so the columns are ordered by minimum degree on Aᵀ + A and applied to
#: the rows as well (SymmetricMode), and the diagonal is taken as pivot whenever it is
#: nonzero (diag_pivot_thresh = 0; a zero diagonal, e.g. a pressure row, still pivots).  On
#: the 200×40 chute this fills 3.8× nnz(A) instead of COLAMD's 7.6× and factorises 2× faster
#: (bench/README.md).  Without threshold pivoting the factors can grow; every answer passes
#: the residual check of :func:`_check` or is recomputed with :data:`SUPERLU_SAFE`.
SUPERLU_FAST = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                    options=dict(SymmetricMode=True))
#: SuperLU's defaults (COLAMD ordering, partial pivoting with threshold 1): the fallback
SUPERLU_SAFE = dict(permc_spec="COLAMD")
#: :data:`SUPERLU_FAST` with the COLAMD column ordering, an alternative a caller may ask for.
#: It was the ordering of cut-cell systems until their pressure ghost penalty gave the
#: pressure rows of cut cells a diagonal: before, minimum degree on Aᵀ + A eliminated those
#: pressure nodes (zero diagonal) before their velocity neighbours and filled 7.5× nnz(A);
#: with it, minimum degree fills 3.4× against COLAMD's 4.9× on the 200×40 chute's cut-cell
#: systems and factorises 2–3× faster, with no residual-check fallback over the whole run
#: (bench/README.md).  On whole-cell systems COLAMD without partial pivoting fails the
#: residual check in 40 % of the solves.
SUPERLU_COLAMD = dict(SUPERLU_FAST, permc_spec="COLAMD")
#: the orderings a caller may ask for (:meth:`LinearSolver.solve`)
ORDERINGS = {"minimum-degree": SUPERLU_FAST, "colamd": SUPERLU_COLAMD}


def _splu_solve(A, b, options):
    """x with A x = b.  SuperLU factorises a CSC matrix; the CSR A is the CSC of Aᵀ without
    a copy, so Aᵀ is factorised and Aᵀᵀ x = b solved (trans='T'; the ordering on Aᵀ + A is
    the same, and the conversion to CSC, 3 ms a step on 200×40, is saved)."""
    try:
        if A.format == "csr":
            return spla.splu(A.T, **options).solve(b, trans="T")
        return spla.splu(A.tocsc(), **options).solve(b)
    except RuntimeError as exc:  # "Factor is exactly singular"
        raise LinearSolveError(f"sparse solve failed (superlu): {exc}") from None


def _superlu(A, b, stats=None, ordering="minimum-degree"):
    """x with A x = b by SuperLU: the fast options with the column ``ordering`` of
    :data:`ORDERINGS` first, SuperLU's defaults when their answer fails the residual check
    (counted in ``stats['fallbacks']``)."""
    try:
        x = _splu_solve(A, b, ORDERINGS[ordering])
        _check(A, x, b, "superlu")
        return x
    except LinearSolveError:
        if stats is not None:
            stats["fallbacks"] += 1
    x = _splu_solve(A, b, SUPERLU_SAFE)
    _check(A, x, b, "superlu, partial pivoting")
    return x


class RowUpdatedSolver:
    """Solves of systems that differ from a factorised one in a few rows, by the Woodbury
    identity on its SuperLU factors.

    ``factorise(A)`` factorises A (SuperLU, the fast options of ``ordering``);
    ``solve(A2, b)`` solves A2 x = b: when A2 − A is non-zero in k ≤ ``max_rows`` rows R,
    A2 = A + E_R V with V = (A2 − A)[R] and E_R the unit columns of R, so

        x = y − Z (I + V Z)⁻¹ V y,   y = A⁻¹ b,   Z = A⁻¹ E_R   (k + 1 triangular solves),

    checked like every answer (finite, relative residual below 1e-8); otherwise, or when the
    check fails, A2 is factorised afresh (and becomes the factorised matrix).  For the
    re-solves of a stick/slip change, whose friction and stuck rows change at a few bed
    nodes (docs/theory-fem.md, "Linear solver")."""

    def __init__(self, ordering: str = "minimum-degree", max_rows: int = 64, stats=None):
        self.options = ORDERINGS[ordering]
        self.max_rows = max_rows
        self.stats = stats
        self.A = None
        self._lu = None
        self.updated = 0            # solves answered by the Woodbury identity
        self.factorised = 0         # factorisations

    def _solve_lu(self, B):
        return self._lu.solve(B, trans="T")      # factors of Aᵀ (the CSR of A is the CSC of Aᵀ)

    def factorise(self, A) -> None:
        A = _csr(A)
        try:
            self._lu = spla.splu(A.T, **self.options)
        except RuntimeError as exc:  # "Factor is exactly singular"
            raise LinearSolveError(f"sparse solve failed (superlu): {exc}") from None
        self.A = A
        self.factorised += 1

    def solve(self, A2, b) -> np.ndarray:
        A2, b = _csr(A2), np.asarray(b, dtype=np.float64)
        t0 = time.perf_counter()
        x = self._updated(A2, b) if self.A is not None and A2.shape == self.A.shape else None
        if x is None:
            try:
                self.factorise(A2)
                x = self._solve_lu(b)
                _check(A2, x, b, "superlu")
            except LinearSolveError:        # singular without pivoting, or inaccurate
                if self.stats is not None:
                    self.stats["fallbacks"] += 1
                self.A, self._lu = None, None
                x = _splu_solve(A2, b, SUPERLU_SAFE)
                _check(A2, x, b, "superlu, partial pivoting")
        if self.stats is not None:
            self.stats["calls"] += 1
            self.stats["unknowns"] += A2.shape[0]
            self.stats["factorisation"] += time.perf_counter() - t0
        return x

    def _updated(self, A2, b):
        """x by the Woodbury identity, or None (too many rows changed, or inaccurate)."""
        D = (A2 - self.A).tocsr()
        D.eliminate_zeros()
        rows = np.flatnonzero(np.diff(D.indptr))
        if len(rows) > self.max_rows:
            return None
        y = self._solve_lu(b)
        if len(rows):
            V = D[rows]
            E = np.zeros((A2.shape[0], len(rows)))
            E[rows, np.arange(len(rows))] = 1.0
            Z = self._solve_lu(E)
            S = np.eye(len(rows)) + V @ Z
            try:
                y = y - Z @ np.linalg.solve(S, V @ y)
            except np.linalg.LinAlgError:
                return None
        try:
            _check(A2, y, b, "superlu, row update")
        except LinearSolveError:
            return None
        self.updated += 1
        return y


def _csr(A):
    A = A if (sp.issparse(A) and A.format == "csr") else sp.csr_matrix(A)
    if A.dtype != np.float64:
        A = A.astype(np.float64)
    if not A.has_sorted_indices:
        A = A.copy()
        A.sort_indices()
    if not A.has_canonical_format:
        A = A.copy()
        A.sum_duplicates()
    return A


_MKL = []


def _mkl():
    """pypardiso's loader of mkl_rt, made once per process (finding the library runs
    ldconfig/gcc through ctypes.util.find_library: ~0.1-1 s)."""
    if not _MKL:
        from pypardiso import PyPardisoSolver
        _MKL.append(PyPardisoSolver())
    return _MKL[0]


class _Pardiso:
    """One MKL PARDISO handle (real unsymmetric, zero-based CSR) with explicit phases."""

    def __init__(self, threads: int | None = None):
        import ctypes

        self._ct = ctypes
        self._lib = _mkl()
        self._call = self._lib._mkl_pardiso
        self.pt = np.zeros(64, dtype=np.int64)
        self.iparm = np.zeros(64, dtype=np.int32)
        self.threads = threads
        self.n = 0
        self.ia = self.ja = None
        self.analysed = False
        self.factorised = False

    def _set_threads(self):
        # default: one thread below SERIAL_BELOW unknowns (no gain from a second thread there,
        # and OpenMP threads competing with other processes slowed factorisations 2-10x),
        # MKL's default (the physical cores) above
        threads = self.threads or (1 if self.n < SERIAL_BELOW else (os.cpu_count() or 1))
        if threads:
            try:
                self._lib.libmkl.MKL_Set_Num_Threads(self._ct.c_int(int(threads)))
            except AttributeError:  # pragma: no cover - very old MKL
                pass

    def _iparm(self, n):
        ip = self.iparm
        ip[:] = 0
        ip[0] = 1                          # iparm supplied
        ip[1] = 2 if n >= METIS_FROM else 0  # ordering: METIS / minimum degree
        ip[7] = 2                          # at most 2 iterative refinement steps
        ip[9] = 13                         # pivot perturbation 1e-13
        ip[10] = 1                         # scaling ...
        ip[12] = 1                         # ... and weighted matching (unsymmetric default)
        ip[34] = 1                         # zero-based ia/ja

    def _run(self, phase, data, b=None, nrhs=1):
        ct = self._ct
        i32p, f64p = ct.POINTER(ct.c_int32), ct.POINTER(ct.c_double)
        err = ct.c_int32(0)
        if b is None:
            b = np.zeros(self.n)
        x = np.zeros_like(b)
        self._call(self.pt.ctypes.data_as(ct.POINTER(ct.c_int64)),
                   ct.byref(ct.c_int32(1)), ct.byref(ct.c_int32(1)),
                   ct.byref(ct.c_int32(11)), ct.byref(ct.c_int32(phase)),
                   ct.byref(ct.c_int32(self.n)),
                   data.ctypes.data_as(f64p) if data is not None else None,
                   self.ia.ctypes.data_as(i32p) if self.ia is not None else None,
                   self.ja.ctypes.data_as(i32p) if self.ja is not None else None,
                   None, ct.byref(ct.c_int32(nrhs)), self.iparm.ctypes.data_as(i32p),
                   ct.byref(ct.c_int32(0)), b.ctypes.data_as(f64p), x.ctypes.data_as(f64p),
                   ct.byref(err))
        if err.value != 0:
            raise LinearSolveError(f"PARDISO phase {phase} failed with error {err.value}")
        return x

    def analyse(self, indptr, indices, data):
        """Phase 11 on a new pattern (the values inform scaling and matching)."""
        self.release()
        self.n = len(indptr) - 1
        self.ia = np.ascontiguousarray(indptr, dtype=np.int32)
        self.ja = np.ascontiguousarray(indices, dtype=np.int32)
        self._iparm(self.n)
        self._set_threads()
        self._run(11, data)
        self.analysed = True

    def factorise(self, data):
        self._set_threads()
        self._run(22, data)
        self.factorised = True

    def solve(self, data, b):
        return self._run(33, data, np.ascontiguousarray(b, dtype=np.float64))

    def release(self):
        if self.analysed:
            try:
                self._run(-1, None, np.zeros(max(self.n, 1)))
            except LinearSolveError:  # pragma: no cover
                pass
        self.pt[:] = 0
        self.analysed = self.factorised = False

    def __del__(self):  # pragma: no cover - interpreter shutdown order
        try:
            self.release()
        except Exception:
            pass


class LinearSolver:
    """A sparse direct solver that keeps PARDISO's analysis while the pattern holds.

    ``name``: 'auto', 'pardiso' or 'superlu'; ``threads``: MKL threads for PARDISO (default
    the environment variable FEMCHUTE_PARDISO_THREADS, else MKL's own choice).
    """

    def __init__(self, name: str = "auto", threads: int | None = None):
        self.name = resolve_solver(name)
        env = os.environ.get("FEMCHUTE_PARDISO_THREADS")
        self.threads = threads if threads is not None else (int(env) if env else None)
        self._pd = None
        self._pattern = None      # (indptr, indices) of the analysed matrix
        self.stats = dict(calls=0, analyses=0, factorisations=0, fallbacks=0,
                          analysis=0.0, factorisation=0.0, solve=0.0, other=0.0,
                          unknowns=0)

    def reset_stats(self):
        for k in self.stats:
            self.stats[k] = 0.0 if isinstance(self.stats[k], float) else 0

    def __str__(self):
        return self.name

    def release(self):
        """Free PARDISO's memory and forget the cached analysis."""
        if self._pd is not None:
            self._pd.release()
        self._pattern = None

    # ------------------------------------------------------------------ public
    def solve(self, A, b, ordering: str = "minimum-degree") -> np.ndarray:
        """x with A x = b; finite, relative residual below 1e-8 (else LinearSolveError).
        ``ordering``: SuperLU's column ordering (:data:`ORDERINGS`; PARDISO keeps its own)."""
        if ordering not in ORDERINGS:
            raise ValueError(f"ordering {ordering!r}: must be one of {', '.join(ORDERINGS)}")
        t0 = time.perf_counter()
        st = self.stats
        A = _csr(A)
        b = np.asarray(b, dtype=np.float64)
        n = A.shape[0]
        st["calls"] += 1
        st["unknowns"] += n
        if n == 0:
            return np.zeros(0)
        if not np.all(np.diff(A.indptr)):   # (PARDISO may crash on an empty row)
            raise LinearSolveError("sparse solve: matrix is singular (empty row)")
        if self.name == "superlu":
            t1 = time.perf_counter()
            x = _superlu(A, b, st, ordering)   # checked inside
            st["factorisation"] += time.perf_counter() - t1   # factorisation and solve
            st["other"] += t1 - t0
            return x
        try:
            x = self._pardiso(A, b, t0)
            t3 = time.perf_counter()
            _check(A, x, b, "pardiso")
            st["other"] += time.perf_counter() - t3
            return x
        except LinearSolveError:
            st["fallbacks"] += 1
        # fresh analysis of A itself, then SuperLU
        self.release()
        try:
            x = self._pardiso(A, b, time.perf_counter())
            _check(A, x, b, "pardiso")
            return x
        except LinearSolveError:
            self.release()
        return _superlu(A, b, st, ordering)

    # ----------------------------------------------------------------- pardiso
    def _handle(self):
        if self._pd is None:
            self._pd = _Pardiso(self.threads)
        return self._pd

    def _pardiso(self, A, b, t0):
        """Phases 11 (only for a pattern other than the analysed one), 22 and 33."""
        st = self.stats
        pd = self._handle()
        same = (self._pattern is not None and pd.analysed and pd.n == A.shape[0]
                and np.array_equal(self._pattern[0], A.indptr)
                and np.array_equal(self._pattern[1], A.indices))
        if not same:
            self._pattern = (A.indptr.copy(), A.indices.copy())
        t1 = time.perf_counter()
        st["other"] += t1 - t0
        if not same:
            pd.analyse(A.indptr, A.indices, A.data)
            st["analyses"] += 1
        t2 = time.perf_counter()
        pd.factorise(A.data)
        t3 = time.perf_counter()
        y = pd.solve(A.data, b)
        t4 = time.perf_counter()
        st["analysis"] += t2 - t1
        st["factorisation"] += t3 - t2
        st["solve"] += t4 - t3
        st["factorisations"] += 1
        return y


_DEFAULT: dict[str, LinearSolver] = {}


def default_solver(name: str = "auto") -> LinearSolver:
    """The process-wide LinearSolver for ``name`` (used by :func:`solve` given a name)."""
    key = resolve_solver(name)
    if key not in _DEFAULT:
        _DEFAULT[key] = LinearSolver(key)
    return _DEFAULT[key]


def solve(A: sp.spmatrix, b: np.ndarray, solver="superlu",
          ordering: str = "minimum-degree") -> np.ndarray:
    """x with A x = b; checks that x is finite and the relative residual is below 1e-8.

    ``solver``: a name ('superlu', 'pardiso', 'auto': the process-wide solver of that name,
    which reuses PARDISO's analysis for a repeated pattern) or a :class:`LinearSolver`;
    ``ordering``: SuperLU's column ordering (:data:`ORDERINGS`)."""
    ls = solver if isinstance(solver, LinearSolver) else default_solver(solver)
    return ls.solve(A, b, ordering)
