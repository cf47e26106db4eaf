"""Tuning strategies: the protocol, the Taguchi staged-window rule, and the registry.

See docs/campaigns.md for the rules and the protocol.
"""

from taguchi_tune.tuning.base import (
    Batch,
    Candidate,
    Decision,
    History,
    Measured,
    Measurement,
    Proposal,
    Stop,
    Strategy,
    StudySpec,
)
from taguchi_tune.tuning.registry import StudyContext, build_strategy, register, strategies
from taguchi_tune.tuning.windows import StageRule, Window, WindowDecision, next_windows

__all__ = [
    "Batch", "Candidate", "Decision", "History", "Measured", "Measurement", "Proposal", "Stop",
    "Strategy", "StudySpec", "StudyContext", "build_strategy", "register", "strategies",
    "StageRule", "Window", "WindowDecision", "next_windows",
]
