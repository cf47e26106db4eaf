"""The S/N vocabulary has one place (taguchi_tune.doe.sn); the command line and the campaign
file offer exactly its kinds."""

import pytest

from taguchi_tune.campaign.config import QualityConfig
from taguchi_tune.cli.analyze import _SN_CHOICES
from taguchi_tune.doe.sn import SN_KINDS, TUNING_SN_KINDS


def test_analyze_offers_every_sn_kind():
    assert tuple(_SN_CHOICES) == SN_KINDS


def test_a_campaign_tunes_with_every_sn_kind_but_none():
    assert TUNING_SN_KINDS == tuple(k for k in SN_KINDS if k != "none")
    for kind in TUNING_SN_KINDS:
        assert QualityConfig(sn=kind).sn == kind  # nominal_adj included
    with pytest.raises(ValueError, match="unknown S/N kind 'none'"):
        QualityConfig(sn="none")
