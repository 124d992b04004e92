"""Validation campaigns: search a scenario space for the SUT's failures, estimate P(violation).

A space (TOML) maps named parameters onto episode-config keys; requirements are STL formulas
over per-tick signals; a method proposes samples, the experiments runner evaluates them, and
every evaluated case is a replayable file. See ``docs/campaigns.md``.
"""

from mjtestbed.campaigns.campaign import Campaign, CampaignSettings, run_campaign
from mjtestbed.campaigns.cases import load_case, replay_case
from mjtestbed.campaigns.evaluate import run_case
from mjtestbed.campaigns.methods import METHODS, Estimate, make_method, search
from mjtestbed.campaigns.signals import SIGNALS
from mjtestbed.campaigns.space import Parameter, Requirement, ScenarioSpace, load_space
from mjtestbed.campaigns.stl import Formula

__all__ = [
    "METHODS",
    "SIGNALS",
    "Campaign",
    "CampaignSettings",
    "Estimate",
    "Formula",
    "Parameter",
    "Requirement",
    "ScenarioSpace",
    "load_case",
    "load_space",
    "make_method",
    "replay_case",
    "run_campaign",
    "run_case",
    "search",
]
