"""Make ``paper_campaign.py`` (the packaged campaign, adapted for tests) importable everywhere."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
