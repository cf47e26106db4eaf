"""Tuning campaigns: staged Design of Experiment I, Design of Experiment II, the store.

The campaign file (:mod:`.config`), the stage rule (:mod:`.windows`), one study on an array
(:mod:`.study`), the engine that runs the paper's procedure (:mod:`.engine`), the SQLite store
(:mod:`.store`), run/resume/status (:mod:`.session`) and the summary (:mod:`.summary`).
"""

from taguchi_tune.campaign.config import CampaignConfig, load_campaign
from taguchi_tune.campaign.engine import CampaignEngine
from taguchi_tune.campaign.session import campaign_status, resume_campaign, start_campaign
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.tuning.windows import StageRule, Window, next_windows

__all__ = [
    "CampaignConfig",
    "CampaignEngine",
    "CampaignStore",
    "StageRule",
    "Window",
    "campaign_status",
    "load_campaign",
    "next_windows",
    "resume_campaign",
    "start_campaign",
]
