"""``python -m openmmdem.analysis RUN_DIR [--t-min S] [--out DIR]``."""
import sys

from .report import main

sys.exit(main())
