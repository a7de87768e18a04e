"""VDA 5050's messages, versions 2.0.0 and 2.1.0 (topic level ``v2``), as pydantic models.

One model set serves both versions: a field 2.1.0 added is optional, and the version
decides the rest.

* Reading: :func:`parse` takes an MQTT payload (bytes from anyone who can publish on
  the broker) and returns a model or raises :class:`VdaMessageError`, and nothing
  else, whatever the bytes. The payload is bounded (:data:`MAX_PAYLOAD`), so is its
  nesting (:data:`MAX_DEPTH`), and it is validated by the rules of the version the
  AGV speaks: the JSON schemas' names, types, enumerations and required fields of
  that version (an optional field is left out, never null: no schema allows null).
  What an AGV reports (``state``, ``connection``, ``visualization``, ``factsheet``)
  may carry fields the models do not know: they are ignored.
* Writing: :func:`order_message`, :func:`instant_actions_message` and :func:`action`
  build the master control's messages; :func:`dump` (a dict) and :func:`encode`
  (UTF-8 JSON bytes) write one for a version, in exactly that version's shape: for
  2.0.0 the fields 2.1.0 added are left out, and a value 2.0.0 cannot say (a
  ``GLOBAL`` edge orientation, an object as an action parameter) is refused.

Where a version's schema and its text disagree, the rule applied is said where it
is applied; the text wins where 2.1.0 says it does ("If there are differences between
the JSON schemas and this document, the variant in this document applies"). In brief:

* ``actionStatus`` ``PAUSED`` is read in both versions (both texts define it; neither
  schema lists it).
* 2.0.0's schemas name two fields unlike its text: ``instantActions`` requires
  ``actionName`` where the text (and the order) say ``actionType``, and
  ``nodePosition`` has ``allowedDeviationXy`` for the text's ``allowedDeviationXY``.
  A 2.0.0 message is written with both names (the schema allows more fields, so it
  validates, and an AGV built from either reads it), and read with either.
* Vehicles built on VDA 5050 1.x habits (npm's vda-5050-lib 1.4.0 among them) read a
  2.0.0 ``instantActions``'s list as ``instantActions``, its 1.1 name, where 2.0.0
  says ``actions``: a 2.0.0 message carries the list under both.
* 2.0.0's ``factsheet.json`` puts its definitions beside ``properties`` instead of in
  it, so a validator checks only the names it requires; its definitions are applied
  (read with its typos: ``maxWeigth`` as ``maxWeight``, ``PHYSICAL_LINDE_GUIDED`` as
  ``PHYSICAL_LINE_GUIDED``).
* 2.1.0's factsheet types ``blockingTypes`` as an array whose value is one of three
  strings, which no value satisfies; it is read as the text's array of blocking types.
* ``headerId`` is the text's uint32 (the schemas say integer).
"""

from __future__ import annotations

import json
import re
import uuid
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime, timedelta, timezone
from typing import Annotated, Any, ClassVar, Literal, TypeAlias, TypeVar, overload

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    JsonValue,
    PlainSerializer,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

__all__ = [
    "CODES", "INBOUND_TOPICS", "LATEST_VERSION", "MAX_DEPTH", "MAX_PAYLOAD",
    "OUTBOUND_TOPICS", "SUPPORTED_VERSIONS", "TOPICS", "TOPIC_VERSION",
    "Action", "ActionParameter", "ActionScope", "ActionState", "ActionStatus",
    "AgvAction", "AgvActionParameter", "AgvClass", "AgvError", "AgvGeometry",
    "AgvKinematic", "AgvMap", "AgvPosition", "BatteryState", "BlockingType",
    "BoundingBoxReference", "Connection", "ConnectionState", "ControlPoint", "Corridor",
    "CorridorRefPoint", "EStop", "Edge", "EdgeState", "Envelope2d", "Envelope3d",
    "ErrorLevel", "ErrorReference", "Factsheet", "InboundMessage", "Info", "InfoLevel",
    "InfoReference", "InstantActions", "Load", "LoadDimensions", "LoadSet",
    "LoadSpecification", "LocalizationType", "MapStatus", "MaxArrayLens",
    "MaxStringLens", "Message", "NavigationType", "Network", "Node", "NodePosition",
    "NodeState", "NodeStatePosition", "OperatingMode", "OptionalParameter", "Order",
    "OrientationType", "OutboundMessage", "ParameterValue", "PhysicalParameters",
    "PolygonPoint",
    "ProtocolFeatures", "ProtocolLimits", "ProtocolTiming", "ReportedControlPoint",
    "ReportedTrajectory", "SafetyState", "State", "Support", "Timestamp", "Trajectory",
    "TypeSpecification", "VdaMessageError", "VehicleConfig", "Velocity", "VersionInfo",
    "Visualization", "VisualizationPosition", "ValueDataType", "WheelDefinition",
    "WheelPosition", "WheelType", "action", "dump", "encode", "format_timestamp",
    "instant_actions_message", "order_message", "parse", "parse_timestamp",
    "timestamp_now",
]

#: the protocol versions these models speak, and the one a message is written in by default
SUPPORTED_VERSIONS: tuple[str, ...] = ("2.0.0", "2.1.0")
LATEST_VERSION = "2.1.0"
#: the topic level of both: ``interfaceName/v2/manufacturer/serialNumber/topic``
TOPIC_VERSION = "v2"

#: The largest payload :func:`parse` reads, in bytes. MQTT carries up to 256 MB and
#: any client allowed on the broker can publish under ``v2/#``: without a bound, one
#: message makes the master control decode and validate that much (and hold it, and
#: its models, in memory). The largest real messages are a state mid-order, about
#: 0.5 KB for each node ahead (its node state, the edge state to it with a trajectory,
#: an action state), so 100 nodes ahead are some 56 KB, read in about 10 ms, and a
#: factsheet listing its actions (a few KB to tens of KB): 256 KiB leaves four times
#: that, a state of some 450 nodes ahead. VDA 5050 leaves the limit to the integration
#: (an AGV says its own in ``factsheet.protocolLimits.maxStringLens.msgLen``).
MAX_PAYLOAD = 256 * 1024
#: The deepest nesting of objects and arrays :func:`parse` reads (the message itself
#: is 1). The messages need 7 (a state's trajectory control point); the rest is room
#: for an AGV's own fields.
MAX_DEPTH = 32

