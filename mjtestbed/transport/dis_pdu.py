"""IEEE 1278.1 (DIS version 7) PDUs: Entity State and Detonation, encoded and decoded with opendis.

What opendis 1.0 gives and what this module adds:

* opendis has the record layout of every PDU (``EntityStatePdu``, ``DetonationPdu``, ...), big
  endian, and a parser per PDU. Its serialisers do not fill the header's PDU length; a new PDU
  object writes PDU type and protocol family 0 (``PduSuperclass.__init__`` shadows the class
  values); and its defaults for ``pduStatus`` (an object) and ``entityAppearance`` /
  ``capabilities`` (bytes) do not serialise at all. :func:`encode_entity_state` sets every field
  and writes the length.
* Its parsers trust their input: a short datagram raises ``struct.error`` from inside, a length
  field is never checked, bundled PDUs are not split, markings may not decode.
  :func:`split_datagram` and :func:`decode_pdu` check the header first and turn every failure
  into a :class:`DisParseError` with a :class:`DisDropReason`.
* Orientation: DIS Euler angles ``(ψ, θ, φ)`` are the z-y-x rotation from ECEF to the DIS body
  frame (x forward, y right, z down); our bodies are x forward, y left, z up, so
  :func:`dis_euler_from_matrix` and :func:`matrix_from_dis_euler` convert through
  ``diag(1, -1, -1)``.
"""

from __future__ import annotations

import io
import math
import struct
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from mjtestbed.errors import ConfigError

try:
    from opendis.DataInputStream import DataInputStream
    from opendis.DataOutputStream import DataOutputStream
    from opendis.dis7 import (
        DeadReckoningParameters,
        DetonationPdu,
        EntityID,
        EntityMarking,
        EntityStatePdu,
        EntityType,
        EulerAngles,
        EventIdentifier,
        MunitionDescriptor,
        SimulationAddress,
        Vector3Double,
        Vector3Float,
    )
except ImportError:  # pragma: no cover - the Makefile installs it
    raise ConfigError(
        "the DIS bridge needs opendis: pip install --no-deps 'opendis==1.0' (its metadata pins "
        "numpy<2; `make install` does this)"
    ) from None

__all__ = [
    "APPEARANCE_DAMAGE_SHIFT",
    "APPEARANCE_DEACTIVATED",
    "APPEARANCE_MOBILITY_KILL",
    "DETONATION_BYTES",
    "DIS_VERSION",
    "DRM_FPW",
    "ENTITY_STATE_BYTES",
    "HEADER_BYTES",
    "PDU_DETONATION",
    "PDU_ENTITY_STATE",
    "PDU_TYPE_NAMES",
    "DetonationRecord",
    "DisDropReason",
    "DisEntityType",
    "DisParseError",
    "EntityStateRecord",
    "decode_pdu",
    "dis_euler_from_matrix",
    "dis_timestamp",
    "encode_detonation",
    "encode_entity_state",
    "matrices_from_dis_euler",
    "matrix_from_dis_euler",
    "matrix_to_quat",
    "quat_to_matrix",
    "split_datagram",
]

DIS_VERSION = 7
"""Protocol version we send (IEEE 1278.1-2012); version 6 PDUs are accepted too."""
ACCEPTED_VERSIONS = frozenset({6, 7})
HEADER_BYTES = 12
ENTITY_STATE_BYTES = 144  # without variable parameters (16 bytes each)
DETONATION_BYTES = 104
VARIABLE_PARAMETER_BYTES = 16
PDU_ENTITY_STATE = 1
PDU_FIRE = 2
PDU_DETONATION = 3
FAMILY_ENTITY_INFORMATION = 1
FAMILY_WARFARE = 2
DRM_FPW = 2
"""Dead reckoning DRM(F, P, W): constant velocity in world (ECEF) coordinates, fixed attitude."""
MARKING_ASCII = 1
MARKING_CHARS = 11

