"""``python -m linear_engine.cli ...``: the ``linear-engine`` command (as cli.py ran it)."""
import sys

from . import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
