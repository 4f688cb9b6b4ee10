"""Python client of the semmap gRPC service (semantic topological localization and mapping).

>>> from semmap_client import Client
>>> with Client("127.0.0.1:50051") as c:          # doctest: +SKIP
...     s = c.create_session("urban")
...     step = c.localize(s.id, ["bakery"])

For asyncio, ``semmap_client.aio.AsyncClient`` has the same surface with
coroutines. Results are the dataclasses of ``semmap_client.models``; failures raise
``SemmapError`` with the gRPC status code and message. Every call about one
session carries its id in the ``SESSION_HEADER`` (``semmap-session-id``)
header, for a router's session affinity. The generated protobuf/gRPC stubs
are in ``semmap_client.pb``.
"""

from ._requests import SESSION_HEADER
from .client import Client, MapWatch, QueryAnswer, Row, Walker
from .errors import SemmapError
from .models import (
    ClosureCheck,
    DecisionRule,
    EngineParams,
    ExportedMap,
    GeoOrigin,
    Hypothesis,
    LabelMatch,
    Leg,
    LikelihoodModel,
    LikelihoodResult,
    Map,
    MapFormat,
    Observation,
    ObservedClass,
    OntologyClass,
    ResolvedClasses,
    OntologyInfo,
    Place,
    Point,
    RawResult,
    RdfFormat,
    Reasoning,
    Relatedness,
    Relation,
    RelationKind,
    ResultFormat,
    SaidWord,
    SessionInfo,
    Step,
    Transition,
)

__all__ = [
    "Client",
    "ClosureCheck",
    "MapWatch",
    "DecisionRule",
    "EngineParams",
    "ExportedMap",
    "GeoOrigin",
    "Hypothesis",
    "LabelMatch",
    "Leg",
    "LikelihoodModel",
    "LikelihoodResult",
    "Map",
    "MapFormat",
    "Observation",
    "ObservedClass",
    "OntologyClass",
    "ResolvedClasses",
    "OntologyInfo",
    "Place",
    "Point",
    "QueryAnswer",
    "RawResult",
    "RdfFormat",
    "Reasoning",
    "Relatedness",
    "Relation",
    "RelationKind",
    "ResultFormat",
    "Row",
    "SESSION_HEADER",
    "SaidWord",
    "SemmapError",
    "SessionInfo",
    "Step",
    "Transition",
    "Walker",
]