APPEARANCE_MOBILITY_KILL = 1 << 1
"""Land platform appearance bit 1: mobility kill."""
APPEARANCE_DAMAGE_SHIFT = 3
"""Land platform appearance bits 3-4: damage (0 none, 1 slight, 2 moderate, 3 destroyed)."""
APPEARANCE_DEACTIVATED = 1 << 23
"""General appearance bit 23: state deactivated (the entity left the exercise)."""

PDU_TYPE_NAMES = {
    1: "entity_state",
    2: "fire",
    3: "detonation",
    4: "collision",
    11: "create_entity",
    12: "remove_entity",
    13: "start_resume",
    14: "stop_freeze",
    20: "data",
    22: "comment",
    25: "transmitter",
    26: "signal",
    27: "receiver",
    67: "entity_state_update",
}
"""Names of the PDU types a receiver counts by name (others count as ``type_<n>``)."""

_MIN_BYTES = {PDU_ENTITY_STATE: ENTITY_STATE_BYTES, PDU_DETONATION: DETONATION_BYTES}
_ECEF_NORM_RANGE_M = (6.0e6, 4.3e7)  # below the deepest ocean floor .. above geostationary
_MOTION_LIMITS = {"velocity": 1.0e5, "acceleration": 1.0e5, "angular velocity": 1.0e3}
"""Largest accepted magnitudes (m/s, m/s², rad/s): beyond them dead reckoning is meaningless."""


class DisDropReason(StrEnum):
    """Why a received datagram (or one PDU in it) was refused; receivers count by these."""

    TRUNCATED = "truncated"
    LENGTH = "length_mismatch"
    VERSION = "version"
    UNSUPPORTED = "unsupported_type"
    MALFORMED = "malformed"
    NON_FINITE = "non_finite"
    IMPLAUSIBLE_LOCATION = "implausible_location"
    IMPLAUSIBLE_MOTION = "implausible_motion"


class DisParseError(ValueError):
    """A PDU is not one we can use; ``reason`` is its :class:`DisDropReason`."""

    def __init__(self, reason: DisDropReason, message: str, pdu_type: int | None = None) -> None:
        super().__init__(message)
        self.reason = reason
        self.pdu_type = pdu_type


