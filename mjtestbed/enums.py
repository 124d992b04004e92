"""Enumerations shared by logistics, the ICD and the transport (string-valued on the wire)."""

from __future__ import annotations

from enum import IntEnum, StrEnum


class TerrainClass(IntEnum):
    """Terrain classes of the class raster (uint8 codes)."""

    NO_GO = 0
    KEY_TERRAIN = 1
    MOBILITY_CORRIDOR = 2


class ThreatLevel(StrEnum):
    """Threat level of the operating area; ordered LOW < ELEVATED < HIGH."""

    LOW = "LOW"
    ELEVATED = "ELEVATED"
    HIGH = "HIGH"

    @property
    def rank(self) -> int:
        """0 for LOW, 1 for ELEVATED, 2 for HIGH."""
        return _THREAT_ORDER.index(self)

    def shifted(self, steps: int) -> ThreatLevel:
        """The level ``steps`` up (positive) or down (negative), clamped to LOW..HIGH."""
        return _THREAT_ORDER[min(max(self.rank + steps, 0), len(_THREAT_ORDER) - 1)]


_THREAT_ORDER = (ThreatLevel.LOW, ThreatLevel.ELEVATED, ThreatLevel.HIGH)


class OperationalStatus(StrEnum):
    """Entity status: the paper's NOMINAL, CRITICAL, RESUPPLYING plus DISABLED (no fuel)."""

    NOMINAL = "NOMINAL"
    CRITICAL = "CRITICAL"
    RESUPPLYING = "RESUPPLYING"
    DISABLED = "DISABLED"


class ServiceOutcome(StrEnum):
    """Outcome of one resupply request (paper eq. 6)."""

    SUCCESS = "SUCCESS"
    DENIAL = "DENIAL"
    LATENCY = "LATENCY"


class EventTopic(StrEnum):
    """ZeroMQ topics of injected events."""

    ENVIRONMENT_UPDATE = "ENVIRONMENT_UPDATE"
    THREAT_VECTOR = "THREAT_VECTOR"


class EventType(StrEnum):
    """Known event types. The wire accepts any upper-snake name; unknown ones are counted."""

    THREAT_LEVEL_INCREASE = "THREAT_LEVEL_INCREASE"
    THREAT_LEVEL_DECREASE = "THREAT_LEVEL_DECREASE"
    DEGRADED_INFRASTRUCTURE = "DEGRADED_INFRASTRUCTURE"
    WEATHER_DEGRADATION = "WEATHER_DEGRADATION"
    POPUP_THREAT = "POPUP_THREAT"


class CommandType(StrEnum):
    """Commands that TriggerManager rules emit."""

    LOGISTICS_FRICTION = "LOGISTICS_FRICTION"
    SET_THREAT = "SET_THREAT"
    ENVIRONMENT_CHANGE = "ENVIRONMENT_CHANGE"


class EpisodeOutcome(StrEnum):
    """How a supply run ended."""

    COMPLETED = "COMPLETED"
    STARVED = "STARVED"
    IMMOBILIZED = "IMMOBILIZED"
    TIMEOUT = "TIMEOUT"
    SUT_FAULT = "SUT_FAULT"
    """The SUT failed as a participant (late, disconnected, malformed); not a planning result."""