#: :attr:`VdaMessageError.code` -> what it means
CODES: dict[str, str] = {
    "empty": "the payload is empty (on a retained topic: the retained message was cleared)",
    "too_large": f"the payload is larger than {MAX_PAYLOAD} bytes",
    "malformed_json": "the payload is not one JSON value in UTF-8 (NaN and infinities, "
                      "duplicate keys and unpaired surrogates are not JSON here)",
    "too_deep": f"objects and arrays are nested deeper than {MAX_DEPTH} levels",
    "not_an_object": "the JSON value is not an object",
    "wrong_version": "the message's version is not the one expected",
    "invalid_message": "the message does not follow its topic's schema",
    "unknown_topic": "no message of VDA 5050 has that topic",
    "not_in_version": "the message has a value the version it is written in cannot say",
}

_CONTEXT = "vda5050"  # the key of the validation context: "2.0" or "2.1"


class VdaMessageError(ValueError):
    """A payload that is not a message of its topic, or a message a version cannot say.

    ``code`` is one of :data:`CODES`' (stable: a transport may count and act on them),
    ``message`` says what and where, ``details`` lists a schema's complaints, each as
    ``location: complaint`` (``invalid_message`` only)."""

    def __init__(self, code: str, message: str, details: Sequence[str] = ()) -> None:
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message
        self.details = tuple(details)


def _minor(version: str) -> str:
    """A supported version's rules, "2.0" or "2.1" (a patch keeps its version's schemas)."""
    match = re.fullmatch(r"2\.([01])\.[0-9]+", version) if isinstance(version, str) else None
    if match is None:
        raise ValueError(f"VDA 5050 version {version!r} is not one of "
                         f"{', '.join(SUPPORTED_VERSIONS)} (or a patch of one)")
    return f"2.{match.group(1)}"


def _is_2_0(context: Any) -> bool:
    return isinstance(context, dict) and context.get(_CONTEXT) == "2.0"


# -- timestamps ----------------------------------------------------------------------
_TIMESTAMP = re.compile(
    r"([0-9]{4})-([0-9]{2})-([0-9]{2})[Tt]([0-9]{2}):([0-9]{2}):([0-9]{2})"
    r"(?:\.([0-9]+))?(?:([Zz])|([+-])([0-9]{2}):([0-9]{2}))")


def parse_timestamp(text: str) -> datetime:
    """A timestamp as the standard writes them, in UTC: ISO 8601 in its RFC 3339 form
    (the schemas' ``date-time``), ``YYYY-MM-DDTHH:mm:ss`` with any fraction of a second
    and ``Z`` or an offset, e.g. ``2017-04-15T11:40:03.12Z``. Digits past microseconds
    are dropped. ``ValueError`` for anything else (no zone, a space for ``T``, a date
    that does not exist, a leap second)."""
    match = _TIMESTAMP.fullmatch(text) if isinstance(text, str) else None
    if match is None:
        raise ValueError("a timestamp is ISO 8601 with a zone, e.g. 2017-04-15T11:40:03.12Z")
    year, month, day, hour, minute, second, fraction, _, sign, zh, zm = match.groups()
    if int(zh or 0) > 23 or int(zm or 0) > 59:
        raise ValueError(f"no such zone offset: {sign}{zh}:{zm}")
    offset = timedelta(hours=int(zh or 0), minutes=int(zm or 0))
    zone = timezone(-offset if sign == "-" else offset)
    micro = int((fraction or "0")[:6].ljust(6, "0"))
    try:
        moment = datetime(int(year), int(month), int(day), int(hour), int(minute),
                          int(second), micro, tzinfo=zone)
        return moment.astimezone(UTC)
    except (ValueError, OverflowError) as error:  # 2017-02-30, 25:00, 60 s, year 0
        raise ValueError(f"no such time: {text[:40]}") from error


def format_timestamp(moment: datetime) -> str:
    """``moment`` in UTC as the standard writes it, to the millisecond:
    ``2026-12-18T11:40:03.120Z``. A naive datetime is refused (``ValueError``)."""
    if moment.tzinfo is None or moment.utcoffset() is None:
        raise ValueError("a naive datetime has no zone: give it one (datetime.now(UTC))")
    t = moment.astimezone(UTC)
    return (f"{t.year:04d}-{t.month:02d}-{t.day:02d}T{t.hour:02d}:{t.minute:02d}:"
            f"{t.second:02d}.{t.microsecond // 1000:03d}Z")


def timestamp_now() -> str:
    """Now, as :func:`format_timestamp` writes it."""
    return format_timestamp(datetime.now(UTC))


def _to_timestamp(value: object) -> object:
    if isinstance(value, str):
        return parse_timestamp(value)
    if isinstance(value, datetime):
        if value.tzinfo is None or value.utcoffset() is None:
            raise ValueError("a naive datetime has no zone")
        return value.astimezone(UTC)
    raise ValueError("a timestamp is a string (ISO 8601, UTC)")


_ABSENT = object()  # a field 2.0.0 requires, left out (see _Inbound)


def _not_null(value: object, info: ValidationInfo) -> object:
    """An optional field is left out, never null, in a payload (no schema allows null);
    in Python, None is "not given"."""
    if value is _ABSENT:
        raise PydanticCustomError("missing", "Field required in version 2.0")
    if value is None and info.context is not None:
        raise PydanticCustomError("null", "null is not a value: leave the field out")
    return value


