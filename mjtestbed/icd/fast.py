"""The fast wire codec: msgspec structs generated from the pydantic ICD models.

The pydantic models of :mod:`mjtestbed.icd` stay the contract (and the source of the JSON
Schemas); this module derives one ``msgspec.Struct`` per model from their fields, so the two
cannot drift: every field, default and range of the models is carried over, and a rule the
generator does not know is an error at import, not a silently weaker check. The cross-field
rules (unit quaternions, id pattern, unique ids, world bounds, ordered bounds, one control mode)
run the models' own functions on the structs.

Accepting is fast; refusing is exact. A message the structs refuse is handed to the pydantic
model, which names the field, the rule and the :class:`~mjtestbed.icd.DropReason`, so a drop
reason is the reference's by construction; ``tests/icd/test_icd_fast_equivalence.py`` proves on
every example in ``bridge/examples`` and on more than 10,000 mutated messages that the structs
accept exactly what the models accept, with equal values.

Structs have the models' field names (``m.entities[0].position_m``); enums are the models' enum
members; ``.to_model()`` gives the pydantic message. The wire JSON written by :func:`encode`
leaves out fields at their ICD default (receivers fill them in), so it is shorter than the
models' JSON and parses to the same message.
"""

from __future__ import annotations

import logging
import operator
import re
import sys
import types
import typing
from collections.abc import Callable, Mapping
from enum import Enum
from operator import is_
from typing import Annotated, Any, Literal, TypeVar, get_args, get_origin

import annotated_types as at
import msgspec
import msgspec.inspect
import numpy as np
from pydantic import AfterValidator, BaseModel, GetPydanticSchema, Strict, ValidationError
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from mjtestbed.icd import models as icd
from mjtestbed.icd.models import (
    _MAX_ENTITIES,
    DropReason,
    IcdParseError,
    Message,
    format_validation_error,
    parse_message,
)

__all__ = [
    "build",
    "build_bytes",
    "decode",
    "decoder",
    "encode",
    "items_valid",
    "seal",
    "seal_columns",
    "seal_items",
    "struct_type",
    "to_model",
]

log = logging.getLogger(__name__)

_M = TypeVar("_M", bound=Message)

# Lists of items whose per-item rules (unit quaternion, id pattern) the owning message checks
# for the whole list in its ``_check`` (see icd._entity_list); only these may skip them here.
_BATCH_CHECKED = {
    (icd.ScenarioManifest, "entities"): icd.EntityState,
    (icd.TelemetryPacket, "entities"): icd.EntityTelemetry,
}

_STRUCTS: dict[type[BaseModel], type[msgspec.Struct]] = {}
_CHECKS: dict[type[BaseModel], list[tuple[tuple[str, ...], Callable[[Any], Any]]]] = {}


def _anchored(pattern: str) -> str:
    # pydantic-core's Rust regex reads a final ``$`` as the end of the text; Python's ``re``
    # (msgspec) would also match before a final newline: make it ``\Z``.
    if pattern.endswith("$") and not pattern.endswith(r"\$"):
        return pattern[:-1] + r"\Z"
    return pattern


def _constraints(items: typing.Iterable[Any], where: str, batch: bool) -> dict[str, Any]:
    meta: dict[str, Any] = {}
    for m in items:
        if isinstance(m, at.Ge):
            meta["ge"] = m.ge
        elif isinstance(m, at.Gt):
            meta["gt"] = m.gt
        elif isinstance(m, at.Le):
            meta["le"] = m.le
        elif isinstance(m, at.Lt):
            meta["lt"] = m.lt
        elif isinstance(m, at.MinLen):
            meta["min_length"] = m.min_length
        elif isinstance(m, at.MaxLen):
            meta["max_length"] = m.max_length
        elif isinstance(m, Strict):
            pass  # msgspec decodes strictly; the only lax inputs (tuples, enums) are JSON's own
        elif isinstance(m, FieldInfo):
            meta.update(_constraints(m.metadata, where, batch))
        elif type(m).__name__ == "_PydanticGeneralMetadata":
            extra = dict(vars(m))
            if set(extra) - {"pattern"}:
                raise TypeError(f"{where}: rule {extra} has no fast-path equivalent")
            if "pattern" in extra and not batch:
                meta["pattern"] = _anchored(extra["pattern"])
        elif isinstance(m, AfterValidator) and m.func is icd._unit_quat and batch:
            pass  # checked for the whole list by the owning message
        elif isinstance(m, GetPydanticSchema):
            pass  # serialisation of enums, or the batch-validated entity list (bounded below)
        else:
            raise TypeError(f"{where}: rule {m!r} has no fast-path equivalent")
    return meta


