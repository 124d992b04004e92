"""Transport of ICD messages: UDP bridges (``udp``) and ZeroMQ events (``events``)."""

from mjtestbed.transport.udp import (
    COMMAND_PORT,
    DEFAULT_HOST,
    MANIFEST_PORT,
    TELEMETRY_PORT,
    DatagramReceiver,
    DatagramSender,
    ManifestPublisher,
    ManifestReceiver,
    PublisherStats,
    ReceiverStats,
    SutCommandReceiver,
    SutCommandSender,
    TelemetryReceiver,
    TelemetrySender,
    parse_target,
)

__all__ = [
    "COMMAND_PORT",
    "DEFAULT_HOST",
    "MANIFEST_PORT",
    "TELEMETRY_PORT",
    "DatagramReceiver",
    "DatagramSender",
    "ManifestPublisher",
    "ManifestReceiver",
    "PublisherStats",
    "ReceiverStats",
    "SutCommandReceiver",
    "SutCommandSender",
    "TelemetryReceiver",
    "TelemetrySender",
    "parse_target",
]
