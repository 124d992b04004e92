"""Systems under test: the SUT protocol and the built-in planners (greedy, replanning,
risk_aware, direct)."""

from mjtestbed.sut.planners import DirectSut, GreedySut, ReplanningSut, RiskAwareSut, make_sut
from mjtestbed.sut.protocol import STOP, Command, MissionContext, Sut, Telemetry

__all__ = [
    "STOP",
    "Command",
    "DirectSut",
    "GreedySut",
    "MissionContext",
    "ReplanningSut",
    "RiskAwareSut",
    "Sut",
    "Telemetry",
    "make_sut",
]
