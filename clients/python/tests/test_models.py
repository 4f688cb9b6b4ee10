"""The hand-written wrappers agree with the generated descriptors, field by field (no server needed).

``EngineParams`` is written out by hand so it can have docstrings, real
``None`` defaults and Python enums; these tests are what keep it from
drifting from ``semmap.v1.EngineParams``: a field added to the proto and not
to the dataclass (or renamed, retyped, or made non-optional) fails here.
"""

from __future__ import annotations

import dataclasses
import enum
import typing

import pytest
from google.protobuf.descriptor import FieldDescriptor

from semmap_client import EngineParams
from semmap_client.pb import session_pb2

PROTO = session_pb2.EngineParams.DESCRIPTOR

# The Python type a proto scalar field is set from.
PYTHON_TYPE: dict[int, type] = {
    FieldDescriptor.TYPE_BOOL: bool,
    FieldDescriptor.TYPE_DOUBLE: float,
    FieldDescriptor.TYPE_FLOAT: float,
    FieldDescriptor.TYPE_INT32: int,
    FieldDescriptor.TYPE_INT64: int,
    FieldDescriptor.TYPE_UINT32: int,
    FieldDescriptor.TYPE_UINT64: int,
    FieldDescriptor.TYPE_STRING: str,
}


def test_engine_params_has_every_proto_field_in_order() -> None:
    # Same names in the same order, so positional construction follows the
    # field numbers and ``to_pb`` (which walks the dataclass) sets them all.
    assert [f.name for f in dataclasses.fields(EngineParams)] == [f.name for f in PROTO.fields]


@pytest.mark.parametrize("proto_field", list(PROTO.fields), ids=lambda f: f.name)
def test_engine_params_field_matches_the_descriptor(proto_field: FieldDescriptor) -> None:
    ours = {f.name: f for f in dataclasses.fields(EngineParams)}
    assert proto_field.name in ours, f"EngineParams has no {proto_field.name}: add it to models.py"
    field = ours[proto_field.name]
    hint = typing.get_type_hints(EngineParams)[proto_field.name]
    assert not proto_field.is_repeated, "a repeated field needs a tuple, not handled yet"
    if proto_field.type == FieldDescriptor.TYPE_ENUM:
        # An enum is our IntEnum with the proto's numbers, defaulting to the
        # zero (UNSPECIFIED) value, which means "server default" on the wire.
        assert isinstance(hint, type) and issubclass(hint, enum.IntEnum), f"{proto_field.name}: {hint} is not an IntEnum"
        values = proto_field.enum_type.values
        assert {m.value for m in hint} == {v.number for v in values}
        for v in values:
            assert v.name.endswith("_" + hint(v.number).name), f"{v.name} is {hint(v.number)!r}"
        assert field.default is hint(0)
    else:
        # A scalar must be `optional` in the proto (explicit presence) so
        # that None, not sent, can mean "server default" distinctly from 0.
        assert proto_field.has_presence, f"{proto_field.name} is not optional in the proto: 0 would read as unset"
        assert field.default is None
        assert hint == PYTHON_TYPE[proto_field.type] | None


# A value per proto type that differs from the proto's zero value, to see
# every field set on the message.
SAMPLE: dict[int, object] = {
    FieldDescriptor.TYPE_BOOL: True,
    FieldDescriptor.TYPE_DOUBLE: 0.125,
    FieldDescriptor.TYPE_UINT32: 7,
}


def test_to_pb_sets_exactly_the_given_fields() -> None:
    assert EngineParams().to_pb().ByteSize() == 0, "nothing given, nothing sent: the server defaults everything"
    hints = typing.get_type_hints(EngineParams)
    # An enum takes its last member (never the zero value); a scalar its SAMPLE.
    values = {f.name: list(hints[f.name])[-1] if f.type == FieldDescriptor.TYPE_ENUM else SAMPLE[f.type] for f in PROTO.fields}
    m = EngineParams(**values).to_pb()  # type: ignore[arg-type]
    for f in PROTO.fields:
        if f.has_presence:
            assert m.HasField(f.name), f.name
        assert getattr(m, f.name) == values[f.name], f.name
    # One field alone sets that field alone.
    only = EngineParams(heading_gain=0.25).to_pb()
    assert [f.name for f, _ in only.ListFields()] == ["heading_gain"]
    # False and 0.0 are values, not "unset": presence keeps them.
    zero = EngineParams(keep_belief_on_create=False, heading_sd_rad=0.0).to_pb()
    assert zero.HasField("keep_belief_on_create") and zero.HasField("heading_sd_rad")
