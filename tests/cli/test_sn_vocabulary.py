"""The S/N vocabulary has one place (taguchi_tune.doe.sn); the command line and the campaign
file offer exactly its kinds."""

import subprocess
import sys

import pytest

from taguchi_tune.campaign.config import QualityConfig
from taguchi_tune.cli.analyze import _SN_CHOICES
from taguchi_tune.doe.sn import SN_KINDS, TUNING_SN_KINDS


def test_analyze_offers_every_sn_kind():
    assert tuple(_SN_CHOICES) == SN_KINDS
    assert "nominal_adj" in _SN_CHOICES and "bogus" not in _SN_CHOICES


def test_analyze_reads_the_vocabulary_only_when_it_parses():
    # Building the parser does not import doe/sn.py (every command's start); parsing --sn does,
    # and refuses a kind doe/sn.py does not know.
    code = ("import argparse, sys\n"
            "from taguchi_tune.cli import analyze\n"
            "p = argparse.ArgumentParser(); analyze.register(p.add_subparsers())\n"
            "print('taguchi_tune.doe.sn' in sys.modules)\n"
            "print(p.parse_args(['analyze', 't.csv', '--sn', 'nominal_adj']).sn)\n"
            "print('taguchi_tune.doe.sn' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "nominal_adj", "True"]


def test_a_campaign_tunes_with_every_sn_kind_but_none():
    assert TUNING_SN_KINDS == tuple(k for k in SN_KINDS if k != "none")
    for kind in TUNING_SN_KINDS:
        assert QualityConfig(sn=kind).sn == kind  # nominal_adj included
    with pytest.raises(ValueError, match="unknown S/N kind 'none'"):
        QualityConfig(sn="none")