def _integral(value: object) -> object:
    """JSON's integers include 3.0 (as the schemas' validators read them)."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


_T = TypeVar("_T")
#: an optional field: left out of a payload, or None in Python; never null in a payload
Opt: TypeAlias = Annotated[_T | None, BeforeValidator(_not_null)]
#: an aware datetime in UTC, written as :func:`format_timestamp` writes it
Timestamp: TypeAlias = Annotated[datetime, BeforeValidator(_to_timestamp),
                                 PlainSerializer(format_timestamp, return_type=str,
                                                 when_used="json")]
Integer: TypeAlias = Annotated[int, BeforeValidator(_integral)]
UInt32: TypeAlias = Annotated[int, BeforeValidator(_integral), Field(ge=0, le=2**32 - 1)]
_PI = 3.14159265359  # the schemas' bound on an angle (a little more than pi)
Angle: TypeAlias = Annotated[float, Field(ge=-_PI, le=_PI)]
Unit: TypeAlias = Annotated[float, Field(ge=0.0, le=1.0)]
NonNegativeFloat: TypeAlias = Annotated[float, Field(ge=0.0)]

BlockingType: TypeAlias = Literal["NONE", "SOFT", "HARD"]
OrientationType: TypeAlias = Literal["GLOBAL", "TANGENTIAL"]
CorridorRefPoint: TypeAlias = Literal["KINEMATICCENTER", "CONTOUR"]
OperatingMode: TypeAlias = Literal["AUTOMATIC", "SEMIAUTOMATIC", "MANUAL", "SERVICE",
                                   "TEACHIN"]
ActionStatus: TypeAlias = Literal["WAITING", "INITIALIZING", "RUNNING", "PAUSED",
                                  "FINISHED", "FAILED"]
ErrorLevel: TypeAlias = Literal["WARNING", "FATAL"]
InfoLevel: TypeAlias = Literal["INFO", "DEBUG"]
EStop: TypeAlias = Literal["AUTOACK", "MANUAL", "REMOTE", "NONE"]
MapStatus: TypeAlias = Literal["ENABLED", "DISABLED"]
ConnectionState: TypeAlias = Literal["ONLINE", "OFFLINE", "CONNECTIONBROKEN"]
AgvKinematic: TypeAlias = Literal["DIFF", "OMNI", "THREEWHEEL"]
AgvClass: TypeAlias = Literal["FORKLIFT", "CONVEYOR", "TUGGER", "CARRIER"]
LocalizationType: TypeAlias = Literal["NATURAL", "REFLECTOR", "RFID", "DMC", "SPOT", "GRID"]
NavigationType: TypeAlias = Literal["PHYSICAL_LINE_GUIDED", "VIRTUAL_LINE_GUIDED",
                                    "AUTONOMOUS"]
Support: TypeAlias = Literal["SUPPORTED", "REQUIRED"]
ActionScope: TypeAlias = Literal["INSTANT", "NODE", "EDGE"]
ValueDataType: TypeAlias = Literal["BOOL", "NUMBER", "INTEGER", "FLOAT", "STRING", "OBJECT",
                                   "ARRAY"]
WheelType: TypeAlias = Literal["DRIVE", "CASTER", "FIXED", "MECANUM"]
#: an action parameter's value: 2.0.0 an array, boolean, number or string; 2.1.0 also an object
ParameterValue: TypeAlias = bool | int | float | str | list[JsonValue] | dict[str, JsonValue]


# -- the model bases -------------------------------------------------------------------
class _Model(BaseModel):
    """Strict JSON types (no "1" for 1, no 1 for true), no NaN or infinities."""

    model_config = ConfigDict(strict=True, allow_inf_nan=False)

    #: fields 2.1.0 added: left out of a 2.0.0 message
    _ONLY_2_1: ClassVar[frozenset[str]] = frozenset()

    def _to_2_0(self, data: dict[str, Any]) -> dict[str, Any]:
        """This model's fields (``data``, serialized) as 2.0.0 writes them."""
        for name in self._ONLY_2_1:
            data.pop(name, None)
        return data

    def _not_in_2_0(self) -> str | None:
        """What of this model 2.0.0 cannot say (leaving it out would change the meaning)."""
        return None


class _Outbound(_Model):
    """A master control's message: exactly the schema's fields, none other."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    @model_validator(mode="before")
    @classmethod
    def _read_2_0(cls, data: Any, info: ValidationInfo) -> Any:
        if _is_2_0(info.context) and isinstance(data, dict):
            late = sorted(cls._ONLY_2_1 & data.keys())
            if late:
                raise ValueError(f"{', '.join(late)}: not in version 2.0")
            return cls._from_2_0(dict(data))
        return data

    @classmethod
    def _from_2_0(cls, data: dict[str, Any]) -> dict[str, Any]:
        """A 2.0.0 message's fields (``data``, as read) under this model's names."""
        return data


class _Inbound(_Model):
    """An AGV's message: the fields the schema declares are checked, others ignored."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    #: optional fields 2.0.0 requires
    _REQUIRED_2_0: ClassVar[frozenset[str]] = frozenset()

    @model_validator(mode="before")
    @classmethod
    def _read_2_0(cls, data: Any, info: ValidationInfo) -> Any:
        # a 2.0.0 AGV's field of a 2.1.0 name is one 2.0.0 does not know: ignored
        if _is_2_0(info.context) and isinstance(data, dict):
            data = {k: v for k, v in data.items() if k not in cls._ONLY_2_1}
            for name in cls._REQUIRED_2_0:
                data.setdefault(name, _ABSENT)  # refused where it is (Opt)
            return cls._from_2_0(data)
        return data

    @classmethod
    def _from_2_0(cls, data: dict[str, Any]) -> dict[str, Any]:
        return data


def _same_or_renamed(data: dict[str, Any], old: str, new: str) -> dict[str, Any]:
    """2.0.0's schema name ``old`` for the text's ``new``: either, or both if equal."""
    if old in data:
        value = data.pop(old)
        if new not in data:
            data[new] = value
        elif data[new] != value:
            raise ValueError(f"{old} and {new} differ (2.0.0 names one field both ways)")
    return data


# -- order and instantActions (master control -> AGV) ---------------------------------
class ActionParameter(_Outbound):
    """``{key, value}``; an object ``value`` is 2.1.0's."""

    key: str
    value: ParameterValue

    @field_validator("value")
    @classmethod
    def _value_in_2_0(cls, value: ParameterValue, info: ValidationInfo) -> ParameterValue:
        if _is_2_0(info.context) and isinstance(value, dict):
            raise ValueError("an object as a parameter's value is 2.1.0's")
        return value

    def _not_in_2_0(self) -> str | None:
        if isinstance(self.value, dict):
            return f"action parameter {self.key!r}: an object as a value is 2.1.0's"
        return None


class Action(_Outbound):
    """An action on a node, an edge, or at once (``instantActions``)."""

    actionType: str
    actionId: str
    actionDescription: Opt[str] = None
    blockingType: BlockingType
    actionParameters: Opt[list[ActionParameter]] = None