def _convert(tp: Any, meta: dict[str, Any], where: str, batch: bool) -> Any:
    """The msgspec type of a pydantic annotation ``tp`` with the constraints ``meta``."""
    origin = get_origin(tp)
    if origin is Annotated:
        inner, *extra = get_args(tp)
        return _convert(inner, {**_constraints(extra, where, batch), **meta}, where, batch)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) != 1 or len(get_args(tp)) != 2:
            raise TypeError(f"{where}: only Optional unions are supported, not {tp}")
        return _convert(args[0], meta, where, batch) | None
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            base: Any = tuple[_convert(args[0], {}, where, batch), ...]
        else:
            base = tuple[tuple(_convert(a, {}, where, batch) for a in args)]
    elif tp is float:
        # allow_inf_nan=False: bounds at the largest finite double refuse inf and NaN (from
        # Python; msgspec's JSON decoder never yields them).
        base = tp
        meta = dict(meta)
        if "ge" not in meta and "gt" not in meta:
            meta["ge"] = -sys.float_info.max
        if "le" not in meta and "lt" not in meta:
            meta["le"] = sys.float_info.max
    elif origin is Literal or tp in (int, bool, str):
        base = tp
    elif isinstance(tp, type) and issubclass(tp, Enum):
        base = tp
    elif isinstance(tp, type) and issubclass(tp, BaseModel):
        base = struct_type(tp)
    else:
        raise TypeError(f"{where}: type {tp!r} has no fast-path equivalent")
    return Annotated[base, msgspec.Meta(**meta)] if meta else base


def struct_type(model: type[BaseModel]) -> type[msgspec.Struct]:
    """The msgspec struct generated from a pydantic ICD model (cached)."""
    found = _STRUCTS.get(model)
    if found is not None:
        return found
    fields = []
    checks: list[tuple[tuple[str, ...], Callable[[Any], Any]]] = []
    for name, info in model.model_fields.items():
        where = f"{model.__name__}.{name}"
        item_model = _BATCH_CHECKED.get((model, name))
        meta = _constraints(info.metadata, where, batch=False)
        if item_model is not None:
            meta["max_length"] = _MAX_ENTITIES
            _STRUCTS.setdefault(item_model, _make(item_model, batch=True))
        tp = _convert(info.annotation, meta, where, batch=False)
        if issubclass(model, Message) and name == "schema_version":
            fields.append((name, tp))  # required on the wire: a missing one is a `version` drop
        elif info.default_factory is not None:
            factory = info.default_factory
            sub = struct_type(factory) if isinstance(factory, type) else None
            if sub is None:
                raise TypeError(f"{where}: default_factory {factory!r} is not a model")
            fields.append((name, tp, msgspec.field(default_factory=sub)))
        elif info.default is PydanticUndefined:
            fields.append((name, tp))
        else:
            fields.append((name, tp, info.default))
        sub_model = _model_of(info.annotation)
        if sub_model is not None:
            checks += [((name, *path), fn) for path, fn in _checks_of(sub_model)]
    struct = msgspec.defstruct(
        f"{model.__name__}Struct",
        fields,
        kw_only=True,
        frozen=True,
        forbid_unknown_fields=True,
        omit_defaults=True,
        namespace={"MODEL": model, "to_model": to_model, "__doc__": _doc(model)},
        module=__name__,
    )
    _STRUCTS[model] = struct
    checks += _validators(model)
    _CHECKS[model] = checks
    return struct


def _make(model: type[BaseModel], batch: bool) -> type[msgspec.Struct]:
    fields = []
    for name, info in model.model_fields.items():
        where = f"{model.__name__}.{name}"
        tp = _convert(info.annotation, _constraints(info.metadata, where, batch), where, batch)
        if _model_of(info.annotation) is not None or _validators(model):
            raise TypeError(f"{where}: list items with nested models or validators are unsupported")
        if info.default is PydanticUndefined and info.default_factory is None:
            fields.append((name, tp))
        else:
            fields.append((name, tp, info.default))
    # Positional too where no required field follows one with a default (EntityState: the
    # kernel makes a manifest's entities with ``starmap``).
    lengths = [len(f) for f in fields]
    return msgspec.defstruct(
        f"{model.__name__}Struct",
        fields,
        kw_only=lengths != sorted(lengths),
        frozen=True,
        forbid_unknown_fields=True,
        omit_defaults=True,
        namespace={"MODEL": model, "__doc__": _doc(model)},
        module=__name__,
    )


def _doc(model: type[BaseModel]) -> str:
    first = (model.__doc__ or "").strip().splitlines()
    return f"Fast-codec struct of :class:`mjtestbed.icd.{model.__name__}`. " + (
        first[0] if first else ""
    )