class DisEntityType(BaseModel):
    """A DIS entity type (SISO-REF-010): kind, domain, country, category, subcategory, ..."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    kind: int = Field(1, ge=0, le=255, description="Entity kind (1 platform, 2 munition, ...).")
    domain: int = Field(1, ge=0, le=255, description="Domain (1 land, 2 air, 3 surface, ...).")
    country: int = Field(225, ge=0, le=65535, description="Country code (225 United States).")
    category: int = Field(
        9, ge=0, le=255, description="Category (land: 7 large wheeled, 9 large tracked utility)."
    )
    subcategory: int = Field(0, ge=0, le=255, description="Subcategory (0 other).")
    specific: int = Field(0, ge=0, le=255, description="Specific (0 other).")
    extra: int = Field(0, ge=0, le=255, description="Extra (0 other).")

    def as_tuple(self) -> tuple[int, int, int, int, int, int, int]:
        """``(kind, domain, country, category, subcategory, specific, extra)``."""
        return (
            self.kind,
            self.domain,
            self.country,
            self.category,
            self.subcategory,
            self.specific,
            self.extra,
        )

    def _opendis(self) -> EntityType:
        return EntityType(*self.as_tuple())


@dataclass(frozen=True)
class EntityStateRecord:
    """The fields of an Entity State PDU that mjtestbed uses (ECEF, SI units, radians)."""

    exercise: int
    site: int
    application: int
    entity: int
    force_id: int
    entity_type: tuple[int, int, int, int, int, int, int]
    location_ecef_m: tuple[float, float, float]
    velocity_ecef_mps: tuple[float, float, float]
    euler_rad: tuple[float, float, float]
    appearance: int
    dr_algorithm: int
    acceleration_mps2: tuple[float, float, float]
    angular_velocity_rps: tuple[float, float, float]
    marking: str
    timestamp: int
    version: int = DIS_VERSION


@dataclass(frozen=True)
class DetonationRecord:
    """The fields of a Detonation PDU that mjtestbed uses."""

    exercise: int
    firing: tuple[int, int, int]
    target: tuple[int, int, int]
    location_ecef_m: tuple[float, float, float]
    munition_type: tuple[int, int, int, int, int, int, int]
    result: int
    event_number: int
    timestamp: int


# ----------------------------------------------------------------------------- orientation
_BODY_TO_DIS = np.diag([1.0, -1.0, -1.0])  # ours (x fwd, y left, z up) <-> DIS (x fwd, y right)


def dis_euler_from_matrix(body_to_ecef: np.ndarray) -> tuple[float, float, float]:
    """DIS ``(ψ, θ, φ)`` in radians from the rotation of our body frame to ECEF."""
    m = np.asarray(body_to_ecef, dtype=np.float64) @ _BODY_TO_DIS
    f, r, d = m[:, 0], m[:, 1], m[:, 2]  # forward, right, down in ECEF
    theta = -math.asin(max(-1.0, min(1.0, f[2])))
    if abs(f[2]) > 1.0 - 1e-12:  # gimbal lock: ψ and φ share one rotation; put it all in φ
        psi = 0.0
        phi = math.atan2(-f[2] * r[0], r[1])  # right = (sin φ sin θ, cos φ, 0), sin θ = -f_z
    else:
        psi = math.atan2(f[1], f[0])
        phi = math.atan2(r[2], d[2])
    return psi, theta, phi


def matrix_from_dis_euler(psi: float, theta: float, phi: float) -> np.ndarray:
    """The rotation of our body frame to ECEF from DIS ``(ψ, θ, φ)`` in radians."""
    cps, sps = math.cos(psi), math.sin(psi)
    cth, sth = math.cos(theta), math.sin(theta)
    cph, sph = math.cos(phi), math.sin(phi)
    rz = np.array([[cps, sps, 0.0], [-sps, cps, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cth, 0.0, -sth], [0.0, 1.0, 0.0], [sth, 0.0, cth]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cph, sph], [0.0, -sph, cph]])
    ecef_to_dis_body = rx @ ry @ rz
    return ecef_to_dis_body.T @ _BODY_TO_DIS


def matrices_from_dis_euler(euler_rad: np.ndarray) -> np.ndarray:
    """:func:`matrix_from_dis_euler` of ``[..., (ψ, θ, φ)]``: ``[..., 3, 3]``."""
    e = np.asarray(euler_rad, dtype=np.float64)
    cps, sps = np.cos(e[..., 0]), np.sin(e[..., 0])
    cth, sth = np.cos(e[..., 1]), np.sin(e[..., 1])
    cph, sph = np.cos(e[..., 2]), np.sin(e[..., 2])
    # rows of ECEF -> DIS body (Rx Ry Rz); its transpose has the DIS body axes as columns
    m = np.empty((*e.shape[:-1], 3, 3))
    m[..., 0, 0] = cth * cps
    m[..., 1, 0] = cth * sps
    m[..., 2, 0] = -sth
    m[..., 0, 1] = sph * sth * cps - cph * sps
    m[..., 1, 1] = sph * sth * sps + cph * cps
    m[..., 2, 1] = sph * cth
    m[..., 0, 2] = cph * sth * cps + sph * sps
    m[..., 1, 2] = cph * sth * sps - sph * cps
    m[..., 2, 2] = cph * cth
    return m * np.array([1.0, -1.0, -1.0])  # DIS body -> our body columns


def quat_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices ``[..., 3, 3]`` of unit quaternions ``[..., (w, x, y, z)]``."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty((*q.shape[:-1], 3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions ``[..., (w, x, y, z)]`` (w >= 0) of rotation matrices ``[..., 3, 3]``."""
    m = np.asarray(m, dtype=np.float64)
    d0, d1, d2 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Shepperd: start from the largest of 4w², 4x², 4y², 4z² (no cancellation)
    sq = np.stack([1 + d0 + d1 + d2, 1 + d0 - d1 - d2, 1 - d0 + d1 - d2, 1 - d0 - d1 + d2], -1)
    k = np.argmax(sq, axis=-1)
    r = 0.5 * np.sqrt(np.maximum(np.take_along_axis(sq, k[..., None], -1)[..., 0], 1e-300))
    f = 0.25 / r
    a, b, c = m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]
    p, s_, t = m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1]
    q = np.choose(
        k[..., None],
        [
            np.stack([r, a * f, b * f, c * f], -1),
            np.stack([a * f, r, p * f, s_ * f], -1),
            np.stack([b * f, p * f, r, t * f], -1),
            np.stack([c * f, s_ * f, t * f, r], -1),
        ],
    )
    q = np.where(q[..., :1] < 0, -q, q)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def dis_timestamp(sim_time_s: float) -> int:
    """A relative DIS timestamp: time past the hour in units of 3600 s / 2^31, low bit 0."""
    past_hour = float(sim_time_s) % 3600.0
    units = min(int(past_hour / 3600.0 * 2**31), 2**31 - 1)
    return units << 1


