"""Sparse direct solvers for the step system, chosen by name.

'superlu' is scipy's SuperLU (always available, the fallback); 'pardiso' is Intel MKL
PARDISO through the optional package pypardiso (``pip install femchute[fast]``), unsymmetric
mode (the step system is not symmetric: convection and the Coulomb pressure term).
'auto' takes pardiso when it imports, else superlu.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def _have_pardiso() -> bool:
    try:
        import pypardiso  # noqa: F401
    except Exception:
        return False
    return True


def resolve_solver(name: str) -> str:
    """The solver actually used for ``name`` ('auto' resolves by what is installed)."""
    if name == "auto":
        return "pardiso" if _have_pardiso() else "superlu"
    if name == "pardiso" and not _have_pardiso():
        raise RuntimeError("discretisation.solver = 'pardiso' but pypardiso is not installed "
                           "(pip install 'femchute[fast]'); use 'superlu' or 'auto'")
    if name not in ("superlu", "pardiso"):
        raise ValueError(f"discretisation.solver = {name!r}: unknown")
    return name


class LinearSolveError(RuntimeError):
    """The sparse solve failed or returned a non-finite or inaccurate answer."""


def solve(A: sp.spmatrix, b: np.ndarray, solver: str = "superlu") -> np.ndarray:
    """x with A x = b; checks that x is finite and the relative residual is below 1e-8."""
    A = sp.csr_matrix(A)
    if A.shape[0] == 0:
        return np.zeros(0)
    try:
        if solver == "pardiso":
            import pypardiso
            x = pypardiso.spsolve(A, b)
        else:
            x = spla.splu(A.tocsc(), permc_spec="COLAMD").solve(b)
    except RuntimeError as exc:  # SuperLU: "Factor is exactly singular"
        raise LinearSolveError(f"sparse solve failed ({solver}): {exc}") from None
    if not np.all(np.isfinite(x)):
        raise LinearSolveError(f"sparse solve ({solver}) returned non-finite values")
    r = np.linalg.norm(A @ x - b)
    scale = np.linalg.norm(b) + 1e-300
    if r > 1e-8 * scale and r > 1e-12:
        raise LinearSolveError(f"sparse solve ({solver}) inaccurate: relative residual "
                               f"{r / scale:.2e}")
    return x
