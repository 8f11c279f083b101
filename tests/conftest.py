import os
import sys

# Helpers shared by the test files (tests/helpers.py, tests/synthetic_run.py).
sys.path.insert(0, os.path.dirname(__file__))