def _model_of(tp: Any) -> type[BaseModel] | None:
    """The model of a field typed ``Model`` or ``Model | None`` (not of lists of models)."""
    if get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        tp = args[0] if len(args) == 1 else None
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


def _validators(model: type[BaseModel]) -> list[tuple[tuple[str, ...], Callable[[Any], Any]]]:
    out: list[tuple[tuple[str, ...], Callable[[Any], Any]]] = []
    for name, deco in model.__pydantic_decorators__.model_validators.items():
        if deco.info.mode != "after":
            raise TypeError(f"{model.__name__}.{name}: only 'after' model validators are supported")
        if name == "_finish" and issubclass(model, Message):
            out.append(((), model._check))  # the message's cross-field rules
        else:
            out.append(((), deco.func))
    for name in model.__pydantic_decorators__.field_validators:
        raise TypeError(f"{model.__name__}.{name}: field validators are unsupported")
    return out


def _checks_of(model: type[BaseModel]) -> list[tuple[tuple[str, ...], Callable[[Any], Any]]]:
    struct_type(model)
    return _CHECKS[model]


def _run_checks(model: type[BaseModel], msg: Any, but: Callable[[Any], Any] | None = None) -> None:
    for path, fn in _CHECKS[model]:
        if fn is but:
            continue
        obj = msg
        for attr in path:
            obj = getattr(obj, attr)
            if obj is None:
                break
        else:
            fn(obj)


# --------------------------------------------------------------------------- the codec

_DECODERS: dict[type[BaseModel], msgspec.json.Decoder] = {}
_ENCODER = msgspec.json.Encoder()
_warned: set[str] = set()


def _decoder_of(cls: type[Message]) -> msgspec.json.Decoder:
    dec = _DECODERS.get(cls)
    if dec is None:
        dec = _DECODERS[cls] = msgspec.json.Decoder(struct_type(cls), strict=True)
    return dec


def _disagree(cls: type[Message], msg: Message) -> Any:
    # Never seen in the equivalence tests; if it happens, the reference decides and we say so.
    if cls.__name__ not in _warned:
        _warned.add(cls.__name__)
        log.warning("fast path refused a %s that the models accept (logged once)", cls.__name__)
    return msgspec.convert(
        msg.model_dump(mode="python"), struct_type(cls), strict=True, from_attributes=True
    )


def decode(cls: type[_M], data: bytes | bytearray | memoryview | str) -> Any:
    """Validate one message from the wire into its struct.

    Args:
        cls: the expected message model (``ScenarioManifest``, ...).
        data: UTF-8 JSON of one message (for a fragmented manifest, the reassembled whole).

    Returns:
        The validated struct (``struct_type(cls)``).

    Raises:
        IcdParseError: with the reason and message of :func:`mjtestbed.icd.parse_message`.
    """
    try:
        msg = _decoder_of(cls).decode(data)
        _run_checks(cls, msg)
        return msg
    except (msgspec.MsgspecError, ValidationError, ValueError, TypeError):
        pass
    return _disagree(cls, parse_message(cls, data))  # raises IcdParseError with the reason


def decoder(cls: type[_M]) -> Callable[[bytes | bytearray | memoryview | str], Any]:
    """``decode`` bound to ``cls`` (for :class:`~mjtestbed.transport.udp.DatagramReceiver`)."""
    dec = _decoder_of(cls)
    run = _run_checks

    def decode_one(data: bytes | bytearray | memoryview | str) -> Any:
        try:
            msg = dec.decode(data)
            run(cls, msg)
            return msg
        except (msgspec.MsgspecError, ValidationError, ValueError, TypeError):
            return _disagree(cls, parse_message(cls, data))

    return decode_one


def build(cls: type[_M], fields: Mapping[str, Any]) -> Any:
    """Validate Python values (dicts or the models' instances, tuples, enums or their strings).

    The values are checked by the same rules as ``cls(**fields)``, without the datagram size
    limit (a large manifest is sent in parts).

    Raises:
        pydantic.ValidationError: the error the model raises for these values.
    """
    struct = struct_type(cls)
    data = {k: _plain(v) for k, v in fields.items()}
    if issubclass(cls, Message):
        data.setdefault("schema_version", icd.SCHEMA_VERSION)
    try:
        msg = msgspec.convert(data, struct, strict=True)
        _run_checks(cls, msg)
        return msg
    except (msgspec.MsgspecError, ValidationError, ValueError, TypeError):
        pass
    return _disagree(cls, cls.model_validate(data, context={"unbounded": True}))


def _plain(value: Any) -> Any:
    """Model instances (a field's, or a list's items) as dicts; other values as they are.

    Only the models' own instances: any other object is refused, as the strict models do.
    """
    if isinstance(value, BaseModel):
        return value.model_dump()
    if type(value) in (list, tuple) and value and isinstance(value[0], BaseModel):
        return [v.model_dump() if isinstance(v, BaseModel) else v for v in value]
    return value


