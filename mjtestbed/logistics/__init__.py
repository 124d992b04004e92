"""Logistics: terrain-coupled fuel burn, resupply under threat, constraints and triggers.

Public API (paper names): ``consumption``, ``LogisticsManager``, ``ConstraintManager``,
``TriggerManager``. The ZeroMQ ``EventInjector`` / ``EventSubscriber`` live in
``mjtestbed.transport.events``.
"""

from mjtestbed.logistics.constraints import (
    ConstraintConfig,
    ConstraintManager,
    ConstraintSnapshot,
    ThreatConstraints,
)
from mjtestbed.logistics.energy import (
    DEFAULT_PROFILE,
    PowertrainProfile,
    consumption,
    get_profile,
    list_profiles,
)
from mjtestbed.logistics.manager import (
    EntityLogistics,
    LogisticsConfig,
    LogisticsEvent,
    LogisticsManager,
    Motion,
)
from mjtestbed.logistics.service import draw_outcomes, outcome_probabilities, resupply_trial
from mjtestbed.logistics.triggers import (
    EnvironmentConditions,
    TriggerManager,
    TriggerRecord,
    TriggerRule,
    TriggerRules,
)

__all__ = [
    "DEFAULT_PROFILE",
    "ConstraintConfig",
    "ConstraintManager",
    "ConstraintSnapshot",
    "EntityLogistics",
    "EnvironmentConditions",
    "LogisticsConfig",
    "LogisticsEvent",
    "LogisticsManager",
    "Motion",
    "PowertrainProfile",
    "ThreatConstraints",
    "TriggerManager",
    "TriggerRecord",
    "TriggerRule",
    "TriggerRules",
    "consumption",
    "draw_outcomes",
    "get_profile",
    "list_profiles",
    "outcome_probabilities",
    "resupply_trial",
]
