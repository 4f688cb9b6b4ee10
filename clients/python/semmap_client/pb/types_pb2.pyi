from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class RelationKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    RELATION_KIND_UNSPECIFIED: _ClassVar[RelationKind]
    RELATION_KIND_SAME: _ClassVar[RelationKind]
    RELATION_KIND_PARENT: _ClassVar[RelationKind]
    RELATION_KIND_CHILD: _ClassVar[RelationKind]
    RELATION_KIND_SIBLING: _ClassVar[RelationKind]
    RELATION_KIND_ANCESTOR: _ClassVar[RelationKind]
    RELATION_KIND_DESCENDANT: _ClassVar[RelationKind]
    RELATION_KIND_UNRELATED: _ClassVar[RelationKind]
RELATION_KIND_UNSPECIFIED: RelationKind
RELATION_KIND_SAME: RelationKind
RELATION_KIND_PARENT: RelationKind
RELATION_KIND_CHILD: RelationKind
RELATION_KIND_SIBLING: RelationKind
RELATION_KIND_ANCESTOR: RelationKind
RELATION_KIND_DESCENDANT: RelationKind
RELATION_KIND_UNRELATED: RelationKind

class Relation(_message.Message):
    __slots__ = ("kind", "hops")
    KIND_FIELD_NUMBER: _ClassVar[int]
    HOPS_FIELD_NUMBER: _ClassVar[int]
    kind: RelationKind
    hops: int
    def __init__(self, kind: _Optional[_Union[RelationKind, str]] = ..., hops: _Optional[int] = ...) -> None: ...

class Leg(_message.Message):
    __slots__ = ("heading_rad", "distance_m", "heading_sd_rad", "distance_sd_m")
    HEADING_RAD_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    HEADING_SD_RAD_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_SD_M_FIELD_NUMBER: _ClassVar[int]
    heading_rad: float
    distance_m: float
    heading_sd_rad: float
    distance_sd_m: float
    def __init__(self, heading_rad: _Optional[float] = ..., distance_m: _Optional[float] = ..., heading_sd_rad: _Optional[float] = ..., distance_sd_m: _Optional[float] = ...) -> None: ...

class GeoOrigin(_message.Message):
    __slots__ = ("latitude_deg", "longitude_deg", "altitude_m", "y_axis_bearing_deg")
    LATITUDE_DEG_FIELD_NUMBER: _ClassVar[int]
    LONGITUDE_DEG_FIELD_NUMBER: _ClassVar[int]
    ALTITUDE_M_FIELD_NUMBER: _ClassVar[int]
    Y_AXIS_BEARING_DEG_FIELD_NUMBER: _ClassVar[int]
    latitude_deg: float
    longitude_deg: float
    altitude_m: float
    y_axis_bearing_deg: float
    def __init__(self, latitude_deg: _Optional[float] = ..., longitude_deg: _Optional[float] = ..., altitude_m: _Optional[float] = ..., y_axis_bearing_deg: _Optional[float] = ...) -> None: ...

class Displacement(_message.Message):
    __slots__ = ("dx_m", "dy_m")
    DX_M_FIELD_NUMBER: _ClassVar[int]
    DY_M_FIELD_NUMBER: _ClassVar[int]
    dx_m: float
    dy_m: float
    def __init__(self, dx_m: _Optional[float] = ..., dy_m: _Optional[float] = ...) -> None: ...

class Odometry(_message.Message):
    __slots__ = ("displacement", "legs")
    DISPLACEMENT_FIELD_NUMBER: _ClassVar[int]
    LEGS_FIELD_NUMBER: _ClassVar[int]
    displacement: Displacement
    legs: Legs
    def __init__(self, displacement: _Optional[_Union[Displacement, _Mapping]] = ..., legs: _Optional[_Union[Legs, _Mapping]] = ...) -> None: ...

class Legs(_message.Message):
    __slots__ = ("legs",)
    LEGS_FIELD_NUMBER: _ClassVar[int]
    legs: _containers.RepeatedCompositeFieldContainer[Leg]
    def __init__(self, legs: _Optional[_Iterable[_Union[Leg, _Mapping]]] = ...) -> None: ...

class Point(_message.Message):
    __slots__ = ("x_m", "y_m")
    X_M_FIELD_NUMBER: _ClassVar[int]
    Y_M_FIELD_NUMBER: _ClassVar[int]
    x_m: float
    y_m: float
    def __init__(self, x_m: _Optional[float] = ..., y_m: _Optional[float] = ...) -> None: ...

class OntologyClass(_message.Message):
    __slots__ = ("iri", "label")
    IRI_FIELD_NUMBER: _ClassVar[int]
    LABEL_FIELD_NUMBER: _ClassVar[int]
    iri: str
    label: str
    def __init__(self, iri: _Optional[str] = ..., label: _Optional[str] = ...) -> None: ...
