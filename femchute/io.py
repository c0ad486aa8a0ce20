"""Deprecated alias of :mod:`femchute.rundir` (studies under cases/ import it)."""
from .rundir import *  # noqa: F401,F403