def encode(msg: Any) -> bytes:
    """Wire JSON of a struct from :func:`build` or :func:`decode` (fields at their default left
    out). A struct made with its constructor is not validated: use :func:`build`."""
    return _ENCODER.encode(msg)


def build_bytes(cls: type[_M], fields: Mapping[str, Any]) -> tuple[Any, bytes]:
    """:func:`build` then :func:`encode`: the validated struct and its wire JSON."""
    msg = build(cls, fields)
    return msg, _ENCODER.encode(msg)


def seal(msg: Any) -> tuple[Any, bytes]:
    """Encode a struct made with its constructors, then validate those bytes as a receiver does.

    The way to build a large message fast: constructors check nothing, so the wire bytes are
    decoded with every rule of the models (:func:`decode`) before they may be sent.

    Returns:
        The validated struct (decoded from the bytes) and the bytes.

    Raises:
        IcdParseError: a value breaks a rule (the reason and the field named, as a receiver
            would drop it).
    """
    data = _ENCODER.encode(msg)
    return decode(type(msg).MODEL, data), data


def items_valid(owner: type[Message], field: str, columns: Mapping[str, Any]) -> bool:
    """Whether items built from ``columns`` surely pass every per-item rule of ``owner.field``.

    ``columns`` maps item field names to the values of all the items: a float64 array (``(n,)``,
    or ``(n, k)`` for a k-tuple of floats), an int64 array, or a sequence of strings or enum
    members; or a tuple of names of float fields to one float64 array of their rows, ``(k, n)``,
    in that order (a k-tuple field takes k rows; the form of a kernel's columns: its values are
    reduced as one array). Every rule of the field's items is checked (finite floats, ranges,
    string lengths, enum members), read from the very struct the decoder uses, so the two cannot
    drift; a field left out must be at its default. True means a receiver decoding the items
    accepts them; False means not sure (a value breaks a rule, or a column of another form), and
    the caller seals the message, which decides and names the rule. The rules across items (unit
    quaternions, the id pattern, unique ids, world bounds) are the owner's: :func:`seal_items`
    and :func:`seal_columns` run them.
    """
    return _item_bounds(owner, field, columns) is not None


_ITEM_CHECKS: dict[
    tuple[type[BaseModel], str],
    tuple[dict[str, Callable[[Any], bool]], dict[str, tuple[tuple[int, ...], list[Any]]]],
] = {}

_Found = dict[str, tuple[list[Any], list[Any], np.ndarray, int, int]]
"""What :func:`_item_bounds` reduced, per float field: the smallest and largest value of each
row of the array it was part of, that array (``(rows, n)``) and the field's rows in it."""


def _item_bounds(owner: type[Message], field: str, columns: Mapping[str, Any]) -> _Found | None:
    """:func:`items_valid`'s decision, and what it found on the way: for each float field
    checked by its bounds, the row bounds it was checked by (:data:`_Found`). None: not sure."""
    found = _ITEM_CHECKS.get((owner, field))
    if found is None:
        info = _list_info(owner, field)
        fields = () if info is None else info.fields
        found = _ITEM_CHECKS[(owner, field)] = (
            {f.name: _column_check(f.type) for f in fields},
            {f.name: b for f in fields if (b := _float_bounds(f.type)) is not None},
        )
    checks, float_bounds = found
    if not checks:
        return None
    out: _Found = {}
    # float64 columns of the same length: their bounds checked on one array (min, max), one
    # row per item field (numpy reduces a contiguous row far faster than a column)
    names: list[str] = []
    arrays: list[np.ndarray] = []
    for name, values in columns.items():
        if type(name) is tuple:  # float fields' rows as one array
            stack = _stack(owner, field, float_bounds, name)
            if (
                stack is None
                or type(values) is not np.ndarray
                or values.dtype != np.float64
                or values.ndim != 2
                or values.shape[0] != stack[2]
            ):
                return None
            if values.shape[1] and not _stack_holds(stack, values, out):
                return None
            continue
        check = checks.get(name)
        if check is None:
            return None
        bounds = float_bounds.get(name)
        if bounds is not None and type(values) is np.ndarray and values.dtype == np.float64:
            if values.shape[1:] == bounds[0] and values.size:
                names.append(name)
                arrays.append(values.reshape(values.shape[0], -1).T)
                continue
        if not check(values):
            return None
    if len({a.shape[1] for a in arrays}) > 1:  # of other lengths: each on its own
        for name, a in zip(names, arrays, strict=True):
            stack = _stack(owner, field, float_bounds, (name,))
            if not _stack_holds(stack, a, out):  # type: ignore[arg-type]
                return None
    elif arrays:
        stack = _stack(owner, field, float_bounds, tuple(names))
        rows = arrays[0] if len(arrays) == 1 else np.concatenate(arrays, axis=0)
        if not _stack_holds(stack, rows, out):  # type: ignore[arg-type]
            return None
    return out