# ----------------------------------------------------------------------------- encoding
def _finish(pdu: EntityStatePdu | DetonationPdu) -> bytes:
    buf = io.BytesIO()
    pdu.serialize(DataOutputStream(buf))
    data = bytearray(buf.getvalue())
    struct.pack_into(">H", data, 8, len(data))  # opendis leaves the PDU length at 0
    return bytes(data)


def _header(pdu: EntityStatePdu | DetonationPdu, exercise: int, timestamp: int) -> None:
    # PduSuperclass.__init__ sets instance pduType/protocolFamily to 0, hiding the class values.
    pdu.pduType = type(pdu).pduType
    pdu.protocolFamily = type(pdu).protocolFamily
    pdu.protocolVersion = DIS_VERSION
    pdu.exerciseID = int(exercise)
    pdu.timestamp = int(timestamp)
    pdu.pduStatus = 0  # opendis' default is a PduStatus object, which does not serialise
    pdu.padding = 0


def encode_entity_state(
    *,
    exercise: int,
    site: int,
    application: int,
    entity: int,
    force_id: int,
    entity_type: DisEntityType,
    location_ecef_m: np.ndarray,
    velocity_ecef_mps: np.ndarray,
    euler_rad: tuple[float, float, float],
    appearance: int,
    marking: str,
    timestamp: int,
    dr_algorithm: int = DRM_FPW,
    acceleration_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0),
    angular_velocity_rps: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> bytes:
    """One Entity State PDU (DIS 7, 144 bytes); we send DRM(F, P, W) dead reckoning."""
    pdu = EntityStatePdu()
    _header(pdu, exercise, timestamp)
    pdu.entityID = EntityID(int(site), int(application), int(entity))
    pdu.forceId = int(force_id)
    pdu.entityType = entity_type._opendis()
    pdu.alternativeEntityType = entity_type._opendis()
    pdu.entityLinearVelocity = Vector3Float(*(float(v) for v in velocity_ecef_mps))
    pdu.entityLocation = Vector3Double(*(float(v) for v in location_ecef_m))
    pdu.entityOrientation = EulerAngles(*(float(a) for a in euler_rad))
    pdu.entityAppearance = int(appearance)
    pdu.deadReckoningParameters = DeadReckoningParameters(
        deadReckoningAlgorithm=int(dr_algorithm),
        entityLinearAcceleration=Vector3Float(*(float(v) for v in acceleration_mps2)),
        entityAngularVelocity=Vector3Float(*(float(v) for v in angular_velocity_rps)),
    )
    text = marking.encode("ascii", "replace")[:MARKING_CHARS]
    pdu.marking = EntityMarking(MARKING_ASCII, list(text) + [0] * (MARKING_CHARS - len(text)))
    pdu.capabilities = 0
    return _finish(pdu)


