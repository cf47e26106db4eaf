"""Fixtures of the LinuxCNC backend tests (defined in ``hal_helpers.py``, importable here)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from hal_helpers import no_hal_left, user_hal  # noqa: E402

__all__ = ["no_hal_left", "user_hal"]