class NodePosition(_Outbound):
    """Where a node is. ``allowedDeviationTheta`` is held to the text's [0, pi] (the
    schemas allow [-pi, pi]); 2.0.0 writes ``allowedDeviationXY`` under both names."""

    x: float
    y: float
    theta: Opt[Angle] = None
    allowedDeviationXY: Opt[NonNegativeFloat] = None
    allowedDeviationTheta: Opt[Annotated[float, Field(ge=0.0, le=3.141592654)]] = None
    mapId: str
    mapDescription: Opt[str] = None

    def _to_2_0(self, data: dict[str, Any]) -> dict[str, Any]:
        if "allowedDeviationXY" in data:  # the text's name, then its schema's
            data["allowedDeviationXy"] = data["allowedDeviationXY"]
        return data

    @classmethod
    def _from_2_0(cls, data: dict[str, Any]) -> dict[str, Any]:
        return _same_or_renamed(data, "allowedDeviationXy", "allowedDeviationXY")


class Node(_Outbound):
    nodeId: str
    sequenceId: UInt32
    nodeDescription: Opt[str] = None
    released: bool
    nodePosition: Opt[NodePosition] = None
    actions: list[Action] = Field(default_factory=list)


class ControlPoint(_Outbound):
    x: float
    y: float
    weight: Opt[NonNegativeFloat] = None


class Trajectory(_Outbound):
    """A NURBS: ``knotVector`` has as many knots as control points + degree + 1."""

    degree: Annotated[int, BeforeValidator(_integral), Field(ge=1)]
    knotVector: list[Unit]
    controlPoints: list[ControlPoint]


class Corridor(_Outbound):
    """2.1.0: how far a vehicle may leave its path, left and right."""

    leftWidth: NonNegativeFloat
    rightWidth: NonNegativeFloat
    corridorRefPoint: Opt[CorridorRefPoint] = None


class Edge(_Outbound):
    """2.1.0's ``orientationType`` and ``corridor`` are left out of a 2.0.0 order (there,
    orientations are tangential and the path is the path); a ``GLOBAL`` orientation is
    refused in 2.0.0."""

    _ONLY_2_1 = frozenset({"orientationType", "corridor"})

    edgeId: str
    sequenceId: UInt32
    edgeDescription: Opt[str] = None
    released: bool
    startNodeId: str
    endNodeId: str
    maxSpeed: Opt[float] = None
    maxHeight: Opt[float] = None
    minHeight: Opt[float] = None
    orientation: Opt[Angle] = None
    orientationType: Opt[OrientationType] = None
    direction: Opt[str] = None
    rotationAllowed: Opt[bool] = None
    maxRotationSpeed: Opt[float] = None
    length: Opt[float] = None
    trajectory: Opt[Trajectory] = None
    corridor: Opt[Corridor] = None
    actions: list[Action] = Field(default_factory=list)

    def _not_in_2_0(self) -> str | None:
        if self.orientationType == "GLOBAL":
            return (f"edge {self.edgeId!r}: a GLOBAL orientation is 2.1.0's (2.0.0's are "
                    "tangential to the edge)")
        return None


class _OutboundHeader(_Outbound):
    headerId: UInt32
    timestamp: Timestamp
    version: str
    manufacturer: str
    serialNumber: str


class Order(_OutboundHeader):
    """``order``: the graph an AGV is to drive (nodes, and the edges between them)."""

    TOPIC: ClassVar[str] = "order"

    orderId: str
    orderUpdateId: UInt32
    zoneSetId: Opt[str] = None
    nodes: list[Node]
    edges: list[Edge]


class InstantActions(_OutboundHeader):
    """``instantActions``: actions to start at once. 2.0.0's schema names an action's
    type ``actionName`` (its text ``actionType``), and vehicles of 1.x habits read the
    list as ``instantActions``: a 2.0.0 message has both of each."""

    TOPIC: ClassVar[str] = "instantActions"

    actions: list[Action]

    def _to_2_0(self, data: dict[str, Any]) -> dict[str, Any]:
        for item in data.get("actions", []):
            item["actionName"] = item["actionType"]
        data["instantActions"] = data.get("actions", [])
        return data

    @classmethod
    def _from_2_0(cls, data: dict[str, Any]) -> dict[str, Any]:
        if "actions" not in data and "instantActions" in data:
            data["actions"] = data["instantActions"]
        data.pop("instantActions", None)
        actions = data.get("actions")
        if isinstance(actions, list):
            data["actions"] = [_same_or_renamed(dict(item), "actionName", "actionType")
                               if isinstance(item, dict) else item for item in actions]
        return data


# -- state (AGV -> master control) -----------------------------------------------------
class AgvMap(_Inbound):
    """2.1.0: a map stored on the vehicle."""

    mapId: str
    mapVersion: str
    mapDescription: Opt[str] = None
    mapStatus: MapStatus


class NodeStatePosition(_Inbound):
    """A node's position in a state. 2.0.0's schema requires ``theta`` and 2.1.0's does
    not; read as 2.1.0 reads it: a vehicle echoes its order's node positions, where
    ``theta`` is optional, so a 2.0.0 vehicle leaves it out (npm's vda-5050-lib does),
    and refusing the whole state for it would drop its battery, position and action
    states. socm does not read it."""

    x: float
    y: float
    theta: Opt[float] = None
    mapId: str


class NodeState(_Inbound):
    nodeId: str
    sequenceId: Integer
    nodeDescription: Opt[str] = None
    released: bool
    nodePosition: Opt[NodeStatePosition] = None


class ReportedControlPoint(_Inbound):
    """A control point in a state: 2.0.0's schema requires ``weight``, 2.1.0's does not;
    read as 2.1.0 reads it, for the same reason as :class:`NodeStatePosition`'s
    ``theta`` (an order's control points may leave it out)."""

    x: float
    y: float
    weight: Opt[float] = None


class ReportedTrajectory(_Inbound):
    degree: Integer
    knotVector: list[Unit]
    controlPoints: list[ReportedControlPoint]


class EdgeState(_Inbound):
    edgeId: str
    sequenceId: Integer
    edgeDescription: Opt[str] = None
    released: bool
    trajectory: Opt[ReportedTrajectory] = None


class VisualizationPosition(_Inbound):
    """Where the AGV is (``visualization``)."""

    x: float
    y: float
    theta: float
    mapId: str
    positionInitialized: bool
    localizationScore: Opt[Unit] = None
    deviationRange: Opt[float] = None