_Stack = tuple[
    tuple[list[Any], list[Any], list[Any], list[Any]],
    list[tuple[str, int, int]],
    int,
    tuple[np.ndarray, ...],
]

_STACKS: dict[tuple[type[BaseModel], str, tuple[str, ...]], _Stack | None] = {}


def _stack(
    owner: type[BaseModel],
    field: str,
    float_bounds: dict[str, tuple[tuple[int, ...], list[Any]]],
    names: tuple[str, ...],
) -> _Stack | None:
    """The bounds of the rows of the float fields ``names`` stacked in that order (``ge``,
    ``gt``, ``le``, ``lt`` per row, as lists and as float64 arrays), each field's rows and
    their number; None when a name is no float field bounded on both sides (made once per
    ``names``)."""
    key = (owner, field, names)
    if key in _STACKS:
        return _STACKS[key]
    stack: _Stack | None = None
    if all(type(n) is str and n in float_bounds for n in names) and len(set(names)) == len(names):
        limits: tuple[list[Any], list[Any], list[Any], list[Any]] = ([], [], [], [])
        at, row = [], 0
        for name in names:
            for item in float_bounds[name][1]:
                for side, value in zip(limits, item, strict=True):
                    side.append(value)
            k = len(float_bounds[name][1])
            at.append((name, row, row + k))
            row += k
        stack = (limits, at, row, tuple(np.array(side, dtype=np.float64) for side in limits))
    _STACKS[key] = stack
    return stack


def _stack_holds(stack: _Stack, rows: np.ndarray, out: _Found) -> bool:
    """Whether every row of ``rows`` (one per stacked row of ``stack``) lies within its bounds;
    the row bounds go into ``out`` by field name. A NaN fails every bound. Compiled
    (:func:`mjtestbed.icd.compiled.rows_within`), or with numpy where numba is missing."""
    (ge, gt, le, lt), at, _, arrays = stack
    if not rows.shape[1]:
        return True  # no items: no bounds to find
    compiled = _compiled()
    if compiled is not None:
        found = np.empty((2, rows.shape[0]))
        if not compiled.rows_within(rows, *arrays, found):
            return False
        lo, hi = found.tolist()
        for name, a, b in at:
            out[name] = (lo, hi, rows, a, b)
        return True
    lo, hi = _row_bounds(rows)
    if not (
        all(map(operator.ge, lo, ge))
        and all(map(operator.gt, lo, gt))
        and all(map(operator.le, hi, le))
        and all(map(operator.lt, hi, lt))
    ):
        return False
    for name, a, b in at:
        out[name] = (lo, hi, rows, a, b)
    return True


def _row_bounds(rows: np.ndarray) -> tuple[list[Any], list[Any]]:
    """The smallest and largest value of each row of a 2-D array (as Python lists), reduced
    over a contiguous copy: the same values as along the columns of its transpose, at a
    fraction of the cost (a NaN in a row gives NaN, which fails every bound)."""
    c = np.ascontiguousarray(rows)
    return np.minimum.reduce(c, axis=1).tolist(), np.maximum.reduce(c, axis=1).tolist()


def _float_bounds(tp: Any) -> tuple[tuple[int, ...], list[tuple[Any, Any, Any, Any]]] | None:
    """For a float field (or a tuple of floats) bounded on both sides, the shape of a row of
    its column (``()`` or ``(k,)``) and each item's ``(ge, gt, le, lt)``; None for any other
    field. A bound the rule leaves out is an infinity: with the bound on the same side it
    refuses nothing more (that bound is finite: it refuses the infinity too), so the four
    bounds decide as the rule does; a NaN fails both sides, and an infinity one."""
    mi = msgspec.inspect
    if isinstance(tp, mi.UnionType):
        others = [t for t in tp.types if not isinstance(t, mi.NoneType)]
        return _float_bounds(others[0]) if len(others) == 1 and len(tp.types) == 2 else None
    items = tp.item_types if isinstance(tp, mi.TupleType) else (tp,)
    limits = []
    inf = float("inf")
    for t in items:
        if not isinstance(t, mi.FloatType) or (t.ge is None and t.gt is None):
            return None
        if t.le is None and t.lt is None:
            return None
        if t.multiple_of is not None:
            return None
        limits.append(
            tuple(-inf if v is None else v for v in (t.ge, t.gt))
            + tuple(inf if v is None else v for v in (t.le, t.lt))
        )
    return ((len(items),) if isinstance(tp, mi.TupleType) else ()), limits


