"""``python -m openmmdem ...``: the same as the ``openmmdem`` command (see :mod:`openmmdem.cli`)."""
import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