class AgvPosition(VisualizationPosition):
    """Where the AGV is (``state``)."""

    mapDescription: Opt[str] = None


class Velocity(_Inbound):
    vx: Opt[float] = None
    vy: Opt[float] = None
    omega: Opt[float] = None


class BoundingBoxReference(_Inbound):
    x: float
    y: float
    z: float
    theta: Opt[float] = None


class LoadDimensions(_Inbound):
    length: float
    width: float
    height: Opt[float] = None


class Load(_Inbound):
    """A load the AGV carries; 2.1.0 holds ``weight`` non-negative."""

    loadId: Opt[str] = None
    loadType: Opt[str] = None
    loadPosition: Opt[str] = None
    boundingBoxReference: Opt[BoundingBoxReference] = None
    loadDimensions: Opt[LoadDimensions] = None
    weight: Opt[float] = None

    @field_validator("weight")
    @classmethod
    def _weight_in_2_1(cls, value: float | None, info: ValidationInfo) -> float | None:
        if not _is_2_0(info.context) and value is not None and value < 0:
            raise ValueError("at least 0 in version 2.1")
        return value


class ActionState(_Inbound):
    """An action's progress. ``PAUSED`` is read in both versions: both texts define it,
    neither schema lists it."""

    actionId: str
    actionType: Opt[str] = None
    actionDescription: Opt[str] = None
    actionStatus: ActionStatus
    resultDescription: Opt[str] = None


class BatteryState(_Inbound):
    """``batteryCharge`` is a percentage. ``batteryHealth`` and ``reach`` are integers
    in 2.0.0, numbers in 2.1.0 (health in [0, 100], reach at least 0)."""

    batteryCharge: float
    batteryVoltage: Opt[float] = None
    batteryHealth: Opt[float] = None
    charging: bool
    reach: Opt[float] = None

    @field_validator("batteryHealth", "reach")
    @classmethod
    def _by_version(cls, value: float | None, info: ValidationInfo) -> float | None:
        if value is None:
            return value
        if _is_2_0(info.context):
            if not value.is_integer():
                raise ValueError("an integer in version 2.0")
        elif info.field_name == "batteryHealth" and not 0 <= value <= 100:
            raise ValueError("in [0, 100] in version 2.1")
        elif value < 0:
            raise ValueError("at least 0 in version 2.1")
        return value


class ErrorReference(_Inbound):
    referenceKey: str
    referenceValue: str


class AgvError(_Inbound):
    """An error the AGV reports; ``errorHint`` is 2.1.0's."""

    _ONLY_2_1 = frozenset({"errorHint"})

    errorType: str
    errorReferences: Opt[list[ErrorReference]] = None
    errorDescription: Opt[str] = None
    errorHint: Opt[str] = None
    errorLevel: ErrorLevel


class InfoReference(_Inbound):
    referenceKey: str
    referenceValue: str


class Info(_Inbound):
    infoType: str
    infoReferences: Opt[list[InfoReference]] = None
    infoDescription: Opt[str] = None
    infoLevel: InfoLevel


class SafetyState(_Inbound):
    eStop: EStop
    fieldViolation: bool


class _InboundHeader(_Inbound):
    headerId: UInt32
    timestamp: Timestamp
    version: str
    manufacturer: str
    serialNumber: str


class State(_InboundHeader):
    """``state``: everything the AGV reports of itself; ``maps`` is 2.1.0's."""

    TOPIC: ClassVar[str] = "state"
    _ONLY_2_1 = frozenset({"maps"})

    maps: Opt[list[AgvMap]] = None
    orderId: str
    orderUpdateId: Integer
    zoneSetId: Opt[str] = None
    lastNodeId: str
    lastNodeSequenceId: Integer
    driving: bool
    paused: Opt[bool] = None
    newBaseRequest: Opt[bool] = None
    distanceSinceLastNode: Opt[float] = None
    operatingMode: OperatingMode
    nodeStates: list[NodeState]
    edgeStates: list[EdgeState]
    agvPosition: Opt[AgvPosition] = None
    velocity: Opt[Velocity] = None
    loads: Opt[list[Load]] = None
    actionStates: list[ActionState]
    batteryState: BatteryState
    errors: list[AgvError]
    information: Opt[list[Info]] = None
    safetyState: SafetyState


class Connection(_InboundHeader):
    """``connection`` (retained; the broker's last will says ``CONNECTIONBROKEN``)."""

    TOPIC: ClassVar[str] = "connection"

    connectionState: ConnectionState


class Visualization(_Inbound):
    """``visualization``: position and velocity, more often than ``state``; the schemas
    require none of its fields."""

    TOPIC: ClassVar[str] = "visualization"

    headerId: Opt[UInt32] = None
    timestamp: Opt[Timestamp] = None
    version: Opt[str] = None
    manufacturer: Opt[str] = None
    serialNumber: Opt[str] = None
    agvPosition: Opt[VisualizationPosition] = None
    velocity: Opt[Velocity] = None


# -- factsheet (AGV -> master control) -------------------------------------------------
class TypeSpecification(_Inbound):
    seriesName: str
    seriesDescription: Opt[str] = None
    agvKinematic: AgvKinematic
    agvClass: AgvClass
    maxLoadMass: NonNegativeFloat
    localizationTypes: list[LocalizationType]
    navigationTypes: list[NavigationType]

    @classmethod
    def _from_2_0(cls, data: dict[str, Any]) -> dict[str, Any]:
        kinds = data.get("navigationTypes")
        if isinstance(kinds, list):  # 2.0.0's factsheet.json spells it PHYSICAL_LINDE_GUIDED
            data["navigationTypes"] = ["PHYSICAL_LINE_GUIDED"
                                       if kind == "PHYSICAL_LINDE_GUIDED" else kind
                                       for kind in kinds]
        return data


class PhysicalParameters(_Inbound):
    speedMin: float
    speedMax: float
    accelerationMax: float
    decelerationMax: float
    heightMin: Opt[float] = None
    heightMax: float
    width: float
    length: float


class MaxStringLens(_Inbound):
    msgLen: Opt[Integer] = None
    topicSerialLen: Opt[Integer] = None
    topicElemLen: Opt[Integer] = None
    idLen: Opt[Integer] = None
    idNumericalOnly: Opt[bool] = None
    enumLen: Opt[Integer] = None
    loadIdLen: Opt[Integer] = None


