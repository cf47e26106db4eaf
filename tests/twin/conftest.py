"""Make ``twin_stores.py`` (stores of twin-generated traces) importable from the twin tests."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
