"""``python -m femchute``: the command line (femchute.cli), as the ``femchute`` script."""
import sys

from .cli import main

sys.exit(main())
