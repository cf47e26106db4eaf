"""Tuning campaigns: the campaign file, the procedure, the engine, the store and the results.

The campaign file (:mod:`.config`), the studies it describes (:mod:`.procedure`), the engine
that plans, claims, runs and records them with any strategy (:mod:`.engine`), the SQLite store
(:mod:`.store`), run/resume/status (:mod:`.session`), the summary (:mod:`.summary`) and the
typed result (:mod:`.results`). The strategies live in :mod:`taguchi_tune.tuning`.
"""

from taguchi_tune.campaign.config import CampaignConfig, campaign_from_dict, load_campaign
from taguchi_tune.campaign.engine import CampaignEngine, CampaignFailed
from taguchi_tune.campaign.results import CampaignResult
from taguchi_tune.campaign.session import campaign_status, resume_campaign, start_campaign
from taguchi_tune.campaign.store import CampaignStore

__all__ = [
    "CampaignConfig",
    "CampaignEngine",
    "CampaignFailed",
    "CampaignResult",
    "CampaignStore",
    "campaign_from_dict",
    "campaign_status",
    "load_campaign",
    "resume_campaign",
    "start_campaign",
]