class MaxArrayLens(_Inbound):
    """The schema's keys are dotted (``order.nodes``); the attributes are not."""

    orderNodes: Opt[Integer] = Field(None, alias="order.nodes")
    orderEdges: Opt[Integer] = Field(None, alias="order.edges")
    nodeActions: Opt[Integer] = Field(None, alias="node.actions")
    edgeActions: Opt[Integer] = Field(None, alias="edge.actions")
    actionsActionsParameters: Opt[Integer] = Field(None, alias="actions.actionsParameters")
    instantActions: Opt[Integer] = Field(None, alias="instantActions")
    trajectoryKnotVector: Opt[Integer] = Field(None, alias="trajectory.knotVector")
    trajectoryControlPoints: Opt[Integer] = Field(None, alias="trajectory.controlPoints")
    stateNodeStates: Opt[Integer] = Field(None, alias="state.nodeStates")
    stateEdgeStates: Opt[Integer] = Field(None, alias="state.edgeStates")
    stateLoads: Opt[Integer] = Field(None, alias="state.loads")
    stateActionStates: Opt[Integer] = Field(None, alias="state.actionStates")
    stateErrors: Opt[Integer] = Field(None, alias="state.errors")
    stateInformation: Opt[Integer] = Field(None, alias="state.information")
    errorErrorReferences: Opt[Integer] = Field(None, alias="error.errorReferences")
    informationInfoReferences: Opt[Integer] = Field(None,
                                                      alias="information.infoReferences")


class ProtocolTiming(_Inbound):
    minOrderInterval: float
    minStateInterval: float
    defaultStateInterval: Opt[float] = None
    visualizationInterval: Opt[float] = None


class ProtocolLimits(_Inbound):
    maxStringLens: MaxStringLens
    maxArrayLens: MaxArrayLens
    timing: ProtocolTiming


class OptionalParameter(_Inbound):
    parameter: str
    support: Support
    description: Opt[str] = None


class AgvActionParameter(_Inbound):
    """A parameter an action takes (not the order's ``{key, value}``)."""

    key: str
    valueDataType: ValueDataType
    description: Opt[str] = None
    isOptional: Opt[bool] = None


class AgvAction(_Inbound):
    """An action the AGV can do. ``blockingTypes`` is read as the text's array of
    blocking types (2.1.0's schema types it so that no value validates)."""

    actionType: str
    actionDescription: Opt[str] = None
    actionScopes: list[ActionScope]
    actionParameters: Opt[list[AgvActionParameter]] = None
    resultDescription: Opt[str] = None
    blockingTypes: Opt[list[BlockingType]] = None


class ProtocolFeatures(_Inbound):
    optionalParameters: list[OptionalParameter]
    agvActions: list[AgvAction]


class WheelPosition(_Inbound):
    x: float
    y: float
    theta: Opt[float] = None


class WheelDefinition(_Inbound):
    type: WheelType
    isActiveDriven: bool
    isActiveSteered: bool
    position: WheelPosition
    diameter: float
    width: float
    centerDisplacement: Opt[float] = None
    constraints: Opt[str] = None


class PolygonPoint(_Inbound):
    x: float
    y: float


class Envelope2d(_Inbound):
    set: str
    polygonPoints: list[PolygonPoint]
    description: Opt[str] = None


class Envelope3d(_Inbound):
    """(Its ``description`` is not read: the schemas type it integer, the text string.)"""

    set: str
    format: str
    data: Opt[dict[str, Any]] = None
    url: Opt[str] = None


class AgvGeometry(_Inbound):
    wheelDefinitions: Opt[list[WheelDefinition]] = None
    envelopes2d: Opt[list[Envelope2d]] = None
    envelopes3d: Opt[list[Envelope3d]] = None


class LoadSet(_Inbound):
    """A load the AGV can handle. (Its ``description`` is not read: 2.0.0's schema types
    it number, 2.1.0's string.)"""

    setName: str
    loadType: str
    loadPositions: Opt[list[str]] = None
    boundingBoxReference: Opt[BoundingBoxReference] = None
    loadDimensions: Opt[LoadDimensions] = None
    maxWeight: Opt[float] = None
    minLoadhandlingHeight: Opt[float] = None
    maxLoadhandlingHeight: Opt[float] = None
    minLoadhandlingDepth: Opt[float] = None
    maxLoadhandlingDepth: Opt[float] = None
    minLoadhandlingTilt: Opt[float] = None
    maxLoadhandlingTilt: Opt[float] = None
    agvSpeedLimit: Opt[float] = None
    agvAccelerationLimit: Opt[float] = None
    agvDecelerationLimit: Opt[float] = None
    pickTime: Opt[float] = None
    dropTime: Opt[float] = None

    @classmethod
    def _from_2_0(cls, data: dict[str, Any]) -> dict[str, Any]:
        return _same_or_renamed(data, "maxWeigth", "maxWeight")  # 2.0.0's schema's name


class LoadSpecification(_Inbound):
    loadPositions: Opt[list[str]] = None
    loadSets: Opt[list[LoadSet]] = None


class VersionInfo(_Inbound):
    key: str
    value: str


class Network(_Inbound):
    dnsServers: Opt[list[str]] = None
    localIpAddress: Opt[str] = None
    ntpServers: Opt[list[str]] = None
    netmask: Opt[str] = None
    defaultGateway: Opt[str] = None


class VehicleConfig(_Inbound):
    """2.1.0: the vehicle's software and hardware versions, and its network."""

    versions: Opt[list[VersionInfo]] = None
    network: Opt[Network] = None


class Factsheet(_Inbound):
    """``factsheet`` (retained; 2.1.0's ``factsheetRequest`` action asks for it): what the
    AGV is and can do. ``headerId`` and ``timestamp`` are optional here; ``vehicleConfig``
    is 2.1.0's."""

    TOPIC: ClassVar[str] = "factsheet"
    _ONLY_2_1 = frozenset({"vehicleConfig"})

    headerId: Opt[UInt32] = None
    timestamp: Opt[Timestamp] = None
    version: str
    manufacturer: str
    serialNumber: str
    typeSpecification: TypeSpecification
    physicalParameters: PhysicalParameters
    protocolLimits: ProtocolLimits
    protocolFeatures: ProtocolFeatures
    agvGeometry: AgvGeometry
    loadSpecification: LoadSpecification
    vehicleConfig: Opt[VehicleConfig] = None