def seal_items(msg: Any, field: str, columns: Mapping[str, Any] | None = None) -> tuple[Any, bytes]:
    """:func:`seal`, without decoding the items of the list ``field`` again.

    For a message whose items were each checked field by field: made by :func:`build` or
    ``msgspec.convert``, or with the constructors from columns that :func:`items_valid`
    accepted. The rest of the message is validated from its own bytes, and the message's rules
    across fields and items run on the whole, or, given the ``columns`` of every item (in
    order) where the message's rules have a column form (a manifest's entities: ``id``,
    ``quat_wxyz``, ``position_m``), on those. Whatever is refused goes to :func:`seal`, which
    names the rule; the bytes are :func:`seal`'s.
    """
    hold = _COLUMN_RULES.get((type(msg).MODEL, field))

    def held(items: tuple[Any, ...]) -> bool:
        return (
            columns is not None
            and hold is not None
            and len(columns["id"]) == len(items)
            and hold(msg, columns)
        )

    return _seal_checked(msg, field, held)


def seal_columns(msg: Any, field: str, columns: Mapping[str, Any]) -> tuple[Any, bytes]:
    """:func:`seal` of a message whose list ``field`` begins with items made with the
    constructors from ``columns`` (in :func:`items_valid`'s forms, ``id`` among them) and ends
    with items each checked field by field (made by :func:`build` or ``msgspec.convert``: a
    manifest's goal marker and depots).

    The columns are checked by every per-item rule (:func:`items_valid`); the message's rules
    across items, where they have a column form (a manifest's entities: the id pattern, unique
    ids, unit quaternions, inside ``world_bounds``), run on the columns, reusing the row bounds
    the per-item rules found, and on the last items; the rest of the message is validated from
    its own bytes. Whatever is not surely valid goes to :func:`seal`, which decodes the bytes
    and names the rule; the bytes are :func:`seal`'s.
    """
    model = type(msg).MODEL
    found = _item_bounds(model, field, columns)
    if found is None:
        return seal(msg)
    hold = _LEADING_COLUMN_RULES.get((model, field))

    def held(items: tuple[Any, ...]) -> bool:
        return hold is not None and hold(msg, columns, found)

    return _seal_checked(msg, field, held)


def _seal_checked(
    msg: Any, field: str, held: Callable[[tuple[Any, ...]], bool]
) -> tuple[Any, bytes]:
    """:func:`seal` of a message whose items of the list ``field`` each pass their own rules:
    the rest from its bytes, then the message's rules (its rules across items only unless
    ``held(items)``)."""
    model = type(msg).MODEL
    data = _ENCODER.encode(msg)
    info = _list_info(model, field, whole=True)
    items = getattr(msg, field)
    if info is not None and (info.max_length is None or len(items) <= info.max_length):
        try:
            decode(model, _ENCODER.encode(msgspec.structs.replace(msg, **{field: ()})))
            _run_checks(model, msg, but=model._check if held(items) else None)
            return msg, data
        except (IcdParseError, ValidationError, ValueError, TypeError):
            pass
    return decode(model, data), data


def _manifest_entities_hold(msg: Any, columns: Mapping[str, Any]) -> bool:
    """Whether a manifest's entities, as the columns they were made from, surely pass the
    manifest's rules across entities (``ScenarioManifest._check``: the id pattern, unit
    quaternions, unique ids, inside ``world_bounds``): its decisions, on arrays. False: not
    sure (the manifest's own check decides)."""
    ids, quat, pos = columns["id"], columns["quat_wxyz"], columns["position_m"]
    n = len(ids)
    for a, width in ((quat, 4), (pos, 3)):
        if type(a) is not np.ndarray or a.dtype != np.float64 or a.shape != (n, width):
            return False
    if n == 0:
        return True
    if not icd._ids_hold(list(ids)):
        return False
    w, x, y, z = np.ascontiguousarray(quat.T)
    with np.errstate(over="ignore", invalid="ignore"):  # a huge component: inf, refused
        norm = np.sqrt(w * w + x * x + y * y + z * z)  # _unit_quat's operations, in its order
    if not (np.abs(norm - 1.0) <= icd.QUAT_NORM_TOLERANCE).all():
        return False
    (x0, y0, z0), (x1, y1, z1) = _row_bounds(pos.T)
    return _inside(msg.world_bounds, x0, y0, z0, x1, y1, z1)


def _inside(b: Any, x0: float, y0: float, z0: float, x1: float, y1: float, z1: float) -> bool:
    return (
        b.x_min_m <= x0
        and x1 <= b.x_max_m
        and b.y_min_m <= y0
        and y1 <= b.y_max_m
        and b.z_min_m <= z0
        and z1 <= b.z_max_m
    )