def encode_detonation(
    *,
    exercise: int,
    firing: tuple[int, int, int],
    location_ecef_m: np.ndarray,
    munition_type: DisEntityType,
    result: int = 1,
    event_number: int = 1,
    timestamp: int = 0,
) -> bytes:
    """One Detonation PDU (DIS 7, 104 bytes); result 1 is "entity impact", 3 "ground impact"."""
    pdu = DetonationPdu()
    _header(pdu, exercise, timestamp)
    pdu.firingEntityID = EntityID(*firing)
    pdu.explodingEntityID = EntityID(*firing)
    pdu.eventID = EventIdentifier(SimulationAddress(firing[0], firing[1]), int(event_number))
    pdu.location = Vector3Double(*(float(v) for v in location_ecef_m))
    pdu.descriptor = MunitionDescriptor(munition_type._opendis(), 1000, 1000, 1, 0)
    pdu.detonationResult = int(result)
    return _finish(pdu)


# ----------------------------------------------------------------------------- decoding
def split_datagram(data: bytes) -> list[bytes]:
    """The PDUs of one datagram (DIS 7 allows several back to back), by their length fields.

    Raises:
        DisParseError: the datagram is shorter than a header or a length field is wrong.
    """
    out = []
    pos = 0
    n = len(data)
    while pos < n:
        if n - pos < HEADER_BYTES:
            raise DisParseError(
                DisDropReason.TRUNCATED, f"{n - pos} bytes left, a PDU header is {HEADER_BYTES}"
            )
        length = struct.unpack_from(">H", data, pos + 8)[0]
        if length < HEADER_BYTES or pos + length > n:
            raise DisParseError(
                DisDropReason.LENGTH,
                f"PDU length field {length} at byte {pos} does not fit the {n}-byte datagram",
                data[pos + 2],
            )
        out.append(bytes(data[pos : pos + length]))
        pos += length
    return out


def _finite(values: tuple[float, ...], what: str, pdu_type: int) -> tuple[float, ...]:
    if not math.isfinite(sum(values)) and not all(map(math.isfinite, values)):
        raise DisParseError(DisDropReason.NON_FINITE, f"{what} is not finite: {values}", pdu_type)
    return values


def _motion(v: Vector3Float, what: str, pdu_type: int) -> tuple[float, float, float]:
    vec = _finite((v.x, v.y, v.z), what, pdu_type)
    if math.hypot(*vec) > _MOTION_LIMITS[what]:
        raise DisParseError(
            DisDropReason.IMPLAUSIBLE_MOTION,
            f"{what} {vec} is over {_MOTION_LIMITS[what]:g} (SI units)",
            pdu_type,
        )
    return vec  # type: ignore[return-value]


def _location(v: Vector3Double, pdu_type: int) -> tuple[float, float, float]:
    loc = _finite((v.x, v.y, v.z), "location", pdu_type)
    norm = math.sqrt(sum(c * c for c in loc))
    lo, hi = _ECEF_NORM_RANGE_M
    if not lo <= norm <= hi:
        raise DisParseError(
            DisDropReason.IMPLAUSIBLE_LOCATION,
            f"ECEF location {loc} is {norm:.0f} m from the Earth's centre, not in [{lo:g}, {hi:g}]",
            pdu_type,
        )
    return loc  # type: ignore[return-value]


def _marking(m: EntityMarking) -> str:
    chars = bytes(c & 0xFF for c in m.characters).split(b"\0", 1)[0]
    return "".join(chr(c) if 32 < c < 127 else "_" for c in chars)