InboundMessage: TypeAlias = State | Connection | Visualization | Factsheet
OutboundMessage: TypeAlias = Order | InstantActions
Message: TypeAlias = InboundMessage | OutboundMessage

_TOPIC_MODELS: dict[str, type[Order | InstantActions | State | Connection | Visualization
                              | Factsheet]] = {
    model.TOPIC: model for model in (State, Connection, Visualization, Factsheet, Order,
                                     InstantActions)}
#: what an AGV publishes, what master control does, and all of them (:func:`parse` reads all)
INBOUND_TOPICS: tuple[str, ...] = ("state", "connection", "visualization", "factsheet")
OUTBOUND_TOPICS: tuple[str, ...] = ("order", "instantActions")
TOPICS: tuple[str, ...] = INBOUND_TOPICS + OUTBOUND_TOPICS


# -- reading ------------------------------------------------------------------------------
class _NotJson(ValueError):
    pass


def _refuse_constant(name: str) -> Any:
    raise _NotJson(f"{name} is not a JSON number")


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    result = dict(pairs)
    if len(result) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                raise _NotJson(f"key {key[:40]!r} is given twice")
            seen.add(key)
    return result


# a \uD800-\uDFFF escape: only then can a decoded string hold an unpaired surrogate
_SURROGATE_ESCAPE = re.compile(r"\\u[dD][89abcdefABCDEF]")


def _deeper_than(value: Any, limit: int, check_strings: bool) -> bool:
    """Whether objects and arrays nest deeper than ``limit`` in ``value``; with
    ``check_strings``, an unpaired surrogate in a string or key raises :class:`_NotJson`."""
    stack: list[tuple[Any, int]] = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children: Any = item.values()
            if check_strings:
                for key in item:
                    _encodable(key)
        elif isinstance(item, list):
            children = item
        else:
            if check_strings and isinstance(item, str):
                _encodable(item)
            continue
        if depth > limit:
            return True
        stack.extend((child, depth + 1) for child in children)
    return False


def _encodable(text: str) -> None:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError as error:
        raise _NotJson("a string holds an unpaired surrogate (not Unicode)") from error


def _load(payload: bytes) -> Any:
    if not payload:
        raise VdaMessageError("empty", "the payload is empty")
    if len(payload) > MAX_PAYLOAD:
        raise VdaMessageError("too_large",
                              f"the payload is {len(payload)} bytes, more than {MAX_PAYLOAD}")
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as error:
        raise VdaMessageError("malformed_json",
                              f"not UTF-8 (byte {error.start})") from None
    try:
        data = json.loads(text, parse_constant=_refuse_constant,
                          object_pairs_hook=_unique_keys)
    except RecursionError:
        raise VdaMessageError("too_deep",
                              f"nested deeper than {MAX_DEPTH} levels") from None
    except json.JSONDecodeError as error:
        raise VdaMessageError("malformed_json",
                              f"not JSON: {error.msg} (character {error.pos})") from None
    except _NotJson as error:
        raise VdaMessageError("malformed_json", f"not JSON: {error}") from None
    except ValueError:  # an integer of more digits than Python converts
        raise VdaMessageError("invalid_message", "a number has too many digits") from None
    surrogates = _SURROGATE_ESCAPE.search(text) is not None
    if not surrogates and text.count("{") + text.count("[") <= MAX_DEPTH:
        return data  # (no deeper than its brackets: most messages, with no walk)
    try:
        too_deep = _deeper_than(data, MAX_DEPTH, surrogates)
    except _NotJson as error:
        raise VdaMessageError("malformed_json", f"not JSON: {error}") from None
    if too_deep:
        raise VdaMessageError("too_deep", f"nested deeper than {MAX_DEPTH} levels")
    return data


def _location(loc: tuple[int | str, ...]) -> str:
    return "".join(f"[{part}]" if isinstance(part, int) else f".{part}"
                   for part in loc).lstrip(".") or "(message)"


@overload
def parse(topic_kind: Literal["state"], payload: bytes | bytearray, *,
          version: str) -> State: ...
@overload
def parse(topic_kind: Literal["connection"], payload: bytes | bytearray, *,
          version: str) -> Connection: ...
@overload
def parse(topic_kind: Literal["visualization"], payload: bytes | bytearray, *,
          version: str) -> Visualization: ...
@overload
def parse(topic_kind: Literal["factsheet"], payload: bytes | bytearray, *,
          version: str) -> Factsheet: ...
@overload
def parse(topic_kind: Literal["order"], payload: bytes | bytearray, *,
          version: str) -> Order: ...
@overload
def parse(topic_kind: Literal["instantActions"], payload: bytes | bytearray, *,
          version: str) -> InstantActions: ...
@overload
def parse(topic_kind: str, payload: bytes | bytearray, *, version: str) -> Message: ...
def parse(topic_kind: str, payload: bytes | bytearray, *, version: str) -> Message:
    """The message ``payload`` carries on topic ``topic_kind`` (its last level: ``state``,
    ``connection``, ...) from an AGV that speaks ``version`` ("2.0.0" or "2.1.0"; its
    patches too), validated by that version's rules.

    Whatever the bytes, the only exception is :class:`VdaMessageError` (its ``code``:
    :data:`CODES`), in this order: ``unknown_topic``, ``empty``, ``too_large``,
    ``malformed_json``, ``too_deep``, ``not_an_object``, ``wrong_version`` (the
    message's ``version`` is not ``version`` or a patch of it), ``invalid_message``.
    An AGV's own fields are ignored; ``order`` and ``instantActions`` (which master
    control writes, and a simulated AGV reads) refuse them. ``ValueError`` for a
    ``version`` this module does not speak: that is the caller's, not the payload's.
    """
    minor = _minor(version)
    if not isinstance(payload, bytes | bytearray | memoryview):
        raise TypeError(f"a payload is bytes, not {type(payload).__name__}")
    model = _TOPIC_MODELS.get(topic_kind) if isinstance(topic_kind, str) else None
    if model is None:
        raise VdaMessageError("unknown_topic", f"no VDA 5050 topic {str(topic_kind)[:40]!r} "
                              f"(the topics: {', '.join(TOPICS)})")
    data = _load(bytes(payload))
    if not isinstance(data, dict):
        raise VdaMessageError("not_an_object",
                              f"a message is a JSON object, not {type(data).__name__}")
    said = data.get("version")
    if isinstance(said, str) and not re.fullmatch(re.escape(minor) + r"\.[0-9]+", said):
        raise VdaMessageError("wrong_version", f"the message is version {said[:20]!r}, "
                              f"expected {minor}.x")
    context = {_CONTEXT: minor}
    try:
        return model.model_validate(data, context=context)
    except ValidationError as error:
        count = error.error_count()
        if count <= _MAX_DETAILS:
            details = _details(error)
        else:  # listing 100,000 errors would take seconds: those of the arrays' first items
            try:
                model.model_validate(_first_items(data), context=context)
                details = []
            except ValidationError as some:
                details = _details(some)[:_MAX_DETAILS]
        shown = "; ".join(details[:3]) or "(in items past the first few of an array)"
        more = f"; {count} errors in all" if count > min(len(details), 3) else ""
        raise VdaMessageError("invalid_message", f"not a {topic_kind} message of version "
                              f"{minor}: {shown}{more}", details) from None