def _manifest_columns_hold(msg: Any, columns: Mapping[str, Any], found: _Found) -> bool:
    """:func:`_manifest_entities_hold` for a manifest whose first entities were made from
    ``columns`` (checked by :func:`_item_bounds`, which ``found`` their row bounds) and whose
    others were checked field by field: the manifest's rules across entities, on the columns
    (the positions' smallest and largest values are those the per-item rules found) and on the
    others one by one. False: not sure (the manifest's own check decides)."""
    ids = columns.get("id")
    items = msg.entities
    if ids is None or len(items) < len(ids):
        return False
    n = len(ids)
    rest = items[n:]
    if not icd._ids_hold([*ids, *(e.id for e in rest)]):
        return False
    b = msg.world_bounds
    if n:
        quat, pos = found.get("quat_wxyz"), found.get("position_m")
        if quat is None or pos is None:
            return False
        lo, hi, rows, at, to = quat
        if min(lo[at:to]) < -2.0 or max(hi[at:to]) > 2.0:
            return False  # no unit quaternion has such a part (and no square overflows below)
        if not _unit_rows(rows[at:to]):
            return False
        lo, hi, _, at, to = pos
        if not _inside(b, *lo[at:to], *hi[at:to]):
            return False
    for e in rest:
        try:
            icd._unit_quat(e.quat_wxyz)
        except ValueError:
            return False
        x, y, z = e.position_m
        if not _inside(b, x, y, z, x, y, z):
            return False
    return True


def _unit_rows(q: np.ndarray) -> bool:
    """Whether the quaternions given as rows ``(4, n)`` (w, x, y, z; every part within
    [-2, 2]) are all unit ones by ``_unit_quat``'s rule: its operations, in its order
    (compiled; the same with numpy where numba is missing)."""
    compiled = _compiled()
    if compiled is not None:
        return bool(compiled.unit_rows(q, icd.QUAT_NORM_TOLERANCE))
    sq = q * q
    norm = sq[0] + sq[1]
    norm += sq[2]
    norm += sq[3]
    np.sqrt(norm, out=norm)
    norm -= 1.0
    np.abs(norm, out=norm)
    return bool((norm <= icd.QUAT_NORM_TOLERANCE).all())


_COMPILED: list[Any] = []


def _compiled() -> Any:
    """:mod:`mjtestbed.icd.compiled`, imported on first use; None without numba."""
    if not _COMPILED:
        try:
            from mjtestbed.icd import compiled
        except ImportError:  # pragma: no cover - numba is a dependency
            compiled = None
        _COMPILED.append(compiled)
    return _COMPILED[0]


# Lists whose owner's rules across items (its ``_check``) have a column form, for seal_items
# (the columns of every item) and seal_columns (of the first items, with their row bounds).
_COLUMN_RULES: dict[tuple[type[BaseModel], str], Callable[[Any, Mapping[str, Any]], bool]] = {
    (icd.ScenarioManifest, "entities"): _manifest_entities_hold,
}
_LEADING_COLUMN_RULES: dict[
    tuple[type[BaseModel], str], Callable[[Any, Mapping[str, Any], _Found], bool]
] = {
    (icd.ScenarioManifest, "entities"): _manifest_columns_hold,
}


_LIST_INFO: dict[tuple[type[BaseModel], str], Any] = {}


def _list_info(model: type[BaseModel], field: str, whole: bool = False) -> Any:
    """msgspec's type of the list ``model.field`` (``whole``) or of its struct items; None when
    the field is no list of structs without rules of their own (only those may skip decoding)."""
    key = (model, field)
    if key not in _LIST_INFO:
        found = None
        for f in msgspec.inspect.type_info(struct_type(model)).fields:
            tp = f.type
            if f.name == field and isinstance(tp, msgspec.inspect.VarTupleType):
                item = tp.item_type
                item_model = getattr(getattr(item, "cls", None), "MODEL", None)
                if isinstance(item, msgspec.inspect.StructType) and not _CHECKS.get(item_model):
                    found = tp
        _LIST_INFO[key] = found
    tp = _LIST_INFO[key]
    return tp if tp is None or whole else tp.item_type


def _in_range(tp: Any) -> Callable[[Any, Any], bool] | None:
    """``in_range(lo, hi)``: the smallest and largest value pass the bounds of ``tp``; None
    for a rule other than bounds. A NaN fails every bound."""
    if getattr(tp, "multiple_of", None) is not None:
        return None
    ge, gt, le, lt = tp.ge, tp.gt, tp.le, tp.lt

    def in_range(lo: Any, hi: Any) -> bool:
        return (
            (ge is None or lo >= ge)
            and (gt is None or lo > gt)
            and (le is None or hi <= le)
            and (lt is None or hi < lt)
        )

    return in_range