def _etype(t: EntityType) -> tuple[int, int, int, int, int, int, int]:
    return (t.entityKind, t.domain, t.country, t.category, t.subcategory, t.specific, t.extra)


def decode_pdu(pdu_bytes: bytes) -> EntityStateRecord | DetonationRecord:
    """Decode one PDU (one entry of :func:`split_datagram`).

    Raises:
        DisParseError: any reason the PDU is not a usable Entity State or Detonation PDU.
    """
    if len(pdu_bytes) < HEADER_BYTES:
        raise DisParseError(DisDropReason.TRUNCATED, f"{len(pdu_bytes)} bytes is not a header")
    version, _, pdu_type = pdu_bytes[0], pdu_bytes[1], pdu_bytes[2]
    if version not in ACCEPTED_VERSIONS:
        raise DisParseError(
            DisDropReason.VERSION, f"protocol version {version} (accepted: 6, 7)", pdu_type
        )
    need = _MIN_BYTES.get(pdu_type)
    if need is None:
        name = PDU_TYPE_NAMES.get(pdu_type, f"type_{pdu_type}")
        raise DisParseError(DisDropReason.UNSUPPORTED, f"PDU type {pdu_type} ({name})", pdu_type)
    if len(pdu_bytes) < need:
        raise DisParseError(
            DisDropReason.TRUNCATED,
            f"PDU type {pdu_type} has {len(pdu_bytes)} bytes, needs {need}",
            pdu_type,
        )
    pdu = EntityStatePdu() if pdu_type == PDU_ENTITY_STATE else DetonationPdu()
    stream = DataInputStream(io.BytesIO(pdu_bytes))
    try:
        pdu.parse(stream)
    except (struct.error, ValueError, IndexError, TypeError) as exc:
        raise DisParseError(
            DisDropReason.MALFORMED, f"PDU type {pdu_type}: {exc}", pdu_type
        ) from None
    if stream.stream.tell() != len(pdu_bytes):
        raise DisParseError(
            DisDropReason.LENGTH,
            f"PDU type {pdu_type}: its records end at byte {stream.stream.tell()}, "
            f"its length field says {len(pdu_bytes)}",
            pdu_type,
        )
    if isinstance(pdu, EntityStatePdu):
        o, v, dr = pdu.entityOrientation, pdu.entityLinearVelocity, pdu.deadReckoningParameters
        a, w = dr.entityLinearAcceleration, dr.entityAngularVelocity
        e = pdu.entityID
        return EntityStateRecord(
            exercise=pdu.exerciseID,
            site=e.siteID,
            application=e.applicationID,
            entity=e.entityID,
            force_id=pdu.forceId,
            entity_type=_etype(pdu.entityType),
            location_ecef_m=_location(pdu.entityLocation, pdu_type),
            velocity_ecef_mps=_motion(v, "velocity", pdu_type),
            euler_rad=_finite((o.psi, o.theta, o.phi), "orientation", pdu_type),  # type: ignore[arg-type]
            appearance=pdu.entityAppearance,
            dr_algorithm=dr.deadReckoningAlgorithm,
            acceleration_mps2=_motion(a, "acceleration", pdu_type),
            angular_velocity_rps=_motion(w, "angular velocity", pdu_type),
            marking=_marking(pdu.marking),
            timestamp=pdu.timestamp,
            version=version,
        )
    f, t = pdu.firingEntityID, pdu.targetEntityID
    return DetonationRecord(
        exercise=pdu.exerciseID,
        firing=(f.siteID, f.applicationID, f.entityID),
        target=(t.siteID, t.applicationID, t.entityID),
        location_ecef_m=_location(pdu.location, pdu_type),
        munition_type=_etype(pdu.descriptor.munitionType),
        result=pdu.detonationResult,
        event_number=pdu.eventID.eventNumber,
        timestamp=pdu.timestamp,
    )
