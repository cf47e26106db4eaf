"""Tuning strategies: the protocol, the Taguchi staged-window rule, and the registry.

See docs/campaigns.md for the rules and the protocol.
"""

from taguchi_tune.tuning.base import (
    Batch,
    Candidate,
    Decision,
    DecisionRecord,
    History,
    Measured,
    Measurement,
    Proposal,
    Stop,
    Strategy,
    StudySpec,
    read_decision,
)
from taguchi_tune.tuning.registry import (
    StudyContext,
    build_strategy,
    register,
    strategies,
    strategy_object,
    strategy_options,
)
from taguchi_tune.tuning.windows import StageRule, Window, WindowDecision, next_windows

__all__ = [
    "Batch", "Candidate", "Decision", "DecisionRecord", "History", "Measured", "Measurement",
    "Proposal", "Stop", "Strategy", "StudySpec", "StudyContext", "build_strategy", "read_decision",
    "register", "strategies", "strategy_object", "strategy_options",
    "StageRule", "Window", "WindowDecision", "next_windows",
]