def _never(values: Any) -> bool:
    return False


def _column_check(tp: Any) -> Callable[[Any], bool]:
    """``check(values)``: every value of a column surely passes the rules of the msgspec type
    ``tp`` (made once per item field; see :func:`items_valid` for the forms of a column)."""
    mi = msgspec.inspect
    if isinstance(tp, mi.UnionType):  # Optional[X]: a column of X (None is never in an array)
        others = [t for t in tp.types if not isinstance(t, mi.NoneType)]
        return _column_check(others[0]) if len(others) == 1 and len(tp.types) == 2 else _never
    if isinstance(tp, mi.TupleType):
        return _tuple_check(tp)
    if isinstance(tp, mi.FloatType | mi.IntType):
        return _number_check(tp)
    if isinstance(tp, mi.EnumType):
        kinds = {tp.cls}
        return lambda values: _sequence(values, lambda v: set(map(type, v)) == kinds)
    if isinstance(tp, mi.StrType):
        return _string_check(tp)
    return lambda values: _sequence(values, _never)


def _string_check(tp: Any) -> Callable[[Any], bool]:
    """A column of strings; a list whose items are the very objects of the last list that
    passed (a kernel's ids, the same every tick) passes without checking them again."""
    held: list[tuple[str, ...]] = [()]

    def check(values: Any) -> bool:
        last = held[0]
        if type(values) is list and len(values) == len(last) and all(map(is_, values, last)):
            return True
        ok = _sequence(values, lambda v: _strings_ok(tp, v))
        if ok and type(values) is list:
            held[0] = tuple(values)  # exact str objects (``_strings_ok`` checked the types)
        return ok

    return check


def _sequence(values: Any, check: Callable[[list[Any]], bool]) -> bool:
    """A column of Python values (not an array): empty, or passing ``check`` as a list."""
    if isinstance(values, np.ndarray):
        return values.size == 0
    values = list(values)
    return not values or check(values)


def _number_check(tp: Any) -> Callable[[Any], bool]:
    """A float64 (``FloatType``) or int64 (``IntType``: msgspec's range) array of shape (n,)."""
    in_range = _in_range(tp)
    floats = isinstance(tp, msgspec.inspect.FloatType)
    dtype = np.dtype(np.float64 if floats else np.int64)

    def check(values: Any) -> bool:
        if not isinstance(values, np.ndarray):
            return _sequence(values, _never)
        if values.size == 0:
            return True
        if in_range is None or values.ndim != 1 or values.dtype != dtype:
            return False
        lo, hi = np.minimum.reduce(values), np.maximum.reduce(values)  # values.min(), .max()
        if floats:
            return bool(np.isfinite(values).all()) and in_range(lo, hi)
        return in_range(int(lo), int(hi))

    return check


def _tuple_check(tp: Any) -> Callable[[Any], bool]:
    """A float64 array of shape (n, k) for a k-tuple; checked as one array when every item has
    the same rules (a position, a quaternion), else column by column."""
    items = tp.item_types
    k = len(items)
    per_item = [_column_check(t) for t in items]
    same = all(t == items[0] for t in items)
    whole = _column_check(items[0]) if same else None

    def check(values: Any) -> bool:
        if not isinstance(values, np.ndarray):
            return _sequence(values, _never)
        if values.size == 0:
            return True
        if values.ndim != 2 or values.shape[1] != k:
            return False
        if whole is not None:
            return whole(values.reshape(-1))
        return all(c(values[:, i]) for i, c in enumerate(per_item))

    return check


def _strings_ok(tp: Any, values: list[Any]) -> bool:
    if set(map(type, values)) != {str}:
        return False
    lengths = list(map(len, values))
    if (tp.min_length is not None and min(lengths) < tp.min_length) or (
        tp.max_length is not None and max(lengths) > tp.max_length
    ):
        return False
    if tp.pattern is not None:
        search = re.compile(tp.pattern).search
        return all(search(v) is not None for v in values)
    return True


def to_model(msg: Any) -> Any:
    """The pydantic message of a struct (validated again by the model)."""
    model = type(msg).MODEL
    try:
        return model.model_validate(msgspec.to_builtins(msg), context={"unbounded": True})
    except ValidationError as exc:  # only for a struct made with its constructor
        raise IcdParseError(DropReason.SCHEMA_INVALID, format_validation_error(exc)) from None


for _cls in icd.WIRE_MESSAGES:  # generate at import: an unknown rule fails here, not later
    struct_type(_cls)
del _cls
