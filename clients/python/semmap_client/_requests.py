"""The requests both clients send and the answers both read, in one place.

``Client`` (grpcio) and ``AsyncClient`` (grpc.aio) differ only in how they
call; what they send and how they convert what comes back is built here.
"""

from __future__ import annotations

from collections.abc import Sequence

from .models import (
    EngineParams,
    GeoOrigin,
    Leg,
    LikelihoodResult,
    MapFormat,
    Observation,
    OntologyClass,
    RdfFormat,
    Reasoning,
    Relatedness,
    Relation,
    ResultFormat,
    pb_enum,
)
from .pb import ontology_pb2, query_pb2, session_pb2

SESSION_HEADER = "semmap-session-id"
"""The header naming the session a call is about, sent with every call about one session.

Its value is the call's session id. The server does not read it: a router in
front of many localizers hashes it to send all of a session's calls to the
same one (``docs/haproxy.cfg``). Calls about no single session (ontologies,
``ListSessions``, ``Query``) carry none.
"""

Metadata = tuple[tuple[str, str], ...]


def about(session_id: str) -> Metadata:
    """The metadata of a call about ``session_id``: ``SESSION_HEADER`` with the id.

    Empty for an empty id (the server makes one up) or one that is no valid
    header value (not printable ASCII): the server refuses such an id with
    its own message, which a header grpcio would not send must not hide.
    """
    if session_id and session_id.isascii() and session_id.isprintable():
        return ((SESSION_HEADER, session_id),)
    return ()


def odometry(legs: Sequence[Leg | tuple[float, float]] | None, displacement: tuple[float, float] | None) -> Observation:
    """The odometry of a step as an ``Observation`` without labels."""
    return Observation(
        labels=(),
        legs=tuple(l if isinstance(l, Leg) else Leg(*l) for l in legs or ()),
        displacement=displacement,
    )


def create_session(
    ontology: str, session_id: str, language: str, params: EngineParams | None, origin: GeoOrigin | None
) -> session_pb2.CreateSessionRequest:
    req = session_pb2.CreateSessionRequest(ontology=ontology, session_id=session_id, language=language)
    if params is not None:
        req.params.CopyFrom(params.to_pb())
    if origin is not None:
        req.origin.CopyFrom(origin.to_pb())
    return req


def localize(
    session_id: str,
    labels: Sequence[str],
    legs: Sequence[Leg | tuple[float, float]] | None,
    displacement: tuple[float, float] | None,
) -> session_pb2.LocalizeRequest:
    odo = odometry(legs, displacement).odometry_pb()
    return session_pb2.LocalizeRequest(session_id=session_id, odometry=odo, labels=list(labels))


def walk_step(
    session_id: str,
    labels: Sequence[str],
    legs: Sequence[Leg | tuple[float, float]] | None,
    displacement: tuple[float, float] | None,
) -> session_pb2.WalkRequest:
    odo = odometry(legs, displacement).odometry_pb()
    return session_pb2.WalkRequest(session_id=session_id, odometry=odo, labels=list(labels))


def walk_observation(session_id: str, obs: Observation) -> session_pb2.WalkRequest:
    return session_pb2.WalkRequest(session_id=session_id, odometry=obs.odometry_pb(), labels=list(obs.labels))


def import_map(
    content: bytes,
    ontology: str,
    format: MapFormat,
    session_id: str,
    language: str,
    params: EngineParams | None,
    start_place_id: int,
    origin: GeoOrigin | None,
) -> session_pb2.ImportMapRequest:
    return session_pb2.ImportMapRequest(
        content=content,
        format=pb_enum(format),
        session=create_session(ontology, session_id, language, params, origin),
        start_place_id=start_place_id,
    )


def load_ontology(
    name: str,
    content: bytes,
    format: RdfFormat,
    file_name: str,
    graphs: Sequence[str],
    reasoning: Reasoning,
    preferred_namespaces: Sequence[str] = (),
) -> ontology_pb2.LoadOntologyRequest:
    return ontology_pb2.LoadOntologyRequest(
        name=name,
        content=content,
        format=pb_enum(format),
        file_name=file_name,
        graphs=list(graphs),
        reasoning=pb_enum(reasoning),
        preferred_namespaces=list(preferred_namespaces),
    )


def relatedness(r: ontology_pb2.RelateResponse) -> Relatedness:
    return Relatedness(OntologyClass.from_pb(r.a), OntologyClass.from_pb(r.b), Relation.from_pb(r.relation), r.likelihood)


def likelihood_result(r: ontology_pb2.LikelihoodResponse) -> LikelihoodResult:
    return LikelihoodResult(r.likelihood, OntologyClass.from_pb(r.matched), Relation.from_pb(r.relation), tuple(r.per_class))


def query(
    query: str,
    sessions: Sequence[str],
    ontologies: Sequence[str],
    format: ResultFormat,
    timeout_ms: int,
    row_limit: int,
    commit_tokens: Sequence[str] = (),
) -> query_pb2.QueryRequest:
    return query_pb2.QueryRequest(
        query=query,
        sessions=list(sessions),
        ontologies=list(ontologies),
        format=pb_enum(format),
        timeout_ms=timeout_ms,
        row_limit=row_limit,
        commit_tokens=list(commit_tokens),
    )
