"""Finite-difference MAC reference solver of femchute (the seed paper's method, Sec. 3).

Independent of femchute's discretisation: it shares only the case loader (femchute.cases) and
the output writers (femchute.rundir).  Entry points: ``python -m verification fd CASE.toml`` and
``python -m verification compare CASE.toml``; in Python :func:`run_fd`.
"""
__version__ = "0.1.0"

from .runner import run_fd  # noqa: E402

__all__ = ["run_fd", "__version__"]