_MAX_DETAILS = 50


def _details(error: ValidationError) -> list[str]:
    return [f"{_location(e['loc'])}: {e['msg']}" for e in error.errors()]


def _first_items(value: Any, keep: int = 3) -> Any:
    """``value`` with every array cut to its first ``keep`` items (what errors it has,
    ``value`` has at the same places: an item's rules are its own)."""
    if isinstance(value, dict):
        return {key: _first_items(item, keep) for key, item in value.items()}
    if isinstance(value, list):
        return [_first_items(item, keep) for item in value[:keep]]
    return value


# -- writing ------------------------------------------------------------------------------
def _as_2_0(model: BaseModel, data: dict[str, Any]) -> dict[str, Any]:
    """``data``, ``model`` dumped, as 2.0.0 writes it (its fields' first)."""
    if isinstance(model, _Model):
        problem = model._not_in_2_0()
        if problem is not None:
            raise VdaMessageError("not_in_version", f"not in version 2.0: {problem}")
    for name, field in type(model).model_fields.items():
        key = field.alias or name
        if key not in data:
            continue
        value = getattr(model, name)
        if isinstance(value, BaseModel):
            data[key] = _as_2_0(value, data[key])
        elif isinstance(value, list):
            data[key] = [_as_2_0(item, out) if isinstance(item, BaseModel) else out
                         for item, out in zip(value, data[key], strict=True)]
    return model._to_2_0(data) if isinstance(model, _Model) else data


def dump(message: Message, version: str | None = None) -> dict[str, Any]:
    """``message`` as a JSON object of ``version`` (by default its own ``version``): the
    schema's names, no field that is not set, timestamps as :func:`format_timestamp`
    writes them, and ``version`` set to ``version``. For 2.0.0 the fields 2.1.0 added
    are left out (and 2.0.0's schema names written beside the text's, see the module);
    what 2.0.0 cannot say raises :class:`VdaMessageError` ``not_in_version``.
    ``ValueError`` for a version this module does not speak."""
    target = version if version is not None else message.version
    if target is None:
        raise ValueError("the message has no version: say which to write")
    minor = _minor(target)
    data = message.model_dump(mode="json", by_alias=True, exclude_none=True)
    if minor == "2.0":
        data = _as_2_0(message, data)
    data["version"] = target
    return data


def encode(message: Message, version: str | None = None) -> bytes:
    """:func:`dump` as an MQTT payload: compact JSON in UTF-8."""
    return json.dumps(dump(message, version), ensure_ascii=False, allow_nan=False,
                      separators=(",", ":")).encode("utf-8")


def action(action_type: str, *, blocking_type: BlockingType, action_id: str | None = None,
           parameters: Mapping[str, ParameterValue] | None = None,
           description: str | None = None) -> Action:
    """An action (for a node, an edge or ``instantActions``): ``action_type`` as the
    standard names them (``pick``, ``cancelOrder``, ``factsheetRequest``, ...) or as the
    AGV's factsheet does; ``action_id`` a new UUID unless given; ``parameters`` in order,
    as ``actionParameters``."""
    return Action(actionType=action_type, actionId=action_id or str(uuid.uuid4()),
                  actionDescription=description, blockingType=blocking_type,
                  actionParameters=None if parameters is None else [
                      ActionParameter(key=key, value=value)
                      for key, value in parameters.items()])


def order_message(*, header_id: int, manufacturer: str, serial_number: str, order_id: str,
                  order_update_id: int, nodes: Sequence[Node], edges: Sequence[Edge] = (),
                  zone_set_id: str | None = None, version: str = LATEST_VERSION,
                  timestamp: datetime | str | None = None) -> Order:
    """An ``order`` to the AGV ``manufacturer``/``serial_number``: ``nodes`` and the
    ``edges`` between them (one node and no edge is an order too), stamped now unless
    ``timestamp`` is given. ``header_id`` counts the messages on this AGV's order topic."""
    _minor(version)
    return Order(headerId=header_id, timestamp=_stamp(timestamp), version=version,
                 manufacturer=manufacturer, serialNumber=serial_number, orderId=order_id,
                 orderUpdateId=order_update_id, zoneSetId=zone_set_id, nodes=list(nodes),
                 edges=list(edges))


def instant_actions_message(*, header_id: int, manufacturer: str, serial_number: str,
                            actions: Sequence[Action], version: str = LATEST_VERSION,
                            timestamp: datetime | str | None = None) -> InstantActions:
    """``instantActions`` to the AGV ``manufacturer``/``serial_number`` (see
    :func:`action`), stamped now unless ``timestamp`` is given."""
    _minor(version)
    return InstantActions(headerId=header_id, timestamp=_stamp(timestamp), version=version,
                          manufacturer=manufacturer, serialNumber=serial_number,
                          actions=list(actions))


def _stamp(timestamp: datetime | str | None) -> datetime:
    if timestamp is None:
        return datetime.now(UTC)
    if isinstance(timestamp, str):
        return parse_timestamp(timestamp)
    format_timestamp(timestamp)  # refuses a naive one
    return timestamp.astimezone(UTC)
