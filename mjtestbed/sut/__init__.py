"""Systems under test: the SUT protocol and the built-in planners (greedy, risk_aware, direct)."""

from mjtestbed.sut.planners import DirectSut, GreedySut, RiskAwareSut, make_sut
from mjtestbed.sut.protocol import STOP, Command, MissionContext, Sut, Telemetry

__all__ = [
    "STOP",
    "Command",
    "DirectSut",
    "GreedySut",
    "MissionContext",
    "RiskAwareSut",
    "Sut",
    "Telemetry",
    "make_sut",
]
